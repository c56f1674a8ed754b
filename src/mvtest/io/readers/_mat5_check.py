"""A bounded walk over the element structure of a Level 5 MAT file, before scipy reads it.

``scipy.io.loadmat`` (1.17 and earlier) crashes the process (SIGSEGV) on some damaged v5
files instead of raising: the data type code of a numeric or char element indexes a C table of
dtypes without a range check, so a code with no dtype (0, 8, 10, 11, 14, 15, or >= 19) reads a
NULL or wild pointer (scipy PRs #25349 and #25829, not merged). A char array with no
dimensions (an empty dims element) crashes it as well: ``chars_to_strings`` reads the last of
the shape of a 0-d array. Its reader also recurses in C per nesting level of cells/structs (a
deep enough nesting overflows the C stack) and allocates ``prod(dims)`` elements for a char or
field-less struct array that has no data behind it.

:func:`check_mat5` walks the file the way scipy's ``VarReader5`` reads it (same elements in the
same order, reading only tags, dims and field-name lengths; data is skipped, a compressed
variable is inflated in chunks) and raises :class:`Mat5Damage` for anything that would reach
those paths. Everything scipy itself rejects with a Python exception is left to scipy.
"""

from __future__ import annotations

import struct
import zlib
from typing import BinaryIO

#: Element data type codes (MAT-file format, table 1-1).
MI_INT8, MI_INT32, MI_UINT32 = 1, 5, 6
MI_MATRIX, MI_COMPRESSED, MI_UTF8 = 14, 15, 16
#: The codes scipy's reader has a dtype for (numeric 1-7, 9, 12, 13; text 16-18).
_DATA_TYPES = frozenset({1, 2, 3, 4, 5, 6, 7, 9, 12, 13, 16, 17, 18})

#: Array classes (MAT-file format, table 1-3).
_NUMERIC = frozenset(range(6, 16))
MX_CELL, MX_STRUCT, MX_OBJECT, MX_CHAR, MX_SPARSE, MX_FUNCTION, MX_OPAQUE = 1, 2, 3, 4, 5, 16, 17

#: Deepest nesting of cells/structs accepted: far above any lab file, far below the C stack.
MAX_DEPTH = 64
#: Largest element count of an array with no data behind it (a blank char array or a struct
#: array without fields): scipy allocates it from the dims alone.
MAX_DATALESS = 1 << 20
#: Largest dims element scipy's header buffer holds (32 int32 dims).
_MAX_DIMS_BYTES = 128
_CHUNK = 1 << 16


class Mat5Damage(ValueError):
    """A v5 element structure scipy cannot be trusted to reject; the message says what."""


class _ScipyRaises(Exception):
    """An element scipy's reader rejects itself, with a Python exception: the walk stops there.

    The file or a compressed variable ends inside it, or a tag has the wrong type.
    """


class _FileStream:
    """Sequential reads over ``[pos, end)`` of an open file (scipy's ``GenericStream``).

    :meth:`read` and :meth:`skip` need the bytes to be there (scipy reads them); :meth:`pad`
    (an element's padding to 8 bytes) does not: scipy seeks over it, silently past the end.
    """

    def __init__(self, fh: BinaryIO, end: int) -> None:
        self.fh = fh
        self.end = end

    def read(self, n: int) -> bytes:
        if self.fh.tell() + n > self.end:
            raise _ScipyRaises
        return self.fh.read(n)

    def skip(self, n: int) -> None:
        if self.fh.tell() + n > self.end:
            raise _ScipyRaises
        self.fh.seek(n, 1)

    def pad(self, n: int) -> None:
        self.fh.seek(n, 1)


