"""The sandbox controller: the one place that turns user actions into simulator/renderer calls.

The GGUI window (mouse, keys, panel) and offscreen input scripts both drive a `Sandbox`, so a
scripted `grab` does exactly what a left click does and a `set` exactly what a panel widget does.

Pixels here are continuous image coordinates with y UP (what `Camera.ray` and GGUI's cursor use);
`app.sandbox.script` converts script pixels (y from the top) before calling in.
"""
import functools
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from clothlab.app.errors import UserError
from clothlab.app.sandbox.picking import Picker, ray_plane, side_ids
from clothlab.app.scene.settings_table import check_setting

# settings that change the link set (World.set_params rebuilds the links; a held grab is let go)
TOPOLOGY = ("bend_distance", "extra_ring")
SIM_PARAMS = ("solver", "iterations", "substeps", "self_collision", "tethers")
RENDER = ("normal_map", "shadows", "pcf", "light", "antialias", "translucency", "ambient_model")
LOOK = ("translucency", "ambient_model", "antialias")     # what RenderSettings.thesis() switches off
BLOWN_UP_SPREAD = 2.0    # a particle this many times the start's largest distance from the cloth's centre: exploded


@dataclass
class Grab:
    ids: np.ndarray          # flat particle ids held with inverse mass 0
    offsets: np.ndarray      # (k, 3) particle position minus the picked point
    point: np.ndarray        # picked point (on the cloth, on the first ray)
    normal: np.ndarray       # camera-facing plane through `point` the particles move in
    picked: int              # the particle under the cursor


