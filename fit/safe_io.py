"""Input bytes checked before they are decoded: images by the size their header declares, zip members by
compression method, encryption and declared size, files by their size on disk.

A file that declares more than it may (a 1.25 MB zip whose member inflates to 1 GiB, a PNG header of
100 000 x 100 000 pixels) is refused with one line before any memory is spent on it; decoders' own messages
(libpng, OpenCV) written straight to stderr are folded into that line or dropped.

Caps (a photograph of a stack; the Bonn database's are 256 x 256, 81 per view):
  MAX_IMAGE_PIXELS   8192 x 8192 pixels in one image
  MAX_STACK_PIXELS   2^27 pixels in all images of one stack (1.5 GiB as float32 RGB)
  MAX_MEMBER_BYTES   512 MiB for one file or zip member read into memory (an image, a nested zip)
  MAX_ZIP_BYTES      8 GiB declared uncompressed for the members read from one zip, nested zips included
Zip members must be stored or deflated (what every zip tool writes; Deflate64, bzip2, LZMA are refused) and
not encrypted.
"""
import io
import os
import struct
import tempfile
import warnings
import zipfile
from pathlib import Path

from .errors import FitError

MAX_IMAGE_PIXELS = 8192 * 8192
MAX_STACK_PIXELS = 2 ** 27
MAX_MEMBER_BYTES = 512 * 2 ** 20
MAX_ZIP_BYTES = 8 * 2 ** 30
ZIP_METHODS = {zipfile.ZIP_STORED: "stored", zipfile.ZIP_DEFLATED: "deflate"}
ZIP_METHOD_NAMES = {9: "Deflate64", 12: "bzip2", 14: "LZMA", 93: "Zstandard", 95: "xz", 98: "PPMd", 99: "AES"}
CHUNK = 1 << 20
ZIP_ERRORS = (zipfile.BadZipFile, zipfile.LargeZipFile, OSError, EOFError, ValueError, NotImplementedError,
              RuntimeError, OverflowError, struct.error)      # what zipfile raises on hostile bytes


def _mib(n):
    return f"{n / 2 ** 20:.0f} MiB"


# ------------------------------------------------------------------------------------------------ images
def declared_size(data: bytes, where: str):
    """(width, height) that the image's header declares, read without decoding its pixels. A header that cannot
    be read, or a size over MAX_IMAGE_PIXELS, raises FitError naming `where`."""
    from PIL import Image, UnidentifiedImageError

    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")           # PIL's DecompressionBombWarning, EXIF warnings
            with Image.open(io.BytesIO(data)) as im:  # (lazy: reads the header only)
                w, h = im.size
    except Image.DecompressionBombError:
        raise FitError(f"{where}: declares more pixels than an image may have ({MAX_IMAGE_PIXELS} = "
                       "8192 x 8192); use smaller photographs") from None
    except UnidentifiedImageError:
        raise FitError(f"{where}: not an image file (the name says image, the bytes do not)") from None
    except (OSError, SyntaxError, ValueError, EOFError, struct.error, IndexError, KeyError, TypeError) as e:
        raise FitError(f"{where}: corrupt or truncated image header ({one_line(e)})") from None
    if w < 1 or h < 1 or w * h > MAX_IMAGE_PIXELS:
        raise FitError(f"{where}: declares {w} x {h} pixels; an image may have 1 to {MAX_IMAGE_PIXELS} "
                       "(8192 x 8192); use smaller photographs")
    return w, h


class PixelBudget:
    """The pixels of one stack's images, counted from their headers before each is decoded."""

    def __init__(self, where: str, cap: int = None):
        self.where, self.cap, self.used = where, MAX_STACK_PIXELS if cap is None else cap, 0

    def take(self, data: bytes, image_where: str):
        """Count one image's pixels from its header -> (width, height); refused (FitError) once the stack's
        images hold more than the cap, or an image declares an impossible size."""
        w, h = declared_size(data, image_where)
        self.used += w * h
        if self.used > self.cap:
            raise FitError(f"{self.where}: the images hold more than {self.cap} pixels in all (at {image_where}); "
                           "use fewer or smaller photographs")
        return w, h


class folded_stderr:
    """What C libraries write to file descriptor 2 inside the block (libpng, OpenCV warnings) is kept, not shown:
    `.text` after the block, for an error message to fold in."""

    def __enter__(self):
        self.text, self._tmp = "", tempfile.TemporaryFile()
        try:
            self._saved = os.dup(2)
            os.dup2(self._tmp.fileno(), 2)
        except OSError:
            self._saved = None
        return self

    def __exit__(self, *exc):
        if self._saved is not None:
            os.dup2(self._saved, 2)
            os.close(self._saved)
        self._tmp.seek(0)
        self.text = one_line(self._tmp.read().decode("utf-8", "replace"))
        self._tmp.close()


