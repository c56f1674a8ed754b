"""MAT v5 files that crash ``scipy.io.loadmat`` (SIGSEGV) are refused in one line first.

scipy's v5 reader (1.17 and earlier) indexes its C table of dtypes with a numeric or char
element's type code unchecked (scipy PRs #25349, #25829): a code with no dtype (0, 8, 10, 11,
14, 15, >= 19) kills the process, and so does a nesting of cells deep enough to overflow the C
stack, and a char array with no dimensions (scipy's ``chars_to_strings`` reads the shape of a
0-d array). ``mvtest ingest`` of such a damaged file must give one line, not exit 139
(:mod:`mvtest.io.readers._mat5_check` walks the element headers before scipy reads them).

Every crashing case is read in a subprocess, so a regression fails this test instead of
killing pytest. The files are built here byte by byte (little-endian v5: header, then
miMATRIX elements of tag, array flags, dims, name, data), plus two files found by fuzzing
(tests/data/mat/): ``segv_dtype_byte_flip.mat``, savemat's output with one byte of the first
variable's data tag changed from 9 (miDOUBLE) to 250; ``segv_char_no_dims.mat``, a struct
array whose char field lost its dims (their byte count 8 changed to 0), among other damage.
"""

from __future__ import annotations

import io
import struct
import subprocess
import sys
import zlib
from pathlib import Path

import numpy as np
import pytest

from mvtest.io.readers import mat_reader
from mvtest.io.readers._mat5_check import MAX_DEPTH, check_mat5

DATA = Path(__file__).parent / "data" / "mat"
MI_INT8, MI_INT32, MI_UINT32, MI_DOUBLE, MI_MATRIX, MI_COMPRESSED, MI_UTF8 = 1, 5, 6, 9, 14, 15, 16
MX_CELL, MX_STRUCT, MX_CHAR, MX_SPARSE, MX_DOUBLE = 1, 2, 4, 5, 6


def _header() -> bytes:
    text = b"MATLAB 5.0 MAT-file, built by mvtest's tests"
    return text.ljust(116, b" ") + b"\0" * 8 + struct.pack("<H", 0x0100) + b"IM"


def _el(mdtype: int, data: bytes) -> bytes:
    """A data element: full tag, data, padding to 8 bytes."""
    return struct.pack("<II", mdtype, len(data)) + data + b"\0" * (-len(data) % 8)


def _small(mdtype: int, data: bytes) -> bytes:
    """A small data element (<= 4 bytes packed into the tag)."""
    return struct.pack("<HH", mdtype, len(data)) + data.ljust(4, b"\0")


def _matrix(mclass: int, dims: list[int], name: bytes, *parts: bytes, flags: int = 0) -> bytes:
    body = (
        _el(MI_UINT32, struct.pack("<II", mclass | flags, 0))
        + _el(MI_INT32, struct.pack(f"<{len(dims)}i", *dims))
        + _el(MI_INT8, name)
        + b"".join(parts)
    )
    return struct.pack("<II", MI_MATRIX, len(body)) + body


def _vector(name: bytes, values: list[float], mdtype: int = MI_DOUBLE) -> bytes:
    return _matrix(
        MX_DOUBLE, [1, len(values)], name, _el(mdtype, struct.pack(f"<{len(values)}d", *values))
    )


def _cells(depth: int) -> bytes:
    """A 1x1 cell in a 1x1 cell ... ``depth`` levels around a 4-sample vector."""
    inner = _vector(b"", [1.0, 2.0, 3.0, 4.0])
    for level in range(depth):
        inner = _matrix(MX_CELL, [1, 1], b"c" if level == depth - 1 else b"", inner)
    return inner


def _file(*variables: bytes) -> bytes:
    return _header() + b"".join(variables)


