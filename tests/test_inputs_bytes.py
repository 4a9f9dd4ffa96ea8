"""Input bytes and the environment checked where they enter: images by declared size, zips by member, light
directions, --gt, any path bytes written, TI_ARCH and CLOTHLAB_LLVM_OPTIONS, caches that heal; every refusal
one line on stderr, exit 2, nothing written (docs/contracts.md)."""
import io
import json
import os
import resource
import struct
import warnings
import zipfile
import zlib
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from clothlab.app.commands.cli import main
from conftest import clothlab

# ------------------------------------------------------------------------------------------------ helpers


def png_bytes(w=8, h=8, value=128):
    buf = io.BytesIO()
    Image.fromarray(np.full((h, w, 3), value, np.uint8)).save(buf, format="PNG")
    return buf.getvalue()


def png_declaring(w, h):
    """A valid small PNG whose IHDR (CRC fixed) declares w x h pixels."""
    data = bytearray(png_bytes())
    ihdr = bytearray(data[12:29])               # b"IHDR" + 13 bytes
    ihdr[4:12] = struct.pack(">II", w, h)
    data[12:29] = ihdr
    data[29:33] = struct.pack(">I", zlib.crc32(bytes(ihdr)))
    return bytes(data)


def jpeg_declaring(w, h):
    buf = io.BytesIO()
    Image.fromarray(np.full((8, 8, 3), 100, np.uint8)).save(buf, format="JPEG")
    data = bytearray(buf.getvalue())
    at = data.find(b"\xff\xc0")
    data[at + 5:at + 9] = struct.pack(">HH", h, w)
    return bytes(data)


def lights_stack(folder, images, directions=None):
    """A lights.json stack of the given image bytes (names img_k.png), lit from distinct directions."""
    folder.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(0)
    entries = []
    for k, data in enumerate(images):
        name = f"img_{k}.png"
        (folder / name).write_bytes(data)
        d = directions[k] if directions is not None else [*(rng.uniform(-0.5, 0.5, 2)), 1.0]
        entries.append({"file": name, "direction": [float(x) for x in d]})
    (folder / "lights.json").write_text(json.dumps({"images": entries}))
    return folder


def refuse(capsys, tmp_path, *argv, needle=()):
    """Run `clothlab ARGV` in-process (a refusal happens before any Taichi work): exit 2, one line naming the
    needles, nothing written at --out."""
    out = tmp_path / "out"
    rc = main([str(a) for a in argv] + ["--out", str(out)])
    err = capsys.readouterr().err
    assert rc == 2, err
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err, err
    for n in needle if isinstance(needle, tuple) else (needle,):
        assert n in err, err
    assert not out.exists()
    return err


def bonn_zip(path, members):
    """A flat Bonn-layout zip; members: {name: bytes}."""
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as zf:
        for name, data in members.items():
            zf.writestr(name, data)
    return path


def bonn_members(n=6):
    names = [f"{k:05d} tl{t:03d} pl{p:03d} tv000 pv000.png" for k, (t, p) in
             enumerate([(0, 0), (15, 0), (15, 120), (30, 60), (30, 240), (45, 300)][:n])]
    return {name: png_bytes(value=100 + 10 * k) for k, name in enumerate(names)}


def patch_zip(data, member_index=0, flag=None, method=None, file_size=None):
    """Set a member's flag bits / method / declared uncompressed size in its local header and central entry."""
    data = bytearray(data)
    loc = [i for i in range(len(data) - 3) if data[i:i + 4] == b"PK\x03\x04"][member_index]
    cen = [i for i in range(len(data) - 3) if data[i:i + 4] == b"PK\x01\x02"][member_index]
    for at, off in ((loc, 6), (cen, 8)):
        if flag is not None:
            data[at + off:at + off + 2] = struct.pack("<H", struct.unpack_from("<H", data, at + off)[0] | flag)
        if method is not None:
            data[at + off + 2:at + off + 4] = struct.pack("<H", method)
        if file_size is not None:
            data[at + off + 16:at + off + 20] = struct.pack("<I", file_size)
    return bytes(data)


