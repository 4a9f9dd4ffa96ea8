"""Reader for the BTF Database Bonn (UBO2003 layout): zips (nested or flat) and unpacked folders.

File names look like `00000 tl000 pl000 tv000 pv000.jpg`; separators (space or underscore) and
prefixes vary between downloads, so the four angles are parsed with independent regexes. Only one
view is used (default the frontal one, as in the thesis: 81 lights); other views are ignored.
"""
import re
import zipfile
from pathlib import Path

import numpy as np

from .errors import FitError
from .images import decode_image, is_image_name
from .safe_io import PixelBudget, ZipBudget, check_member, open_zip, read_file, read_member
from .stack import Stack, light_dir

_ANGLE = {k: re.compile(rf"(?<![a-z]){k}(\d+)", re.IGNORECASE) for k in ("tl", "pl", "tv", "pv")}


def parse_angles(basename: str):
    """'00012 tl015 pl060 tv000 pv000.jpg' -> (15, 60, 0, 0); None if any angle is missing."""
    stem = basename.rsplit(".", 1)[0]
    vals = []
    for k in ("tl", "pl", "tv", "pv"):
        m = _ANGLE[k].search(stem)
        if not m:
            return None
        vals.append(int(m.group(1)))
    return tuple(vals)


class Entry:
    """One image file inside a folder or (nested) zip; bytes read on demand."""

    def __init__(self, where, basename, read):
        self.where, self.basename, self._read = where, basename, read

    def read(self) -> bytes:
        """The file's bytes (read now, from the folder or the zip)."""
        return self._read()


def _zip_entries(zf: zipfile.ZipFile, where: str, out: list, budget: ZipBudget):
    """Every image member (recursing into nested zips), each checked by method, encryption and declared size
    before it is read (fit/safe_io.py)."""
    for info in zf.infolist():
        if info.is_dir():
            continue
        base = info.filename.rsplit("/", 1)[-1]
        label = f"{where}:{info.filename}"
        if base.lower().endswith(".zip"):
            check_member(info, label, budget)
            inner = open_zip(read_member(zf, info, label), label)
            _zip_entries(inner, label, out, budget)
        elif is_image_name(base) and not base.startswith("._"):
            check_member(info, label, budget)
            out.append(Entry(label, base, lambda zf=zf, info=info, label=label: read_member(zf, info, label)))


def list_entries(path: Path) -> list:
    """Every image file under a folder or zip (recursing into folders and nested zips)."""
    out = []
    if path.is_dir():
        for p in sorted(path.rglob("*")):
            if not p.is_file():
                continue
            if p.suffix.lower() == ".zip":
                out.extend(list_entries(p))
            elif is_image_name(p.name) and not p.name.startswith("._"):
                out.append(Entry(str(p), p.name, lambda p=p: read_file(p)))
        return out
    _zip_entries(open_zip(path, str(path)), str(path), out, ZipBudget(str(path)))
    return out


def parsed_entries(path: Path):
    """[(tl, pl, tv, pv, entry)] for the entries whose names carry all four angles."""
    res = []
    for e in list_entries(path):
        a = parse_angles(e.basename)
        if a is not None:
            res.append((*a, e))
    return res


def read_btf(path, view=(0, 0), parsed=None) -> Stack:
    """A Bonn UBO2003 capture (zip, nested zips or folder; file names carry tl/pl/tv/pv) -> the Stack of one
    view (tv, pv), samples sorted by light. Refused (FitError naming the file): no angle-named files, a view
    that is not there, a light given twice, unreadable or oversized images."""
    path = Path(path)
    parsed = parsed if parsed is not None else parsed_entries(path)
    if not parsed:
        raise FitError(f"{path}: no file names with tl/pl/tv/pv angles (e.g. '00000 tl000 pl000 tv000 pv000.jpg') "
                        "and no lights.json")
    tv, pv = view
    sel = [p for p in parsed if p[2] == tv and p[3] == pv]
    if not sel:
        views = sorted({(p[2], p[3]) for p in parsed})
        shown = ", ".join(f"{a},{b}" for a, b in views[:12]) + (" ..." if len(views) > 12 else "")
        raise FitError(f"{path}: view tv={tv} pv={pv} not present (available --view values: {shown})")
    sel.sort(key=lambda p: (p[0], p[1]))
    for a, b in zip(sel, sel[1:]):
        if (a[0], a[1]) == (b[0], b[1]):
            raise FitError(f"{path}: duplicate light angle tl={a[0]} pl={a[1]} in view {tv},{pv}: "
                            f"{a[4].where} and {b[4].where}; remove one")
    images, pixels = [], PixelBudget(str(path))
    for p in sel:
        data = p[4].read()
        pixels.take(data, p[4].where)                 # the header's size, before the pixels are decoded
        img = decode_image(data, p[4].where)
        if images and img.shape != images[0].shape:
            raise FitError(f"{p[4].where}: image size {img.shape[1]}x{img.shape[0]} differs from "
                            f"{images[0].shape[1]}x{images[0].shape[0]} of {sel[0][4].where}; all samples must match")
        images.append(img)
    theta = np.array([p[0] for p in sel], float)
    phi = np.array([p[1] for p in sel], float)
    return Stack(images=np.stack(images), lights=light_dir(theta, phi), theta=theta, phi=phi,
                 rings=theta.astype(int), names=[p[4].where for p in sel], source=str(path), kind="btf",
                 view=(tv, pv))
