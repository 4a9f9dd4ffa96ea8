"""A minimal reader of MATLAB level-5 .mat files: the numeric arrays, nothing else (DiLiGenT's Normal_gt.mat).

Read: the 128-byte header (either byte order), data elements of type miMATRIX, plain or inside miCOMPRESSED
(zlib), whose class is a real numeric array (double, single, 8/16/32/64-bit integers); small-element tags;
column-major data (MATLAB's order) returned as a C-ordered numpy array of the same shape. Not read (refused with
a line naming the file): v7.3 files (HDF5), complex, sparse, cell, struct, char and object arrays are skipped, and
a file with none of the wanted variable is refused.
"""
import struct
import zlib
from pathlib import Path

import numpy as np

from .errors import FitError

MI_MATRIX, MI_COMPRESSED = 14, 15
MI_TYPES = {1: "i1", 2: "u1", 3: "i2", 4: "u2", 5: "i4", 6: "u4", 7: "f4", 9: "f8", 12: "i8", 13: "u8"}
NUMERIC_CLASSES = set(range(6, 16))     # mxDOUBLE .. mxUINT64
COMPLEX_FLAG = 0x0800


def _elements(buf, bo, where):
    """Yield (type, payload bytes) of the data elements in buf (byte order bo: '<' or '>')."""
    pos = 0
    while pos + 8 <= len(buf):
        first, second = struct.unpack_from(bo + "II", buf, pos)
        if first >> 16:                                         # small element: size and type in one word
            typ, size = first & 0xFFFF, first >> 16
            if size > 4:
                raise FitError(f"{where}: corrupt .mat (small element of {size} bytes)")
            yield typ, buf[pos + 4:pos + 4 + size]
            pos += 8
            continue
        typ, size = first, second
        start, end = pos + 8, pos + 8 + size
        if end > len(buf):
            raise FitError(f"{where}: truncated .mat (an element of {size} bytes runs past the end)")
        yield typ, buf[start:end]
        pos = end if typ == MI_COMPRESSED else start + ((size + 7) // 8) * 8


def _matrix(payload, bo, where):
    """-> (name, array) of one miMATRIX, or (name, None) when it is not a real numeric array."""
    subs = list(_elements(payload, bo, where))
    if len(subs) < 3:
        return "", None
    flags = np.frombuffer(subs[0][1], bo + "u4")
    cls, complex_ = int(flags[0]) & 0xFF, bool(int(flags[0]) & COMPLEX_FLAG)
    name = subs[2][1].decode("latin-1")
    if cls not in NUMERIC_CLASSES or complex_ or len(subs) < 4:
        return name, None
    dims = tuple(int(x) for x in np.frombuffer(subs[1][1], bo + MI_TYPES.get(subs[1][0], "i4")))
    typ, data = subs[3]
    if typ not in MI_TYPES:
        raise FitError(f"{where}: variable {name!r} has data type {typ}, not a numeric one")
    arr = np.frombuffer(data, bo + MI_TYPES[typ])
    if arr.size != int(np.prod(dims)):
        raise FitError(f"{where}: variable {name!r} holds {arr.size} values for dimensions {dims}")
    return name, arr.reshape(dims, order="F").astype(np.float64)


def read_mat_arrays(path) -> dict:
    """-> {name: float64 array} of the real numeric arrays in a level-5 .mat file."""
    path = Path(path)
    try:
        raw = path.read_bytes()
    except OSError as e:
        raise FitError(f"{path}: cannot be read ({e})") from None
    if raw[:8] == b"\x89HDF\r\n\x1a\n" or raw[512:520] == b"\x89HDF\r\n\x1a\n":
        raise FitError(f"{path}: a MATLAB v7.3 (HDF5) file, which is not read; save it with -v7, or give the "
                        "normals as .npy or .png")
    if len(raw) < 128 or raw[126:128] not in (b"IM", b"MI"):
        raise FitError(f"{path}: not a MATLAB level-5 .mat file (no 'MATLAB 5.0' header)")
    bo = "<" if raw[126:128] == b"IM" else ">"
    out = {}
    for typ, payload in _elements(raw[128:], bo, str(path)):
        if typ == MI_COMPRESSED:
            try:
                payload = zlib.decompress(payload)
            except zlib.error as e:
                raise FitError(f"{path}: corrupt compressed element ({e})") from None
            inner = list(_elements(payload, bo, str(path)))
            if not inner:
                continue
            typ, payload = inner[0]
        if typ == MI_MATRIX:
            name, arr = _matrix(payload, bo, str(path))
            if arr is not None:
                out[name] = arr
    return out


def write_mat(path, name: str, array):
    """Write one real double array as a MATLAB level-5 .mat file (uncompressed; the test material's
    Normal_gt.mat)."""
    a = np.asarray(array, np.float64)
    dims = np.array(a.shape, "<i4")
    nm = name.encode("latin-1")

    def element(typ, data: bytes):
        pad = (-len(data)) % 8
        return struct.pack("<II", typ, len(data)) + data + b"\0" * pad

    body = (element(6, np.array([6, 0], "<u4").tobytes())                   # array flags: mxDOUBLE_CLASS
            + element(5, dims.tobytes()) + element(1, nm)
            + element(9, a.reshape(-1, order="F").astype("<f8").tobytes()))
    text = b"MATLAB 5.0 MAT-file, written by clothlab".ljust(116, b" ")
    header = text + b"\0" * 8 + struct.pack("<H", 0x0100) + b"IM"     # subsystem offset, version, byte order
    Path(path).write_bytes(header + struct.pack("<II", MI_MATRIX, len(body)) + body)
