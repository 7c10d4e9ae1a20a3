"""PLY vertices from any PLY file: ascii, binary little- or big-endian, any scalar properties.

:mod:`.ply` reads back what this toolkit writes; this module reads the clouds others write, such
as the DTU benchmark's STL reference clouds (binary little-endian, float ``x y z`` and more
properties, sometimes a ``face`` element after the vertices). Only the ``vertex`` element is
read; elements before it are skipped (in a binary file only where they have no rows with
lists, so that their size is known); those after it are read past to the file's end (ascii rows
checked to be theirs, binary lists walked), so that a header announcing fewer vertices than the
data is refused rather than measuring part of the cloud.

Convention: points are returned in the file's own frame and unit, float64 ``(N, 3)``, in file
order. Header lines in messages are 1-based.
"""

from __future__ import annotations

import os
import stat
from pathlib import Path

import numpy as np

from ucsnet_deploy.common.errors import UcsError, where

#: PLY scalar type names (both spellings of the specification) and their NumPy codes.
SCALAR_TYPES = {
    "char": "i1", "uchar": "u1", "short": "i2", "ushort": "u2", "int": "i4", "uint": "u4",
    "float": "f4", "double": "f8",
    "int8": "i1", "uint8": "u1", "int16": "i2", "uint16": "u2", "int32": "i4", "uint32": "u4",
    "float32": "f4", "float64": "f8",
}
FORMATS = {"ascii": None, "binary_little_endian": "<", "binary_big_endian": ">"}
#: A header longer than this is not a PLY header (protects against reading a huge wrong file).
MAX_HEADER_LINES = 10_000
#: Nor is one of more bytes than this: a file without line ends (a binary file, a device) is
#: refused after reading this much, not read to its end.
MAX_HEADER_BYTES = 1 << 20


class _Element:
    def __init__(self, name: str, count: int, line: int):
        self.name, self.count, self.line = name, count, line
        self.properties: list[tuple[str, str | None]] = []  # (name, numpy code or None for a list)
        self.list_types: dict[str, tuple[str, str]] = {}  # a list's (count, item) numpy codes

    @property
    def has_lists(self) -> bool:
        return any(code is None for _, code in self.properties)


class _HeaderLines:
    """``next_line()``: the header's next line, never reading more than :data:`MAX_HEADER_BYTES`
    in all (a longer header, or a line without end, is refused naming the file)."""

    def __init__(self, f, path):
        self.f, self.path, self.used = f, path, 0

    def next_line(self) -> bytes:
        raw = self.f.readline(MAX_HEADER_BYTES - self.used + 1)
        self.used += len(raw)
        if self.used > MAX_HEADER_BYTES:
            raise UcsError(f"{self.path}: no 'end_header' within the first {MAX_HEADER_BYTES >> 20} MiB: "
                           "not a PLY header (expected short text lines 'ply', 'format', 'element', "
                           "'property', 'end_header')")
        return raw