# ------------------------------------------------------------------------------------------------ images
@pytest.mark.parametrize("kind", ["png", "jpeg"])
def test_an_image_declaring_too_many_pixels_is_refused_before_decoding(kind, tmp_path, capsys):
    huge = png_declaring(100_000, 100_000) if kind == "png" else jpeg_declaring(60_000, 60_000)
    stack = lights_stack(tmp_path / "s", [png_bytes()] * 3 + [huge] + [png_bytes()])
    refuse(capsys, tmp_path, "fit", stack, needle=("img_3.png", "pixels"))


def test_an_image_just_over_the_cap_is_refused_and_one_at_it_is_read():
    from clothlab.fit.safe_io import MAX_IMAGE_PIXELS, declared_size
    from clothlab.fit.errors import FitError

    assert declared_size(png_declaring(8192, 8192), "x.png") == (8192, 8192)
    assert 8192 * 8192 == MAX_IMAGE_PIXELS
    with pytest.raises(FitError, match="8193 x 8192"):
        declared_size(png_declaring(8193, 8192), "x.png")


def test_a_stack_over_the_pixel_total_is_refused(tmp_path, capsys, monkeypatch):
    from clothlab.fit import safe_io as sio

    monkeypatch.setattr(sio, "MAX_STACK_PIXELS", 8 * 8 * 4)       # 4 of the 8 x 8 images
    stack = lights_stack(tmp_path / "s", [png_bytes()] * 5)
    refuse(capsys, tmp_path, "fit", stack, needle=("img_4.png", "pixels in all"))


@pytest.mark.parametrize("cut", [8, 20, 30])
def test_a_truncated_image_header_is_one_line(cut, tmp_path, capsys):
    stack = lights_stack(tmp_path / "s", [png_bytes()] * 3 + [png_bytes()[:cut]])
    refuse(capsys, tmp_path, "fit", stack, needle="img_3.png")


def test_libpng_complaints_are_folded_into_the_one_line(tmp_path, capfd):
    data = bytearray(png_bytes(32, 32))
    at = data.find(b"IDAT") + 8
    data[at] ^= 0xFF                                   # a damaged IDAT: libpng reports a CRC error itself
    stack = lights_stack(tmp_path / "s", [png_bytes(32, 32)] * 3 + [bytes(data)])
    out = tmp_path / "out"
    assert main(["fit", str(stack), "--out", str(out)]) == 2
    err = capfd.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "img_3.png" in err, err
    assert not out.exists()


def test_material_maps_are_checked_by_declared_size(tmp_path):
    from clothlab.render.errors import RenderError
    from clothlab.render.material import load_material

    d = tmp_path / "mat"
    d.mkdir()
    (d / "normal.png").write_bytes(png_declaring(20_000, 20_000))      # 400 Mpx: PIL's bomb error before
    (d / "albedo.png").write_bytes(png_bytes())
    with pytest.raises(RenderError, match="normal.png: the normal map image declares more than"):
        load_material(d)
    (d / "normal.png").write_bytes(png_declaring(9000, 9000))          # between the cap and PIL's limit
    with pytest.raises(RenderError, match="9000 x 9000"):
        load_material(d)
    (d / "normal.png").write_bytes(png_bytes()[:30])
    with pytest.raises(RenderError, match="cannot read the normal map"):
        load_material(d)


# ------------------------------------------------------------------------------------------------ zips
def test_a_zip_member_declaring_a_gibibyte_is_refused_before_memory_grows(tmp_path, capsys):
    """A 1 GiB member of zeros deflates to about 1 MB: refused by its declared size, never inflated."""
    z = tmp_path / "bomb.zip"
    members = bonn_members()
    with zipfile.ZipFile(z, "w", zipfile.ZIP_DEFLATED, compresslevel=9) as zf:
        for name, data in list(members.items())[:5]:
            zf.writestr(name, data)
        with zf.open("00005 tl045 pl300 tv000 pv000.png", "w", force_zip64=True) as f:
            block = bytes(1 << 24)
            for _ in range(64):
                f.write(block)
    assert z.stat().st_size < 2 * 2 ** 20
    peak0 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    refuse(capsys, tmp_path, "fit", z, needle=("bomb.zip", "00005 tl045 pl300", "1024 MiB"))
    grown_kb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - peak0
    assert grown_kb < 200 * 1024, grown_kb


