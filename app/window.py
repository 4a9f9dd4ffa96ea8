"""The interactive GGUI window: our renderer's image via canvas.set_image, a panel, mouse dragging.

Each frame: read input -> run the steps the fixed-rate clock says are due (sim.clock.FixedClock) ->
render once -> set_image -> panel -> show. All actions go through `app.actions.Sandbox`, the same
controller the input scripts drive.
"""
import contextlib
import math
import os
import time
from pathlib import Path

import numpy as np

from app.errors import INPUT_ERRORS, UserError

KEY_HELP = """\
controls:
  left drag        grab the cloth particle under the cursor (moves in the camera-facing plane)
  shift+left drag  grab the whole handle side of the cloth nearest the picked particle
  right drag       orbit the camera around its target
  W/S A/D Q/E      fly forward/back, left/right, down/up (height follows the terrain)
  R                reset the camera        Z/X   zoom in / out
  space            pause / resume          N     single simulation step
  backspace        reset the cloth         H     hide / show the panel
  esc              quit
panel (left): wind, solver, iterations/substeps, bend distance/extra ring, pins, material,
  normal mapping, shadows, PCF, holes, tearing, self-collision, light, day-night speed,
  pause / step / reset; HUD: render fps, sim steps/s, particles, mean stretch %."""

NO_DISPLAY = ("no display: clothlab run needs a desktop session (DISPLAY or WAYLAND_DISPLAY); "
              "on a server use `xvfb-run -a clothlab run ...`, or render offscreen with `clothlab render`")
NO_VULKAN = ("no Vulkan: GGUI needs a Vulkan driver (e.g. `apt-get install mesa-vulkan-drivers libvulkan1` "
             "for lavapipe, VK_ICD_FILENAMES=/usr/share/vulkan/icd.d/lvp_icd.x86_64.json), "
             "or render offscreen with `clothlab render`")
LVP_ICD = "/usr/share/vulkan/icd.d/lvp_icd.x86_64.json"

PANEL = (0.0, 0.0, 0.30, 1.0)   # x, y (top-left), width, height as fractions of the window


class NoDisplay(UserError):
    """Raised before any window exists; cli prints the one line and exits 2."""


def check_display():
    if not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
        raise NoDisplay(NO_DISPLAY)
    if not os.environ.get("WAYLAND_DISPLAY") and not _x_display_opens():
        # GLFW would print 'cannot initialize GLFW' and exit the process: find out first
        raise NoDisplay(f"cannot open the X display {os.environ.get('DISPLAY')!r} (is the X server running, "
                        "XAUTHORITY set?); on a server use `xvfb-run -a clothlab run ...`, "
                        "or render offscreen with `clothlab render`")


def _x_display_opens():
    """XOpenDisplay through libX11 (what GLFW uses); True if libX11 is not there to ask."""
    import ctypes
    import ctypes.util

    name = ctypes.util.find_library("X11") or "libX11.so.6"
    try:
        x11 = ctypes.CDLL(name)
    except OSError:
        return True
    x11.XOpenDisplay.restype = ctypes.c_void_p
    x11.XOpenDisplay.argtypes = [ctypes.c_char_p]
    x11.XCloseDisplay.argtypes = [ctypes.c_void_p]
    d = x11.XOpenDisplay(None)
    if not d:
        return False
    x11.XCloseDisplay(d)
    return True


def ensure_vulkan_icd():
    """With no GPU device node and lavapipe installed, point the Vulkan loader at lavapipe.

    The hardware ICDs (intel, radeon) fail without /dev/dri; naming lavapipe avoids a noisy probe.
    """
    if os.environ.get("VK_ICD_FILENAMES") or os.environ.get("VK_DRIVER_FILES"):
        return
    has_gpu_node = Path("/dev/dri").is_dir() or Path("/dev/nvidia0").exists()
    if not has_gpu_node and Path(LVP_ICD).is_file():
        os.environ["VK_ICD_FILENAMES"] = LVP_ICD