def _read_header(f, path):
    """``(format, elements, header_lines)`` with ``f`` left at the first data byte."""
    lines = _HeaderLines(f, path)
    first = lines.next_line()
    if first.rstrip() != b"ply":  # trailing blanks or CR LF tolerated, as other readers do
        raise UcsError(f"{where(path, 1)}: not a PLY file: expected 'ply' on the first line, got {first[:40]!r}")
    fmt, elements = None, []
    for number in range(2, MAX_HEADER_LINES):
        raw = lines.next_line()
        if not raw:
            raise UcsError(f"{path}: truncated PLY header: no 'end_header' line")
        if raw.split()[:1] in ([b"comment"], [b"obj_info"]):
            continue  # free text, in any encoding (a UTF-8 comment: a name, a unit)
        try:
            tokens = raw.decode("ascii").split()
        except UnicodeDecodeError:
            raise UcsError(f"{where(path, number)}: the PLY header has non-ASCII bytes; "
                           f"expected 'end_header' before the data") from None
        if not tokens:
            continue
        key = tokens[0]
        if key == "end_header":
            if fmt is None:
                raise UcsError(f"{path}: the PLY header has no 'format' line")
            return fmt, elements, number
        if key == "format":
            if len(tokens) != 3 or tokens[1] not in FORMATS:
                raise UcsError(f"{where(path, number)}: expected 'format ascii|binary_little_endian|"
                               f"binary_big_endian 1.0', got {' '.join(tokens)!r}")
            fmt = tokens[1]
        elif key == "element":
            if len(tokens) != 3 or not tokens[2].isdigit():
                raise UcsError(f"{where(path, number)}: expected 'element NAME COUNT', got {' '.join(tokens)!r}")
            if any(el.name == tokens[1] for el in elements):
                raise UcsError(f"{where(path, number)}: element {tokens[1]!r} appears twice; expected each "
                               "element once")
            elements.append(_Element(tokens[1], int(tokens[2]), number))
        elif key == "property":
            if not elements:
                raise UcsError(f"{where(path, number)}: a property before any 'element' line")
            el = elements[-1]
            name = tokens[-1] if len(tokens) in (3, 5) else None
            if name is not None and any(n == name for n, _ in el.properties):
                raise UcsError(f"{where(path, number)}: property {name!r} of element {el.name!r} appears twice")
            if len(tokens) == 5 and tokens[1] == "list":
                if tokens[2] not in SCALAR_TYPES or tokens[3] not in SCALAR_TYPES:
                    raise UcsError(f"{where(path, number)}: unknown list types in {' '.join(tokens)!r}")
                if SCALAR_TYPES[tokens[2]][0] not in "iu":
                    raise UcsError(f"{where(path, number)}: a list's count type is {tokens[2]!r}; expected an integer "
                                   "type (uchar, int, ...)")
                el.properties.append((name, None))
                el.list_types[name] = (SCALAR_TYPES[tokens[2]], SCALAR_TYPES[tokens[3]])
            elif len(tokens) == 3 and tokens[1] in SCALAR_TYPES:
                el.properties.append((name, SCALAR_TYPES[tokens[1]]))
            else:
                raise UcsError(f"{where(path, number)}: expected 'property TYPE NAME' with TYPE one of "
                               f"{', '.join(sorted(set(SCALAR_TYPES)))}, or 'property list COUNT_TYPE "
                               f"ITEM_TYPE NAME', got {' '.join(tokens)!r}")
        else:
            raise UcsError(f"{where(path, number)}: unexpected PLY header line {' '.join(tokens)!r}: expected "
                           "'format', 'element', 'property', 'comment' or 'end_header'")
    raise UcsError(f"{path}: no 'end_header' within the first {MAX_HEADER_LINES} lines: not a PLY header")


def read_ply_vertices(path) -> dict[str, np.ndarray]:
    """Every scalar property of the ``vertex`` element, by name, each an array of its length.

    Raises :class:`UcsError` naming the file (and header line) for a file that is not a PLY,
    has no ``vertex`` element, or is shorter than its header announces.
    """
    path = Path(path)
    with open_regular(path, "a PLY file") as f:
        fmt, elements, header_lines = _read_header(f, path)
        names = [el.name for el in elements]
        if "vertex" not in names:
            raise UcsError(f"{path}: the PLY header declares no 'vertex' element (elements: "
                           f"{', '.join(names) or 'none'})")
        k = names.index("vertex")
        vertex = elements[k]
        if vertex.has_lists:
            raise UcsError(f"{where(path, vertex.line)}: the 'vertex' element has list properties; "
                           f"expected scalars only")
        if fmt == "ascii":
            return _read_ascii(f, path, elements[:k], vertex, header_lines, elements[k + 1:])
        return _read_binary(f, path, elements[:k], vertex, FORMATS[fmt], elements[k + 1:])


def _kind(mode: int) -> str:
    for test, name in ((stat.S_ISDIR, "a directory"), (stat.S_ISFIFO, "a FIFO"), (stat.S_ISCHR, "a character device"),
                       (stat.S_ISBLK, "a block device"), (stat.S_ISSOCK, "a socket")):
        if test(mode):
            return name
    return "a special file"


def check_regular(path, expected: str) -> None:
    """Refuse, naming it, a ``path`` that is missing or is not a regular file (a link to one is
    fine), without opening it: a device or a FIFO would be read without end, or wait for a writer."""
    path = Path(path)
    try:
        mode = os.stat(path).st_mode
    except FileNotFoundError:
        what = "a link to nothing" if os.path.islink(path) else "no such file"
        raise UcsError(f"{path}: {what}; expected {expected}") from None
    except OSError as exc:
        raise UcsError(f"{path}: cannot read ({exc.strerror}); expected {expected}") from None
    if not stat.S_ISREG(mode):
        raise UcsError(f"{path}: not a regular file ({_kind(mode)}); expected {expected}")