def test_a_member_that_inflates_past_its_declared_size_stops_there(tmp_path):
    from clothlab.fit.errors import FitError
    from clothlab.fit.loader import load_stack

    members = bonn_members()
    name = list(members)[2]
    members[name] = bytes(4 << 20)                                     # 4 MiB of zeros declared as 100 bytes
    data = patch_zip(bonn_zip(tmp_path / "a.zip", members).read_bytes(), member_index=2, file_size=100)
    (tmp_path / "lie.zip").write_bytes(data)
    with pytest.raises(FitError, match="lie.zip"):
        load_stack(tmp_path / "lie.zip")


@pytest.mark.parametrize("how, needle", [("encrypted", "encrypted"), ("deflate64", "Deflate64"),
                                         ("bzip2", "bzip2"), ("truncated", "not a readable zip"),
                                         ("no_directory", "not a readable zip")])
def test_hostile_zips_are_one_line_naming_zip_and_member(how, needle, tmp_path, capsys):
    data = bonn_zip(tmp_path / "src.zip", bonn_members()).read_bytes()
    if how == "encrypted":
        data = patch_zip(data, 3, flag=0x1)
    elif how == "deflate64":
        data = patch_zip(data, 3, method=9)
    elif how == "bzip2":
        data = patch_zip(data, 3, method=12)
    elif how == "truncated":
        data = data[:-30]
    else:
        data = data[:data.find(b"PK\x01\x02")]
    z = tmp_path / "hostile.zip"
    z.write_bytes(data)
    err = refuse(capsys, tmp_path, "fit", z, needle=("hostile.zip", needle))
    if how in ("encrypted", "deflate64", "bzip2"):
        assert "00003 tl030 pl060" in err


def test_a_nested_zip_is_checked_member_by_member(tmp_path, capsys):
    inner = patch_zip(bonn_zip(tmp_path / "in.zip", bonn_members()).read_bytes(), 1, flag=0x1)
    z = bonn_zip(tmp_path / "outer.zip", {"wool/in.zip": inner})
    refuse(capsys, tmp_path, "fit", z, needle=("outer.zip:wool/in.zip:00001 tl015 pl000", "encrypted"))


# ------------------------------------------------------------------------------------------------ lights
def test_duplicate_light_directions_are_refused(tmp_path, capsys):
    imgs = [png_bytes(value=60 + 20 * k) for k in range(5)]
    dirs = [[0, 0, 1], [0.5, 0, 1], [0, 0.5, 1], [-0.5, -0.5, 1], [1.0, 0.0, 2.0]]      # [4] = [1] scaled
    stack = lights_stack(tmp_path / "s", imgs, dirs)
    refuse(capsys, tmp_path, "fit", stack, needle=("duplicate light direction", "img_1.png", "img_4.png"))


def test_the_duplicate_tolerance_is_the_stated_angle():
    from clothlab.fit.errors import FitError
    from clothlab.fit.stack import DUPLICATE_DEG, Stack, check_distinct_lights, light_dir

    def stack(second_theta):
        th = np.array([30.0, second_theta, 0.0, 50.0])
        ph = np.array([0.0, 0.0, 0.0, 90.0])
        return Stack(images=np.zeros((4, 2, 2, 3), np.float32), lights=light_dir(th, ph), theta=th, phi=ph,
                     rings=th.astype(int), names=["a", "b", "c", "d"])

    with pytest.raises(FitError, match="a and b"):
        check_distinct_lights(stack(30.0 + 0.9 * DUPLICATE_DEG), "s")
    check_distinct_lights(stack(30.0 + 1.1 * DUPLICATE_DEG), "s")
    # the zenith under different azimuths is one direction (Bonn names tl000 pl000 and tl000 pl090)
    th, ph = np.array([0.0, 0.0, 30.0, 45.0]), np.array([0.0, 90.0, 0.0, 180.0])
    with pytest.raises(FitError, match="duplicate"):
        check_distinct_lights(Stack(images=np.zeros((4, 2, 2, 3), np.float32), lights=light_dir(th, ph), theta=th,
                                    phi=ph, rings=th.astype(int)), "s")


