"""The GGUI window under Xvfb + lavapipe, driven by real X pointer events (xdotool)."""
import os
import shutil
import queue
import re
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from conftest import VENV_BIN, clothlab

LVP = "/usr/share/vulkan/icd.d/lvp_icd.x86_64.json"
W, H = 320, 240
FRAMES = 120
FRAME_CAP = 20000          # the dragged run ends on Esc; this only bounds a run that never gets it
SETTLE_FRAMES = 20         # frames held at the final cursor before Esc
WAIT_S = 240               # the longest wait for any one condition (a loaded machine is slow, not wrong)
HAVE_X = shutil.which("xvfb-run") and shutil.which("xdotool") and Path(LVP).is_file()
needs_x = pytest.mark.skipif(not HAVE_X, reason="needs xvfb-run, xdotool and lavapipe "
                                               "(apt-get install xvfb xauth xdotool mesa-vulkan-drivers)")


def clothlab_exe():
    exe = VENV_BIN / "clothlab"
    return [str(exe)] if exe.exists() else [sys.executable, "-m", "clothlab.app.commands.cli"]


@pytest.fixture(scope="module")
def xdisplay():
    """An X server started by xvfb-run; yields (DISPLAY, XAUTHORITY)."""
    p = subprocess.Popen(["xvfb-run", "-a", "-s", "-screen 0 800x600x24", "bash", "-c", "echo $DISPLAY $XAUTHORITY; exec sleep 600"],
                         stdout=subprocess.PIPE, text=True, start_new_session=True)
    disp, auth = (p.stdout.readline().split() + [""])[:2]
    assert disp.startswith(":"), disp
    yield disp, auth
    os.killpg(p.pid, signal.SIGTERM)
    p.wait(timeout=10)


def window_env(x):
    e = dict(os.environ, DISPLAY=x[0], XAUTHORITY=x[1], VK_ICD_FILENAMES=LVP)
    e.pop("WAYLAND_DISPLAY", None)
    return e


def _run_args(tmp, tag):
    return ["run", "--scene", "hang", "--width", W, "--height", H, "--exit-after-frames", FRAMES, "--max-fps", 30,
            "--material", "plain", "--screenshot", tmp / f"{tag}.png", "--dump-positions", tmp / f"{tag}.npy"]


def _project(points):
    """Window pixels (x right, y from the top) of world points, with the camera `clothlab run` uses."""
    from clothlab.app.sandbox.setup import camera_for, render_settings_for
    from clothlab.app.scene.scene_file import load_scene

    scene = load_scene("hang")
    cam = camera_for(scene, render_settings_for(scene, W, H))
    p = np.c_[np.asarray(points, float), np.ones(len(points))] @ cam.view_proj(W / H).T
    ndc = p[:, :3] / p[:, 3:4]
    return np.c_[(ndc[:, 0] + 1) / 2 * W, H - (ndc[:, 1] + 1) / 2 * H], cam


def _ray_distance(points, cam, pixel):
    o, d = cam.ray(pixel[0] - 0.5, pixel[1] - 0.5, W, H)
    v = points.reshape(-1, 3) - o
    return np.linalg.norm(v - np.outer(v @ d, d), axis=1)


def test_no_display_exits_2_with_one_line(tmp_path):
    r = clothlab("run", "--scene", "hang", env={"DISPLAY": "", "WAYLAND_DISPLAY": ""})
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "no display" in lines[0] and "clothlab render" in lines[0] and "xvfb-run" in lines[0]
    assert "Traceback" not in r.stderr + r.stdout
    # a DISPLAY that names no running X server: the same kind of line, not GLFW's hard exit
    r = clothlab("run", "--scene", "hang", env={"DISPLAY": ":97", "WAYLAND_DISPLAY": ""})
    assert r.returncode == 2 and "cannot open the X display" in r.stderr and "clothlab render" in r.stderr


@needs_x
def test_no_vulkan_exits_2_with_one_line(xdisplay):
    r = clothlab("run", "--scene", "hang", "--width", W, "--height", H, "--material", "plain",
                 env={**window_env(xdisplay), "VK_ICD_FILENAMES": "/nonexistent_icd.json"}, timeout=180)
    assert r.returncode == 2, r.stderr
    assert "no Vulkan" in r.stderr and "clothlab render" in r.stderr and "Traceback" not in r.stderr


