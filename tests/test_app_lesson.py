"""`clothlab lesson`: the steps table, the controller, captions, the offscreen video + handout, the real window."""
import re
import subprocess
from pathlib import Path

import numpy as np
import pytest

from conftest import ROOT, clothlab
from test_app_window import HAVE_X, WAIT_S, WindowLog, clothlab_exe, needs_x, window_env, xdisplay  # noqa: F401 (fixture)

THEORY = (ROOT / "docs" / "theory.md").read_text()


def test_steps_are_at_least_twelve_each_citing_what_docs_theory_has_with_valid_settings():
    from clothlab.app.lesson.steps import BASE, FITTED, STEPS
    from clothlab.app.scene.settings_table import check_setting

    assert len(STEPS) >= 12
    for k, st in enumerate(STEPS):
        assert (ROOT / "assets" / "scenes" / f"{st.scene}.toml").is_file(), st.scene
        assert st.caption.count(".") >= 2 and st.try_this and st.title
        nums = re.findall(r"(eq\.|section|chapter) ([\dT.]*\d)", st.cites)
        assert nums, st.cites
        for kind, num in nums:
            first = num.split("-")[0]
            assert f"eq. {first}" in THEORY if kind == "eq." else \
                (f"section {first}" in THEORY or f"Chapter {first}" in THEORY), (k, st.cites)
        for name, v in {**BASE, **st.settings}.items():
            if not (name == "material" and v == FITTED):
                check_setting(name, list(v) if isinstance(v, tuple) else v, f"step {k + 1}")
        assert st.drag in ("", "particle", "side")
    # one idea per step: a step changes few panel values from BASE
    assert all(len(st.settings) <= 4 for st in STEPS)


def _lesson(res=8, w=96, h=64):
    from clothlab.app.lesson.lesson import Lesson
    from clothlab.app.sandbox.setup import build_sandbox

    return Lesson(lambda scene: build_sandbox(scene, w, h, material="plain", res=res), material="plain")


def test_going_to_a_step_sets_its_values_over_the_base_and_going_back_restores_them():
    from clothlab.app.lesson.steps import BASE, STEPS

    ls = _lesson()
    a = next(k for k, st in enumerate(STEPS) if st.settings.get("iterations") == 1)       # one pass
    b = next(k for k, st in enumerate(STEPS) if st.settings.get("iterations") == 16)      # sixteen
    sb, _ = ls.go(b)
    assert sb.get("iterations") == STEPS[b].settings["iterations"] == 16
    sb.set("iterations", 5)           # the teacher plays with the panel ...
    sb.advance(30)
    sb2, _ = ls.go(a)                 # ... and steps back: the step's values and the start of the scene
    assert sb2 is sb and sb.get("iterations") == 1 and sb.world.steps == 0
    assert np.allclose(sb.world.cloth.x.to_numpy(), sb.world.cloth.x_init_np)
    for name in ("solver", "tethers", "wind_strength", "shadows"):
        assert sb.get(name) == {**BASE, **STEPS[a].settings}[name]
    assert ls.position() == f"lesson: step {a + 1} of {len(STEPS)}"
    assert sb.caption.startswith(f"{a + 1}/{len(STEPS)} {STEPS[a].title} ({STEPS[a].cites})")
    assert ls.go(10 ** 6)[0] is ls.sb and ls.k == len(STEPS) - 1 and ls.go(-3) and ls.k == 0   # clamped


def test_the_explicit_euler_step_names_its_stable_step_and_blows_up_in_slow_motion():
    from clothlab.app.lesson.steps import STEPS

    ls = _lesson(res=12)
    k = next(i for i, st in enumerate(STEPS) if st.settings.get("solver") == "explicit")
    sb, _ = ls.go(k)
    assert STEPS[k].slow_motion and ls.time_scale < 1
    # slowed so that the blow-up comes blow_up_after_s into the step
    blow_steps = round(ls.time_scale * ls.blow_up_after_s / sb.world.params.dt)
    assert f"({ls.time_scale:.2g}x)" in sb.caption
    dt_s = sb.stable_dt()
    assert f"{dt_s:.5f}" in sb.caption and f"{sb.world.params.dt:.3f}" in sb.caption and dt_s < sb.world.params.dt
    assert sb.advance(blow_steps - 1) == blow_steps - 1 and sb.blown_up_at is None
    sb.advance(1)
    assert sb.blown_up_at is not None and "blown up at t = " in sb.status_line()
    assert np.isfinite(sb.world.cloth.x.to_numpy()).all()
    ls.go(k + 1)
    ls.go(k)                          # back to it: whole again, running
    assert sb.blown_up_at is None and not sb.paused


