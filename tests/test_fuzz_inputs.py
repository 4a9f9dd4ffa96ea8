"""Property-based fuzzing (Hypothesis) of what a user hands the `clothlab` commands: scene TOML files,
input scripts and small photometric stacks.

The property, for every generated input: either exit 0 with outputs that satisfy the contract (valid
JSON, finite positions, no particle inside a collider beyond the tolerance, finite maps), or exit 2 with
exactly one line on stderr and nothing written. Never a traceback (any other exception fails the test).

Most examples go through the in-process entry point `app.commands.cli.main`; a few real subprocess runs check
the console script. The default suite runs a short budget; the `slow` tests run the long one.
"""
import json
import math
import tempfile
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from clothlab.app.offscreen.out_rule import MANIFEST
from conftest import clothlab

HEALTH = [HealthCheck.function_scoped_fixture, HealthCheck.too_slow, HealthCheck.data_too_large]
# default suite: many examples where only the readers run, a handful where a whole command runs
PARSE = settings(max_examples=150, deadline=None, derandomize=True, database=None, suppress_health_check=HEALTH)
SHORT = settings(max_examples=8, deadline=None, derandomize=True, database=None, suppress_health_check=HEALTH)
LONG = settings(max_examples=300, deadline=None, database=None, suppress_health_check=HEALTH)


def strict_json(text):
    def refuse(token):
        raise AssertionError(f"bare {token} in JSON")

    return json.loads(text, parse_constant=refuse)


def run_main(argv, capsys):
    from clothlab.app.commands.cli import main

    capsys.readouterr()
    try:
        rc = main([str(a) for a in argv])
    except SystemExit as e:          # argparse
        rc = e.code
    err = [ln for ln in capsys.readouterr().err.strip().splitlines()
           if ln.strip() and not ln.startswith("[Taichi]")]
    return rc, err


def assert_refused(rc, err, folder: Path, before):
    assert rc == 2, (rc, err)
    assert len(err) == 1 and "Traceback" not in err[0], err
    assert sorted(p.name for p in folder.iterdir()) == before, "something was written"


# ------------------------------------------------------------------------------------------ TOML writer

def toml_value(v):
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, list):
        return "[" + ", ".join(toml_value(x) for x in v) + "]"
    raise TypeError(v)


def toml_text(doc):
    lines = []
    for k, v in doc.items():
        if not isinstance(v, (dict, list)) or (isinstance(v, list) and not all(isinstance(t, dict) for t in v)):
            lines.append(f"{k} = {toml_value(v)}")
    for k, v in doc.items():
        if isinstance(v, dict):
            lines.append(f"[{k}]")
            lines += [f"{a} = {toml_value(b)}" for a, b in v.items()]
        elif isinstance(v, list) and v and all(isinstance(t, dict) for t in v):
            for t in v:
                lines.append(f"[[{k}]]")
                lines += [f"{a} = {toml_value(b)}" for a, b in t.items()]
    return "\n".join(lines) + "\n"


# ------------------------------------------------------------------------------------------ strategies

def mostly(good, bad, pct_bad=12):
    """`good` most of the time, `bad` in about pct_bad % of the draws (Hypothesis shrinks towards `good`)."""
    @st.composite
    def pick(draw):
        return draw(bad) if draw(st.integers(0, 99)) >= 100 - pct_bad else draw(good)
    return pick()


finite_small = st.floats(-3, 3, allow_nan=False, allow_infinity=False)
weird_number = st.one_of(st.just(float("nan")), st.just(float("inf")), st.just(float("-inf")),
                         st.just(1e308), st.just(-1e308), st.just(0.0), st.just(-1.0), st.integers(-10**9, 10**9))
number = mostly(finite_small, weird_number)
wrong_type = st.one_of(st.text(st.characters(min_codepoint=32, max_codepoint=0x2FF), max_size=4), st.booleans(),
                       st.lists(st.integers(0, 3), max_size=2))


def vec(n=3):
    good = st.lists(finite_small, min_size=n, max_size=n)
    bad = st.one_of(st.lists(weird_number, min_size=n, max_size=n), st.lists(finite_small, min_size=0, max_size=5),
                    wrong_type)
    return mostly(good, bad)


