"""Property-based fuzzing (Hypothesis) of file *bytes*, not only values: random bytes as scene files, image
headers truncated or declaring huge sizes, hostile zips (other compression methods, the encryption bit, huge
declared sizes, cut or damaged central directories).

The property: exit 2 with exactly one line on stderr and nothing written, or exit 0 with a valid result; never a
traceback or a signal. The readers run on many examples directly; the commands run in-process (`app.commands.cli.main`)
on a few, since nearly all of them are refused before any Taichi work. The `slow` tests run longer budgets.
"""
import io
import json
import struct
import tempfile
import zipfile
import zlib
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from PIL import Image

from clothlab.app.errors import INPUT_ERRORS

HEALTH = [HealthCheck.function_scoped_fixture, HealthCheck.too_slow, HealthCheck.data_too_large]
READERS = settings(max_examples=120, deadline=None, derandomize=True, database=None, suppress_health_check=HEALTH)
SHORT = settings(max_examples=6, deadline=None, derandomize=True, database=None, suppress_health_check=HEALTH)
LONG = settings(max_examples=200, deadline=None, database=None, suppress_health_check=HEALTH)
N = 8


def png(value, n=N):
    buf = io.BytesIO()
    Image.fromarray(np.full((n, n, 3), value, np.uint8)).save(buf, format="PNG")
    return buf.getvalue()


def jpeg(value, n=N):
    buf = io.BytesIO()
    Image.fromarray(np.full((n, n, 3), value, np.uint8)).save(buf, format="JPEG")
    return buf.getvalue()


def run_main(argv, capsys):
    from clothlab.app.commands.cli import main

    capsys.readouterr()
    try:
        rc = main([str(a) for a in argv])
    except SystemExit as e:              # argparse
        rc = e.code
    err = [ln for ln in capsys.readouterr().err.strip().splitlines() if ln.strip()]
    return rc, err


def check_outcome(rc, err, folder: Path, before, out: Path, valid):
    """exit 0 with `valid(out)` and only `out` added, or exit 2 with one line and nothing written."""
    after = sorted(p.name for p in folder.iterdir())
    if rc == 0:
        valid(out)
        assert after == sorted(before + [out.name])
    else:
        assert rc == 2, (rc, err)
        assert len(err) == 1 and "Traceback" not in err[0], err
        assert after == before, "something was written"


# ------------------------------------------------------------------------------------------------ images
@st.composite
def image_bytes(draw):
    """A PNG or JPEG with its size fields rewritten (up to 2^31 - 1 / 65535), then maybe cut or damaged."""
    kind = draw(st.sampled_from(["png", "jpeg", "random"]))
    if kind == "random":
        return draw(st.sampled_from([b"\x89PNG\r\n\x1a\n", b"\xff\xd8\xff", b""])) + draw(st.binary(max_size=64))
    data = bytearray(png(120) if kind == "png" else jpeg(120))
    if draw(st.booleans()):
        if kind == "png":
            w, h = draw(st.integers(0, 2 ** 31 - 1)), draw(st.integers(0, 2 ** 31 - 1))
            data[16:24] = struct.pack(">II", w, h)
            if draw(st.booleans()):                                   # a consistent header, or a bad CRC
                data[29:33] = struct.pack(">I", zlib.crc32(bytes(data[12:29])))
        else:
            at = data.find(b"\xff\xc0")
            data[at + 5:at + 9] = struct.pack(">HH", draw(st.integers(0, 65535)), draw(st.integers(0, 65535)))
    if draw(st.booleans()):
        data = data[:draw(st.integers(0, len(data)))]
    if draw(st.booleans()) and data:
        k = draw(st.integers(0, len(data) - 1))
        data[k] ^= draw(st.integers(1, 255))
    return bytes(data)


@READERS
@given(image_bytes())
def test_fuzz_image_decoding(data):
    from clothlab.fit.errors import FitError
    from clothlab.fit.images import decode_image

    try:
        img = decode_image(data, "x.png")
    except FitError as e:
        assert "x.png" in str(e) and "\n" not in str(e)
        return
    assert img.dtype == np.float32 and img.ndim == 3 and img.shape[2] == 3 and np.isfinite(img).all()


def stack_with(folder: Path, odd: bytes):
    folder.mkdir()
    dirs = [[0, 0, 1], [0.5, 0, 1], [0, 0.5, 1], [-0.5, -0.3, 1], [0.3, -0.5, 1]]
    entries = []
    for k, d in enumerate(dirs):
        name = f"i{k}.png"
        (folder / name).write_bytes(odd if k == 3 else png(60 + 30 * k))
        entries.append({"file": name, "direction": d})
    (folder / "lights.json").write_text(json.dumps({"images": entries}))


def put(path: Path, data: bytes) -> Path:
    path.write_bytes(data)
    return path


def fit_valid(out: Path):
    rep = json.loads((out / "report.json").read_text())
    assert rep["size"] == [N, N] and np.isfinite(np.load(out / "normal.npy")).all()


def fit_property(make_input, capsys):
    with tempfile.TemporaryDirectory() as td:
        td = Path(td)
        src = make_input(td)
        before = sorted(p.name for p in td.iterdir())
        out = td / "out"
        rc, err = run_main(["fit", src, "--out", out, "--no-figures"], capsys)
        check_outcome(rc, err, td, before, out, fit_valid)


@SHORT
@given(image_bytes())
def test_fuzz_fit_on_hostile_images(capsys, data):
    fit_property(lambda td: stack_with(td / "stack", data) or td / "stack", capsys)


# ------------------------------------------------------------------------------------------------ zips
ANGLES = [(0, 0), (15, 0), (15, 120), (30, 60), (30, 240), (45, 300)]