class WindowLog:
    """The window's stdout read on a thread; `wait(pred)` blocks until a line satisfies it (the window's own
    reports are the conditions: the window is open, it saw the cursor there, it grabbed, N frames passed)."""

    FRAME = re.compile(r"^frame input: cursor pixel \((-?[\d.]+), (-?[\d.]+)\), dragging (True|False)")

    def __init__(self, proc):
        self.lines = queue.Queue()
        self.seen = []
        threading.Thread(target=self._read, args=(proc.stdout,), daemon=True).start()

    def _read(self, f):
        for line in f:
            self.lines.put(line.rstrip("\n"))
        self.lines.put(None)

    def wait(self, pred, what, timeout=WAIT_S):
        end = time.monotonic() + timeout
        while True:
            try:
                line = self.lines.get(timeout=max(0.0, end - time.monotonic()))
            except queue.Empty:
                raise AssertionError(f"timed out waiting for {what}; last lines: {self.seen[-5:]}") from None
            if line is None:
                raise AssertionError(f"the window exited while waiting for {what}; last lines: {self.seen[-5:]}")
            self.seen.append(line)
            r = pred(line)
            if r:
                return r

    def frame(self, line):
        m = self.FRAME.match(line)
        return (float(m[1]), float(m[2]), m[3] == "True") if m else None

    def wait_cursor(self, x, y, dragging=None, what="the cursor"):
        """Until a frame reads the cursor at window pixel (x, y) (y from the top); -> that frame's (px, py, drag)."""
        want = (x - 0.5, y - 0.5)         # the window's pixel coordinates, y from the top (as xdotool's)

        def at(line):
            f = self.frame(line)
            ok = f and abs(f[0] - want[0]) <= 1.5 and abs(f[1] - want[1]) <= 1.5 and dragging in (None, f[2])
            return f if ok else None
        return self.wait(at, f"{what} at ({x}, {y})")

    def wait_frames(self, n):
        for _ in range(n):
            self.wait(self.frame, "a frame")