def open_regular(path, expected: str):
    """``path`` opened for reading in binary; anything but a regular file (a link to one is fine)
    is refused naming it, before a byte is read: a device or a FIFO would be read without end, or
    wait for a writer. ``expected`` names what the file should be, for the message."""
    path = Path(path)
    try:
        # O_NONBLOCK: opening a FIFO must not wait for a writer (regular files ignore the flag).
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_CLOEXEC", 0))
    except FileNotFoundError:
        raise UcsError(f"{path}: no such file; expected {expected}") from None
    except OSError as exc:
        raise UcsError(f"{path}: cannot read ({exc.strerror}); expected {expected}") from None
    try:
        mode = os.fstat(fd).st_mode
        if not stat.S_ISREG(mode):
            raise UcsError(f"{path}: not a regular file ({_kind(mode)}); expected {expected}")
        os.set_blocking(fd, True)
    except BaseException:
        os.close(fd)
        raise
    return os.fdopen(fd, "rb")


def _element_dtype(el: _Element, endian: str) -> np.dtype:
    """One row of a binary element (scalar properties only) as a structured dtype."""
    return np.dtype([(n, endian + c) for n, c in el.properties])


def _read_binary(f, path, before, vertex, endian, after=()):
    offset = f.tell()
    for el in before:
        if el.has_lists and el.count:  # an element of no rows has no bytes, lists or not
            raise UcsError(f"{where(path, el.line)}: element {el.name!r} (with list properties) comes "
                           f"before 'vertex' in a binary PLY; expected 'vertex' first")
        if el.count:
            offset += el.count * _element_dtype(el, endian).itemsize
    dtype = _element_dtype(vertex, endian)
    needed = offset + vertex.count * dtype.itemsize
    size = os.fstat(f.fileno()).st_size
    if size < needed:
        raise UcsError(f"{path}: truncated: the header announces {vertex.count} vertices "
                       f"({needed} bytes up to their end), the file has {size} bytes")
    whole = _binary_end(f, path, needed, after, endian, size)
    walked = any(el.count and el.has_lists for el in after)
    if whole is not None:  # the file's whole size is known
        extra = size - whole
        # A vertex's bytes or more beyond the announced end: a count lower than the data (fewer
        # trailing bytes, a writer's padding or a final newline, are left alone as other readers
        # do). Where lists follow, their walk from a wrong offset ends anywhere, not only a whole
        # number of vertices on.
        if extra > 0 and dtype.itemsize and (extra >= dtype.itemsize if walked else extra % dtype.itemsize == 0):
            raise UcsError(f"{where(path, vertex.line)}: the header announces {vertex.count} vertices "
                           f"({whole} bytes in all), the file has {size} bytes: {size - whole} more than "
                           "announced (a vertex count lower than the data?)")
    f.seek(offset)
    rec = np.fromfile(f, dtype=dtype, count=vertex.count)
    return {n: rec[n].astype(c) for n, c in vertex.properties}  # native byte order


#: Runs of rows of one layout that :func:`_binary_end` walks before it gives up (a mesh whose
#: polygons change size at almost every row): the file's end is then not checked.
MAX_ROW_RUNS = 10_000
#: Rows :func:`_walk_rows` reads at a time (memory stays flat on a mesh of millions of faces).
MAX_CHUNK_ROWS = 1 << 20


def _binary_end(f, path, offset, after, endian, size) -> int | None:
    """Where the elements ``after`` the vertices end, from ``offset`` (their lists' lengths
    walked); None where that is not known (:data:`MAX_ROW_RUNS`). Rows that run past the file's
    end are refused: a vertex count lower than the data starts the lists inside the vertices,
    whose bytes, read as list lengths, almost never end where the file does."""
    runs = [0]
    for el in after:
        if not el.count:
            continue
        if not el.has_lists:
            offset += el.count * _element_dtype(el, endian).itemsize
        else:
            offset = _walk_rows(f, el, endian, offset, size, runs)
            if offset is None:
                return None
        if offset > size:
            raise UcsError(f"{where(path, el.line)}: the rows of element {el.name!r} after the vertices run past "
                           f"the file's end ({size} bytes): a truncated file, or a vertex count lower than the data")
    return offset