def bonn_zip_bytes(nested=False):
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as zf:
        for k, (t, p) in enumerate(ANGLES):
            zf.writestr(f"{k:05d} tl{t:03d} pl{p:03d} tv000 pv000.jpg", jpeg(60 + 25 * k))
    if not nested:
        return buf.getvalue()
    outer = io.BytesIO()
    with zipfile.ZipFile(outer, "w", zipfile.ZIP_STORED) as zf:
        zf.writestr("mat/inner.zip", buf.getvalue())
    return outer.getvalue()


@st.composite
def hostile_zip(draw):
    """A small Bonn zip, then one or more of: a member's method, flag bits or declared sizes rewritten (local
    header and central directory alike, or only one of them), the file cut, bytes of the central directory
    flipped."""
    data = bytearray(bonn_zip_bytes(nested=draw(st.booleans())))
    heads = [(i, 6) for i in range(len(data) - 3) if data[i:i + 4] == b"PK\x03\x04"]
    cens = [(i, 8) for i in range(len(data) - 3) if data[i:i + 4] == b"PK\x01\x02"]
    for _ in range(draw(st.integers(1, 3))):
        what = draw(st.sampled_from(["method", "flags", "size", "cut", "flip"]))
        k = draw(st.integers(0, len(cens) - 1))
        where = draw(st.sampled_from(["both", "local", "central"]))
        places = ([heads[k]] if where != "central" else []) + ([cens[k]] if where != "local" else [])
        if what in ("method", "flags", "size"):
            for at, off in places:
                if at + off + 20 > len(data):
                    continue
                if what == "method":
                    data[at + off + 2:at + off + 4] = struct.pack("<H", draw(st.sampled_from([1, 6, 9, 12, 14, 93,
                                                                                             98, 99, 255])))
                elif what == "flags":
                    data[at + off:at + off + 2] = struct.pack("<H", draw(st.integers(0, 0xFFFF)))
                else:
                    data[at + off + 16:at + off + 20] = struct.pack("<I", draw(st.integers(0, 2 ** 32 - 1)))
        elif what == "cut":
            data = data[:draw(st.integers(0, len(data)))]
        elif cens and cens[0][0] < len(data):
            at = draw(st.integers(cens[0][0], len(data) - 1))
            data[at] ^= draw(st.integers(1, 255))
    return bytes(data)


@READERS
@given(hostile_zip())
def test_fuzz_zip_reading(data):
    from clothlab.fit.errors import FitError
    from clothlab.fit.loader import load_stack

    with tempfile.TemporaryDirectory() as td:
        z = Path(td) / "h.zip"
        z.write_bytes(data)
        try:
            stack, _ = load_stack(z)
        except FitError as e:
            assert "h.zip" in str(e) and "\n" not in str(e)
            return
        assert stack.samples >= 3 and np.isfinite(stack.images).all()


@SHORT
@given(hostile_zip())
def test_fuzz_fit_on_hostile_zips(capsys, data):
    fit_property(lambda td: put(td / "h.zip", data), capsys)


# ------------------------------------------------------------------------------------------------ scenes
@st.composite
def scene_bytes(draw):
    """Random bytes, or a valid scene with bytes flipped, cut or a non-UTF-8 byte put in."""
    base = b"[cloth]\nres = 4\ncenter = [0.0, 1.0, 0.0]\n[sim]\nrate = 60\n"
    kind = draw(st.sampled_from(["random", "flipped", "cut", "latin1"]))
    if kind == "random":
        return draw(st.binary(max_size=120))
    data = bytearray(base)
    if kind == "flipped":
        for _ in range(draw(st.integers(1, 4))):
            k = draw(st.integers(0, len(data) - 1))
            data[k] ^= draw(st.integers(1, 255))
    elif kind == "cut":
        data = data[:draw(st.integers(0, len(data)))]
    else:
        data.insert(draw(st.integers(0, len(data))), draw(st.integers(0x80, 0xFF)))
    return bytes(data)


@READERS
@given(scene_bytes())
def test_fuzz_scene_reading(data):
    from clothlab.app.scene.scene_file import load_scene

    with tempfile.TemporaryDirectory() as td:
        f = Path(td) / "s.toml"
        f.write_bytes(data)
        try:
            load_scene(str(f))
        except INPUT_ERRORS as e:
            assert "\n" not in str(e).strip()


def simulate_valid(out: Path):
    x = np.load(out / "positions.npy")
    assert x.shape == (4, 4, 3) and np.isfinite(x).all()
    json.loads((out / "metrics.json").read_text())


@SHORT
@given(scene_bytes())
def test_fuzz_simulate_on_scene_bytes(capsys, data):
    with tempfile.TemporaryDirectory() as td:
        td = Path(td)
        (td / "s.toml").write_bytes(data)
        before = sorted(p.name for p in td.iterdir())
        out = td / "out"
        rc, err = run_main(["simulate", "--scene", td / "s.toml", "--seconds", "0.05", "--res", "4", "--out", out],
                           capsys)
        check_outcome(rc, err, td, before, out, simulate_valid)


# ------------------------------------------------------------------------------------------------ long forms
@pytest.mark.slow
@LONG
@given(hostile_zip())
def test_fuzz_fit_on_hostile_zips_long(capsys, data):
    fit_property(lambda td: put(td / "h.zip", data), capsys)


@pytest.mark.slow
@LONG
@given(image_bytes())
def test_fuzz_fit_on_hostile_images_long(capsys, data):
    fit_property(lambda td: stack_with(td / "stack", data) or td / "stack", capsys)