class _ZlibStream:
    """Sequential reads over the inflated contents of a compressed element, in bounded chunks.

    As scipy's ``ZlibInputStream``: at most ``n_compressed`` bytes are inflated, an incomplete
    stream gives what it holds. Skips are lazy: the data after the last header the walk needs
    (a variable's samples, mostly) is never inflated here, only by scipy.
    """

    def __init__(self, fh: BinaryIO, n_compressed: int) -> None:
        self.fh = fh
        self.left = n_compressed  # compressed bytes not yet fed to the inflater
        self.z = zlib.decompressobj()
        self.buf = b""
        self.pending = 0  # bytes to skip before the next read
        self.flushed = False

    def _inflate(self, max_out: int) -> bytes | None:
        """The next at most ``max_out`` inflated bytes (None: the stream has ended)."""
        while True:
            if self.z.unconsumed_tail:
                data = self.z.unconsumed_tail
            elif self.left > 0:
                data = self.fh.read(min(_CHUNK, self.left))
                self.left = self.left - len(data) if data else 0
                if not data:
                    continue
            elif not self.flushed:
                self.flushed = True
                try:
                    out = self.z.flush()
                except zlib.error:
                    raise _ScipyRaises from None
                if out:
                    return out
                continue
            else:
                return None
            try:
                out = self.z.decompress(data, max_out)
            except zlib.error:
                raise _ScipyRaises from None  # scipy's inflater raises on it as well
            if out:
                return out

    def read(self, n: int) -> bytes:
        while self.pending:  # inflate and drop what was skipped, without keeping it
            take = min(self.pending, len(self.buf))
            self.buf, self.pending = self.buf[take:], self.pending - take
            if self.pending:
                out = self._inflate(min(self.pending, 1 << 20))
                if out is None:
                    raise _ScipyRaises  # ended inside the skipped data: so will scipy's read
                self.buf = out
        while len(self.buf) < n:
            out = self._inflate(max(n - len(self.buf), 4096))
            if out is None:
                raise _ScipyRaises
            self.buf += out
        data, self.buf = self.buf[:n], self.buf[n:]
        return data

    def skip(self, n: int) -> None:
        self.pending += n

    def pad(self, n: int) -> None:
        self.pending += n


class _Walker:
    """Reads elements as scipy's ``VarReader5`` does, in byte order ``order`` ('<' or '>')."""

    def __init__(self, order: str) -> None:
        self.u4x2 = struct.Struct(order + "II")
        self.order = order

    def tag(self, s: _FileStream | _ZlibStream) -> tuple[int, int, bytes | None]:
        """``(type, byte count, small-element data or None)`` of the next element tag."""
        raw = s.read(8)
        mdtype, count = self.u4x2.unpack(raw)
        if mdtype >> 16:  # small data element: count and type packed in the first word
            if mdtype >> 16 > 4:
                raise _ScipyRaises  # scipy: "Error in SDE format data"
            return mdtype & 0xFFFF, mdtype >> 16, raw[4:]
        return mdtype, count, None

    def element(self, s: _FileStream | _ZlibStream, what: str) -> tuple[int, bytes | None]:
        """Skip one element's data (with its padding to 8 bytes); its type and, if small, data."""
        mdtype, count, small = self.tag(s)
        if small is None:
            s.skip(count)
            s.pad(-count % 8)
        return mdtype, small

    def data_element(self, s: _FileStream | _ZlibStream, what: str) -> None:
        """A numeric (or char) data element: its type must be one scipy has a dtype for."""
        mdtype, count, small = self.tag(s)
        if mdtype not in _DATA_TYPES:
            raise Mat5Damage(f"{what} has an unknown data type code {mdtype}")
        if small is None:
            s.skip(count)
            s.pad(-count % 8)

    def int32s(self, s: _FileStream | _ZlibStream, max_bytes: int, what: str) -> list[int]:
        mdtype, count, small = self.tag(s)
        if mdtype not in (MI_INT32, MI_UINT32):
            raise _ScipyRaises  # scipy: "Expecting miINT32 as data type"
        if small is None:
            if count > max_bytes:
                raise _ScipyRaises  # scipy: "Unexpected amount of data to read"
            data = s.read(count)
            s.pad(-count % 8)
        else:
            data = small[:count]
        n = len(data) // 4
        return list(struct.unpack(f"{self.order}{n}i", data[: 4 * n]))

    def name(self, s: _FileStream | _ZlibStream, what: str) -> None:
        mdtype, _ = self.element(s, what)
        if mdtype not in (MI_INT8, MI_UTF8):
            raise _ScipyRaises  # scipy: "Expecting miINT8 as data type"

    def sub_matrix(self, s: _FileStream | _ZlibStream, depth: int) -> None:
        """A matrix inside a cell, struct or object (``read_mi_matrix``)."""
        mdtype, count = self.u4x2.unpack(s.read(8))
        if mdtype != MI_MATRIX:
            raise _ScipyRaises  # scipy: "Expecting matrix here"
        if count:
            self.matrix(s, depth + 1)

    def matrix(self, s: _FileStream | _ZlibStream, depth: int) -> None:
        """The contents of an miMATRIX element, its tag already read (``read_header`` on)."""
        if depth > MAX_DEPTH:
            raise Mat5Damage(f"cells/structs nested deeper than {MAX_DEPTH} levels")
        s.skip(8)  # the array-flags tag: scipy does not look at it
        flags, _ = self.u4x2.unpack(s.read(8))
        mclass, is_complex = flags & 0xFF, bool(flags >> 11 & 1)
        if mclass == MX_OPAQUE:  # name, type system, class name, then one matrix
            for what in ("a variable name", "an object's type system", "an object's class"):
                self.name(s, what)
            self.sub_matrix(s, depth)
            return
        dims = self.int32s(s, _MAX_DIMS_BYTES, "an array's dimensions")
        if any(d < 0 for d in dims):
            raise Mat5Damage(f"an array has a negative dimension ({min(dims)})")
        size = 1
        for d in dims:
            size *= d
        self.name(s, "a variable name")
        if mclass in _NUMERIC:
            for _ in range(2 if is_complex else 1):
                self.data_element(s, "a numeric array")
        elif mclass == MX_SPARSE:
            for _ in range(4 if is_complex else 3):
                self.data_element(s, "a sparse array")
        elif mclass == MX_CHAR:
            if not dims:  # scipy's chars_to_strings reads shape[ndim - 1] of a 0-d array
                raise Mat5Damage("a char array has no dimensions")
            mdtype, count, small = self.tag(s)
            if count == 0 and size > MAX_DATALESS:
                raise Mat5Damage(f"an empty char array claims {size} characters")
            if count and mdtype not in _DATA_TYPES:
                raise Mat5Damage(f"a char array has an unknown data type code {mdtype}")
            if small is None:
                s.skip(count)
                s.pad(-count % 8)
        elif mclass in (MX_CELL, MX_STRUCT, MX_OBJECT):
            n_fields = 1
            if mclass == MX_OBJECT:
                self.name(s, "an object's class")
            if mclass != MX_CELL:
                lengths = self.int32s(s, 4, "a struct's field-name length")
                if len(lengths) != 1:
                    raise _ScipyRaises  # scipy: "Only one value for namelength"
                length = lengths[0]
                if length <= 0:  # scipy divides by it, or callocs a negative count
                    raise Mat5Damage(f"a struct's field-name length is {length}")
                mdtype, count, small = self.tag(s)
                if mdtype not in (MI_INT8, MI_UTF8):
                    raise _ScipyRaises  # scipy: "Expecting miINT8 as data type"
                if small is None:
                    s.skip(count)
                    s.pad(-count % 8)
                n_fields = count // length
                if n_fields == 0 and size > MAX_DATALESS:
                    raise Mat5Damage(f"a struct array without fields claims {size} elements")
            # scipy allocates the size * n_fields slots before it reads them: walked here first,
            # each (8 bytes at least) must be in the file, which bounds that allocation
            for _ in range(size * n_fields):
                self.sub_matrix(s, depth)
        elif mclass == MX_FUNCTION:
            self.sub_matrix(s, depth)
        else:
            raise Mat5Damage(f"unknown array class {mclass}")