GOOD = _vector(b"a1", [0.0, 1.0, 0.0, -1.0])
CRASHERS = {  # name -> (file bytes, what the message says)
    "numeric type code 0": (
        _file(GOOD, _vector(b"a2", [1.0, 2.0], mdtype=0)),
        "a numeric array has an unknown data type code 0",
    ),
    "numeric type code 8 (reserved)": (
        _file(_vector(b"a2", [1.0, 2.0], mdtype=8)),
        "unknown data type code 8",
    ),
    "numeric type code 14 (miMATRIX)": (
        _file(_vector(b"a2", [1.0, 2.0], mdtype=MI_MATRIX)),
        "unknown data type code 14",
    ),
    "numeric type code 250": (
        _file(_vector(b"a2", [1.0, 2.0], mdtype=250)),
        "unknown data type code 250",
    ),
    "small element of type 0": (
        _file(_matrix(MX_DOUBLE, [1, 1], b"x", _small(0, b"\1\2\3\4"))),
        "unknown data type code 0",
    ),
    "imaginary part of type 11": (
        _file(
            _matrix(
                MX_DOUBLE,
                [1, 1],
                b"z",
                _el(MI_DOUBLE, b"\0" * 8),
                _el(11, b"\0" * 8),
                flags=1 << 11,
            )
        ),
        "unknown data type code 11",
    ),
    "char data of type 10": (
        _file(GOOD, _matrix(MX_CHAR, [1, 2], b"s", _el(10, b"ab"))),
        "a char array has an unknown data type code 10",
    ),
    "char array without dimensions": (
        _file(GOOD, _matrix(MX_CHAR, [], b"s", _el(MI_INT8, b"xy"))),
        "a char array has no dimensions",
    ),
    "empty char array without dimensions (a struct field)": (
        _file(
            GOOD,
            _matrix(
                MX_STRUCT,
                [1, 1],
                b"st",
                _small(MI_INT32, struct.pack("<i", 8)),
                _el(MI_INT8, b"name\0\0\0\0"),
                _matrix(MX_CHAR, [], b"", _el(MI_UTF8, b"")),
            ),
        ),
        "a char array has no dimensions",
    ),
    "sparse indices of type 19": (
        _file(
            _matrix(
                MX_SPARSE,
                [2, 2],
                b"sp",
                _el(19, struct.pack("<i", 0)),
                _el(MI_INT32, struct.pack("<3i", 0, 1, 1)),
                _el(MI_DOUBLE, struct.pack("<d", 1.0)),
            )
        ),
        "a sparse array has an unknown data type code 19",
    ),
    "bad type inside a compressed variable": (
        _file(
            (lambda z: struct.pack("<II", MI_COMPRESSED, len(z)) + z)(
                zlib.compress(_vector(b"a2", [1.0, 2.0], mdtype=15))
            )
        ),
        "unknown data type code 15",
    ),
    "cells nested 20000 deep (C stack overflow)": (
        _file(_cells(20000)),
        f"nested deeper than {MAX_DEPTH} levels",
    ),
    "fuzz-found byte flip": ((DATA / "segv_dtype_byte_flip.mat").read_bytes(), "code 250"),
    "fuzz-found char without dimensions": (
        (DATA / "segv_char_no_dims.mat").read_bytes(),
        "a char array has no dimensions",
    ),
}

_READ = """
import sys
from pathlib import Path
from mvtest.errors import ReaderError
from mvtest.io.readers import read_raw
try:
    raw = read_raw(Path(sys.argv[1]))
except ReaderError as exc:
    print("ReaderError:", exc)
else:
    print("read:", sorted(raw.channels))
"""


@pytest.mark.parametrize("case", sorted(CRASHERS))
def test_a_file_that_crashes_scipy_is_refused_in_one_line(case, tmp_path):
    data, message = CRASHERS[case]
    path = tmp_path / "run.mat"
    path.write_bytes(data)
    out = subprocess.run(
        [sys.executable, "-c", _READ, str(path)], capture_output=True, text=True, timeout=120
    )
    assert out.returncode == 0, f"{case}: the reader died (exit {out.returncode}): {out.stderr}"
    lines = out.stdout.splitlines()
    assert lines == [lines[0]] and lines[0].startswith(f"ReaderError: {path}: damaged .mat file")
    assert message in lines[0], lines[0]


def test_the_refusal_is_a_reader_error_naming_the_file(tmp_path):
    path = tmp_path / "run.mat"
    path.write_bytes(CRASHERS["numeric type code 0"][0])
    with pytest.raises(mat_reader.ReaderError, match=r"run\.mat: damaged \.mat file: a numeric"):
        mat_reader.read(path)


def test_empty_char_array_claiming_a_gigabyte_is_refused(tmp_path):
    # no crash in scipy but ' ' * 2**30 allocated before it fails: bounded memory
    path = tmp_path / "run.mat"
    path.write_bytes(_file(GOOD, _matrix(MX_CHAR, [1, 1 << 30], b"s", _el(MI_UTF8, b""))))
    with pytest.raises(mat_reader.ReaderError, match="empty char array claims 1073741824"):
        mat_reader.read(path)


@pytest.mark.parametrize("length", [0, -4])
def test_struct_with_a_non_positive_field_name_length_is_refused(tmp_path, length):
    names = _small(MI_INT32, struct.pack("<i", length)) + _el(MI_INT8, b"a\0\0\0")
    path = tmp_path / "run.mat"
    path.write_bytes(_file(GOOD, _matrix(MX_STRUCT, [1, 1], b"st", names, _vector(b"", [1.0]))))
    with pytest.raises(mat_reader.ReaderError, match=f"field-name length is {length}"):
        mat_reader.read(path)


