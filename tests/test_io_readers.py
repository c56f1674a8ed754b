"""Readers: each round-trips a file written by its own format's library; the registry."""

from __future__ import annotations

import csv
import datetime as dt

import numpy as np
import pandas as pd
import pytest
import scipy.io

from mvtest.errors import ReaderError
from mvtest.io.readers import (
    KNOWN_FORMATS,
    csv_reader,
    detect_format,
    mat_reader,
    read_raw,
    tdms_reader,
    uff_reader,
)

FS = 2048.0
N = 1000


def _signals() -> dict[str, np.ndarray]:
    """Known sines and a ramp: values that any precision loss would change."""
    t = np.arange(N) / FS
    return {
        "a1": 0.7 * np.sin(2 * np.pi * 50.0 * t),
        "a2": -1.3e-3 * np.cos(2 * np.pi * 113.0 * t + 0.3),
        "ramp": np.linspace(-2.0, 5.0, N),
    }


# ---- CSV ------------------------------------------------------------------------------------


def test_csv_round_trip_with_time_column_is_exact(tmp_path):
    sig = _signals()
    t = np.arange(N) / FS
    path = tmp_path / "run.csv"
    pd.DataFrame({"Time": t, **sig}).to_csv(path, index=False)
    raw = read_raw(path)
    assert raw.metadata["format"] == "csv"
    assert raw.fs_hz is None  # only a time column: the validator derives the rate
    # pandas writes repr() floats and its C parser reads them back bit-exactly: exact equality.
    np.testing.assert_array_equal(raw.time_s, t)
    assert list(raw.channels) == list(sig)
    for k, v in sig.items():
        np.testing.assert_array_equal(raw.channels[k], v)


def test_csv_comment_lines_inside_the_table_are_skipped(tmp_path):
    # the fast pass skips only the leading comments by count; a '#' line or trailing comment
    # in the body must still read (second pass), and give the same numbers as a clean file
    path = tmp_path / "run.csv"
    path.write_text(
        "# fs_hz = 100\r\n\r\ntime, a1\r\n0.0, 1.5\r\n# pause\r\n"
        "0.01, -2.25  # note\r\n0.02, nan\r\n"
    )
    raw = csv_reader.read(path)
    assert raw.fs_hz == 100.0
    np.testing.assert_array_equal(raw.time_s, [0.0, 0.01, 0.02])  # same decimal strings: exact
    np.testing.assert_array_equal(raw.channels["a1"], [1.5, -2.25, np.nan])


def test_csv_header_comments_give_rate_units_and_metadata(tmp_path):
    sig = _signals()
    path = tmp_path / "run.csv"
    with path.open("w", newline="") as fh:
        fh.write("# fs_hz = 2048\n# unit a1 = mV\n# operator = jz\n\n")
        w = csv.writer(fh)
        w.writerow(list(sig))
        w.writerows(np.column_stack(list(sig.values())).tolist())
    raw = csv_reader.read(path)
    assert raw.fs_hz == 2048.0
    assert raw.time_s is None
    assert raw.units["a1"] == "mV" and raw.units["a2"] == ""
    assert raw.metadata["operator"] == "jz"
    # the csv module writes repr() of Python floats: exact.
    for k, v in sig.items():
        np.testing.assert_array_equal(raw.channels[k], v)


def test_csv_semicolon_delimiter(tmp_path):
    path = tmp_path / "run.csv"
    path.write_text("t;a1\n0;1.5\n0.5;-2.25\n")
    raw = read_raw(path)
    np.testing.assert_array_equal(raw.time_s, [0.0, 0.5])
    np.testing.assert_array_equal(raw.channels["a1"], [1.5, -2.25])


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("# fs_hz = 10\n", "no header row"),
        ("a1,a2\n", "header but no data rows"),
        ("a1,a2\n1,2\n3,", "truncated: the last line has 1 of 2 fields"),
        ("a1,a2,a3\n1,2,3\n4,5", "truncated: the last line has 2 of 3 fields"),
        ("a1,a1\n1,2\n", "duplicate column names a1"),
        ("a1,,a3\n1,2,3\n", "empty column name"),
        ("a1,a2\n1,x\n", "non-numeric value"),
        ("# fs_hz = fast\na1\n1\n", "is not a number"),
        ("# fs_hz = -5\na1\n1\n", "must be > 0"),
        ("# unit a9 = V\na1,a2\n1,2\n", "names no such column: a9"),
        ("time,t,a1\n0,0,1\n", "more than one time column"),
        ("time\n0\n1\n", "no data columns"),
    ],
)
def test_csv_errors(tmp_path, text, match):
    path = tmp_path / "bad.csv"
    path.write_text(text)
    with pytest.raises(ReaderError, match=match):
        csv_reader.read(path)