class Sandbox:
    """Scene + world + renderer + camera + the panel's state; see the module docstring."""

    def __init__(self, scene, world, renderer, camera, lights_fn=None, material_dir=None, tear_threshold=0.5):
        self.scene = scene
        self.world = world
        self.renderer = renderer
        self.camera = camera
        self._lights_fn = lights_fn
        self.picker = Picker()
        self.grab = None
        self.paused = False
        self.day_speed = 0.0
        s = renderer.settings
        self.width, self.height = int(s.width), int(s.height)
        self.time_of_day = float(getattr(s, "time_of_day", 12.0))
        self.material = str(material_dir) if material_dir else "plain"
        self.holes = bool(getattr(world.cloth, "holes_enabled", False) and world.cloth.hole_mask is not None)
        p = world.params
        self.tear_threshold = p.tear_threshold if p.tear_threshold > 0 else tear_threshold
        self.tearing = p.tear_threshold > 0
        self.pins = "scene"
        self.blown_up_at = None     # simulated time of the step that blew the cloth up (None: it has not)
        self.caption = ""           # the text a script's caption event or a lesson step shows
        self.view = "off"           # a teaching view over the image (app/window/teaching_view.py VIEWS)
        self._teaching = None
        self.export_format = "obj"
        # the window's export key / button writes here; absolute now, as the window changes directory later
        self.export_dir = Path.cwd() / "clothlab-export"
        self._exporter = None
        self._lights = None
        self._refresh_lights()

    # ---------------------------------------------------------------- simulation
    @property
    def rate(self):
        return self.world.params.rate

    def advance(self, n):
        """n fixed steps of algorithm 3.1 (none while paused); the day-night clock moves with them.
        The explicit foil runs step by step and stops at the first step that blows the cloth up."""
        if n <= 0 or self.paused:
            return 0
        if self.get("solver") == "explicit":
            done = 0
            while done < n and not self.paused:
                self._guarded_step()
                done += 1
            self._tick_day(done)
            return done
        self.world.advance(n)
        self._tick_day(n)
        return n

    def single_step(self):
        if self.get("solver") == "explicit":
            self._guarded_step()
        else:
            self.world.advance(1)
        self._tick_day(1)

    def _guarded_step(self):
        """One step; if it leaves a position non-finite or the cloth blown apart (`blown_up`), the cloth goes back to
        the step before (the last picture of the blow-up that can be drawn), the simulation pauses and
        `blown_up_at` records the time. Backspace (reset) starts again."""
        import taichi as ti

        c = self.world.cloth
        fields = (c.x, c.x_prev, c.v)
        if getattr(self, "_before", None) is None or self._before[0].shape != c.x.shape:
            self._before = tuple(ti.Vector.field(3, ti.f32, shape=f.shape) for f in fields)
        for b, f in zip(self._before, fields):          # the step before, kept on the device
            b.copy_from(f)
        self.world.advance(1)
        if blown_up(c.x.to_numpy(), c.x_init_np):
            for f, b in zip(fields, self._before):
                f.copy_from(b)
            c.update_normals()
            self.blown_up_at = float(self.world.time)
            self.paused = True

    def status_line(self):
        """What the HUD says about a blown-up cloth ('' while it is whole)."""
        if self.blown_up_at is None:
            return ""
        p = self.world.params
        return (f"blown up at t = {self.blown_up_at:.2f} s (explicit Euler, dt = {p.dt:.4f} s > stable "
                f"{self.stable_dt():.5f} s): Backspace resets")

    def stable_dt(self):
        """Explicit Euler's stable step for this cloth's springs: 2 sqrt(m / k_eff) (docs/theory.md, eq. 3.9-3.10)."""
        p, c = self.world.params, self.world.cloth
        return explicit_stable_dt(p.spring_k, p.mass / (c.nx * c.ny))

    def _tick_day(self, n):
        if self.day_speed > 0:
            self.time_of_day = (self.time_of_day + self.day_speed * n / self.rate) % 24.0
            self.renderer.settings.time_of_day = self.time_of_day
            self._refresh_lights()

    def reset(self):
        self.release()
        self.world.reset()
        self._apply_pins()
        if self.blown_up_at is not None:      # the blow-up paused it: the reset cloth runs again
            self.blown_up_at = None
            self.paused = False

    # ---------------------------------------------------------------- mouse dragging
    def ray(self, px, py):
        o, d = self.camera.ray(px, py, self.width, self.height)
        return np.asarray(o, float), np.asarray(d, float)

    def forward(self):
        f = np.asarray(self.camera.target, float) - np.asarray(self.camera.eye, float)
        return f / np.linalg.norm(f)

    def grab_at(self, px, py, side=False):
        """Left click at pixel (px, py), py counted from the top of the image as in an input script or a screenshot:
        hold the particle under it, or with side=True the handle side.

        The held particles get inverse mass 0 (world.grab) and from now on follow the cursor in the
        camera-facing plane through the picked point. Returns the picked particle id or None (missed).
        """
        self.release()
        o, d = self.ray(px, py)
        hit = self.picker.pick(self.world.cloth, o, d)
        if hit is None:
            return None
        pid, point, _t = hit
        cloth = self.world.cloth
        if side:
            ids = side_ids(pid, cloth.nx, cloth.ny, cloth.active.to_numpy())
            pos = cloth.x.to_numpy().reshape(-1, 3)[ids].astype(np.float64)
            offsets = pos - point
        else:
            ids = np.array([pid], dtype=np.int32)
            offsets = np.zeros((1, 3))       # the picked particle jumps onto the cursor ray
        self.grab = Grab(ids, offsets, point, self.forward(), pid)
        self.world.grab(ids, (point + offsets).astype(np.float32))
        return pid

    def move_to(self, px, py):
        """Cursor moved to (px, py) while held: targets = ray ∩ grab plane (+ each particle's offset)."""
        if self.grab is None:
            return False
        o, d = self.ray(px, py)
        q = ray_plane(o, d, self.grab.point, self.grab.normal)
        if q is None:
            return False
        self.world.move_grab((q + self.grab.offsets).astype(np.float32))
        return True

    def release(self):
        if self.grab is not None:
            self.world.release()
            self.grab = None

    # ---------------------------------------------------------------- panel values
    def set_wind(self, strength=None, direction=None):
        p = self.world.params
        s = p.wind_strength if strength is None else float(strength)
        d = p.wind_direction if direction is None else tuple(float(c) for c in direction)
        self.world.set_wind(s, d)

    def get(self, name):
        p = self.world.params
        rs = self.renderer.settings
        if name in SIM_PARAMS or name in TOPOLOGY:
            return getattr(p, name)
        if name in RENDER:
            return getattr(rs, name)
        if name == "thesis_look":
            return all(getattr(rs, k) == getattr(rs.thesis(), k) for k in LOOK)
        if name == "wind_strength":
            return p.wind_strength
        if name == "wind_direction":
            return tuple(p.wind_direction)
        return getattr(self, name)

    def set(self, name, value, where="set"):
        """Change one panel value (validated as in app/scene/settings_table.py; `view` as app/window/teaching_view.py)."""
        if name == "view":
            from clothlab.app.window.teaching_view import RENDERER_VIEWS, VIEWS

            if value not in VIEWS:
                raise UserError(f"{where}.view must be one of {', '.join(VIEWS)}, got {value!r}")
            self.view = value
            self.renderer.settings.output = value if value in RENDERER_VIEWS else "color"
            return value
        value = check_setting(name, value, where)
        if name == "paused":
            self.paused = value
        elif name in SIM_PARAMS or name in TOPOLOGY:
            if name in TOPOLOGY:
                self.release()
            self._set_params(**{name: value})
        elif name == "tearing":
            self.tearing = value
            self._set_params(tear_threshold=self.tear_threshold if value else 0.0)
        elif name == "holes":
            self.holes = value
            self._apply_holes()
        elif name == "pins":
            self.pins = value
            self._apply_pins()
        elif name == "material":
            self._set_material(value, where)
        elif name in RENDER:
            setattr(self.renderer.settings, name, value)
            if name == "light":
                self._refresh_lights()
        elif name == "thesis_look":
            from clothlab.render.settings import RenderSettings

            look = self.renderer.settings.thesis() if value else RenderSettings()
            for k in LOOK:
                setattr(self.renderer.settings, k, getattr(look, k))
        elif name == "export_format":
            self.export_format = value
        elif name == "day_speed":
            self.day_speed = value
        elif name == "time_of_day":
            self.time_of_day = value
            self.renderer.settings.time_of_day = value
            self._refresh_lights()
        elif name == "wind_strength":
            self.set_wind(strength=value)
        elif name == "wind_direction":
            self.set_wind(direction=value)
        return value

    def export(self):
        """Write the cloth as it is now (export_dir/cloth_NNNNN.FMT; the colliders once); returns the path."""
        from clothlab.app.offscreen.export import Exporter

        ex = self._exporter
        if ex is None or ex.fmt != self.export_format:
            ex = self._exporter = Exporter(self.export_dir, self.export_format)
            existing = list(self.export_dir.glob(f"cloth_*.{self.export_format}"))
            ex.count = len(existing)                 # number on after the files already there
        return ex.frame(self.world)

    def _set_params(self, **kw):
        self.world.set_params(**kw)     # bend_distance / extra_ring rebuild the links there

    def _apply_pins(self):
        ids = self.scene.pin_ids() if self.pins == "scene" else pin_preset(self.pins, self.world.cloth)
        self.world.set_pins(ids)

    def _apply_holes(self):
        self.world.set_holes(self.holes)
        self.renderer.set_cloth_mask(self.world.cloth.hole_mask)     # the mask field the renderer alpha-tests

    def _set_material(self, value, where):
        from clothlab.render.material import load_material, plain_material

        if value == "plain":
            mat = plain_material()
        else:
            mat = load_material(Path(value))     # check_setting made sure it is a fit folder
        self.renderer.set_material(mat)
        self.material = value

    def use_lights(self, lights_fn):
        """Light the scene with lights_fn(scene, settings) -> LightRig from now on."""
        self._lights_fn = lights_fn
        self._refresh_lights()

    def _refresh_lights(self):
        if self._lights_fn is not None:
            self._lights = self._lights_fn(self.scene, self.renderer.settings)

    # ---------------------------------------------------------------- drawing
    def lights(self):
        return self._lights

    def render(self):
        """The frame: the renderer's image, or with a teaching view on, that view drawn over it (same field shape)."""
        from clothlab.app.window.teaching_view import OVERLAYS

        img = self.renderer.render(self.camera, self._lights)
        if self.view not in OVERLAYS:
            return img
        if self._teaching is None:
            from clothlab.app.window.teaching_view import TeachingView

            self._teaching = TeachingView(*img.shape)
        p = self.world.params
        depth = None
        if self.view == "shadow map" and self.renderer.settings.shadows:
            depth = self.renderer.shadow.depth.to_numpy()[0].view(np.float32)     # the first light's map
        return self._teaching.draw(self.view, img, self.world.cloth, self.camera, self.renderer.size,
                                   wind=(p.wind_strength, p.wind_direction), shadow_depth=depth)

    def pixels_rgb8(self):
        """The last frame (render()) as (h, w, 3) uint8, row 0 at the top, teaching view included."""
        from clothlab.app.window.teaching_view import image_rgb8

        from clothlab.app.window.teaching_view import OVERLAYS

        src = self._teaching.image if self.view in OVERLAYS and self._teaching is not None else self.renderer.image
        return image_rgb8(src, self.renderer.size)