def _walk_rows(f, el: _Element, endian: str, offset: int, size: int, runs: list) -> int | None:
    """The offset after ``el``'s rows from ``offset`` (past ``size`` where they do not fit), or
    None after :data:`MAX_ROW_RUNS` runs in all (``runs[0]`` counts them). A run: the rows whose
    lists have the lengths of its first row's (a mesh of triangles is one), checked in one NumPy
    pass."""
    left, chunk = el.count, 1024
    while left:
        runs[0] += 1
        if runs[0] > MAX_ROW_RUNS:
            return None
        fields, lengths, pos = [], {}, offset
        for name, code in el.properties:  # the layout of the run's first row
            if code is None:
                count_code, item_code = el.list_types[name]
                width = np.dtype(count_code).itemsize
                f.seek(pos)
                raw = f.read(width)
                if len(raw) < width:
                    return size + 1
                n = int(np.frombuffer(raw, endian + count_code)[0])
                pos += width + n * np.dtype(item_code).itemsize
                if n < 0 or pos > size:  # before a row of that size is laid out
                    return size + 1
                lengths[name] = n
                k = len(lengths)  # fields named by position: a property's name may be anything
                fields += [(f"count{k}", endian + count_code), (f"items{k}", endian + item_code, (n,))]
            else:
                fields.append((f"scalar{len(fields)}", endian + code))
                pos += np.dtype(code).itemsize
        row = np.dtype(fields)
        if offset + row.itemsize > size:
            return size + 1
        f.seek(offset)
        rows = np.fromfile(f, dtype=row, count=min(left, chunk, (size - offset) // row.itemsize))
        same = np.ones(len(rows), bool)
        for k, n in enumerate(lengths.values()):
            same &= rows[f"count{k + 1}"] == n
        taken = len(rows) if same.all() else int(np.argmin(same))  # the first row is always of its layout
        chunk = min(chunk * 2, MAX_CHUNK_ROWS) if taken == len(rows) else max(16, 2 * taken)
        offset += taken * row.itemsize
        left -= taken
    return offset


def _read_ascii(f, path, before, vertex, header_lines, after=()):
    line_no = header_lines
    # Every vertex line holds at least one character and a separator per value: a count the
    # file's size cannot hold is refused before an array of that count is made.
    left = os.fstat(f.fileno()).st_size - f.tell()
    width = len(vertex.properties)
    if vertex.count * 2 * width > left + 1:
        raise UcsError(f"{where(path, vertex.line)}: truncated: the header announces {vertex.count} vertices, "
                       f"more than the {left} bytes after it can hold in ascii")
    for el in before:  # in ascii every row of every element is one line, lists included
        for _ in range(el.count):
            if not f.readline():
                raise UcsError(f"{path}: truncated: the file ends inside element {el.name!r}")
            line_no += 1
    first = line_no + 1  # the first vertex's line
    values = np.empty((vertex.count, width), np.float64)
    for i in range(vertex.count):
        raw = f.readline()
        line_no += 1
        if not raw:
            raise UcsError(f"{path}: truncated: the header announces {vertex.count} vertices, "
                           f"the file ends after {i}")
        tokens = raw.split()
        if len(tokens) != width:
            raise UcsError(f"{where(path, line_no)}: expected {width} values for a vertex "
                           f"({' '.join(n for n, _ in vertex.properties)}), got {len(tokens)}")
        try:
            if b"_" in raw:  # Python's float() reads 1_0 as 10; a PLY number has no underscore
                raise ValueError
            values[i] = [float(t) for t in tokens]
        except ValueError:
            raise UcsError(f"{where(path, line_no)}: expected numbers, got {raw.strip()[:60]!r}") from None
        if np.isinf(values[i]).any():  # "inf" spelled out is a value; 1e400 is beyond any float
            _check_spelled_infinity(path, line_no, i, vertex, tokens, values[i])
    for j, (name, code) in enumerate(vertex.properties):
        _check_ascii_type(path, first, name, code, values[:, j])
    line_no = _check_ascii_rows(f, path, after, line_no, vertex)
    for rest in iter(f.readline, b""):  # nothing may follow the last element but blank lines
        line_no += 1
        if rest.strip():
            last = f"the {vertex.count} vertices" if not after else f"element {after[-1].name!r}"
            raise UcsError(f"{where(path, line_no)}: more data after {last} the header announces; expected the "
                           f"file to end (a vertex count lower than the data? line {vertex.line})")
    return {n: values[:, j].astype(c) for j, (n, c) in enumerate(vertex.properties)}


def _check_ascii_rows(f, path, elements, line_no: int, vertex) -> int:
    """Read past the rows of ``elements`` (those after the vertices), each checked to be one of
    its element's (a list's length, then that many items): a vertex count lower than the data
    would otherwise have its last vertices taken for the next element's rows. The last line read."""
    for el in elements:
        for _ in range(el.count):
            raw = f.readline()
            line_no += 1
            if not raw:
                raise UcsError(f"{path}: truncated: the file ends inside element {el.name!r}")
            tokens, k = raw.split(), 0
            for name, code in el.properties:
                if code is None:
                    n = tokens[k] if k < len(tokens) else b""
                    if not n.isdigit():
                        k = -1
                        break
                    k += 1 + int(n)
                else:
                    k += 1
            if k != len(tokens):
                shape = " ".join(n if c else f"{n}(list)" for n, c in el.properties)
                raise UcsError(f"{where(path, line_no)}: expected a row of element {el.name!r} ({shape}), got "
                               f"{raw.strip()[:60]!r} (a vertex count lower than the data? line {vertex.line})")
    return line_no


def _check_spelled_infinity(path, line_no: int, i: int, vertex, tokens, row) -> None:
    """Refuse a value read as infinite that is not written as one (``1e400``: beyond what any
    float holds, as ``1e39`` is beyond a float32), naming its line."""
    for (name, code), token, value in zip(vertex.properties, tokens, row):
        if np.isinf(value) and token.lower().lstrip(b"+-") not in (b"inf", b"infinity"):
            raise _beyond_type(path, line_no, i, name, code, token.decode("ascii", "replace")[:40])


def _beyond_type(path, line_no: int, i: int, name, code, shown: str) -> UcsError:
    """The refusal of vertex ``i``'s ``name`` written as ``shown``, beyond what its float or
    integer type ``code`` holds."""
    top = float(np.finfo(code).max) if code[0] == "f" else np.iinfo(code).max
    return UcsError(f"{where(path, line_no)}: vertex {i}'s {name} is {shown}, beyond what its declared type "
                    f"({np.dtype(code).name}) holds; expected a magnitude of at most {top:g}")


def _check_ascii_type(path, first: int, name, code, column) -> None:
    """Refuse an ascii value its declared type cannot hold (300 in a uchar, 6.7 in an int, 1e39 in
    a float), naming its line, rather than wrap, truncate or overflow it (``inf`` and ``nan``
    written as such are values a float holds)."""
    if code[0] == "f":
        with np.errstate(over="ignore"):
            bad = np.flatnonzero(np.isfinite(column) & ~np.isfinite(column.astype(code)))
        if bad.size:
            i = int(bad[0])
            raise _beyond_type(path, first + i, i, name, code, f"{column[i]:g}")
        return
    info = np.iinfo(code)
    bad = np.flatnonzero((column != np.floor(column)) | (column < info.min) | (column > info.max))
    if bad.size:
        i = int(bad[0])
        raise UcsError(f"{where(path, first + i)}: vertex {i}'s {name} is {column[i]:g}, which its "
                       f"declared type ({np.dtype(code).name}) cannot hold; expected an integer in "
                       f"{info.min}..{info.max}")


def read_ply_points(path) -> np.ndarray:
    """The ``x y z`` of the ``vertex`` element as float64 ``(N, 3)``."""
    props = read_ply_vertices(path)
    missing = [a for a in "xyz" if a not in props]
    if missing:
        raise UcsError(f"{path}: the 'vertex' element has no {', '.join(missing)} property "
                       f"(it has {', '.join(props) or 'none'}); expected float x, y, z")
    return np.stack([props[a].astype(np.float64) for a in "xyz"], axis=1)