def test_csv_empty_file(tmp_path):
    path = tmp_path / "empty.csv"
    path.write_bytes(b"")
    with pytest.raises(ReaderError, match=r"empty \(0 bytes\)"):
        csv_reader.read(path)
    with pytest.raises(ReaderError, match=r"empty \(0 bytes\)"):
        read_raw(path)


# ---- TDMS -----------------------------------------------------------------------------------


def _write_tdms(path, sig, *, float32=False, increment=1 / FS, extra_group=False):
    from nptdms import ChannelObject, GroupObject, RootObject, TdmsWriter

    start = np.datetime64("2024-03-05T10:20:30.250000")
    objs = [RootObject({"title": "rig test"}), GroupObject("Accel")]
    for name, x in sig.items():
        props = {"wf_increment": increment, "wf_start_time": start, "unit_string": "V"}
        data = x.astype(np.float32) if float32 else x
        objs.append(ChannelObject("Accel", name, data, properties=props))
    if extra_group:
        objs.append(GroupObject("Other"))
        objs.append(
            ChannelObject("Other", "a1", np.zeros(N), properties={"wf_increment": increment})
        )
    with TdmsWriter(path) as w:
        w.write_segment(objs)


def test_tdms_round_trip_float64_exact(tmp_path):
    sig = _signals()
    path = tmp_path / "run.tdms"
    _write_tdms(path, sig)
    raw = read_raw(path)
    assert raw.metadata["format"] == "tdms"
    # 1/(1/2048) is exact in binary floating point (2048 is a power of two).
    assert raw.fs_hz == FS
    assert raw.start_time == dt.datetime(2024, 3, 5, 10, 20, 30, 250000, tzinfo=dt.UTC)
    assert raw.metadata["file_properties"]["title"] == "rig test"
    for k, v in sig.items():
        np.testing.assert_array_equal(raw.channels[f"Accel/{k}"], v)
        assert raw.units[f"Accel/{k}"] == "V"
        assert raw.metadata["aliases"][k] == f"Accel/{k}"


def test_tdms_round_trip_float32_stored_as_float32(tmp_path):
    sig = _signals()
    path = tmp_path / "run.tdms"
    _write_tdms(path, sig, float32=True)
    raw = tdms_reader.read(path)
    for k, v in sig.items():
        # TDMS stores float32 here: we must get the float32 values back bit-exactly, which is
        # within float32 rounding (rel. 6e-8) of the float64 originals.
        np.testing.assert_array_equal(raw.channels[f"Accel/{k}"], v.astype(np.float32))
        np.testing.assert_allclose(raw.channels[f"Accel/{k}"], v, rtol=6e-8, atol=1e-12)


def test_tdms_plain_name_alias_only_when_unique(tmp_path):
    path = tmp_path / "run.tdms"
    _write_tdms(path, _signals(), extra_group=True)
    raw = tdms_reader.read(path)
    assert "a1" not in raw.metadata["aliases"]  # in two groups: ambiguous
    assert raw.metadata["aliases"]["a2"] == "Accel/a2"


def test_tdms_truncated_file(tmp_path):
    path = tmp_path / "run.tdms"
    _write_tdms(path, _signals())
    data = path.read_bytes()
    path.write_bytes(data[: len(data) - 3000])
    with pytest.raises(ReaderError, match="truncated"):
        tdms_reader.read(path)