# ------------------------------------------------------------------------------------------------ --gt
@pytest.mark.parametrize("kind", ["npz", "object", "complex", "truncated", "empty", "folder", "2d"])
def test_a_bad_gt_is_one_line(kind, tmp_path, capsys):
    stack = lights_stack(tmp_path / "s", [png_bytes(value=80 + 20 * k) for k in range(4)])
    gt = tmp_path / f"gt.{'npz' if kind == 'npz' else 'npy'}"
    n = np.zeros((8, 8, 3), np.float32)
    n[..., 2] = 1
    if kind == "npz":
        np.savez(gt, normal=n)
    elif kind == "object":
        np.save(gt, np.array([{"a": 1}], dtype=object), allow_pickle=True)
    elif kind == "complex":
        np.save(gt, n.astype(complex))
    elif kind == "truncated":
        np.save(gt, n)
        gt.write_bytes(gt.read_bytes()[:-12])
    elif kind == "empty":
        gt.write_bytes(b"")
    elif kind == "folder":
        gt.mkdir()
    else:
        np.save(gt, n[..., 0])
    refuse(capsys, tmp_path, "fit", stack, "--gt", gt, needle=("--gt", gt.name))


# ------------------------------------------------------------------------------------------------ path bytes
def test_output_paths_with_any_bytes_are_written(tmp_path):
    """A non-UTF-8 byte in --out: synth and fit write through Python (cv2.imwrite died by SIGSEGV on it)."""
    import subprocess
    import sys

    def run(*args):
        exe = Path(sys.executable).parent / "clothlab"
        return subprocess.run([os.fsencode(str(exe)), *args], capture_output=True, timeout=600)

    base = os.fsencode(str(tmp_path))
    stack_dir, fit_dir, bonn_dir = base + b"/st\xff", base + b"/fit\xfe\x80", base + b"/bonn\xff"
    r = run(b"synth", b"sphere", b"--size", b"12", b"--out", stack_dir)
    assert r.returncode == 0, r.stderr
    assert os.path.isfile(stack_dir + b"/img_000.png") and os.path.isfile(stack_dir + b"/lights.json")
    r = run(b"synth", b"wool", b"--size", b"8", b"--out", bonn_dir)
    assert r.returncode == 0 and any(n.endswith(b".zip") for n in os.listdir(bonn_dir)), r.stderr
    r = run(b"fit", stack_dir, b"--out", fit_dir, b"--no-figures")
    assert r.returncode == 0, r.stderr
    for f in (b"normal.png", b"albedo.png", b"report.json", b"report.md"):
        assert os.path.getsize(fit_dir + b"/" + f) > 0
    assert Image.open(io.BytesIO(open(fit_dir + b"/normal.png", "rb").read())).size == (12, 12)


# ------------------------------------------------------------------------------------------------ environment
@pytest.mark.parametrize("value", ["banana", "x64", ""])
def test_ti_arch_that_names_no_backend_is_one_line(value, tmp_path, capsys, monkeypatch):
    monkeypatch.setenv("TI_ARCH", value)
    err = refuse(capsys, tmp_path, "simulate", "--scene", "hang", "--seconds", "0.05", "--res", "4",
                 needle="TI_ARCH")
    assert repr(value) in err


@pytest.mark.parametrize("how", ["TI_ARCH", "--arch"])
@pytest.mark.parametrize("backend", ["opengl", "metal"])
def test_a_backend_this_machine_lacks_is_one_line_never_a_signal(backend, how, tmp_path):
    """OpenGL is asked in a child process: where its driver is broken, asking Taichi in-process kills it."""
    import taichi as ti
    from taichi.lang.misc import is_arch_supported

    if backend == "metal" and is_arch_supported(ti.metal):
        pytest.skip("this machine has Metal")
    out = tmp_path / "s"
    extra = ("--arch", backend) if how == "--arch" else ()
    r = clothlab("simulate", "--scene", "hang", "--seconds", "0.05", "--res", "4", *extra, "--out", out,
                 env={"TI_ARCH": backend} if how == "TI_ARCH" else None)
    if r.returncode == 0:                       # (a machine that has it: it ran there)
        assert f"clothlab: backend {backend}" in r.stdout
        return
    assert r.returncode == 2, (r.returncode, r.stderr)           # never a signal (negative) or a traceback
    assert r.stderr.count("\n") == 1 and f"no working {backend} backend" in r.stderr, r.stderr
    assert not out.exists()