def open_window(title, res, fps_limit):
    """ti.ui.Window, turning a Vulkan failure into the one-line NO_VULKAN error."""
    import taichi as ti

    check_display()
    ensure_vulkan_icd()
    # the C++ side prints 'RHI Error ...' itself on failure: keep stderr quiet while we try
    saved = os.dup(2)
    devnull = os.open(os.devnull, os.O_WRONLY)
    os.dup2(devnull, 2)
    try:
        win = ti.ui.Window(title, res, vsync=False, fps_limit=fps_limit)
    except Exception:   # RuntimeError("Vulkan must be available for GGUI") or a GLFW failure
        win = None
    finally:
        os.dup2(saved, 2)
        os.close(saved)
        os.close(devnull)
    if win is None:
        raise NoDisplay(NO_VULKAN)
    return win


def in_panel(cursor, visible=True):
    """GGUI cursor is [0,1]² with origin bottom-left; the panel rect has origin top-left."""
    if not visible:
        return False
    x, y = cursor[0], 1.0 - cursor[1]
    px, py, pw, ph = PANEL
    return px <= x <= px + pw and py <= y <= py + ph


def material_label(m):
    """'plain', or the fitted folder's name (its parent's for app.bundled's .../<name>/fit folders)."""
    if m == "plain":
        return m
    p = Path(m)
    return p.parent.name if p.name == "fit" else p.name


def _cycle(options, current):
    opts = list(options)
    i = opts.index(current) if current in opts else -1
    return opts[(i + 1) % len(opts)]