def maybe(value_strategy):
    return mostly(value_strategy, wrong_type)


@st.composite
def scenes(draw):
    doc = {}
    cloth = {"res": draw(mostly(st.integers(2, 6), st.one_of(st.sampled_from([0, 1, -3, 5000, 1.5]), wrong_type)))}
    if draw(st.booleans()):
        cloth["center"] = draw(vec())
    if draw(st.booleans()):
        cloth["size"] = draw(mostly(st.lists(st.floats(0.2, 2.0), min_size=2, max_size=2), vec(2)))
    if draw(st.booleans()):
        cloth["plane"] = draw(mostly(st.sampled_from(["xz", "xy"]), st.sampled_from(["yz", 3])))
    doc["cloth"] = cloth
    if draw(st.booleans()):
        sim = {}
        unit = st.floats(0.0, 1.0)
        for key, strat in (("gravity", vec()), ("damping", mostly(st.floats(0.9, 1.0), number)),
                           ("rate", mostly(st.sampled_from([60, 100]), st.sampled_from([59, 0, 1e9, "100"]))),
                           ("solver", mostly(st.sampled_from(["xpbd", "gauss-seidel", "jacobi"]), st.just("nope"))),
                           ("iterations", mostly(st.integers(1, 3), st.integers(-5, 10**6))),
                           ("tear_threshold", mostly(unit, number)), ("friction", mostly(unit, number))):
            if draw(st.booleans()):
                sim[key] = draw(strat)
        doc["sim"] = sim
    if draw(st.booleans()):
        doc["wind"] = {"strength": draw(mostly(st.floats(0, 50), number)), "direction": draw(vec())}
    if draw(st.booleans()):
        doc["sphere"] = {"center": draw(vec()), "radius": draw(mostly(st.floats(0.05, 1.0), number))}
    if draw(st.booleans()):
        doc["ground"] = {"y": draw(maybe(number))}
    if draw(st.booleans()):
        lo = draw(vec())
        ext = st.lists(st.floats(0.05, 2.0), min_size=3, max_size=3)
        hi = draw(mostly(ext.map(lambda e: [a + b for a, b in zip(lo, e)]) if isinstance(lo, list) and len(lo) == 3
                         and all(isinstance(c, float) and math.isfinite(c) for c in lo) else vec(), vec()))
        doc["box"] = [{"lo": lo, "hi": hi}]
    if draw(st.booleans()):
        doc["pins"] = {"corners": draw(st.lists(st.sampled_from(["top-left", "top-right", "middle"]), max_size=2))}
    if draw(st.booleans()):
        doc["camera"] = {"eye": draw(vec()), "up": draw(vec())}
    if draw(st.integers(0, 99)) >= 90:        # unknown fields and tables
        doc[draw(st.sampled_from(["cloth", "sim", "wind"]))] = {draw(st.sampled_from(["colour", "sped", "x"])): 1}
    if draw(st.integers(0, 99)) >= 90:
        doc.pop("cloth")                      # missing: the defaults (32x32) would be slow, so a tiny res again
        doc["cloth"] = {"nx": 3, "ny": draw(st.integers(2, 4))}
    return doc


def check_simulated(out: Path, doc):
    assert sorted(p.name for p in out.iterdir()) == [MANIFEST, "metrics.json", "positions.npy"]
    m = strict_json((out / "metrics.json").read_text())
    x = np.load(out / "positions.npy").reshape(-1, 3)
    assert np.isfinite(x).all() and m["finite"] is True
    tol = 0.02
    pinned = bool(doc.get("pins", {}).get("corners"))
    if "sphere" in doc and not pinned:
        c, r = np.asarray(doc["sphere"]["center"], float), float(doc["sphere"]["radius"])
        assert np.linalg.norm(x - c, axis=1).min() >= r - tol - 0.05 * r, "a particle inside the sphere"
    if "ground" in doc and not pinned:
        assert x[:, 1].min() >= float(doc["ground"]["y"]) - tol, "a particle under the ground"