def test_script_caption_event_is_validated_and_sets_the_caption():
    from clothlab.app.errors import UserError
    from clothlab.app.sandbox.script import ScriptPlayer, parse_script

    s = parse_script({"events": [{"t": 0.0, "caption": {"text": "Wind (eq. 3.5)"}},
                                 {"t": 0.05, "caption": {"text": ""}}]}, "a.json")

    class SB:
        rate, caption = 100.0, None

        def advance(self, n):
            self.last = self.caption

    sb = SB()
    p = ScriptPlayer(s, sb)
    p.advance(3)
    assert sb.caption == "Wind (eq. 3.5)"
    p.advance(5)
    assert sb.caption == ""
    for bad, msg in (({"text": 5}, "events[0].caption.text"), ({"txt": "a"}, "unknown field 'txt'"),
                     ({"text": "x" * 3000}, "at most")):
        with pytest.raises(UserError, match=re.escape(msg)):
            parse_script({"events": [{"t": 0, "caption": bad}]}, "a.json")


def test_draw_caption_writes_into_the_bottom_strip_only():
    from clothlab.app.lesson.caption import draw_caption

    img = np.full((90, 160, 3), 200, np.uint8)
    assert draw_caption(img, "") is img
    out = draw_caption(img, "1/17 Title (eq. 3.5)\n" + "A long caption sentence that must wrap. " * 20)
    assert out.shape == img.shape and out.dtype == np.uint8
    rows = np.flatnonzero(np.abs(out.astype(int) - img).sum(axis=(1, 2)))
    assert rows.size and rows.min() >= int(0.5 * 90) and rows.max() == 89     # at most 42 % of the height, cut
    strip = out[rows.min():]
    assert (strip < 100).mean() > 0.5 and (strip > 220).any()                # dark strip, light letters


def _alike(a, b):
    """Two pictures look alike: fewer than 0.2 % of the pixels differ by more than 8 levels."""
    return (np.abs(a.astype(int) - b.astype(int)).max(axis=-1) > 8).mean() < 0.002


def test_offscreen_lesson_writes_the_video_the_handout_and_one_distinct_picture_per_step(tmp_path):
    import imageio_ffmpeg
    from PIL import Image

    from clothlab.app.lesson.steps import STEPS

    out = tmp_path / "lesson"
    fps, secs = 8, 0.5
    r = clothlab("lesson", "--offscreen", "--out", out, "--width", 96, "--height", 54, "--res", 10,
                 "--seconds-per-step", secs, "--fps", fps, "--material", "plain", timeout=900)
    assert r.returncode == 0, r.stderr[-3000:]
    n = len(STEPS)
    assert [f"lesson: step {k} of {n}" in r.stdout for k in range(1, n + 1)] == [True] * n
    frames, _ = imageio_ffmpeg.count_frames_and_secs(str(out / "lesson.mp4"))
    assert frames == n * round(secs * fps)
    md = (out / "index.md").read_text()
    sections = re.findall(r"^## (\d+)\. (.+)$", md, re.M)
    assert [int(k) for k, _ in sections] == list(range(1, n + 1)) and [t for _, t in sections] == [s.title for s in STEPS]
    for k, st in enumerate(STEPS, 1):
        body = md.split(f"## {k}. ")[1].split("\n## ")[0]
        assert st.cites in body and f"clothlab lesson --step {k}" in body and f"](steps/step_{k:02d}.png)" in body
    pics = sorted((out / "steps").glob("*.png"))
    assert [p.name for p in pics] == [f"step_{k:02d}.png" for k in range(1, n + 1)]
    ims = [np.asarray(Image.open(p).convert("RGB")) for p in pics]
    assert all(im.shape == (54, 96, 3) for im in ims)
    alike = [k + 1 for k in range(n - 1) if _alike(ims[k], ims[k + 1])]
    assert not alike, f"steps {alike} look like the step after them"
    assert "blown up at t = " in r.stdout                       # the explicit Euler step reached its blow-up


def test_bad_step_is_refused_with_one_line_and_nothing_written(tmp_path):
    out = tmp_path / "x"
    r = clothlab("lesson", "--offscreen", "--out", out, "--step", 0)
    assert r.returncode == 2 and r.stderr.count("\n") == 1 and "--step must be in 1.." in r.stderr
    assert not out.exists() and "Traceback" not in r.stderr