def test_tdms_truncation_is_captured_per_thread_and_never_printed(tmp_path, capfd, monkeypatch):
    # npTDMS reports truncation only by logging, through a console handler of its own. Each
    # reading thread must get its own file's warning (the good file reads, the cut one fails,
    # both at once, many times), nothing may reach that handler or stderr, and npTDMS's logging
    # is left as it was: a warning logged outside a read still reaches the handler. (The
    # handler writes to the sys.stderr of npTDMS's import, maybe an earlier test's closed
    # capture: point it at a buffer we read.)
    import concurrent.futures as cf
    import io
    import logging

    from nptdms.log import log_manager

    console = io.StringIO()
    monkeypatch.setattr(log_manager.console_handler, "stream", console)
    good, cut = tmp_path / "good.tdms", tmp_path / "cut.tdms"
    _write_tdms(good, _signals())
    _write_tdms(cut, _signals())
    cut.write_bytes(cut.read_bytes()[:-3000])

    def one(path):
        try:
            tdms_reader.read(path)
            return "ok"
        except ReaderError as exc:
            return "truncated" if "truncated" in str(exc) else str(exc)

    with cf.ThreadPoolExecutor(4) as pool:
        got = list(pool.map(one, [good, cut] * 20))
    assert got == ["ok", "truncated"] * 20
    assert console.getvalue() == ""
    assert capfd.readouterr() == ("", "")
    logging.getLogger("nptdms.reader").warning("outside any read")
    assert console.getvalue() == "[nptdms.reader WARNING] outside any read\n"


def test_tdms_garbage_and_mixed_rates(tmp_path):
    from nptdms import ChannelObject, TdmsWriter

    bad = tmp_path / "bad.tdms"
    bad.write_bytes(b"not tdms at all" * 10)
    with pytest.raises(ReaderError, match="not a readable TDMS file"):
        tdms_reader.read(bad)
    mixed = tmp_path / "mixed.tdms"
    with TdmsWriter(mixed) as w:
        w.write_segment(
            [
                ChannelObject("g", "a", np.zeros(8), properties={"wf_increment": 0.001}),
                ChannelObject("g", "b", np.zeros(8), properties={"wf_increment": 0.002}),
            ]
        )
    with pytest.raises(ReaderError, match="different sample rates"):
        tdms_reader.read(mixed)
    empty = tmp_path / "empty.tdms"
    with TdmsWriter(empty) as w:
        w.write_segment([ChannelObject("g", "s", np.array(["x", "y"]))])
    with pytest.raises(ReaderError, match="no numeric channels"):
        tdms_reader.read(empty)


# ---- UFF ------------------------------------------------------------------------------------

_UFF_COMMON = dict(
    func_type=1,
    ref_node=0,
    ref_dir=0,
    abscissa_spacing=1,
    abscissa_spec_data_type=17,
    ordinate_spec_data_type=12,
    orddenom_spec_data_type=13,
    z_axis_spec_data_type=0,
    ver_num=0,
)


def _write_uff(path, sig, *, binary, single=False):
    import pyuff

    t = np.arange(N) / FS
    sets = [
        pyuff.prepare_58(
            binary=binary,
            id1=name,
            id2="run 7",
            rsp_node=i,
            rsp_dir=2,
            data=x,
            x=t,
            ord_data_type=2 if single else 4,
            ordinate_axis_units_lab="V",
            abscissa_axis_units_lab="s",
            **_UFF_COMMON,
        )
        for i, (name, x) in enumerate(sig.items(), start=1)
    ]
    pyuff.UFF(str(path)).write_sets(sets, mode="add", force_double=not single)


def test_uff_binary_double_round_trip_exact(tmp_path):
    sig = _signals()
    path = tmp_path / "run.uff"
    _write_uff(path, sig, binary=1)
    raw = read_raw(path)
    assert raw.metadata["format"] == "uff"
    # pyuff writes abscissa_inc with 6 digits; the reader snaps to the whole-Hz rate.
    assert raw.fs_hz == FS
    for i, (k, v) in enumerate(sig.items(), start=1):
        np.testing.assert_array_equal(raw.channels[k], v)  # binary float64: bit-exact
        assert raw.units[k] == "V"
        assert raw.metadata["aliases"][f"node{i}:2"] == k
        assert raw.metadata["datasets"][k]["id2"] == "run 7"