def scene_property(doc, capsys):
    """A scene the readers refuse runs in-process (cheap); one they accept runs as a real subprocess: a fresh
    process loads the simulator's kernels from Taichi's offline cache, where a second World in this process
    would compile them again."""
    from clothlab.app.errors import INPUT_ERRORS
    from clothlab.app.scene.scene_file import load_scene

    with tempfile.TemporaryDirectory() as td:
        td = Path(td)
        scene = td / "fuzz.toml"
        scene.write_text(toml_text(doc))
        out = td / "out"
        before = sorted(p.name for p in td.iterdir())
        argv = ["simulate", "--scene", scene, "--seconds", "0.03", "--out", out]
        try:
            load_scene(scene)
            accepted = True
        except INPUT_ERRORS:
            accepted = False
        if accepted:
            p = clothlab(*argv)
            rc = p.returncode
            err = [ln for ln in p.stderr.strip().splitlines() if ln.strip() and not ln.startswith("[Taichi]")]
            assert "Traceback" not in p.stderr, p.stderr
        else:
            rc, err = run_main(argv, capsys)
        if rc == 0:
            check_simulated(out, doc)
        else:
            assert_refused(rc, err, td, before)
            assert "fuzz.toml" in err[0] or "--" in err[0], err


def all_vectors_finite(obj):
    import dataclasses

    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return all(all_vectors_finite(getattr(obj, f.name)) for f in dataclasses.fields(obj))
    if isinstance(obj, (list, tuple)):
        return all(all_vectors_finite(v) for v in obj)
    if isinstance(obj, float):
        return math.isfinite(obj) and abs(obj) <= 1e12
    if isinstance(obj, np.ndarray) and obj.dtype.kind == "f":
        return bool(np.isfinite(obj).all())
    return True


@PARSE
@given(scenes())
def test_fuzz_scene_readers(doc):
    """The readers alone (no simulation): a scene is refused with one line naming the file, or every number
    it holds (parameters, cloth, colliders, camera, lights) is finite and in range."""
    from clothlab.app.errors import INPUT_ERRORS
    from clothlab.app.scene.scene_file import load_scene
    from clothlab.app.scene.scene_render import camera_for, lights_for, settings_for_scene
    from clothlab.sim.params import check_params

    with tempfile.TemporaryDirectory() as td:
        path = Path(td) / "fuzz.toml"
        path.write_text(toml_text(doc))
        try:
            scene = load_scene(path)
            s = settings_for_scene(scene)
            rig, cam = lights_for(scene, s), camera_for(scene, s)
        except INPUT_ERRORS as e:
            assert "\n" not in str(e) and "fuzz.toml" in str(e), str(e)
            return
        check_params(scene.params)
        assert all_vectors_finite([scene.params, scene.cloth.center, scene.cloth.size, cam.eye, cam.target, cam.up])
        for c in scene.colliders:
            assert all_vectors_finite([v for v in vars(c).values() if isinstance(v, (float, tuple, list, np.ndarray))])
        assert all(all_vectors_finite([getattr(lt, k) for k in ("direction", "position", "color")
                                       if hasattr(lt, k)]) for lt in rig.lights)
        assert np.isfinite(scene.initial_positions()).all()


@settings(SHORT, max_examples=6)
@given(scenes())
def test_fuzz_scene_files(capsys, doc):
    scene_property(doc, capsys)


@pytest.mark.slow
@LONG
@given(scenes())
def test_fuzz_scene_files_long(capsys, doc):
    scene_property(doc, capsys)


# ------------------------------------------------------------------------------------------ input scripts

W, H = 32, 24
pixel = st.one_of(st.lists(st.integers(0, W - 1), min_size=2, max_size=2),
                  st.lists(number, min_size=2, max_size=2), wrong_type)