@needs_x
def test_lesson_window_steps_with_the_arrow_keys(xdisplay, tmp_path):
    from clothlab.app.lesson.steps import STEPS

    n = len(STEPS)
    env = window_env(xdisplay)
    args = ["lesson", "--step", 2, "--width", 320, "--height", 240, "--res", 10, "--max-fps", 30,
            "--material", "plain", "--exit-after-frames", 20000, "--screenshot", tmp_path / "l.png"]
    err_file = tmp_path / "lesson.stderr"
    with open(err_file, "w") as err:
        proc = subprocess.Popen(clothlab_exe() + [str(a) for a in args], env=env, cwd=tmp_path,
                                stdout=subprocess.PIPE, stderr=err, text=True)
    xdo = lambda *a: subprocess.run(["xdotool", *map(str, a)], env=env, check=True, timeout=30)  # noqa: E731
    try:
        log = WindowLog(proc)
        log.wait(lambda line: "window open" in line, "the window to open")
        wid = subprocess.run(["xdotool", "search", "--sync", "--name", "clothlab - lesson"], env=env,
                             capture_output=True, text=True, timeout=WAIT_S).stdout.split()[0]
        xdo("mousemove", "--window", wid, 250, 60)        # over the cloth's side of the window: it has the keys
        for key, want in (("Right", 3), ("Left", 2), ("Left", 1)):
            xdo("key", key)
            line = log.wait(lambda s: s if s.startswith("lesson: step") else None, f"{key} to step {want}")
            assert line.startswith(f"lesson: step {want} of {n}: {STEPS[want - 1].title}"), line
        xdo("key", "Escape")
        log.wait(lambda s: "frames in" in s, "the window to close after Esc")
        last = log.wait(lambda s: s if s.startswith("lesson: step") else None, "the exit line")
        proc.wait(timeout=WAIT_S)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 0, err_file.read_text()[-3000:]
    assert last == f"lesson: step 1 of {n}"
    from PIL import Image
    assert np.asarray(Image.open(tmp_path / "l.png")).shape[:2] == (240, 320)


@needs_x
def test_the_explicit_euler_step_in_a_real_window_blows_up_and_the_window_carries_on(xdisplay, tmp_path):
    from clothlab.app.lesson.steps import STEPS

    k = 1 + next(i for i, st in enumerate(STEPS) if st.settings.get("solver") == "explicit")
    r = clothlab("lesson", "--step", k, "--width", 160, "--height", 120, "--res", 10, "--material", "plain",
                 "--exit-after-frames", 90, "--max-fps", 30, "--screenshot", tmp_path / "e.png",
                 env=window_env(xdisplay), timeout=WAIT_S, cwd=tmp_path)
    assert r.returncode == 0, r.stderr[-3000:]
    assert "clothlab: blown up at t = " in r.stdout and "Backspace resets" in r.stdout
    assert "90 frames in" in r.stdout and r.stdout.rstrip().endswith(f"lesson: step {k} of {len(STEPS)}")
    assert "Traceback" not in r.stderr


def test_unwritable_out_is_refused_first_with_one_line(tmp_path):
    f = tmp_path / "a_file"
    f.write_text("x")
    r = clothlab("lesson", "--offscreen", "--out", f / "sub", "--step", 999)
    assert r.returncode == 2 and r.stderr.count("\n") == 1 and "--out" in r.stderr, r.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a_file"]


def _view(sb, view):
    sb.set("view", view)
    sb.render()
    return sb.pixels_rgb8().astype(int)