def test_ti_arch_cpu_is_honoured_like_arch_cpu(tmp_path):
    out = tmp_path / "s"
    r = clothlab("simulate", "--scene", "hang", "--seconds", "0.05", "--res", "4", "--out", out,
                 env={"TI_ARCH": "cpu"})
    assert r.returncode == 0 and (out / "positions.npy").is_file(), r.stderr
    assert "Starting on arch=x64" in r.stdout


@pytest.mark.parametrize("value", ["-stop-after=isel", "--help-list-hidden", "-print-after-all", "-regalloc=pbqp",
                                   "-debug-pass=Bogus", "-O0"])
def test_llvm_options_outside_the_whitelist_are_one_line(value, tmp_path):
    out = tmp_path / "s"
    r = clothlab("simulate", "--scene", "hang", "--seconds", "0.05", "--res", "4", "--out", out,
                 env={"CLOTHLAB_LLVM_OPTIONS": value})
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1, r.stderr
    assert "CLOTHLAB_LLVM_OPTIONS" in r.stderr and value in r.stderr and not out.exists()


def test_the_llvm_whitelist_takes_its_options_and_values(monkeypatch):
    from clothlab.app.taichi_tuning import codegen
    from clothlab.app.errors import UserError

    ok = "-disable-lsr --fast-isel -enable-misched=false -regalloc=greedy -debug-pass=Structure -time-passes=1"
    monkeypatch.setenv("CLOTHLAB_LLVM_OPTIONS", ok)
    assert codegen.extra_options() == tuple(ok.split())
    for bad in ("-regalloc", "-disable-lsr=maybe", "-help", "-version", "disable-lsr"):
        monkeypatch.setenv("CLOTHLAB_LLVM_OPTIONS", bad)
        with pytest.raises(UserError, match="CLOTHLAB_LLVM_OPTIONS"):
            codegen.extra_options()
    for o in codegen.QUICK:
        monkeypatch.setenv("CLOTHLAB_LLVM_OPTIONS", o)
        assert codegen.extra_options() == (o,)


# ------------------------------------------------------------------------------------------------ caches
@pytest.fixture
def fresh_cache_choice(monkeypatch):
    from clothlab.app.scene import bundled
    from clothlab.app.scene import cache_dirs

    monkeypatch.setattr(cache_dirs, "_chosen", {})
    monkeypatch.setattr(bundled, "_checked", set())


def test_an_unwritable_kernel_cache_falls_back_with_one_line(tmp_path, monkeypatch, capsys, fresh_cache_choice):
    from clothlab.app.scene.cache_dirs import CacheNote
    from clothlab.app.taichi_tuning.tiinit import kernel_cache

    (tmp_path / "file").write_text("x")
    monkeypatch.setenv("CLOTHLAB_TI_CACHE", str(tmp_path / "file" / "ticache"))
    with pytest.warns(CacheNote) as said:
        got = kernel_cache()
    assert got != tmp_path / "file" / "ticache" and got.is_dir() and os.access(got, os.W_OK)
    assert len(said) == 1 and "kernel cache" in str(said[0].message) and "file/ticache" in str(said[0].message)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert kernel_cache() == got                                        # one note per process
        monkeypatch.setenv("CLOTHLAB_TI_CACHE", str(tmp_path / "ok"))
        assert kernel_cache() == tmp_path / "ok"


def test_a_kernel_cache_under_a_file_runs_with_one_line(tmp_path):
    """Taichi died by SIGSEGV on it; now a temporary cache and one line on stderr."""
    (tmp_path / "file").write_text("x")
    out = tmp_path / "s"
    r = clothlab("simulate", "--scene", "hang", "--seconds", "0.05", "--res", "4", "--out", out,
                 env={"CLOTHLAB_TI_CACHE": str(tmp_path / "file" / "c")})
    assert r.returncode == 0 and (out / "positions.npy").is_file(), r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("clothlab: Taichi's kernel cache") and "file/c" in lines[0], lines