action = st.one_of(
    st.fixed_dictionaries({"grab": st.fixed_dictionaries({"pixel": pixel})}),
    st.fixed_dictionaries({"move": st.fixed_dictionaries({"pixel": pixel})}),
    st.just({"release": {}}),
    st.fixed_dictionaries({"wind": st.fixed_dictionaries({"strength": number, "direction": vec()})}),
    st.fixed_dictionaries({"set": st.dictionaries(st.sampled_from(["shadows", "pcf", "wind_direction", "colour"]),
                                                  st.one_of(st.booleans(), st.sampled_from([1, 9, 4]), vec()),
                                                  min_size=1, max_size=2)}),
    st.just({"step": {}}), st.just({"reset": {}}), st.just({"jump": {}}))


@st.composite
def scripts(draw):
    events = []
    for _ in range(draw(st.integers(0, 5))):
        e = dict(draw(action))
        e["t"] = draw(st.one_of(st.floats(0, 0.1, allow_nan=False), st.floats(0, 0.1, allow_nan=False), number))
        if draw(st.integers(0, 9)) == 0:
            e.pop("t")
        events.append(e)
    return draw(st.one_of(st.just({"events": events}), st.just({"events": events}), st.just({"events": events}),
                          st.just(events), st.just({"events": events, "extra": 1})))


def script_property(script, capsys):
    with tempfile.TemporaryDirectory() as td:
        td = Path(td)
        path = td / "s.json"
        path.write_text(json.dumps(script))      # nan/inf become the JSON extension tokens Python reads
        out = td / "o.png"
        before = sorted(p.name for p in td.iterdir())
        argv = ["render", "--scene", "hang", "--res", "4", "--frames", "3", "--width", W, "--height", H,
                "--no-shadows", "--script", path, "--out", out]
        from clothlab.app.errors import INPUT_ERRORS
        from clothlab.app.sandbox.script import load_script

        try:
            load_script(path, W, H)
            accepted = True
        except INPUT_ERRORS:
            accepted = False
        if accepted:       # a real subprocess: a second Renderer in this process would compile its kernels again
            p = clothlab(*argv)
            rc = p.returncode
            err = [ln for ln in p.stderr.strip().splitlines() if ln.strip() and not ln.startswith("[Taichi]")]
            assert "Traceback" not in p.stderr, p.stderr
        else:
            rc, err = run_main(argv, capsys)
        if rc == 0:
            from PIL import Image

            with Image.open(out) as im:
                assert im.size == (W, H)
            assert sorted(p.name for p in td.iterdir()) == sorted(before + ["o.png"])
        else:
            assert_refused(rc, err, td, before)


@PARSE
@given(scripts())
def test_fuzz_input_script_reader(script):
    """The reader alone: a script is refused with one line naming the event and field, or every event holds
    finite times, pixels inside the image and valid actions."""
    from clothlab.app.errors import INPUT_ERRORS
    from clothlab.app.sandbox.script import KINDS, parse_script

    try:
        sc = parse_script(script, "s.json", W, H)
    except INPUT_ERRORS as e:
        assert "\n" not in str(e) and str(e).startswith("script s.json"), str(e)
        return
    assert [e.t for e in sc.events] == sorted(e.t for e in sc.events)
    for e in sc.events:
        assert math.isfinite(e.t) and e.t >= 0 and e.kind in KINDS
        if "pixel" in e.args:
            x, y = e.args["pixel"]
            assert 0 <= x <= W - 1 and 0 <= y <= H - 1
        for v in e.args.values():
            assert all_vectors_finite(v if isinstance(v, (tuple, list)) else [v] if isinstance(v, float) else [])


@pytest.mark.slow
@SHORT
@given(scripts())
def test_fuzz_input_scripts(capsys, script):
    script_property(script, capsys)


@pytest.mark.slow
@LONG
@given(scripts())
def test_fuzz_input_scripts_long(capsys, script):
    script_property(script, capsys)


# ------------------------------------------------------------------------------------------ stacks

KINDS = ("lambert", "constant", "saturated", "black", "noise", "nan")


@st.composite
def stacks(draw):
    n = draw(mostly(st.integers(6, 12), st.integers(1, 5)))
    kinds = [draw(mostly(st.just("lambert"), st.sampled_from(KINDS), pct_bad=30)) for _ in range(n)]
    if draw(st.integers(0, 99)) >= 80:           # a whole stack of one kind: all saturated, all black, ...
        kinds = [draw(st.sampled_from(KINDS))] * n
    upper = st.tuples(st.floats(-1, 1), st.floats(-1, 1), st.floats(0.3, 1)).map(list)
    dirs = [draw(mostly(upper, vec())) for _ in range(n)]
    return kinds, dirs, draw(st.integers(0, 10**6))


