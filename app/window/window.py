"""The interactive GGUI window: our renderer's image via canvas.set_image, a panel, mouse dragging.

Each frame: read input -> run the steps the fixed-rate clock says are due (sim.clock.FixedClock) ->
render once -> set_image -> panel -> show. All actions go through `app.sandbox.actions.Sandbox`, the same
controller the input scripts drive.
"""
import contextlib
import math
import os
import time
from pathlib import Path

import numpy as np

from clothlab.app.window.display import open_window
from clothlab.app.window.frame_log import FrameLog
from clothlab.app.errors import INPUT_ERRORS

KEY_HELP = """\
controls:
  left drag        grab the cloth particle under the cursor (moves in the camera-facing plane)
  shift+left drag  grab the whole handle side of the cloth nearest the picked particle
  right drag       orbit the camera around its target
  W/S A/D Q/E      fly forward/back, left/right, down/up (height follows the terrain)
  R                reset the camera        Z/X   zoom in / out
  space            pause / resume          N     single simulation step
  backspace        reset the cloth         H     hide / show the panel
  C                split screen: off / iterations (1 | 16) / pcf (1 | 16 taps) / euler (explicit Euler | Verlet)
  O                export the cloth mesh now (panel format; ./clothlab-export/cloth_NNNNN.obj|ply|npz)
  T                thesis look on / off (eq. 2.10 exactly: constant ambient, opaque cloth, no anti-aliasing)
  esc              quit
panel (left): wind, solver, iterations/substeps, bend distance/extra ring, pins, tethers, material,
  normal mapping, shadows, PCF, holes, tearing, self-collision, light, the look (thesis look, anti-aliasing,
  translucency, hemisphere ambient), day-night speed, split screen,
  pause / step / reset, export, hold fps (adapts the render scale while the view moves);
  HUD: fps and ms per frame in simulation / render / present, sim steps/s, particles, mean stretch %,
  render scale (--profile FILE.csv writes the same per frame)."""

PANEL = (0.0, 0.0, 0.30, 1.0)   # x, y (top-left), width, height as fractions of the window
CAPTION = (0.31, 0.79, 0.68, 0.2)   # the lesson's caption: a strip below the cloth, right of the panel
SPLIT_BLOW_UP_S = 3.0               # the euler split screen's slow motion: the springs blow up this long in


def in_panel(cursor, visible=True, rect=PANEL):
    """GGUI cursor is [0,1]² with origin bottom-left; the panel rect has origin top-left."""
    if not visible:
        return False
    x, y = cursor[0], 1.0 - cursor[1]
    px, py, pw, ph = rect
    return px <= x <= px + pw and py <= y <= py + ph