def test_a_cache_note_is_one_line_on_success_and_dropped_on_refusal(tmp_path, capsys, monkeypatch):
    from clothlab.app.commands import fit as cmd_fit
    from clothlab.app.scene.cache_dirs import note
    from clothlab.app.errors import UserError

    def refused(args):
        note("the cache moved\nfor this run")
        raise UserError("x: refused")

    def done(args):
        note("the cache moved\nfor this run")

    for run, rc, err in ((refused, 2, "clothlab fit: error: x: refused\n"), (done, 0, "clothlab: the cache moved for this run\n")):
        monkeypatch.setattr(cmd_fit, "run", run)
        assert main(["fit", str(tmp_path / "x"), "--out", str(tmp_path / "o")]) == rc
        assert capsys.readouterr().err == err


def test_a_damaged_cache_entry_is_reported_rebuilt_and_the_cache_falls_back(tmp_path, monkeypatch, capsys,
                                                                            fresh_cache_choice):
    from clothlab.app.scene import bundled
    from clothlab.render.material import load_material

    from clothlab.app.scene.cache_dirs import CacheNote

    monkeypatch.setenv("CLOTHLAB_CACHE", str(tmp_path / "cache"))
    d = bundled.bundled_material("granite", size=16, seed=1)
    for damage in ("cut_normal", "bad_report", "no_albedo"):
        if damage == "cut_normal":
            (d / "normal.png").write_bytes((d / "normal.png").read_bytes()[:40])
        elif damage == "bad_report":
            (d / "report.json").write_text('{"exponent": ')
        else:
            (d / "albedo.png").unlink()
            (d / "diffuse.png").unlink()
        monkeypatch.setattr(bundled, "_checked", set())                 # a later process
        assert not bundled.is_cached("granite", 16, 1)
        with pytest.warns(CacheNote) as said:
            assert bundled.bundled_material("granite", size=16, seed=1) == d
        err = str(said[0].message)
        assert len(said) == 1 and "damaged" in err and str(d) in err, (damage, err)
        load_material(d)
        assert bundled.is_cached("granite", 16, 1)
    # a cache place under a file: a temporary cache for the run, one line
    (tmp_path / "afile").write_text("x")
    monkeypatch.setenv("CLOTHLAB_CACHE", str(tmp_path / "afile" / "cache"))
    with pytest.warns(CacheNote) as said:
        d2 = bundled.bundled_material("granite", size=16, seed=1)
    err = str(said[0].message)
    assert len(said) == 1 and "cannot be written" in err and "afile" in err, err
    assert not d2.is_relative_to(tmp_path) and load_material(d2).extra["size"] == [16, 16]
    assert (tmp_path / "afile").read_text() == "x"


# ------------------------------------------------------------------------------------------------ warnings
def test_warnings_before_a_refusal_are_folded(tmp_path, capsys, monkeypatch):
    from clothlab.app.commands import fit as cmd_fit
    from clothlab.app.errors import UserError

    def noisy(args):
        np.log(np.zeros(2))                                    # numpy RuntimeWarning
        warnings.warn("a library's note", UserWarning)
        raise UserError("fit x: refused\nover two lines")

    monkeypatch.setattr(cmd_fit, "run", noisy)
    assert main(["fit", str(tmp_path / "x"), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert err == "clothlab fit: error: fit x: refused over two lines\n", err

    def fine(args):
        warnings.warn("a library's note", UserWarning)

    monkeypatch.setattr(cmd_fit, "run", fine)
    with pytest.warns(UserWarning, match="a library's note"):     # shown when the command succeeds
        assert main(["fit", str(tmp_path / "x"), "--out", str(tmp_path / "o")]) == 0


def test_names_an_ascii_terminal_cannot_show_are_escaped(tmp_path):
    out = tmp_path / "sé"
    r = clothlab("simulate", "--scene", "hang", "--seconds", "0.05", "--res", "4", "--out", out,
                 env={"PYTHONIOENCODING": "ascii"})
    assert r.returncode == 0 and (out / "positions.npy").is_file(), r.stderr
    assert "s\\xe9" in r.stdout
    r = clothlab("simulate", "--scene", tmp_path / "nopé.toml", "--seconds", "0.05", "--out", tmp_path / "o",
                 env={"PYTHONIOENCODING": "ascii"})
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1 and "nop\\xe9" in r.stderr, r.stderr