def test_uff_ascii_double_round_trip(tmp_path):
    sig = _signals()
    path = tmp_path / "run.unv"
    _write_uff(path, sig, binary=0)
    raw = uff_reader.read(path)
    for k, v in sig.items():
        # ASCII doubles are written as %20.11e: 12 significant digits, rel. error <= 5e-12.
        np.testing.assert_allclose(raw.channels[k], v, rtol=5e-12, atol=1e-15)


def test_uff_ascii_single_round_trip(tmp_path):
    sig = _signals()
    path = tmp_path / "run.uff"
    _write_uff(path, sig, binary=0, single=True)
    raw = uff_reader.read(path)
    for k, v in sig.items():
        # ASCII singles are written as %13.5e: 6 significant digits, rel. error <= 5e-6 of the
        # value (atol for the samples at a sine's zero crossing).
        np.testing.assert_allclose(raw.channels[k], v, rtol=5e-6, atol=5e-6 * np.abs(v).max())


def test_uff_binary_single_header_mismatch_is_caught(tmp_path):
    # pyuff 2.5.8 writes float64 bytes under a single-precision binary header, so the dataset
    # reads back with twice the points: the reader must refuse it, not return garbage.
    path = tmp_path / "run.uff"
    _write_uff(path, {"a1": _signals()["a1"]}, binary=1, single=True)
    with pytest.raises(ReaderError, match="header says 1000"):
        uff_reader.read(path)


def test_uff_errors(tmp_path):
    bad = tmp_path / "bad.uff"
    bad.write_text("    -1\n    58\nnonsense\n    -1\n")
    with pytest.raises(ReaderError, match="not a readable UFF file"):
        uff_reader.read(bad)
    import pyuff

    nodes = tmp_path / "nodes.uff"
    pyuff.UFF(str(nodes)).write_sets(
        [
            pyuff.prepare_15(
                node_nums=[1, 2],
                def_cs=[0, 0],
                disp_cs=[0, 0],
                color=[1, 1],
                x=[0.0, 1.0],
                y=[0.0, 0.0],
                z=[0.0, 0.0],
            )
        ],
        mode="add",
    )
    with pytest.raises(ReaderError, match="no type-58 datasets"):
        uff_reader.read(nodes)
    cut = tmp_path / "cut.uff"
    _write_uff(cut, {"a1": _signals()["a1"]}, binary=1)
    cut.write_bytes(cut.read_bytes()[:3000])
    with pytest.raises(ReaderError, match="truncated: the file does not end"):
        uff_reader.read(cut)


# ---- MAT ------------------------------------------------------------------------------------


def test_mat_top_level_variables_round_trip_exact(tmp_path):
    sig = _signals()
    path = tmp_path / "run.mat"
    scipy.io.savemat(path, {**sig, "fs": FS, "operator": "jz"})
    raw = read_raw(path)
    assert raw.metadata["format"] == "mat"
    assert raw.fs_hz == FS
    assert raw.metadata["operator"] == "jz"
    for k, v in sig.items():
        np.testing.assert_array_equal(raw.channels[k], v)  # MAT stores doubles: exact


def test_mat_struct_with_time_vector_and_units(tmp_path):
    sig = _signals()
    t = np.arange(N) / FS
    path = tmp_path / "run.mat"
    scipy.io.savemat(
        path, {"run": {**sig, "time": t, "units": {"a1": "mV"}, "matrix": np.zeros((3, 3))}}
    )
    raw = mat_reader.read(path)
    assert raw.fs_hz is None
    np.testing.assert_array_equal(raw.time_s, t)
    assert raw.units["a1"] == "mV"
    assert raw.metadata["ignored"] == ["matrix"]
    for k, v in sig.items():
        np.testing.assert_array_equal(raw.channels[k], v)


def test_mat_float32_variables(tmp_path):
    sig = _signals()
    path = tmp_path / "run.mat"
    scipy.io.savemat(path, {**{k: v.astype(np.float32) for k, v in sig.items()}, "Fs": FS})
    raw = mat_reader.read(path)
    for k, v in sig.items():
        # savemat keeps float32 as single: bit-exact float32 back.
        np.testing.assert_array_equal(raw.channels[k], v.astype(np.float32))


