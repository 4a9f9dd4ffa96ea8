"""The GGUI window under Xvfb + lavapipe, driven by real X pointer events (xdotool)."""
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from conftest import VENV_BIN, clothlab

LVP = "/usr/share/vulkan/icd.d/lvp_icd.x86_64.json"
W, H = 320, 240
FRAMES = 120
HAVE_X = shutil.which("xvfb-run") and shutil.which("xdotool") and Path(LVP).is_file()
needs_x = pytest.mark.skipif(not HAVE_X, reason="needs xvfb-run, xdotool and lavapipe "
                                               "(apt-get install xvfb xauth xdotool mesa-vulkan-drivers)")


def _exe():
    exe = VENV_BIN / "clothlab"
    return [str(exe)] if exe.exists() else [sys.executable, "-m", "app.cli"]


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


def _env(x):
    e = dict(os.environ, DISPLAY=x[0], XAUTHORITY=x[1], VK_ICD_FILENAMES=LVP)
    e.pop("WAYLAND_DISPLAY", None)
    return e


def _run_args(tmp, tag):
    return ["run", "--scene", "hang", "--width", W, "--height", H, "--exit-after-frames", FRAMES, "--max-fps", 30,
            "--material", "plain", "--screenshot", tmp / f"{tag}.png", "--dump-positions", tmp / f"{tag}.npy"]


def _project(points):
    """Window pixels (x right, y from the top) of world points, with the camera `clothlab run` uses."""
    from app.sandbox_setup import camera_for, render_settings_for
    from app.scene_file import load_scene

    scene = load_scene("hang")
    cam = camera_for(scene, render_settings_for(scene, W, H))
    p = np.c_[np.asarray(points, float), np.ones(len(points))] @ cam.view_proj(W / H).T
    ndc = p[:, :3] / p[:, 3:4]
    return np.c_[(ndc[:, 0] + 1) / 2 * W, H - (ndc[:, 1] + 1) / 2 * H], cam


def _ray_distance(points, cam, pixel):
    o, d = cam.ray(pixel[0] - 0.5, (H - pixel[1]) - 0.5, W, H)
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
                 env={**_env(xdisplay), "VK_ICD_FILENAMES": "/nonexistent_icd.json"}, timeout=180)
    assert r.returncode == 2, r.stderr
    assert "no Vulkan" in r.stderr and "clothlab render" in r.stderr and "Traceback" not in r.stderr


@needs_x
def test_real_pointer_drag_pulls_the_cloth_to_the_cursor(xdisplay, tmp_path):
    from app.scene_file import load_scene

    scene = load_scene("hang")
    rest = scene.cloth.rest_positions()
    nx, ny = rest.shape[:2]
    grab_pt = rest[nx // 2, ny // 3]                       # lower middle of the hanging cloth
    right = rest[-1, ny // 3] + np.array([0.7, 0.0, 0.0])   # well to the right of the cloth
    (p0, p1), cam = _project([grab_pt, right])
    assert 0.35 * W < p0[0] < W and 0 < p0[1] < H and p1[0] < W, (p0, p1)   # right of the panel, on screen

    # undisturbed run
    r = clothlab(*_run_args(tmp_path, "still"), env=_env(xdisplay), timeout=240)
    assert r.returncode == 0, r.stderr
    assert "left drag" in r.stdout                        # key help printed on start

    # dragged run: real X pointer events while the window runs
    env = _env(xdisplay)
    proc = subprocess.Popen(_exe() + [str(a) for a in _run_args(tmp_path, "drag")], env=env, cwd=tmp_path,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        t0 = time.time()
        for line in proc.stdout:
            if "window open" in line:
                break
            assert time.time() - t0 < 240, "window did not open"
        wid = subprocess.run(["xdotool", "search", "--sync", "--name", "clothlab - hang"], env=env,
                             capture_output=True, text=True, timeout=30).stdout.split()[0]
        xdo = lambda *a: subprocess.run(["xdotool", *map(str, a)], env=env, check=True, timeout=10)  # noqa: E731
        xdo("mousemove", "--window", wid, int(p0[0]), int(p0[1]))
        time.sleep(0.2)
        xdo("mousedown", 1)
        time.sleep(0.8)         # GGUI events carry no position: let a few frames see the press where it happened
        for k in range(1, 11):
            q = p0 + (p1 - p0) * k / 10
            xdo("mousemove", "--window", wid, int(q[0]), int(q[1]))
            time.sleep(0.1)
        out, err = proc.communicate(timeout=240)       # exits after FRAMES frames, button still held
        xdo("mouseup", 1)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 0, err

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
    from app.window import PANEL, in_panel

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
    from app.sandbox_setup import build_sandbox
    from app.window import PANEL, SandboxWindow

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