def blown_up(x, start):
    """Positions x (nx, ny, 3) non-finite, or a particle farther from the cloth's centre than BLOWN_UP_SPREAD
    times the farthest one at the start (an inextensible cloth never gets there, wherever it is dragged)?"""
    def spread(p):
        p = p.reshape(-1, 3)
        return float(np.linalg.norm(p - p.mean(0), axis=1).max())

    with np.errstate(invalid="ignore", over="ignore"):
        return not (np.isfinite(x).all() and spread(x) < BLOWN_UP_SPREAD * spread(start))


@functools.lru_cache(maxsize=16)
def explicit_stable_dt(k, m):
    """2 sqrt(m / k_eff), k_eff the largest eigenvalue of the 12-link stencil's stiffness (app/bench/sim/stability.py)."""
    from clothlab.app.bench.sim.stability import explicit_bound_dt

    return float(explicit_bound_dt(float(k), float(m)))


def pin_preset(name, cloth):
    """Particle ids for a pin preset; 'top' = the grid edge that is highest at the moment."""
    nx, ny = cloth.nx, cloth.ny
    grid = np.arange(nx * ny, dtype=np.int32).reshape(nx, ny)
    if name == "none":
        return np.zeros(0, dtype=np.int32)
    y = cloth.x.to_numpy()[..., 1]
    edges = {"i0": (grid[0, :], y[0, :]), "i1": (grid[-1, :], y[-1, :]),
             "j0": (grid[:, 0], y[:, 0]), "j1": (grid[:, -1], y[:, -1])}
    top = max(edges, key=lambda k: float(edges[k][1].mean()))
    ids = edges[top][0]
    if name == "top-edge":
        return ids.copy()
    if name == "top-corners":
        return np.array([ids[0], ids[-1]], dtype=np.int32)
    if name == "corners":
        return np.array([grid[0, 0], grid[0, -1], grid[-1, 0], grid[-1, -1]], dtype=np.int32)
    raise UserError(f"unknown pin preset {name!r}")