@needs_x
def test_real_pointer_drag_pulls_the_cloth_to_the_cursor(xdisplay, tmp_path):
    from clothlab.app.scene.scene_file import load_scene

    scene = load_scene("hang")
    rest = scene.cloth.rest_positions()
    nx, ny = rest.shape[:2]
    grab_pt = rest[nx // 2, ny // 3]                       # lower middle of the hanging cloth
    right = rest[-1, ny // 3] + np.array([0.7, 0.0, 0.0])   # well to the right of the cloth
    (p0, p1), cam = _project([grab_pt, right])
    assert 0.35 * W < p0[0] < W and 0 < p0[1] < H and p1[0] < W, (p0, p1)   # right of the panel, on screen

    # undisturbed run
    r = clothlab(*_run_args(tmp_path, "still"), env=window_env(xdisplay), timeout=240)
    assert r.returncode == 0, r.stderr
    assert "left drag" in r.stdout                        # key help printed on start

    # dragged run: real X pointer events while the window runs; every step waits for the window to report
    # that it has seen the last one, and Esc ends the run (the frame cap only bounds a run that never got it)
    env = {**window_env(xdisplay), "CLOTHLAB_DEBUG_INPUT": "1"}
    args = _run_args(tmp_path, "drag")
    args[args.index("--exit-after-frames") + 1] = FRAME_CAP
    err_file = tmp_path / "drag.stderr"
    with open(err_file, "w") as err:          # a file, not a pipe: nothing the window prints can block it
        proc = subprocess.Popen(clothlab_exe() + [str(a) for a in args], env=env, cwd=tmp_path,
                                stdout=subprocess.PIPE, stderr=err, text=True)
    xdo = lambda *a: subprocess.run(["xdotool", *map(str, a)], env=env, check=True, timeout=30)  # noqa: E731
    try:
        log = WindowLog(proc)
        log.wait(lambda line: "window open" in line, "the window to open")
        wid = subprocess.run(["xdotool", "search", "--sync", "--name", "clothlab - hang"], env=env,
                             capture_output=True, text=True, timeout=WAIT_S).stdout.split()[0]
        x0, y0 = int(p0[0]), int(p0[1])
        xdo("mousemove", "--window", wid, x0, y0)
        log.wait_cursor(x0, y0, dragging=False, what="the cursor over the cloth")
        xdo("mousedown", 1)
        press = log.wait(lambda line: line if line.startswith("press LMB") else None, "the press")
        assert press.endswith("grab True"), press      # read at the cursor over the cloth: it grabbed
        for k in range(1, 11):
            q = p0 + (p1 - p0) * k / 10
            xdo("mousemove", "--window", wid, int(q[0]), int(q[1]))
            log.wait_cursor(int(q[0]), int(q[1]), dragging=True, what=f"drag step {k}")
        log.wait_frames(SETTLE_FRAMES)                 # held at the final cursor for a while
        xdo("key", "Escape")                           # to the focused window: the one under test
        log.wait(lambda line: "frames in" in line, "the window to close after Esc")
        proc.wait(timeout=WAIT_S)
        xdo("mouseup", 1)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 0, err_file.read_text()[-3000:]

    still, drag = np.load(tmp_path / "still.npy"), np.load(tmp_path / "drag.npy")
    assert still.shape == drag.shape == (nx, ny, 3) and np.isfinite(drag).all()
    final = (int(p1[0]), int(p1[1]))
    # a grabbed particle sits on the cursor's ray (camera-facing plane ∩ ray); the undisturbed cloth is nowhere near it
    assert _ray_distance(drag, cam, final).min() < 0.01
    assert _ray_distance(still, cam, final).min() > 0.2
    assert drag[..., 0].mean() > still[..., 0].mean() + 0.05       # the cloth moved towards the cursor (+x)

    from PIL import Image
    a = np.asarray(Image.open(tmp_path / "still.png").convert("RGB"), float)
    b = np.asarray(Image.open(tmp_path / "drag.png").convert("RGB"), float)
    assert a.shape == b.shape == (H, W, 3)
    view = slice(int(0.35 * W), W)                   # right of the panel (its HUD text differs run to run)
    assert np.abs(a[:, view] - b[:, view]).mean() > 2.0


def test_panel_hit_test_uses_top_left_panel_rect_and_bottom_left_cursor():
    from clothlab.app.window.window import PANEL, in_panel

    x, y, w, h = PANEL
    assert in_panel((x + w / 2, 1.0 - (y + h / 2)))          # cursor origin bottom-left, panel origin top-left
    assert not in_panel((x + w + 0.05, 0.5))
    assert not in_panel((x + w / 2, 0.5), visible=False)      # hidden panel (H) takes no clicks


class _ScriptedWindow:
    """Stands in for ti.ui.Window in the input handler only: one LMB press at a fixed cursor."""

    def __init__(self, cursor):
        import taichi as ti

        self.cursor, self.pending, self.running = cursor, [ti.ui.LMB], True
        self.event = None

    def get_cursor_pos(self):
        return self.cursor

    def get_event(self, tag):
        import taichi as ti

        if tag == ti.ui.PRESS and self.pending:
            self.event = type("E", (), {"key": self.pending.pop()})()
            return True
        return False

    def is_pressed(self, key):
        import taichi as ti

        return key == ti.ui.LMB


def test_a_press_on_the_panel_never_grabs_the_cloth_behind_it():
    from clothlab.app.sandbox.setup import build_sandbox
    from clothlab.app.window.window import PANEL, SandboxWindow

    w, h = 200, 240
    sb, rig = build_sandbox("hang", w, h, material="plain", res=16)
    win = SandboxWindow(sb, rig, ["plain"])
    x = sb.world.cloth.x.to_numpy().reshape(-1, 3)
    p = np.c_[x, np.ones(len(x))] @ sb.camera.view_proj(w / h).T
    ndc = p[:, :3] / p[:, 3:]
    cx, cy = (ndc[:, 0] + 1) / 2, (ndc[:, 1] + 1) / 2             # GGUI cursor coordinates of every particle
    inside = np.flatnonzero((cx < PANEL[0] + PANEL[2] - 0.02) & (cx > 0.02) & (cy > 0.3) & (cy < 0.7))
    assert inside.size, "no cloth behind the panel in this view"
    cursor = (float(cx[inside[0]]), float(cy[inside[0]]))
    win._mouse_and_keys(_ScriptedWindow(cursor), 0.016)
    assert sb.grab is None and not win.dragging                    # the panel took the click
    win.panel_visible = False                                      # H: panel hidden -> the same click grabs
    win._mouse_and_keys(_ScriptedWindow(cursor), 0.016)
    assert sb.grab is not None and win.dragging
    sb.release()


@needs_x
@pytest.mark.slow
def test_right_drag_orbit_lowers_the_render_scale_and_a_still_view_returns_to_full_scale(xdisplay, tmp_path):
    """--hold-fps 240 cannot be held under lavapipe, so while a real right-drag orbits the camera the render
    scale drops below 1 (app/window/hold_fps.py); once the view is still it is 1 again (the still image is exact)."""
    env = {**window_env(xdisplay), "CLOTHLAB_DEBUG_INPUT": "1"}
    args = _run_args(tmp_path, "orbit") + ["--hold-fps", 240, "--profile", tmp_path / "orbit.csv"]
    args[args.index("--exit-after-frames") + 1] = FRAME_CAP
    err_file = tmp_path / "orbit.stderr"
    with open(err_file, "w") as err:
        proc = subprocess.Popen(clothlab_exe() + [str(a) for a in args], env=env, cwd=tmp_path,
                                stdout=subprocess.PIPE, stderr=err, text=True)
    xdo = lambda *a: subprocess.run(["xdotool", *map(str, a)], env=env, check=True, timeout=30)  # noqa: E731
    try:
        log = WindowLog(proc)
        log.wait(lambda line: "window open" in line, "the window to open")
        wid = subprocess.run(["xdotool", "search", "--sync", "--name", "clothlab - hang"], env=env,
                             capture_output=True, text=True, timeout=WAIT_S).stdout.split()[0]
        x0, y0 = int(0.6 * W), H // 2
        xdo("mousemove", "--window", wid, x0, y0)
        log.wait_cursor(x0, y0, what="the cursor right of the panel")
        xdo("mousedown", 3)
        for k in range(1, 13):
            x = x0 + 6 * k
            xdo("mousemove", "--window", wid, x, y0)
            log.wait_cursor(x, y0, what=f"orbit step {k}")
        xdo("mouseup", 3)
        log.wait_frames(SETTLE_FRAMES)
        xdo("key", "Escape")
        log.wait(lambda line: "frames in" in line, "the window to close after Esc")
        proc.wait(timeout=WAIT_S)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 0, err_file.read_text()[-3000:]
    rows = (tmp_path / "orbit.csv").read_text().splitlines()
    assert rows[0].split(",")[-1] == "render_scale"
    scales = [float(r.split(",")[-1]) for r in rows[1:]]
    assert min(scales) <= 0.5                       # the orbit was drawn at a reduced scale ...
    assert scales[-5:] == [1.0] * 5                 # ... and the still view at full scale again
    from PIL import Image
    assert np.asarray(Image.open(tmp_path / "orbit.png")).shape[:2] == (H, W)


def test_explicit_euler_blows_up_stops_at_the_last_finite_step_and_the_hud_says_so():
    """Springs + explicit Euler at 100 Hz exceed 2 sqrt(m / k_eff): the cloth explodes within a few steps. The
    controller stops at the step that blew it up (the cloth stays at the step before, finite), pauses, and the
    HUD shows 'blown up at t = ...' with the stable step instead of failing on the metrics' null stretch."""
    from clothlab.app.sandbox.setup import build_sandbox
    from clothlab.app.window.window import SandboxWindow

    sb, rig = build_sandbox("hang", 96, 64, material="plain", res=12)
    win = SandboxWindow(sb, rig, ["plain"])
    assert sb.stable_dt() < sb.world.params.dt                  # the foil's step is beyond its bound
    sb.set("solver", "explicit")
    ran = sb.advance(100)
    assert sb.blown_up_at is not None and sb.paused and 0 < ran < 100
    assert sb.blown_up_at == pytest.approx(ran * sb.world.params.dt)
    x = sb.world.cloth.x.to_numpy()
    assert np.isfinite(x).all() and np.abs(x - sb.world.cloth.x_init_np).max() > 0.05    # the last drawable, torn apart
    assert sb.advance(10) == 0                                   # stopped until reset
    for k in range(3):                                           # frames for the HUD's fps
        win.frame_log.add(0.1 * k, 1, 0.001, 0.002, 0.001)
    win.update_hud()
    assert "blown up at t = " in win.hud and "Backspace" in win.hud and f"{sb.stable_dt():.5f}" in win.hud
    sb.reset()                                                   # Backspace
    assert sb.blown_up_at is None and not sb.paused and sb.status_line() == ""
    sb.set("solver", "xpbd")
    assert sb.advance(20) == 20 and sb.blown_up_at is None


def test_frame_log_hud_shows_a_missing_stretch_as_not_finite():
    from clothlab.app.window.window import FrameLog

    for stretch in (None, float("nan"), float("inf")):
        log = FrameLog()
        for k in range(3):
            log.add(0.1 * k, 1, 0.001, 0.002, 0.001)
        assert "stretch - (not finite)" in log.hud(144, stretch)
    log = FrameLog()
    for k in range(3):
        log.add(0.1 * k, 1, 0.001, 0.002, 0.001)
    assert "stretch 1.25 %" in log.hud(144, 1.25)


def test_window_export_lands_in_the_starting_folder_with_an_absolute_path(tmp_path, monkeypatch, capsys):
    """The window changes directory (imgui.ini lives in the cache); O must still write ./clothlab-export of the
    folder clothlab started in, and the status line names it absolutely."""
    from clothlab.app.sandbox.setup import build_sandbox
    from clothlab.app.window.window import SandboxWindow, ui_workdir

    start = tmp_path / "start"
    start.mkdir()
    monkeypatch.chdir(start)
    monkeypatch.setenv("CLOTHLAB_CACHE", str(tmp_path / "cache"))
    sb, rig = build_sandbox("hang", 96, 64, material="plain", res=8)
    win = SandboxWindow(sb, rig, ["plain"])
    with ui_workdir():
        assert Path.cwd() != start
        win._export()
    written = sorted((start / "clothlab-export").glob("cloth_*.obj"))
    assert len(written) == 1
    assert win.status == f"exported {written[0]}" and Path(win.status.split(" ", 1)[1]).is_absolute()
    assert not (tmp_path / "cache" / "ui" / "clothlab-export").exists()


def test_blown_up_means_not_finite_or_torn_apart_never_a_cloth_dragged_far():
    from clothlab.app.sandbox.actions import BLOWN_UP_SPREAD, blown_up

    g = np.stack(np.meshgrid(np.linspace(0, 1.6, 8), np.linspace(0, 1.6, 8), indexing="ij"), -1)
    start = np.concatenate([g, np.zeros((8, 8, 1))], -1)
    assert not blown_up(start + np.array([25.0, -3.0, 40.0]), start)       # carried far away, whole
    assert not blown_up(start * 0.2, start)                                 # crumpled
    wild = start.copy()
    wild[3, 4] += (BLOWN_UP_SPREAD + 0.5) * 1.2 * np.array([0.0, 0.0, 1.0])    # one particle flung off
    assert blown_up(wild, start)
    bad = start.copy()
    bad[0, 0, 1] = np.nan
    assert blown_up(bad, start)


LABEL_RGB = (255, 236, 170)       # app/lesson/caption.py draw_labels: the labels' text colour


LABEL_BOX = (12, 12, 16)          # ... over a dark box


def _label_pixels(rgb8):
    """Pixels of the labels' text: a bright mix of the text colour over the box (anti-aliased glyphs)."""
    c = rgb8.astype(float)
    box, txt = np.array(LABEL_BOX, float), np.array(LABEL_RGB, float)
    t = (c[..., 0] - box[0]) / (txt[0] - box[0])
    mix = box + t[..., None] * (txt - box)
    return (t >= 0.5) & (np.abs(c - mix).max(-1) <= 10)


def test_split_screen_outside_the_lesson_compares_one_setting_and_follows_the_panel_otherwise():
    from clothlab.app.sandbox.setup import build_sandbox
    from clothlab.app.window.split_view import SPLITS
    from clothlab.app.window.window import SPLIT_BLOW_UP_S, SandboxWindow

    w, h = 128, 96
    sb, rig = build_sandbox("hang", w, h, material="plain", res=10)
    win = SandboxWindow(sb, rig, ["plain"], split_builder=lambda: build_sandbox("hang", w, h, material="plain",
                                                                                res=10)[0])
    win.set_split("iterations")
    split = win._split()
    right = split.right
    assert split.left is sb and right is not sb and right.camera is sb.camera
    assert (sb.get("solver"), sb.get("iterations"), sb.get("tethers")) == ("gauss-seidel", 1, False)
    assert (right.get("solver"), right.get("iterations"), right.get("tethers")) == ("gauss-seidel", 16, False)
    assert win.status == f"split screen iterations: left {SPLITS['iterations'][2][0]} | right {SPLITS['iterations'][2][1]}"
    sb.set("wind_strength", 6.0)                  # the teacher changes the left panel ...
    sb.set("iterations", 2)
    split.follow()
    assert right.get("wind_strength") == 6.0      # ... both halves get it, but the compared value stays
    assert right.get("iterations") == 16
    sb.set("wind_strength", 0.0)
    sb.set("iterations", 1)
    split.follow()
    for _ in range(8):
        split.advance(sb.advance(10))
    assert sb.world.steps == right.world.steps == 80
    ml, mr = sb.world.metrics(), right.world.metrics()
    assert mr["stretch_mean_pct"] < 0.5 * ml["stretch_mean_pct"]     # 16 passes against 1 (eq. 3.4)
    split.render(sb.render(), 0.25)
    img = split.rgb8()
    a, b = sb.pixels_rgb8(), right.pixels_rgb8()
    x0 = 32
    hw = (w - x0) // 2
    src = (w - hw) // 2
    strip = 16                                     # the labels' strip at the top (font h / 20, at least 8 px)
    assert (img[strip:, :x0] == a[strip:, :x0]).all()                  # left of the pair: the left image
    assert (img[strip:, x0:x0 + hw - 1] == a[strip:, src:src + hw - 1]).all()
    assert (img[strip:, x0 + hw + 1:] == b[strip:, src + 1:src + w - x0 - hw]).all()
    lab = _label_pixels(img[:strip])
    assert lab[:, x0:x0 + hw].any() and lab[:, x0 + hw:].any() and not lab[:, :x0].any()   # a label on each half
    win.set_split("euler")
    assert win._split() is split and sb.get("solver") == "explicit" and right.get("solver") == "xpbd"
    assert sb.world.steps == right.world.steps == 0                   # both start again
    # in slow motion: the springs blow up SPLIT_BLOW_UP_S wall seconds in
    assert 0 < win.time_scale < 1 and f"({win.time_scale:.2g}x slow motion)" in win.status
    blow = round(win.time_scale * SPLIT_BLOW_UP_S / sb.world.params.dt)
    split.advance(sb.advance(blow - 1))
    assert sb.blown_up_at is None
    split.advance(sb.advance(5))
    assert sb.blown_up_at is not None and right.blown_up_at is None   # the springs blow up, the constraints hold
    assert right.world.steps == sb.world.steps == blow                # (both stop at the last finite step)
    win.set_split("off")
    assert win._split() is None and win.status == "split screen off" and win.time_scale == 1.0


def test_bad_split_is_refused_with_one_line():
    r = clothlab("run", "--scene", "hang", "--split", "bogus", env={"DISPLAY": "", "WAYLAND_DISPLAY": ""})
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1 and "--split" in r.stderr
    assert "Traceback" not in r.stderr


@needs_x
def test_c_key_turns_the_split_screen_on_in_a_real_window(xdisplay, tmp_path):
    """`clothlab run`, then C: 1 against 16 passes side by side, each half labelled; the window's screenshot
    shows the two halves differ (the one-pass cloth sags further) and the labels drawn."""
    env = window_env(xdisplay)
    args = ["run", "--scene", "hang", "--res", 10, "--width", W, "--height", H, "--max-fps", 30,
            "--material", "plain", "--exit-after-frames", FRAME_CAP, "--screenshot", tmp_path / "split.png"]
    err_file = tmp_path / "split.stderr"
    with open(err_file, "w") as err:
        proc = subprocess.Popen(clothlab_exe() + [str(a) for a in args], env=env, cwd=tmp_path,
                                stdout=subprocess.PIPE, stderr=err, text=True)
    xdo = lambda *a: subprocess.run(["xdotool", *map(str, a)], env=env, check=True, timeout=30)  # noqa: E731
    try:
        log = WindowLog(proc)
        log.wait(lambda line: "window open" in line, "the window to open")
        wid = subprocess.run(["xdotool", "search", "--sync", "--name", "clothlab - hang"], env=env,
                             capture_output=True, text=True, timeout=WAIT_S).stdout.split()[0]
        xdo("mousemove", "--window", wid, 250, 60)        # over the cloth's side of the window: it has the keys
        xdo("key", "c")
        line = log.wait(lambda s: s if s.startswith("split screen") else None, "C to turn the split screen on")
        assert line.startswith("split screen iterations: left 1 pass | right 16 passes"), line
        time.sleep(3)                                     # a few simulated seconds: the cloths settle apart
        xdo("key", "Escape")
        log.wait(lambda s: "frames in" in s, "the window to close after Esc")
        proc.wait(timeout=WAIT_S)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 0, err_file.read_text()[-3000:]
    from PIL import Image

    from clothlab.app.window.window import PANEL
    img = np.asarray(Image.open(tmp_path / "split.png").convert("RGB")).astype(int)
    assert img.shape[:2] == (H, W)
    x0 = int(round(PANEL[2] * W))
    hw = (W - x0) // 2
    left, right = img[H // 8:, x0 + 2:x0 + hw - 2], img[H // 8:, x0 + hw + 2:x0 + 2 * hw - 2]
    assert np.abs(left - right).mean() > 2.0                          # two different cloths, not one twice
    lab = _label_pixels(img[:H // 8].astype(np.uint8))
    assert lab[:, x0:x0 + hw].any() and lab[:, x0 + hw:].any()        # each half's label drawn


OFFSCREEN_FIRST_FRAME = """
import sys
from clothlab.app.taichi_tuning import apply
apply()
from clothlab.app.taichi_tuning.tiinit import init_taichi
init_taichi("cpu")
from clothlab.app.sandbox.setup import build_sandbox
sb, _rig = build_sandbox(sys.argv[1], int(sys.argv[2]), int(sys.argv[3]), material="plain", arch="cpu")
scale = float(sys.argv[5])
if scale < 1:          # drawn at the render scale, upscaled as render/upscale.py maps pixel centres
    import numpy as np
    import taichi as ti
    from PIL import Image
    from clothlab.render.upscale import upscale
    rw, rh = sb.renderer.set_render_scale(scale)
    img = sb.render()
    full = ti.Vector.field(3, ti.f32, shape=(int(sys.argv[2]), int(sys.argv[3])))
    upscale(img, full, rw, rh)
    a = full.to_numpy().transpose(1, 0, 2)[::-1]
    Image.fromarray(np.clip(a * 255.0 + 0.5, 0, 255).astype(np.uint8)).save(sys.argv[4])
else:
    sb.render()
    sb.renderer.save_png(sys.argv[4])
"""


@needs_x
@pytest.mark.gpu
@pytest.mark.parametrize("arch, scale", [("cpu", 1.0), ("gpu", 1.0), ("gpu", 0.5)])
def test_the_window_shows_the_offscreen_frame(xdisplay, tmp_path, arch, scale):
    """`clothlab run --paused --hide-panel` (the whole window is the picture, the cloth as the scene starts) on the
    CPU and on Vulkan: the window's screenshot matches the CPU's offscreen frame of the same sandbox, at most 1 % of
    the pixels off by more than 16/255. The panel hidden leaves nothing of GGUI's own in the picture. At render
    scale 0.5 on Vulkan the window upscales on the device (no host round trip): it matches the CPU's frame drawn
    at that scale and upscaled by the same mapping."""
    from PIL import Image

    w, h = 320, 180
    shot = tmp_path / f"window_{arch}_{scale}.png"
    r = clothlab("run", "--scene", "drape", "--width", w, "--height", h, "--material", "plain", "--paused",
                 "--hide-panel", "--exit-after-frames", 3, "--screenshot", shot, "--arch", arch, "--render-scale", scale,
                 env=window_env(xdisplay), timeout=600)
    assert r.returncode == 0, r.stderr[-2000:]
    off = tmp_path / "offscreen.png"
    o = subprocess.run([sys.executable, "-c", OFFSCREEN_FIRST_FRAME, "drape", str(w), str(h), str(off), str(scale)],
                       capture_output=True, text=True, timeout=600,
                       env={**os.environ, "TI_SKIP_VERSION_CHECK": "ON"})
    assert o.returncode == 0, o.stderr[-2000:]
    a = np.asarray(Image.open(shot).convert("RGB"))
    b = np.asarray(Image.open(off).convert("RGB"))
    assert a.shape == b.shape == (h, w, 3)
    off_px = (np.abs(a.astype(np.int32) - b.astype(np.int32)).max(axis=2) > 16).mean()
    assert off_px <= 0.01, f"{off_px:.2%} of the window's pixels differ from the offscreen frame"
    assert b.std() > 10          # a picture, not a blank frame