def test_negative_dimension_is_refused(tmp_path):
    path = tmp_path / "run.mat"
    path.write_bytes(_file(GOOD, _matrix(MX_CELL, [1, -3], b"c")))
    with pytest.raises(mat_reader.ReaderError, match=r"negative dimension \(-3\)"):
        mat_reader.read(path)


def test_cells_nested_to_the_limit_still_read(tmp_path):
    # the round trip: the vector at the bottom of MAX_DEPTH cells is what scipy reads
    import scipy.io

    path = tmp_path / "deep.mat"
    path.write_bytes(_file(GOOD, _cells(MAX_DEPTH)))
    with path.open("rb") as fh:
        check_mat5(fh, path.stat().st_size)  # no Mat5Damage
    value, levels = scipy.io.loadmat(path)["c"], 0
    while value.dtype == object:  # a 1x1 cell
        value, levels = value[0, 0], levels + 1
    assert levels == MAX_DEPTH
    np.testing.assert_array_equal(value, [[1.0, 2.0, 3.0, 4.0]])  # exact: doubles copied as is
    raw = mat_reader.read(path)  # simplify_cells unwraps the cells: c is a channel
    np.testing.assert_array_equal(raw.channels["c"], [1.0, 2.0, 3.0, 4.0])
    path.write_bytes(_file(GOOD, _cells(MAX_DEPTH + 1)))
    with pytest.raises(mat_reader.ReaderError, match="nested deeper than 64 levels"):
        mat_reader.read(path)


def _savemat_files() -> dict[str, bytes]:
    """Valid files of every kind savemat writes (v5 plain and compressed, v4)."""
    import scipy.io
    import scipy.sparse

    rng = np.random.default_rng(1)
    variables = {
        "a1": rng.normal(size=64),
        "i16": np.arange(5, dtype=np.int16),
        "u64": np.arange(3, dtype=np.uint64),
        "f4": np.ones(3, np.float32),
        "z": np.arange(4) + 1j,
        "flags": np.array([True, False]),
        "fs": 100.0,
        "note": "hello",
        "unicode": "héllo ünïcode",
        "blank": "",
        "empty": np.zeros((0, 3)),
        "sp": scipy.sparse.random(5, 4, density=0.3, format="csc", random_state=1),
        "spz": scipy.sparse.csc_matrix(np.array([[1j, 0], [0, 2]])),
        "units": {"a1": "V", "nested": {"deeper": {"deepest": 1.0}}},
        "cell": np.array([np.arange(2.0), "abc", np.array([[1, 2]])], dtype=object),
        "records": np.array([[("a", 1.0)], [("b", 2.0)]], dtype=[("n", object), ("v", object)]),
        "chars": np.array(["ab", "cd"]),
        "matrix": rng.normal(size=(30, 7)),
        "nofields": {},
        "nocells": np.empty((0,), dtype=object),
    }
    out = {}
    for compress in (False, True):
        buf = io.BytesIO()
        scipy.io.savemat(buf, variables, do_compression=compress)
        out[f"v5 compress={compress}"] = buf.getvalue()
    buf = io.BytesIO()
    scipy.io.savemat(buf, {"a1": variables["a1"], "fs": 100.0, "note": "x"}, format="4")
    out["v4"] = buf.getvalue()
    return out


@pytest.mark.parametrize("kind", ["v5 compress=False", "v5 compress=True", "v4"])
def test_valid_files_of_every_kind_pass_the_check_and_read(kind, tmp_path):
    data = _savemat_files()[kind]
    check_mat5(io.BytesIO(data), len(data))  # no Mat5Damage on any variable class
    path = tmp_path / "run.mat"
    path.write_bytes(data)
    raw = mat_reader.read(path)
    assert "a1" in raw.channels and raw.fs_hz == 100.0
    assert len(raw.channels["a1"]) == 64


def test_a_cut_or_corrupt_compressed_variable_is_left_to_scipy_and_refused(tmp_path):
    # not a crash path: the walk stops where the data ends and scipy raises there itself, so
    # the message stays scipy's kind of failure (as the bad corpus's mat_truncated has it)
    import scipy.io

    buf = io.BytesIO()
    scipy.io.savemat(buf, {"a1": np.arange(4096.0), "fs": 100.0}, do_compression=True)
    data = buf.getvalue()
    cut = data[: 128 + (len(data) - 128) // 2]
    bad = bytearray(data)
    bad[128 + 8 : 128 + 10] = b"\xff\xff"  # the first variable's zlib header
    for damaged in (cut, bytes(bad)):
        check_mat5(io.BytesIO(damaged), len(damaged))  # no Mat5Damage: scipy's to reject
        path = tmp_path / "run.mat"
        path.write_bytes(damaged)
        with pytest.raises(mat_reader.ReaderError, match=r"not a readable \(or a truncated\)"):
            mat_reader.read(path)