def check_mat5(fh: BinaryIO, size: int) -> None:
    """Walk a v5 MAT file (``fh`` at any position, ``size`` bytes long) or raise Mat5Damage.

    Files scipy does not read with its v5 reader (v4, v7.3, too short) pass unchecked: scipy's
    own version test decides those, in Python. So does a file cut short (or a compressed
    variable that does not inflate): the walk stops where the data ends, having checked every
    element before, and scipy's reader, reading the same elements, raises there.
    """
    fh.seek(0)
    head = fh.read(128)
    if len(head) < 128 or 0 in head[:4]:
        return  # v4 (or too short for scipy to take as v5)
    major = head[124 + (head[126] == ord("I"))]
    if major != 1:
        return
    try:
        _walk(fh, size, _Walker("<" if head[126:128] == b"IM" else ">"))
    except _ScipyRaises:
        return


def _walk(fh: BinaryIO, size: int, walker: _Walker) -> None:
    top = _FileStream(fh, size)
    while fh.tell() < size:
        mdtype, count = walker.u4x2.unpack(top.read(8))  # a full tag here, never a small one
        if count == 0:
            return  # scipy raises "Did not read any bytes"
        next_pos = fh.tell() + count
        if mdtype == MI_COMPRESSED:
            inner = _ZlibStream(fh, min(count, size - fh.tell()))
            mdtype, _ = walker.u4x2.unpack(inner.read(8))
            stream: _FileStream | _ZlibStream = inner
        else:
            stream = top
        if mdtype != MI_MATRIX:
            return  # scipy raises "Expecting miMATRIX type here"
        walker.matrix(stream, 0)  # scipy reads a header even when the byte count is 0
        fh.seek(next_pos)