def one_line(x) -> str:
    """A message (or an exception's) as one line: whitespace runs, newlines included, become one space."""
    return " ".join(str(x).split())


# ------------------------------------------------------------------------------------------------ files
def read_file(path: Path, where: str = None) -> bytes:
    """The bytes of a file of at most MAX_MEMBER_BYTES; FitError naming it otherwise or when unreadable."""
    where = where or str(path)
    try:
        with open(path, "rb") as f:
            size = os.fstat(f.fileno()).st_size
            data = f.read(MAX_MEMBER_BYTES + 1) if size <= MAX_MEMBER_BYTES else b""
    except OSError as e:
        raise FitError(f"{where}: cannot be read ({e.strerror or one_line(e)})") from None
    if size > MAX_MEMBER_BYTES or len(data) > MAX_MEMBER_BYTES:
        raise FitError(f"{where}: {_mib(max(size, len(data)))}, more than the {_mib(MAX_MEMBER_BYTES)} a file of a "
                       "stack may have")
    return data


# ------------------------------------------------------------------------------------------------ zips
class ZipBudget:
    """The declared uncompressed bytes of the members read from one zip (and the zips inside it)."""

    def __init__(self, where: str, cap: int = None):
        self.where, self.cap, self.used = where, MAX_ZIP_BYTES if cap is None else cap, 0


def open_zip(source, where: str) -> zipfile.ZipFile:
    """A ZipFile on a path or bytes; FitError naming `where` for bytes that are no readable zip."""
    try:
        return zipfile.ZipFile(io.BytesIO(source) if isinstance(source, bytes) else source)
    except ZIP_ERRORS as e:
        raise FitError(f"{where}: not a readable zip file ({one_line(e)}); pass a Bonn zip, a folder of images or "
                       "a folder with lights.json") from None


def check_member(info: zipfile.ZipInfo, label: str, budget: ZipBudget):
    """Refuse a member before it is read: a method other than stored/deflate, encryption, a declared size over
    MAX_MEMBER_BYTES, or the zip's total over MAX_ZIP_BYTES."""
    if info.flag_bits & 0x1:
        raise FitError(f"{label}: encrypted zip member; clothlab reads unencrypted zips only")
    if info.compress_type not in ZIP_METHODS:
        name = ZIP_METHOD_NAMES.get(info.compress_type, f"method {info.compress_type}")
        raise FitError(f"{label}: compressed with {name}; clothlab reads zip members stored or deflated only "
                       "(re-zip with a common tool)")
    if info.file_size > MAX_MEMBER_BYTES:
        raise FitError(f"{label}: declares {_mib(info.file_size)} uncompressed, more than the "
                       f"{_mib(MAX_MEMBER_BYTES)} a member may have")
    budget.used += info.file_size
    if budget.used > budget.cap:
        raise FitError(f"{budget.where}: its members declare more than {_mib(budget.cap)} uncompressed in all "
                       f"(at {label})")


def read_member(zf: zipfile.ZipFile, info: zipfile.ZipInfo, label: str) -> bytes:
    """A checked member's bytes, read in chunks: never more than it declares (a member that inflates past its
    declared size is corrupt: zipfile stops there and the CRC fails)."""
    try:
        parts, left = [], info.file_size
        with zf.open(info) as f:
            while True:
                b = f.read(min(CHUNK, left + 1))
                if not b:
                    break
                parts.append(b)
                left -= len(b)
                if left < 0:
                    raise FitError(f"{label}: holds more than the {info.file_size} bytes it declares (corrupt zip)")
        return b"".join(parts)
    except FitError:
        raise
    except ZIP_ERRORS as e:
        raise FitError(f"{label}: cannot be read from the zip ({one_line(e)})") from None


# ------------------------------------------------------------------------------------------------ images
def read_image_raw(path: Path, where: str = None, fold: bool = True):
    """An image file as OpenCV decodes it (uint8/uint16, BGR(A) or grey), its declared size checked before
    decoding and the file read by Python (any bytes in the path); None if it cannot be decoded. FitError
    names the file when it is unreadable, too large or declares too many pixels. fold: libpng's warnings kept
    off stderr (file descriptor 2 is the process's: threads decoding at once pass False and fold around
    them all, or one thread's restore would leave another's redirection in place)."""
    import cv2
    import numpy as np

    where = where or str(path)
    data = read_file(Path(path), where)
    declared_size(data, where)
    if not fold:
        return cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_UNCHANGED)
    with folded_stderr():
        return cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_UNCHANGED)