def material_label(m):
    """'plain', or the fitted folder's name (its parent's for app.scene.bundled's .../<name>/fit folders)."""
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
                 screenshot=None, dump_positions=None, fps_limit=60, max_catchup_steps=10, key_help=True,
                 profile=None, window_res=None, render_scale=1.0, hold_fps=0, split_builder=None):
        from clothlab.sim.clock import FixedClock

        self.sb = sandbox
        self.rig = rig
        self.materials = materials          # ["plain", folder, ...]
        self.title = title
        self.exit_after = int(exit_after_frames or 0)
        self.screenshot = screenshot
        self.dump_positions = dump_positions
        self.profile = profile              # FILE.csv: per frame ms of sim, render, present (written on exit)
        self.frame_log = FrameLog()
        self.drive = None                   # benchmarks: drive(frame) acts for the user before each frame
        # render scale: the renderer's fields have the window's size (sb.width, sb.height); it draws s× that in
        # their corner, which set_image gets as an array of that size (GGUI stretches it). --hold-fps adapts s.
        self.window_res = tuple(window_res) if window_res else (sandbox.width, sandbox.height)
        self._small = {}                    # render size -> the array handed to set_image (render/upscale.py)
        self._device_full = None            # on a GPU backend: the window-sized field a scaled frame is upscaled into
        self.render_scale = float(render_scale)    # the scale without hold-fps
        self.hold = None
        self.set_hold_fps(hold_fps)
        self._view_key = None
        self.clock = FixedClock(sandbox.rate, max_catchup_steps)
        self.fps_limit = fps_limit
        self.key_help = key_help
        self.panel_visible = True
        self.dragging = False
        self.orbiting = None
        self.hud = ""
        self.status = ""
        self._wind_az, self._wind_el = self._wind_angles()
        self.lesson = None                  # app.lesson.lesson.Lesson: Right/Left step through it, its caption is drawn
        self.time_scale = 1.0               # simulated seconds per wall second (a lesson step's slow motion)
        self._sim_t = 0.0                   # wall seconds times time_scale since the clock started
        # split screen outside the lesson (C, the panel, --split): the right half is a second sandbox of the scene,
        # built by split_builder() on first use
        self.split_builder = split_builder
        self.split_mode = "off"
        self.split = None
        self._split_view = None

    # ------------------------------------------------------------------ lesson
    def set_lesson(self, lesson):
        """Walk `lesson` (already at its first step, whose sandbox this window was made with)."""
        self.lesson = lesson
        self.time_scale = lesson.time_scale

    def _go(self, k):
        """Lesson step k: its sandbox and camera, the clock started again, what the step is printed."""
        ls = self.lesson
        sb, rig = ls.go(k)
        if sb is not self.sb:
            sb.export_dir = self.sb.export_dir
        self.sb, self.rig = sb, rig
        self._restart_clock()
        self.time_scale = ls.time_scale
        self.dragging, self.orbiting, self._view_key = False, None, None
        self._wind_az, self._wind_el = self._wind_angles()
        print(f"{ls.position()}: {ls.step.title}", flush=True)

    def _restart_clock(self):
        """The fixed clock from zero (a new step, a new split screen: their slow motion counts from there)."""
        from clothlab.sim.clock import FixedClock

        self.clock = FixedClock(self.sb.rate, self.clock.max_catchup_steps)
        self._sim_t = 0.0

    def _split(self):
        """The split screen on now: the lesson's while its step has one, else the one C / --split chose (the left
        half is this window's sandbox)."""
        return self.lesson.split if self.lesson is not None else self.split

    # ------------------------------------------------------------------ split screen
    def set_split(self, mode):
        """Split screen `mode` (app/window/split_view.py SPLITS, or "off"): both halves get the comparison's values,
        the right one its own on top; both cloths start again. The lesson's steps choose their own."""
        from clothlab.app.window.split_view import SPLIT_CHOICES, SplitView

        if mode not in SPLIT_CHOICES:
            raise ValueError(f"split must be one of {', '.join(SPLIT_CHOICES)}, got {mode!r}")
        if self.lesson is not None:
            self.status = "split screen: the lesson's steps choose it"
            return
        self.split_mode, self.split = mode, None
        if mode == "off":
            self.time_scale = 1.0
            self.status = "split screen off"
            print(self.status, flush=True)
            return
        if self.split_builder is None:
            self.status = "split screen: not offered here"
            self.split_mode = "off"
            return
        if self._split_view is None:
            self._split_view = SplitView(self.sb, self.split_builder(), ())
        self.split = self._split_view
        self.split.compare(mode)
        self.dragging = False
        self._restart_clock()
        self.time_scale = 1.0
        if mode == "euler":            # slow motion: the springs blow up a few seconds in, watchable
            from clothlab.app.lesson.lesson import blow_up_time_scale

            self.time_scale = blow_up_time_scale(self.sb, SPLIT_BLOW_UP_S)
        labels = self.split.labels
        slow = f" ({self.time_scale:.2g}x slow motion)" if self.time_scale < 1 else ""
        self.status = f"split screen {mode}: left {labels[0]} | right {labels[1]}{slow}"
        print(self.status, flush=True)

    def _caption(self, gui):
        """The lesson's caption in a strip below the cloth (GGUI text wraps nowhere: wrapped to the strip here)."""
        x, y, w, h = CAPTION
        chars = max(30, int(w * self.window_res[0] / 7.5))
        with gui.sub_window("lesson (Left / Right: step)", x, y, w, h) as g:
            split = self._split()
            if split is not None:
                g.text(f"left: {split.labels[0]}   |   right: {split.labels[1]}")
            g.text(_wrap(self.sb.caption, chars))

    # ------------------------------------------------------------------ render scale
    def set_hold_fps(self, fps):
        """Hold `fps` frames per second while the view moves by adapting the render scale (app/window/hold_fps.py); 0: off."""
        from clothlab.app.window.hold_fps import HoldFps

        fps = int(fps or 0)
        if fps <= 0:
            self.hold = None
        elif self.hold is None:
            self.hold = HoldFps(fps)
        else:
            self.hold.fps = fps
        self.hold_fps = fps

    def _view_moves(self):
        """Did the camera or the lights (the day-night clock) change since the last frame?"""
        c = self.sb.camera
        key = (tuple(c.eye), tuple(c.target), getattr(c, "fov_deg", None), self.sb.time_of_day)
        moved = self._view_key is not None and key != self._view_key
        self._view_key = key
        return moved

    def _pick_scale(self):
        s = self.hold.before_frame(self._view_moves()) if self.hold else self.render_scale
        self.sb.renderer.set_render_scale(s)
        return s

    # ------------------------------------------------------------------ helpers
    def _wind_angles(self):
        d = np.asarray(self.sb.get("wind_direction"), float)
        n = np.linalg.norm(d)
        d = d / n if n > 1e-9 else np.array([1.0, 0.0, 0.0])
        return math.degrees(math.atan2(d[2], d[0])) % 360.0, math.degrees(math.asin(max(-1, min(1, d[1]))))

    def _cursor_pixel(self, win):
        cx, cy = win.get_cursor_pos()
        # GGUI's cursor (0..1, y up) -> pixel coordinates, y from the top (the API's convention; Camera.ray adds
        # the 0.5 of the centre)
        return cx * self.sb.width - 0.5, (1.0 - cy) * self.sb.height - 0.5, (cx, cy)

    # ------------------------------------------------------------------ input
    def _mouse_and_keys(self, win, dt):
        import taichi as ti

        px, py, cur = self._cursor_pixel(win)
        sb = self.sb
        if os.environ.get("CLOTHLAB_DEBUG_INPUT"):      # one line a frame: what tests driving the window wait on
            print(f"frame input: cursor pixel ({px:.1f}, {py:.1f}), dragging {self.dragging}", flush=True)
        # GGUI events carry only a key: drain presses, then releases (a click inside one frame still pairs up)
        while win.get_event(ti.ui.PRESS):
            key = win.event.key
            on_ui = in_panel(cur, self.panel_visible) or in_panel(cur, self.lesson is not None, CAPTION)
            if key == ti.ui.LMB and not on_ui and self._split() is None:     # a split step: no grabbing
                side = win.is_pressed(ti.ui.SHIFT)
                self.dragging = sb.grab_at(px, py, side=side) is not None
                if os.environ.get("CLOTHLAB_DEBUG_INPUT"):
                    print(f"press LMB at pixel ({px:.1f}, {py:.1f}) -> grab {self.dragging}", flush=True)
            elif key == ti.ui.RMB and not on_ui:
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
                if self._split() is not None:
                    self._split().reset()
                self.dragging = False
            elif key in ("h", "H"):
                self.panel_visible = not self.panel_visible
            elif key in ("t", "T"):
                self.sb.set("thesis_look", not self.sb.get("thesis_look"))
            elif key in ("o", "O"):
                self._export()
            elif key in ("c", "C"):
                from clothlab.app.window.split_view import SPLIT_CHOICES

                self.set_split(_cycle(SPLIT_CHOICES, self.split_mode))
            elif key in (ti.ui.RIGHT, ti.ui.LEFT) and self.lesson is not None:
                self._go(self.lesson.k + (1 if key == ti.ui.RIGHT else -1))
                sb = self.sb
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
            chars = self._panel_chars()
            g.text(_wrap(self.hud, chars))
            if self.status:
                g.text(_wrap(self.status, chars))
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
                from clothlab.app.scene.settings_table import SOLVERS
                sb.set("solver", _cycle(SOLVERS, sb.get("solver")))
            it = g.slider_int("iterations (GS, Jacobi)", int(sb.get("iterations")), 1, 16)   # no effect on XPBD
            if it != sb.get("iterations"):
                sb.set("iterations", it)
            su = g.slider_int("substeps (XPBD)", int(sb.get("substeps")), 1, 16)
            if su != sb.get("substeps"):
                sb.set("substeps", su)
            if g.button(f"bend distance: {sb.get('bend_distance')}"):
                sb.set("bend_distance", _cycle((2, 4, 6), sb.get("bend_distance")))
            self._toggle(g, "extra ring", "extra_ring")
            if g.button(f"pins: {sb.pins}"):
                from clothlab.app.scene.settings_table import PIN_PRESETS
                sb.set("pins", _cycle(PIN_PRESETS, sb.pins))
            self._toggle(g, "tethers", "tethers")
            self._toggle(g, "holes", "holes")
            self._toggle(g, "tearing", "tearing")
            self._toggle(g, "self-collision", "self_collision")
            g.text("rendering")
            hf = g.slider_int("hold fps (0: off)", int(self.hold_fps), 0, 60)
            if hf != self.hold_fps:
                self.set_hold_fps(hf)
            if self.hold:
                g.text(f"render scale {sb.renderer.size[0] / sb.width:.3f} (moving: {self.hold.moving_scale:.3f})")
            if self.lesson is None and g.button(f"split screen (C): {self.split_mode}"):
                from clothlab.app.window.split_view import SPLIT_CHOICES

                self.set_split(_cycle(SPLIT_CHOICES, self.split_mode))
            if g.button(f"view: {sb.view}"):
                from clothlab.app.window.teaching_view import VIEWS
                sb.set("view", _cycle(VIEWS, sb.view))
            if g.button(f"material: {material_label(sb.material)}"):
                sb.set("material", _cycle(self.materials, sb.material))
            self._toggle(g, "normal mapping", "normal_map")
            self._toggle(g, "shadows", "shadows")
            if g.button(f"PCF taps: {sb.get('pcf')}"):
                sb.set("pcf", _cycle((1, 9, 16), sb.get("pcf")))
            if g.button(f"light: {sb.get('light')}"):
                from clothlab.app.scene.settings_table import LIGHTS
                sb.set("light", _cycle(LIGHTS, sb.get("light")))
            self._look_panel(g)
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
                if self._split() is not None:
                    self._split().reset()
                self.dragging = False
            if g.button("reset camera"):
                self.rig.reset()
            if g.button(f"export format: {sb.export_format}"):
                sb.set("export_format", _cycle(("obj", "ply", "npz"), sb.export_format))
            if g.button("export cloth (O)"):
                self._export()

    def _look_panel(self, g):
        """The look beyond the thesis (docs/rendering.md): the thesis switch (key T) and its three parts."""
        self._toggle(g, "thesis look (T)", "thesis_look")
        if g.button(f"anti-aliasing: {self.sb.get('antialias')}"):
            self.sb.set("antialias", _cycle(("edges", "off"), self.sb.get("antialias")))
        if g.button(f"ambient: {self.sb.get('ambient_model')}"):
            self.sb.set("ambient_model", _cycle(("hemisphere", "constant"), self.sb.get("ambient_model")))
        tr = g.slider_float("translucency (eq. 2.10b)", float(self.sb.get("translucency")), 0.0, 1.0)
        if tr != self.sb.get("translucency"):
            self.sb.set("translucency", tr)

    def _export(self):
        try:
            self.status = f"exported {Path(self.sb.export()).resolve()}"
        except OSError as e:
            self.status = f"export failed: {e}"
        print(self.status, flush=True)

    def update_hud(self):
        """The HUD from the frames since the last update and the cloth's metrics; a blown-up cloth says so."""
        c = self.sb.world.cloth
        self.hud = self.frame_log.hud(c.nx * c.ny, self.sb.world.metrics().get("stretch_mean_pct"))
        blown = self.sb.status_line()
        if blown:
            self.hud = f"{self.hud}\n{blown}" if self.hud else blown

    def _panel_chars(self):
        """Characters of ImGui's font (about 7 px) that fit across the panel."""
        return max(24, int(PANEL[2] * self.window_res[0] / 7.5) - 3)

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

    def _shown(self, img):
        """The image the window shows: the renderer's own at render scale 1. Else, on the CPU, the corner it drew
        as an array of the render size, which GGUI's set_image samples bilinearly onto the window (no full-size
        pass); on a GPU backend the corner upscaled into a window-sized field on the device (render/upscale.py),
        so the frame never makes a host round trip."""
        size = self.sb.renderer.size
        if self.window_res == size:
            return img
        if on_gpu():
            return self._upscaled_on_device(img, size)
        from clothlab.render.upscale import corner_to_array

        buf = self._small.get(size)
        if buf is None:
            buf = self._small[size] = np.zeros((*size, 3), np.float32)
        corner_to_array(img, buf)
        return buf

    def _upscaled_on_device(self, img, size):
        """The corner `size` of img upscaled into the window-sized field (allocated once)."""
        import taichi as ti

        from clothlab.render.upscale import upscale

        if self._device_full is None:
            self._device_full = ti.Vector.field(3, ti.f32, shape=self.window_res)
        upscale(img, self._device_full, size[0], size[1])
        return self._device_full

    def _warm_up(self, win):
        """Compile what the first frames need, saying so in the window (it is open and drawn at once): the
        first (full) render of the scene as it starts, which is shown at once, then with it on screen the
        simulation step, the incremental frame's kernels, metrics and picking."""
        from clothlab.app.taichi_tuning.startup_profile import process_age

        sb = self.sb
        show_status(win, "compiling the renderer ...")
        sb.renderer.set_render_scale(1.0 if self.hold else self.render_scale)
        first = self._shown(sb.render())
        show_status(win, "compiling the simulation step ...", first)
        print(f"clothlab run: first shaded frame at {process_age():.2f} s after start", flush=True)
        sb.world.advance(1)     # JIT of the step kernels; reset() puts the cloth back where it started
        sb.world.reset()
        show_status(win, "compiling the incremental frame ...", first)
        self._shown(sb.render())     # same view again: the incremental frame's kernels
        if self.hold and on_gpu():       # the scaled frame's kernel, before the first moving frame needs it
            self._upscaled_on_device(sb.renderer.image, (16, 16))
        elif self.hold:
            from clothlab.render.upscale import corner_to_array

            corner_to_array(sb.renderer.image, np.zeros((16, 16, 3), np.float32))
        sb.world.metrics()
        sb.picker.pick(sb.world.cloth, sb.camera.eye, sb.forward())

    def _run(self, win):
        from clothlab.app.taichi_tuning.startup_profile import process_age

        sb = self.sb
        self._warm_up(win)
        canvas = win.get_canvas()
        gui = win.get_gui()
        t0 = last = time.perf_counter()
        hud_t = t0
        frames = 0
        log = self.frame_log
        if self.lesson is not None:
            self.lesson.on_build = lambda scene: show_status(win, f"building the {scene} scene ...")
        try:
            while win.running:
                now = time.perf_counter()
                dt, last = now - last, now
                try:
                    self._mouse_and_keys(win, dt)
                except INPUT_ERRORS as e:      # e.g. a light kind the scene does not have: say so, keep running
                    self.status = str(e)
                if self.drive is not None:
                    self.drive(frames)
                sb = self.sb                    # a lesson step may have changed the sandbox
                self._sim_t += dt * self.time_scale
                n = self.clock.due(self._sim_t)
                ta = time.perf_counter()
                whole = sb.blown_up_at is None
                steps = sb.advance(n)
                split = self._split()
                if split is not None:
                    if split is self.split:
                        split.follow()          # the panel's changes on the left reach the right half too
                    split.advance(steps)
                if whole and sb.blown_up_at is not None:     # said once on the terminal too
                    print(f"clothlab: {sb.status_line()}", flush=True)
                scale = self._pick_scale()
                tb = time.perf_counter()
                board = self.lesson.board if self.lesson is not None else None
                x0 = PANEL[2] if self.panel_visible else 0.0
                if board is not None:          # the lesson's fit step: its board instead of the scene
                    img = board.render(sb, x0)
                else:
                    img = sb.render()
                if split is not None:          # the pair beside the panel
                    img = split.render(img, x0)
                img = self._shown(img)
                tc = time.perf_counter()
                canvas.set_image(img)
                if self.panel_visible:          # the panel is drawn only while it is shown
                    try:
                        self._panel(gui)
                    except INPUT_ERRORS as e:
                        self.status = str(e)
                if self.lesson is not None:
                    self._caption(gui)
                frames += 1
                if now - hud_t >= 0.5:
                    self.update_hud()
                    hud_t = now
                # the last frame: --exit-after-frames reached, or Esc / closed (--screenshot saves it either way)
                last_frame = (self.exit_after and frames >= self.exit_after) or not win.running
                if last_frame and self.screenshot:
                    _save_window_image(win, self.screenshot)
                win.show()
                td = time.perf_counter()
                log.add(now - t0, steps, tb - ta, tc - tb, td - tc, scale)
                if self.hold:
                    self.hold.after_frame(1e3 * (td - ta), 1e3 * (tc - tb))
                if frames == 1:
                    w, h = self.window_res
                    print(f"clothlab run: window open ({w}x{h}, rendered at {sb.width}x{sb.height}) at "
                          f"{process_age():.2f} s after start", flush=True)
                if last_frame:
                    break
        finally:
            if self.dump_positions:
                _atomic_npy(self.dump_positions, sb.world.cloth.x.to_numpy())
            if self.profile:
                log.write_csv(self.profile)
        elapsed = time.perf_counter() - t0
        sim, ren, pre = log.means(skip=1)       # the first frame is mostly JIT compilation
        print(f"clothlab run: {frames} frames in {elapsed:.1f} s ({frames / max(elapsed, 1e-9):.1f} fps), "
              f"{sb.world.steps} simulation steps; per frame after the first: simulation {sim:.1f} ms, "
              f"render {ren:.1f} ms, present (set_image + panel + show) {pre:.1f} ms", flush=True)
        if self.lesson is not None:
            print(self.lesson.position(), flush=True)
        return 0


def on_gpu():
    """Whether Taichi runs on a GPU backend (then frames stay on the device)."""
    from clothlab.app.taichi_tuning.tiinit import current_arch

    return current_arch() == "gpu"


def _wrap(text, width):
    """Lines of at most `width` characters (GGUI's text does not wrap): a long path stays readable in the panel."""
    import textwrap

    return "\n".join(textwrap.fill(line, width, break_long_words=True) for line in text.splitlines())


def show_status(win, text, image=None):
    """One frame with a line of text (e.g. while kernels compile) over `image` or a plain background: the
    window shows what it is doing."""
    canvas = win.get_canvas()
    if image is not None:
        canvas.set_image(image)
    else:
        canvas.set_background_color((0.12, 0.12, 0.14))
    with win.get_gui().sub_window("starting", 0.3, 0.4, 0.4, 0.12) as g:
        g.text(f"clothlab: {text}")
    win.show()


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
    from clothlab.app.offscreen.atomic import atomic_file

    with atomic_file(path) as tmp:
        win.save_image(str(tmp))


def _atomic_npy(path, arr):
    from clothlab.app.offscreen.atomic import atomic_file

    with atomic_file(path) as tmp:
        np.save(tmp, arr)