class SandboxWindow:
    def __init__(self, sandbox, rig, materials, title="clothlab", exit_after_frames=0,
                 screenshot=None, dump_positions=None, fps_limit=60, max_catchup_steps=10, key_help=True):
        from sim.clock import FixedClock

        self.sb = sandbox
        self.rig = rig
        self.materials = materials          # ["plain", folder, ...]
        self.title = title
        self.exit_after = int(exit_after_frames or 0)
        self.screenshot = screenshot
        self.dump_positions = dump_positions
        self.clock = FixedClock(sandbox.rate, max_catchup_steps)
        self.fps_limit = fps_limit
        self.key_help = key_help
        self.panel_visible = True
        self.dragging = False
        self.orbiting = None
        self.hud = ""
        self.status = ""
        self._wind_az, self._wind_el = self._wind_angles()

    # ------------------------------------------------------------------ helpers
    def _wind_angles(self):
        d = np.asarray(self.sb.get("wind_direction"), float)
        n = np.linalg.norm(d)
        d = d / n if n > 1e-9 else np.array([1.0, 0.0, 0.0])
        return math.degrees(math.atan2(d[2], d[0])) % 360.0, math.degrees(math.asin(max(-1, min(1, d[1]))))

    def _cursor_pixel(self, win):
        cx, cy = win.get_cursor_pos()
        # continuous cursor position -> pixel index coordinates (Camera.ray adds the 0.5 of the centre)
        return cx * self.sb.width - 0.5, cy * self.sb.height - 0.5, (cx, cy)

    # ------------------------------------------------------------------ input
    def _mouse_and_keys(self, win, dt):
        import taichi as ti

        px, py, cur = self._cursor_pixel(win)
        sb = self.sb
        # GGUI events carry only a key: drain presses, then releases (a click inside one frame still pairs up)
        while win.get_event(ti.ui.PRESS):
            key = win.event.key
            if key == ti.ui.LMB and not in_panel(cur, self.panel_visible):
                side = win.is_pressed(ti.ui.SHIFT)
                self.dragging = sb.grab_at(px, py, side=side) is not None
                if os.environ.get("CLOTHLAB_DEBUG_INPUT"):
                    print(f"press LMB at pixel ({px:.1f}, {py:.1f}) -> grab {self.dragging}", flush=True)
            elif key == ti.ui.RMB and not in_panel(cur, self.panel_visible):
                self.orbiting = cur
            elif key == ti.ui.ESCAPE:
                win.running = False
            elif key == ti.ui.SPACE:
                sb.set("paused", not sb.paused)
            elif key in ("n", "N"):
                sb.single_step()
            elif key in ("r", "R"):
                self.rig.reset()
            elif key == ti.ui.BACKSPACE:
                sb.reset()
                self.dragging = False
            elif key in ("h", "H"):
                self.panel_visible = not self.panel_visible
        while win.get_event(ti.ui.RELEASE):
            key = win.event.key
            if key == ti.ui.LMB and self.dragging:
                sb.release()
                self.dragging = False
            elif key == ti.ui.RMB:
                self.orbiting = None
        # GGUI has no motion events: follow held buttons by polling
        if self.dragging:
            if win.is_pressed(ti.ui.LMB):
                sb.move_to(px, py)
            else:
                sb.release()
                self.dragging = False
        if self.orbiting is not None:
            if win.is_pressed(ti.ui.RMB):
                dx, dy = cur[0] - self.orbiting[0], cur[1] - self.orbiting[1]
                self.rig.orbit(dx * 2 * math.pi, -dy * math.pi)
                self.orbiting = cur
            else:
                self.orbiting = None
        speed = 2.0 * dt   # metres per second of wall time
        f = (win.is_pressed("w") - win.is_pressed("s")) * speed
        r = (win.is_pressed("d") - win.is_pressed("a")) * speed
        u = (win.is_pressed("e") - win.is_pressed("q")) * speed
        if f or r or u:
            self.rig.fly(f, r, u)
        if win.is_pressed("z"):
            self.rig.zoom(1.0 - dt)
        if win.is_pressed("x"):
            self.rig.zoom(1.0 + dt)

    # ------------------------------------------------------------------ panel
    def _panel(self, gui):
        sb = self.sb
        x, y, w, h = PANEL
        with gui.sub_window("clothlab", x, y, w, h) as g:
            g.text(self.hud)
            if self.status:
                g.text(self.status[:80])
            g.text("wind (eq. 3.5)")
            s = g.slider_float("strength", float(sb.get("wind_strength")), 0.0, 50.0)
            az = g.slider_float("azimuth", self._wind_az, 0.0, 360.0)
            el = g.slider_float("elevation", self._wind_el, -90.0, 90.0)
            if s != sb.get("wind_strength"):
                sb.set("wind_strength", s)
            if (az, el) != (self._wind_az, self._wind_el):
                self._wind_az, self._wind_el = az, el
                a, e = math.radians(az), math.radians(el)
                sb.set("wind_direction", [math.cos(e) * math.cos(a), math.sin(e), math.cos(e) * math.sin(a)])
            g.text("simulation")
            if g.button(f"solver: {sb.get('solver')}"):
                from app.settings_table import SOLVERS
                sb.set("solver", _cycle(SOLVERS, sb.get("solver")))
            it = g.slider_int("iterations", int(sb.get("iterations")), 1, 16)
            if it != sb.get("iterations"):
                sb.set("iterations", it)
            su = g.slider_int("substeps", int(sb.get("substeps")), 1, 16)
            if su != sb.get("substeps"):
                sb.set("substeps", su)
            if g.button(f"bend distance: {sb.get('bend_distance')}"):
                sb.set("bend_distance", _cycle((2, 4, 6), sb.get("bend_distance")))
            self._toggle(g, "extra ring", "extra_ring")
            if g.button(f"pins: {sb.pins}"):
                from app.settings_table import PIN_PRESETS
                sb.set("pins", _cycle(PIN_PRESETS, sb.pins))
            self._toggle(g, "holes", "holes")
            self._toggle(g, "tearing", "tearing")
            self._toggle(g, "self-collision", "self_collision")
            g.text("rendering")
            if g.button(f"material: {material_label(sb.material)}"):
                sb.set("material", _cycle(self.materials, sb.material))
            self._toggle(g, "normal mapping", "normal_map")
            self._toggle(g, "shadows", "shadows")
            if g.button(f"PCF taps: {sb.get('pcf')}"):
                sb.set("pcf", _cycle((1, 9, 16), sb.get("pcf")))
            if g.button(f"light: {sb.get('light')}"):
                from app.settings_table import LIGHTS
                sb.set("light", _cycle(LIGHTS, sb.get("light")))
            ds = g.slider_float("day speed h/s", float(sb.day_speed), 0.0, 4.0)
            if ds != sb.day_speed:
                sb.set("day_speed", ds)
            g.text(f"time of day {sb.time_of_day:5.2f} h")
            if g.button("resume" if sb.paused else "pause"):
                sb.set("paused", not sb.paused)
            if g.button("single step"):
                sb.single_step()
            if g.button("reset cloth"):
                sb.reset()
                self.dragging = False
            if g.button("reset camera"):
                self.rig.reset()

    def _toggle(self, g, label, name):
        cur = bool(self.sb.get(name))
        v = g.checkbox(label, cur)
        if v != cur:
            self.sb.set(name, v)

    # ------------------------------------------------------------------ main loop
    def run(self, win=None):
        """Main loop; `win` may be a window opened beforehand (open_window), so a missing Vulkan
        fails before the scene is built."""
        if self.key_help:
            print(KEY_HELP, flush=True)
        with ui_workdir():
            if win is None:
                win = open_window(self.title, (self.sb.width, self.sb.height), self.fps_limit)
            try:
                return self._run(win)
            finally:
                win.destroy()     # ImGui saves imgui.ini now, while still in the cache folder

    def _warm_up(self):
        """Compile the render, picking and metrics kernels before the window opens, so the first
        interactive frames do not stall (a press would otherwise be read late, after the cursor moved)."""
        sb = self.sb
        sb.world.advance(1)     # JIT of the step kernels; reset() puts the cloth back where it started
        sb.world.reset()
        sb.render()
        sb.world.metrics()
        sb.picker.pick(sb.world.cloth, sb.camera.eye, sb.forward())

    def _run(self, win):
        sb = self.sb
        self._warm_up()
        canvas = win.get_canvas()
        gui = win.get_gui()
        t0 = last = time.perf_counter()
        hud_t, hud_frames, hud_steps = t0, 0, 0
        frames = 0
        cost = [0.0, 0.0, 0.0]      # seconds in simulation, render + set_image, panel + show
        particles = sb.world.cloth.nx * sb.world.cloth.ny
        try:
            while win.running:
                now = time.perf_counter()
                dt, last = now - last, now
                try:
                    self._mouse_and_keys(win, dt)
                except INPUT_ERRORS as e:      # e.g. a light kind the scene does not have: say so, keep running
                    self.status = str(e)
                n = self.clock.due(now - t0)
                ta = time.perf_counter()
                hud_steps += sb.advance(n)
                tb = time.perf_counter()
                canvas.set_image(sb.render())
                tc = time.perf_counter()
                if frames >= 1:     # the first frame is mostly JIT compilation
                    cost[0] += tb - ta
                    cost[1] += tc - tb
                if self.panel_visible:
                    try:
                        self._panel(gui)
                    except INPUT_ERRORS as e:
                        self.status = str(e)
                frames += 1
                hud_frames += 1
                if now - hud_t >= 0.5:
                    stretch = sb.world.metrics().get("stretch_mean_pct", float("nan"))
                    self.hud = (f"{hud_frames / (now - hud_t):5.1f} fps render | {hud_steps / (now - hud_t):4.0f} steps/s\n"
                                f"{particles} particles | stretch {stretch:.2f} %")
                    hud_t, hud_frames, hud_steps = now, 0, 0
                last_frame = self.exit_after and frames >= self.exit_after
                if last_frame and self.screenshot:
                    _save_window_image(win, self.screenshot)
                win.show()
                if frames >= 2:
                    cost[2] += time.perf_counter() - tc
                if frames == 1:
                    print(f"clothlab run: window open ({sb.width}x{sb.height})", flush=True)
                if last_frame:
                    break
        finally:
            if self.dump_positions:
                _atomic_npy(self.dump_positions, sb.world.cloth.x.to_numpy())
        elapsed = time.perf_counter() - t0
        k = max(frames - 1, 1)
        print(f"clothlab run: {frames} frames in {elapsed:.1f} s ({frames / max(elapsed, 1e-9):.1f} fps), "
              f"{sb.world.steps} simulation steps; per frame after the first: simulation {1e3 * cost[0] / k:.1f} ms, "
              f"render+set_image {1e3 * cost[1] / k:.1f} ms, panel+show {1e3 * cost[2] / k:.1f} ms", flush=True)
        return 0


@contextlib.contextmanager
def ui_workdir():
    """ImGui reads and writes imgui.ini in the working directory: keep it in the cache, not the user's folder.
    Open the window and destroy it inside this block (paths given by the user must be absolute by then)."""
    cwd = os.getcwd()
    os.chdir(_ui_state_dir())
    try:
        yield
    finally:
        os.chdir(cwd)


def _ui_state_dir():
    d = Path(os.environ.get("CLOTHLAB_CACHE", Path.home() / ".cache" / "clothlab")) / "ui"
    d.mkdir(parents=True, exist_ok=True)
    return d


def _save_window_image(win, path):
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.stem}.tmp{path.suffix}")
    win.save_image(str(tmp))
    os.replace(tmp, path)


def _atomic_npy(path, arr):
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp.npy")
    np.save(tmp, arr)
    os.replace(tmp, path)