def test_mat_errors(tmp_path):
    path = tmp_path / "run.mat"
    scipy.io.savemat(path, {"a1": np.zeros(10), "fs": "fast"})
    with pytest.raises(ReaderError, match="variable fs must be a scalar number"):
        mat_reader.read(path)
    scipy.io.savemat(path, {"a1": np.zeros(10), "fs": 0.0})
    with pytest.raises(ReaderError, match="variable fs must be > 0"):
        mat_reader.read(path)
    scipy.io.savemat(path, {"note": "nothing"})
    with pytest.raises(ReaderError, match="no 1-D numeric variables"):
        mat_reader.read(path)
    scipy.io.savemat(path, {"a1": np.arange(5000.0), "fs": 10.0})
    data = path.read_bytes()
    path.write_bytes(data[:600])
    with pytest.raises(ReaderError, match="truncated"):
        mat_reader.read(path)
    v73 = tmp_path / "v73.mat"
    v73.write_bytes(b"MATLAB 7.3 MAT-file, Platform: GLNXA64".ljust(512, b" "))
    with pytest.raises(ReaderError, match="v7.3"):
        mat_reader.read(v73)


# ---- registry -------------------------------------------------------------------------------


def test_known_formats():
    assert set(KNOWN_FORMATS) == {"csv", "tdms", "uff", "mat"}


def test_sniffing_picks_the_reader_when_the_extension_is_unknown(tmp_path):
    sig = _signals()
    p_mat = tmp_path / "run.bin"
    scipy.io.savemat(p_mat, {**sig, "fs": FS}, appendmat=False)
    p_tdms = tmp_path / "run.dat1"
    _write_tdms(p_tdms, sig)
    p_csv = tmp_path / "run.log"
    p_csv.write_text("a1,a2\n1,2\n")
    p_uff = tmp_path / "run.58"
    _write_uff(p_uff, sig, binary=0)
    assert [detect_format(p) for p in (p_mat, p_tdms, p_csv, p_uff)] == [
        "mat",
        "tdms",
        "csv",
        "uff",
    ]
    # A TDMS file with a .csv extension: the content wins over the name.
    wrong = tmp_path / "really_tdms.csv"
    wrong.write_bytes(p_tdms.read_bytes())
    assert detect_format(wrong) == "tdms"


def test_sniffers_reject_each_other(tmp_path):
    sig = _signals()
    files = {
        "mat": tmp_path / "a.mat",
        "tdms": tmp_path / "a.tdms",
        "uff": tmp_path / "a.uff",
        "csv": tmp_path / "a.csv",
    }
    scipy.io.savemat(files["mat"], {**sig, "fs": FS})
    _write_tdms(files["tdms"], sig)
    _write_uff(files["uff"], sig, binary=1)
    pd.DataFrame(sig).to_csv(files["csv"], index=False)
    readers = {"mat": mat_reader, "tdms": tdms_reader, "uff": uff_reader, "csv": csv_reader}
    for fmt, path in files.items():
        hits = [name for name, r in readers.items() if r.sniff(path)]
        assert hits == [fmt], (fmt, hits)


def test_unknown_format_lists_known_and_suggests_closest(tmp_path):
    path = tmp_path / "run.tdmx"
    path.write_bytes(b"\x00\x01binary junk")
    with pytest.raises(
        ReaderError,
        match=r"unknown format '\.tdmx' \(known formats: csv, tdms, "
        r"uff, mat; closest: 'tdms'\)",
    ):
        read_raw(path)
    with pytest.raises(ReaderError, match=r"unknown format 'matlab'.*closest: 'mat'"):
        read_raw(path, fmt="matlab")


def test_missing_file(tmp_path):
    with pytest.raises(ReaderError, match="no such file"):
        read_raw(tmp_path / "nope.csv")


def test_forced_format(tmp_path):
    path = tmp_path / "x.weird"
    path.write_text("a1\n1\n2\n")
    raw = read_raw(path, fmt="csv")
    np.testing.assert_array_equal(raw.channels["a1"], [1.0, 2.0])