def write_stack(folder: Path, kinds, dirs, seed, N=8):
    import cv2

    rng = np.random.default_rng(seed)
    folder.mkdir()
    normal = np.dstack([rng.uniform(-0.3, 0.3, (N, N)), rng.uniform(-0.3, 0.3, (N, N)), np.ones((N, N))])
    normal /= np.linalg.norm(normal, axis=-1, keepdims=True)
    entries = []
    for k, (kind, d) in enumerate(zip(kinds, dirs)):
        l = np.asarray(d, float) if isinstance(d, list) and len(d) == 3 and all(
            isinstance(c, (int, float)) and not isinstance(c, bool) for c in d) else np.array([0.3, 0.2, 1.0])
        with np.errstate(all="ignore"):
            lu = l / np.linalg.norm(l)
            lam = np.clip(0.1 + 0.8 * np.nan_to_num(normal @ lu), 0, 1)
        img = {"lambert": lam, "constant": np.full((N, N), 0.5), "saturated": np.ones((N, N)),
               "black": np.zeros((N, N)), "noise": rng.uniform(0, 1, (N, N)), "nan": lam}[kind]
        if kind == "nan":
            a = np.repeat(img[..., None], 3, 2).astype(np.float32)
            a[rng.integers(0, N), rng.integers(0, N)] = np.nan
            name = f"i{k}.tif"
            cv2.imwrite(str(folder / name), a)
        else:
            name = f"i{k}.png"
            cv2.imwrite(str(folder / name), np.rint(np.repeat(img[..., None], 3, 2) * 255).astype(np.uint8))
        entries.append({"file": name, "direction": d})
    (folder / "lights.json").write_text(json.dumps({"images": entries}))


def stack_property(kinds, dirs, seed, capsys):
    with tempfile.TemporaryDirectory() as td:
        td = Path(td)
        write_stack(td / "stack", kinds, dirs, seed)
        out = td / "out"
        before = sorted(p.name for p in td.iterdir())
        rc, err = run_main(["fit", td / "stack", "--out", out, "--no-figures"], capsys)
        if rc == 0:
            rep = strict_json((out / "report.json").read_text())
            assert rep["size"] == [8, 8]
            assert np.isfinite(np.load(out / "normal.npy")).all()
            assert np.isfinite(np.load(out / "ambient.npy")).all()
            assert sorted(p.name for p in td.iterdir()) == sorted(before + ["out"])
        else:
            assert_refused(rc, err, td, before)


@SHORT
@given(stacks())
def test_fuzz_stacks(capsys, stack):
    stack_property(*stack, capsys)


@pytest.mark.slow
@LONG
@given(stacks())
def test_fuzz_stacks_long(capsys, stack):
    stack_property(*stack, capsys)


# ------------------------------------------------------------------------------------------ the console script

@pytest.mark.parametrize("text", [
    "[cloth]\nres = 4\n[sphere]\ncenter = [0, nan, 0]\nradius = 0.5\n",
    "[cloth]\nres = 4\n[sim]\ngravity = [0, -1e308, 0]\n",
    "[cloth]\nres = 4\n[sim]\nrate = 59\n",
])
def test_console_script_refuses_bad_scenes_in_one_line(tmp_path, text):
    scene = tmp_path / "bad.toml"
    scene.write_text(text)
    p = clothlab("simulate", "--scene", scene, "--seconds", "0.1", "--out", tmp_path / "out")
    assert p.returncode == 2 and "Traceback" not in p.stderr
    lines = [ln for ln in p.stderr.strip().splitlines() if not ln.startswith("[Taichi]")]
    assert len(lines) == 1 and "bad.toml" in lines[0], p.stderr
    assert sorted(q.name for q in tmp_path.iterdir()) == ["bad.toml"]