def _project_pixels(sb, x):
    w, h = sb.renderer.size
    q = np.c_[x.reshape(-1, 3), np.ones(x.size // 3)] @ sb.camera.view_proj(w / h).T
    ndc = q[:, :2] / q[:, 3:4]
    col = np.floor((ndc[:, 0] + 1) / 2 * w).astype(int)
    row = h - 1 - np.floor((ndc[:, 1] + 1) / 2 * h).astype(int)          # image order: row 0 at the top
    return col, row


def test_particles_view_marks_every_particle_white_and_dims_the_rest():
    from clothlab.app.sandbox.setup import build_sandbox
    from clothlab.app.window.teaching_view import DIM

    sb, _ = build_sandbox("hang", 160, 120, material="plain", res=8)
    plain = _view(sb, "off")
    img = _view(sb, "particles")
    col, row = _project_pixels(sb, sb.world.cloth.x.to_numpy())
    white = (img == 255).all(-1)
    near = [white[max(0, r - 1):r + 2, max(0, c - 1):c + 2].any() for r, c in zip(row, col)]
    assert all(near)                                                     # a white dot on every particle (float32 rounding: +-1)
    assert white.sum() == len(set(zip(row, col))) == 64                  # one pixel each below 480 rows, nothing else
    far = np.ones_like(white)
    for r, c in zip(row, col):
        far[max(0, r - 3):r + 4, max(0, c - 3):c + 4] = False
    assert np.abs(img[far] - np.round(plain[far] * DIM)).max() <= 1     # elsewhere the frame, dimmed
    sb.set("view", "off")


def test_stretch_view_colours_links_blue_at_rest_length_and_red_beyond_heat_full():
    from clothlab.app.sandbox.setup import build_sandbox
    from clothlab.app.window.teaching_view import HEAT_FULL

    sb, _ = build_sandbox("hang", 160, 120, material="plain", res=8)
    c = sb.world.cloth
    rest = c.x_rest_np
    centre = rest.reshape(-1, 3).mean(0)
    marked = lambda img: img[img.max(-1) >= 250]   # noqa: E731 (full-colour marks; the dimmed frame is darker)
    for scale, want in ((1.0, (0, 0, 255)), (1.0 + 2 * HEAT_FULL, (255, 0, 0))):
        c.x.from_numpy((centre + (rest - centre) * scale).astype(np.float32))
        px = marked(_view(sb, "stretch"))
        assert len(px) > 50
        assert (px == want).all(-1).mean() > 0.99, (scale, np.unique(px, axis=0)[:5])


def test_links_view_uses_one_colour_per_link_kind_and_the_ring_only_when_on():
    from clothlab.app.sandbox.setup import build_sandbox
    from clothlab.app.window.teaching_view import KIND_RGB

    sb, _ = build_sandbox("hang", 160, 120, material="plain", res=8)
    q = lambda v: tuple(np.floor(v * 255 + 0.5).astype(int))      # noqa: E731 (as the PNGs quantise)
    kinds = {q(v) for v in KIND_RGB}
    ring = q(KIND_RGB[6])
    for extra in (False, True):
        sb.set("extra_ring", extra)
        x = sb.world.cloth.x_rest_np.copy()           # rows waved in the image plane: bend links become chords
        x[..., 0] += 0.15 * np.sin(6.0 * x[..., 1])
        sb.world.cloth.x.from_numpy(x)
        img = _view(sb, "links")
        cols = {tuple(v) for v in img.reshape(-1, 3)}
        drawn = cols & kinds
        assert len(drawn) == (4 if extra else 3) and (ring in drawn) == extra


def test_split_step_shows_the_middle_halves_of_both_cloths_and_more_passes_stretch_less():
    from clothlab.app.lesson.steps import STEPS

    ls = _lesson(res=12, w=96, h=64)
    k = next(i for i, st in enumerate(STEPS) if st.compare)
    sb, _ = ls.go(k)
    split = ls.split
    assert split is not None and split.left is sb and split.right is not sb
    assert split.right.get("iterations") == STEPS[k].compare["iterations"] != sb.get("iterations")
    assert split.right.camera is sb.camera
    for _ in range(10):
        split.advance(sb.advance(10))
    assert sb.world.steps == split.right.world.steps == 100
    ml, mr = sb.world.metrics(), split.right.world.metrics()
    assert mr["stretch_mean_pct"] < 0.5 * ml["stretch_mean_pct"]          # 16 passes against 1 (eq. 3.4)
    split.render(sb.render())
    img = split.rgb8()
    a = sb.pixels_rgb8()                                                  # the left cloth's own (stretch) view
    b = split.right.pixels_rgb8()
    w, strip = 96, 12                                                     # the labels' strip: font 8 px + padding
    assert (img[strip:, : w // 2 - 1] == a[strip:, w // 4: w // 4 + w // 2 - 1]).all()
    assert (img[strip:, w // 2 + 1:] == b[strip:, w // 4 + 1: w // 4 + w // 2]).all()
    assert (img[strip:, w // 2 - 1: w // 2 + 1] == 255).all()              # the line between them
    from clothlab.app.lesson.caption import draw_labels
    labels = draw_labels(np.zeros_like(img), STEPS[k].labels)
    drawn = labels.max(-1) > 0
    assert drawn[:strip, : w // 2].any() and drawn[:strip, w // 2:].any() and not drawn[strip:].any()
    assert (img[drawn] == labels[drawn]).all()                            # each half's label drawn into the frame
    ls.go(k + 1)
    assert ls.split is None


def test_a_scripts_caption_event_is_drawn_into_the_render_video(tmp_path):
    """A teacher's own lesson: `clothlab render --script` with caption events draws them into the video."""
    import imageio_ffmpeg

    frames = {}
    for tag, events in (("plain", []), ("caption", [{"t": 0.0, "caption": {"text": "Wind (eq. 3.5)"}}])):
        (tmp_path / f"{tag}.json").write_text(__import__("json").dumps({"events": events + [{"t": 0.01, "step": {}}]}))
        r = clothlab("render", "--scene", "hang", "--res", 8, "--width", 96, "--height", 64, "--frames", 3,
                     "--material", "plain", "--out", tmp_path / f"{tag}.png", "--script", tmp_path / f"{tag}.json",
                     "--video", tmp_path / f"{tag}.mp4", timeout=600)
        assert r.returncode == 0, r.stderr[-2000:]
        gen = imageio_ffmpeg.read_frames(str(tmp_path / f"{tag}.mp4"))
        meta = next(gen)
        frames[tag] = [np.frombuffer(f, np.uint8).reshape(meta["size"][1], meta["size"][0], 3).astype(int) for f in gen]
    a, b = frames["plain"][-1], frames["caption"][-1]
    diff = np.abs(a - b).max(-1) > 24
    assert diff[-12:].mean() > 0.05 and diff[:20].mean() < 0.01         # the caption strip at the bottom only


@pytest.mark.slow
def test_the_offscreen_lesson_is_deterministic(tmp_path):
    """Two fresh lessons (new sandboxes) over a drag step, the explicit Euler split step and the tearing step write
    the same pictures bit for bit."""
    from PIL import Image

    from clothlab.app.lesson.lesson import Lesson
    from clothlab.app.lesson.offscreen import write_lesson
    from clothlab.app.lesson.steps import STEPS
    from clothlab.app.sandbox.setup import build_sandbox

    picks = [STEPS[k] for k, st in enumerate(STEPS) if st.drag == "particle"][:1] + \
            [st for st in STEPS if st.slow_motion] + [st for st in STEPS if st.settings.get("tearing")]
    assert len(picks) == 3
    pics = []
    for k in range(2):
        ls = Lesson(lambda scene: build_sandbox(scene, 64, 36, material="plain", res=8), steps=picks,
                    blow_up_after_s=0.3)
        out = tmp_path / f"l{k}"
        out.mkdir()
        write_lesson(ls, out, seconds=0.5, fps=6, log=lambda m: None)
        pics.append([np.asarray(Image.open(p)) for p in sorted((out / "steps").glob("*.png"))])
    assert len(pics[0]) == len(pics[1]) == 3 and all((a == b).all() for a, b in zip(*pics))


def test_no_display_exits_2_with_one_line_naming_the_offscreen_lesson():
    r = clothlab("lesson", env={"DISPLAY": "", "WAYLAND_DISPLAY": ""})
    assert r.returncode == 2 and r.stderr.count("\n") == 1 and "Traceback" not in r.stderr
    assert "no display" in r.stderr and "clothlab lesson --offscreen" in r.stderr and "xvfb-run" in r.stderr


def test_renderer_views_show_the_normal_buffer_and_off_gives_the_colour_frame_back():
    from clothlab.app.sandbox.setup import build_sandbox

    sb, _ = build_sandbox("hang", 160, 120, material="plain", res=8)
    colour = _view(sb, "off")
    col, row = _project_pixels(sb, sb.world.cloth.x.to_numpy()[3:5, 3:5])    # the middle of the hanging cloth
    normal = _view(sb, "normal")
    assert sb.renderer.settings.output == "normal"
    n = normal[row, col] / 255.0 * 2 - 1                                       # n * 0.5 + 0.5 encoded
    assert np.allclose(n, [0, 0, 1], atol=0.05)                                 # facing the camera (+z)
    assert (_view(sb, "off") == colour).all() and sb.renderer.settings.output == "color"


def test_shadow_inset_maps_near_to_dark_far_to_light_and_empty_to_white():
    from clothlab.app.window.teaching_view import shadow_inset

    d = np.tile(np.linspace(2.0, 18.0, 64, dtype=np.float32)[:, None], (1, 64))
    d[:, :8] = np.inf                                                   # nothing seen there
    g = shadow_inset(d, 16)
    assert g.shape == (16, 16) and (g[:, :2] == 1.0).all()
    assert g[0, 5] == pytest.approx(0.1, abs=0.02) and g[-1, 5] == pytest.approx(0.9, abs=0.02)
    assert (np.diff(g[:, 5]) > 0).all()                                 # farther -> lighter


def test_shadow_map_view_keeps_the_frame_and_insets_the_light_s_depth_top_right():
    from clothlab.app.sandbox.setup import build_sandbox
    from clothlab.app.window.teaching_view import INSET

    sb, _ = build_sandbox("drape", 160, 90, material="plain", res=8)
    colour = _view(sb, "off")
    img = _view(sb, "shadow map")
    s = int(INSET * 90)
    assert (img[s:, :] == colour[s:, :]).all() and (img[:, :160 - s] == colour[:, :160 - s]).all()
    inset = img[:s, 160 - s:]
    assert (inset[..., 0] == inset[..., 1]).all() and inset.std() > 5      # grey, and not flat
    sb.set("shadows", False)
    assert (_view(sb, "shadow map")[:s, 160 - s:] == _view(sb, "off")[:s, 160 - s:]).all()   # no map: no inset


def test_fit_board_shows_the_captures_samples_then_the_fitted_maps_and_the_step_pages_through_them():
    import json

    from clothlab.app.lesson.fit_board import BACKGROUND, MAPS, PHOTOS, compose, fitted_maps, photographs
    from clothlab.app.lesson.lesson import Lesson
    from clothlab.app.lesson.steps import STEPS
    from clothlab.app.sandbox.setup import build_sandbox
    from clothlab.app.scene.bundled import bundled_material
    from clothlab.fit.loader import load_stack

    folder = bundled_material("wool", size=16)
    photos = photographs(folder)
    # the samples of the capture the fit read, at the light directions asked for (the Bonn layout has each)
    stack, _ = load_stack(json.loads((folder / "report.json").read_text())["source"])
    assert [lab for _, lab in photos] == [f"light theta {t} (phi {p})" for t, p in PHOTOS]
    for (img, _), (t, p) in zip(photos, PHOTOS):
        k = int(np.flatnonzero((stack.theta == t) & (stack.phi == p))[0])
        assert (img == np.clip(stack.images[k] * 255 + 0.5, 0, 255).astype(np.uint8)).all()
    maps = fitted_maps(folder)
    assert [lab.split(" (")[1] for _, lab in maps] == [f"{eq})" for _, _, eq in MAPS]
    # a page: the tiles in a row, square, equal, left to right right of x0, above the caption's part
    colours = [(200, 30, 30), (30, 200, 30), (30, 30, 200)]
    tiles = [(np.full((4, 4, 3), c, np.uint8), f"tile {k} (eq. 4.14)") for k, c in enumerate(colours)]
    page = compose(tiles, "title", 240, 135, x0=40)
    boxes = []
    for c in colours:
        ys, xs = np.nonzero((page == c).all(-1))
        boxes.append((xs.min(), xs.max(), ys.min(), ys.max()))
        assert (page[ys.min():ys.max() + 1, xs.min():xs.max() + 1] == c).all()       # one solid square
        assert xs.max() - xs.min() == ys.max() - ys.min() and xs.size == (xs.max() - xs.min() + 1) ** 2
    assert boxes[0][0] > 40 and boxes[0][1] < boxes[1][0] and boxes[1][1] < boxes[2][0] and boxes[2][1] < 240
    assert max(b[3] for b in boxes) < 0.6 * 135 and (page[:, :40] == BACKGROUND).all()
    # the lesson's fit step: the photographs page, then (after board_period_s simulated seconds) the maps page
    k = next(i for i, st in enumerate(STEPS) if st.board == "fit")
    ls = Lesson(lambda scene: build_sandbox(scene, 96, 64, material="plain", res=8), material=str(folder),
                board_period_s=0.25)
    sb, _ = ls.go(k)
    assert ls.board is not None and ls.board.folder == folder
    ls.board.render(sb)
    first = ls.board.rgb8()
    assert (first == compose(photos, ls.board.pages[0][0], 96, 64)).all()
    sb.advance(int(0.3 * sb.rate))
    ls.board.render(sb)
    second = ls.board.rgb8()
    assert (second == compose(maps, ls.board.pages[1][0], 96, 64)).all() and not (second == first).all()
    ls.go(k + 1)
    assert ls.board is None
