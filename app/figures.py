"""The thesis's figures, regenerated from the running code (`clothlab figures --out DIR [--quick]`).

Every figure is made by the real simulator, renderer and fit — nothing is drawn by hand — and
carries a caption naming what it shows and which equation it demonstrates. DIR/index.md collects
them with the images side by side. One Renderer is shared by all render figures (its kernels are
compiled once); variants of a scene reuse one World through set_params/reset.
"""
import dataclasses
import json
import shutil
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from app.errors import UserError


@dataclass
class Figure:
    key: str                 # "2.7"
    title: str
    caption: str
    panels: list = field(default_factory=list)   # [(label, file name in DIR)]
    table: str = ""          # markdown (tables 4.1-4.3)


@dataclass
class Sizes:
    width: int
    height: int
    res: int                 # cloth particles per side
    shadow: int
    fit_size: int            # texels of the synthetic material used for the fit figures
    table_size: int          # texels of the five materials behind tables 4.2/4.3


QUICK = Sizes(256, 160, 24, 512, 48, 32)
FULL = Sizes(640, 400, 40, 2048, 128, 64)


class FigureMaker:
    def __init__(self, out: Path, quick: bool, log=print):
        from app.tiinit import init_taichi, is_initialised

        if not is_initialised():
            init_taichi("cpu")
        self.out = Path(out)
        self.sz = QUICK if quick else FULL
        self.quick = quick
        self.log = log
        self._renderer = None
        self._worlds = {}
        self._fits = {}

    # ------------------------------------------------------------------ plumbing
    @property
    def renderer(self):
        if self._renderer is None:
            from render.renderer import Renderer
            from render.settings import RenderSettings

            self._renderer = Renderer(RenderSettings(width=self.sz.width, height=self.sz.height,
                                                     shadow_size=self.sz.shadow))
        return self._renderer

    def sandbox(self, scene_name, material="plain", lights_fn=None, camera=None, **sim):
        """A Sandbox on a (cached) World of the scene, sharing the one renderer; the world is reset."""
        from app.actions import Sandbox
        from app.sandbox_setup import camera_for
        from app.scene_render import lights_for
        from app.scene_file import load_scene
        from sim.world import World

        if scene_name not in self._worlds:
            scene = load_scene(scene_name, res=self.sz.res)
            self._worlds[scene_name] = (scene, World(scene, arch=current_arch()))
        scene, world = self._worlds[scene_name]
        base = dataclasses.asdict(scene.params)
        base.update(sim)
        world.set_params(**{k: base[k] for k in ("solver", "iterations", "substeps", "bend_distance", "extra_ring",
                                                  "wind_strength", "wind_direction", "tear_threshold")})
        world.release()
        world.reset()
        world.set_pins(scene.pin_ids())
        r = self.renderer
        r.settings = dataclasses.replace(r.settings, shadows=True, pcf=16, normal_map=True, light="all",
                                         time_of_day=15.0)
        from app.world_view import bind_world
        bind_world(r, world)
        sb = Sandbox(scene, world, r, camera or camera_for(scene, r.settings), lights_fn=lights_fn or lights_for)
        sb.set("material", str(material))
        return sb

    def shot(self, sb, name, **settings):
        for k, v in settings.items():
            setattr(sb.renderer.settings, k, v)
        if "time_of_day" in settings or "light" in settings:
            sb._refresh_lights()
        sb.render()
        sb.renderer.save_png(self.out / name)
        return name

    def fitted(self, material, size, figures=False):
        """Fit folder of a bundled synthetic material (the synth zip comes from app.bundled's cache)."""
        key = (material, size, figures)
        if key in self._fits:
            return self._fits[key]
        from app.bundled import bundled_material

        d = bundled_material(material, size=size)
        if figures and not (d / "fig_reconstruction.png").is_file():
            # the cached fit was written without its figures: fit the same synthetic stack again, with them
            d = self._fit_with_figures(d, material, size)
        self._fits[key] = d
        return d

    def _fit_with_figures(self, bundled_dir, material, size):
        from fit.loader import load_stack
        from fit.pipeline import FitParams, fit_stack
        from fit.report import write_output

        synth = bundled_dir.parent / "synth"
        zips = sorted(synth.glob("*.zip"))
        if not zips:
            raise UserError(f"figures: no synthetic stack next to {bundled_dir} (delete the cache folder and re-run)")
        stack, t_load = load_stack(zips[0])
        gt = np.load(synth / "normal_gt.npy") if (synth / "normal_gt.npy").is_file() else None
        res = fit_stack(stack, FitParams(method="thesis"), gt=gt, load_seconds=t_load)
        out = self.out / f"fit_{material}"
        if out.exists():
            shutil.rmtree(out)
        write_output(res, out, figures=True)
        return out

    def copy(self, src, name):
        shutil.copyfile(src, self.out / name)
        return name

    # ------------------------------------------------------------------ the figures
    def all(self):
        figs = []
        for fn in (self.fig_2_7, self.fig_2_9, self.fig_2_12, self.fig_2_14, self.fig_2_3, self.fig_3_6,
                   self.fig_3_7, self.fig_3_8, self.fig_4_7, self.fig_4_fit, self.tables_4_1_to_4_3, self.fig_4_11):
            self.log(f"figures: {fn.__name__.replace('_', ' ', 1).replace('_', '.')}")
            r = fn()
            figs += r if isinstance(r, list) else [r]
        return figs

    def settled_drape(self, material="plain", seconds=2.0, camera=None, **sim):
        sb = self.sandbox("drape", material, camera=camera, **sim)
        sb.advance(int(round(seconds * sb.rate)))
        return sb

    def fig_2_7(self):
        """Ambient only -> + diffuse -> + specular: the three terms of eq. 2.10 on the sphere and the cloth."""
        from render import mesh as M

        sb = self.settled_drape()
        r = sb.renderer
        meshes = M.collider_meshes(sb.world.colliders)
        cloth_s = M.Surface((0.8, 0.8, 0.8), 1.0, 1.0, 1.0, 32.0, textured=True, masked=True, two_sided=True)
        mat = r.material
        panels = []
        for label, kd, ks, name in (("ambient I_A K_A T", 0.0, 0.0, "fig2_7_ambient.png"),
                                    ("+ diffuse I_D K_D T (eq. 2.5)", 1.0, 0.0, "fig2_7_diffuse.png"),
                                    ("+ specular I_S K_S (eq. 2.8-2.9)", 1.0, 1.0, "fig2_7_specular.png")):
            ms = [dataclasses.replace(m, surface=dataclasses.replace(m.surface, kd=m.surface.kd * kd,
                                                                     ks=m.surface.ks * ks)) for m in meshes]
            r.set_meshes(ms, cloth=sb.world.cloth, cloth_surface=cloth_s)
            r.set_material(dataclasses.replace(mat, k_diffuse=mat.k_diffuse * kd, k_specular=mat.k_specular * ks))
            panels.append((label, self.shot(sb, name)))
        r.set_material(mat)
        from app.world_view import bind_world
        bind_world(r, sb.world)
        return Figure("2.7", "Lighting terms", "The cloth draped over the sphere lit per pixel, adding the terms of "
                      "eq. 2.10 P = (I_A K_A + I_D K_D a) ⊗ T + I_S K_S a one at a time: ambient only, plus the "
                      "diffuse term max(n·l, 0) (eq. 2.5), plus the Blinn-Phong highlight max(n·h, 0)^n with "
                      "h = (l + v)/|l + v| (eq. 2.8-2.9).", panels)

    def close_camera(self):
        from render.camera import Camera

        return Camera((0.0, 1.55, 1.25), (0.0, 0.95, 0.1), fov_deg=40.0)

    def fig_2_9(self):
        wool = self.fitted("wool", self.sz.fit_size)
        sb = self.settled_drape(wool, camera=self.close_camera())
        panels = []
        for hour in (9.5, 15.5):
            for nm in (False, True):
                name = f"fig2_9_{'normal' if nm else 'texture'}_{int(hour)}h.png"
                label = f"{'normal mapping' if nm else 'texture only'}, sun at {hour:g} h"
                panels.append((label, self.shot(sb, name, normal_map=nm, time_of_day=hour, light="sun")))
        return Figure("2.9", "Texture mapping vs normal mapping",
                      "The fitted wool material on the draped cloth, texture only (left of each pair) and with "
                      "tangent-space normal mapping (eq. 2.11 n = 2T/255 − 1, frame t, b = n × t, n of eq. 2.12-2.13), "
                      "for two sun positions: with normal mapping the knit relief changes as the light moves, "
                      "the plain texture does not.", panels)

    def fig_2_12(self):
        sb = self.settled_drape()
        panels = [("no shadows", self.shot(sb, "fig2_12_off.png", shadows=False, time_of_day=10.0, light="sun")),
                  ("shadow map, 1 tap", self.shot(sb, "fig2_12_pcf1.png", shadows=True, pcf=1)),
                  ("shadow map, PCF 16-tap Poisson", self.shot(sb, "fig2_12_pcf16.png", shadows=True, pcf=16))]
        return Figure("2.12", "Shadow mapping", "Without and with shadow mapping (fig. 2.11: two passes, depth from the sun's "
                      "orthographic camera, then each pixel's light-space depth compared with it, slope-scaled bias). "
                      "The cloth shadows the ground and the sphere and itself in its folds (self-shadowing); "
                      "percentage-closer filtering blends 16 shadow-map taps for soft edges.", panels)

    @staticmethod
    def front_light(scene, settings):
        """A sun from the camera's side: the hanging scenes face +z, the day-night sun always stands at -z."""
        from render.lights import DirectionalLight, LightRig

        return LightRig([DirectionalLight((-0.35, -0.55, -1.0), (1.0, 0.97, 0.92), 1.0)], (0.22, 0.23, 0.26))

    def fig_2_14(self):
        sb = self.sandbox("tear", "plain", lights_fn=self.front_light, tear_threshold=0.0)
        sb.advance(int(0.8 * sb.rate))
        sb.set("holes", False)
        sb.world.reset()
        sb.advance(int(0.8 * sb.rate))
        off = self.shot(sb, "fig2_14_no_holes.png")
        sb.set("holes", True)
        sb.world.reset()
        sb.advance(int(0.8 * sb.rate))
        on = self.shot(sb, "fig2_14_holes.png")
        panels = [("without holes", off), ("with the hole mask", on)]
        mask = getattr(sb.scene.cloth, "mask", None)
        if mask:
            from PIL import Image

            Image.open(mask).convert("RGB").resize((self.sz.height, self.sz.height)).save(self.out / "fig2_14_mask.png")
            panels.append(("the mask texture (white = cloth)", "fig2_14_mask.png"))
        return Figure("2.14", "Holes from a mask texture", "The hanging cloth without and with the hole mask (thesis fig. 2.14): particles "
                      "in black texels leave the simulation (their links and collisions are skipped), and the renderer "
                      "alpha-tests the mask per pixel in the camera pass and in the shadow pass, so the holes show "
                      "what is behind them and cast correct shadows.", panels)

    def fig_2_3(self):
        from render.lights import DirectionalLight, LightRig, PointLight, SpotLight

        amb = (0.06, 0.06, 0.07)
        rigs = {
            "directional (sun)": LightRig([DirectionalLight((-0.4, -1.0, -0.5), (1.0, 0.97, 0.9), 1.0)], amb),
            "point, a = 1 − d/r (eq. 2.4)": LightRig([PointLight((0.5, 1.6, 0.9), (1.0, 0.8, 0.55), 1.6,
                                                                 radius=2.5)], amb),
            "spot, inner/outer cone": LightRig([SpotLight((0.0, 2.6, 1.2), (0.0, -1.0, -0.55), 12.0, 22.0,
                                                          (1.0, 1.0, 0.95), 1.8)], amb),
        }
        panels = []
        for k, (label, rig) in enumerate(rigs.items()):
            sb = self.settled_drape() if k == 0 else sb
            sb._lights_fn = lambda scene, settings, rig=rig: rig
            sb._refresh_lights()
            panels.append((label, self.shot(sb, f"fig2_3_{['sun', 'point', 'spot'][k]}.png", shadows=True)))
        return Figure("2.3", "The three kinds of light", "The same draped cloth lit by a directional light (parallel "
                      "rays, attenuation 1), a point light with the radius attenuation a = 1 − d/r of eq. 2.4 (the "
                      "thesis's lantern) and a spot light whose intensity falls off smoothly between the inner and "
                      "the outer cone; each casts shadows (orthographic, cube-map and perspective shadow maps).", panels)

    def fig_3_6(self):
        sb = self.sandbox("wind")
        sb.advance(int(2.0 * sb.rate))
        a = self.shot(sb, "fig3_6_wind.png", time_of_day=15.0, light="all")
        sb2 = self.sandbox("terrain")
        sb2.advance(int(2.5 * sb2.rate))
        b = self.shot(sb2, "fig3_6_terrain.png")
        return Figure("3.6", "Wind and colliders", "Left: the top edge held, wind w_i = s (n_i·r) n_i (eq. 3.5) pushes "
                      "the cloth against the sphere, which it cannot enter (projection, eq. 3.7). Right: the cloth "
                      "dropped on the sphere lying on the height-map terrain: particles below the bilinear terrain "
                      "height are lifted onto it.", [("wind against the sphere", a), ("sphere + terrain", b)])

    def fig_3_7(self):
        sb = self.sandbox("drape")
        panels, t = [], 0.0
        for t_next in (0.0, 0.3, 0.6, 1.0, 2.0):
            sb.advance(int(round((t_next - t) * sb.rate)))
            t = t_next
            panels.append((f"t = {t:g} s", self.shot(sb, f"fig3_7_{int(t * 10):02d}.png", time_of_day=15.0,
                                                    light="all")))
        return Figure("3.7", "Cloth dropped over a sphere", "The drape scene as a sequence: Verlet integration "
                      "x' = x + (x − x*)·0.99 + a Δt² (eq. 3.14) with one-pass Jakobsen distance constraints "
                      "(eq. 3.3-3.4) and sphere projection (eq. 3.7); the cloth settles into folds with bulges at "
                      "the edges, without wind.", panels)

    def fig_3_8(self):
        panels = []
        for ring in (False, True):
            for k in (2, 4, 6):
                sb = self.settled_drape(bend_distance=k, extra_ring=ring)
                panels.append((f"bend distance {k}{' + extra ring' if ring else ''}",
                               self.shot(sb, f"fig3_8_k{k}{'_ring' if ring else ''}.png")))
        return Figure("3.8", "Stiffness from the neighbour pattern", "The same drape with the 4 bend links at grid "
                      "distance 2, 4 and 6 (top row) and with the extra ring of 4 further links (bottom row, "
                      "fig. 3.4/3.8): longer and more links make the cloth stiffer, so it folds less.", panels)

    def fig_4_7(self):
        wool = self.fitted("wool", self.sz.fit_size)
        sample = self._sample_image(wool)
        panels = [("a single sample (light 0°, frontal)", sample),
                  ("diffuse texture T = mean of all samples", self.copy(wool / "diffuse.png", "fig4_7_diffuse.png"))]
        return Figure("4.7", "Diffuse texture vs a single sample", "The diffuse texture T is the per-pixel mean of "
                      "all 81 photos of the (synthetic) wool BTF (eq. 4.14): it removes the highlights and the "
                      "light-dependent shading any single sample has.", panels)

    def _sample_image(self, fit_dir):
        import zipfile

        from PIL import Image

        zips = sorted((fit_dir.parent / "synth").glob("*.zip"))
        if not zips:
            return None
        with zipfile.ZipFile(zips[0]) as z:
            names = sorted(n for n in z.namelist() if n.lower().endswith((".jpg", ".png")))
            front = [n for n in names if "tl000" in n.replace(" ", "").replace("_", "") and
                     "tv000" in n.replace(" ", "").replace("_", "")] or names
            with z.open(front[0]) as f:
                Image.open(f).convert("RGB").save(self.out / "fig4_7_sample.png")
        return "fig4_7_sample.png"

    def fig_4_fit(self):
        wool = self.fitted("wool", self.sz.fit_size, figures=True)
        c = self.copy
        return [
            Figure("4.9/4.13/4.17", "Originals vs reconstructions", "The first sample of each theta ring of the "
                   "wool stack next to its reconstruction from the per-texel least-squares fit (eq. 4.21-4.27: "
                   "unknowns n and a per texel, normal equations AᵀA x = Aᵀb).",
                   [("original / reconstruction per ring", c(wool / "fig_reconstruction.png", "fig4_9_reconstruction.png"))]),
            Figure("4.10", "Difference images", "Original minus reconstruction on neutral grey: what the Lambert "
                   "model with ambient (eq. 4.14) cannot explain — cast shadows of the yarn and highlights.",
                   [("differences on grey", c(wool / "fig_difference.png", "fig4_10_difference.png"))]),
            Figure("4.14/4.15", "Per-texel error histograms", "Histograms of the per-texel mean squared error "
                   "without and with the specular term (eq. 4.29/4.30).",
                   [("MSE per texel", c(wool / "fig_mse_hist.png", "fig4_14_mse_hist.png"))]),
            Figure("4.16", "One pixel over all light directions", "One texel's values over the 81 light directions "
                   "l = (sin θ cos φ, sin θ sin φ, cos θ) (eq. 4.28) drawn as a disc (rings = theta, position "
                   "on a ring = phi), original vs reconstruction.",
                   [("light disc", c(wool / "fig_light_disc.png", "fig4_16_light_disc.png"))]),
        ]

    def tables_4_1_to_4_3(self):
        from fit.report import TABLE_41_N
        from fit.synth import MATERIALS

        reports = {}
        for m in MATERIALS:
            d = self.fitted(m, self.sz.table_size)
            reports[m] = json.loads((d / "report.json").read_text())
        wool = reports["wool"]
        sw = wool["exponent_sweep"]
        ns = [n for n in TABLE_41_N if n <= len(sw["n"])]
        t41 = ["| variant | " + " | ".join(f"n={n}" for n in ns) + " | best n |", "|---|" + "---|" * (len(ns) + 1)]
        for v in ("thesis", "improved"):
            t41.append(f"| {v} (eq. {'4.29' if v == 'thesis' else '4.30'}) | "
                       + " | ".join(f"{sw[v][n - 1]:.4f}" for n in ns) + f" | {wool['exponent'][v]} |")
        rings = list(wool["per_ring_pct"]["none"])
        t42 = ["| specular | total | " + " | ".join(f"θ={r}" for r in rings) + " |", "|---|---|" + "---|" * len(rings)]
        for v in ("none", "thesis", "improved"):
            t42.append(f"| {v} | {wool['total_deviation_pct'][v]:.4f} | "
                       + " | ".join(f"{wool['per_ring_pct'][v][r]:.4f}" for r in rings) + " |")
        t43 = ["| material | no specular | specular (4.29), best n | improved (4.30), best n |", "|---|---|---|---|"]
        for m, r in reports.items():
            td, ex = r["total_deviation_pct"], r["exponent"]
            t43.append(f"| {m} | {td['none']:.4f} | {td['thesis']:.4f} (n={ex['thesis']}) | "
                       f"{td['improved']:.4f} (n={ex['improved']}) |")
        size = self.sz.table_size
        table = (f"**Table 4.1** — wool ({size}×{size} texels), total deviation % vs exponent n:\n\n" + "\n".join(t41)
                 + f"\n\n**Table 4.2** — wool ({size}×{size} texels), total and per-ring deviation %:\n\n" + "\n".join(t42)
                 + f"\n\n**Table 4.3** — all five synthetic materials ({size}×{size} texels):\n\n" + "\n".join(t43))
        sweep = self.fitted("wool", self.sz.fit_size, figures=True) / "fig_sweep.png"
        panels = [("deviation vs exponent (table 4.1)", self.copy(sweep, "table4_1_sweep.png"))] if sweep.is_file() else []
        return Figure("tables 4.1-4.3", "Fit error tables", "From `clothlab fit` on the bundled synthetic materials: "
                      "total deviation % = 100 × mean (original − clip(reconstruction))² over texels, channels and "
                      "samples; specular map = residual of the frontal sample (eq. 4.29) with the exponent swept over "
                      "1..1024, and the improved variant with n_s = (0, 0, 1) (eq. 4.30), which reproduces the θ=0 "
                      "ring exactly (eq. 4.31: its deviation is 0).", panels, table)

    def fig_4_11(self):
        wool = self.fitted("wool", self.sz.fit_size)
        sb = self.settled_drape("plain", camera=self.close_camera())
        plain = self.shot(sb, "fig4_11_plain.png", normal_map=False, time_of_day=10.0, light="sun")
        sb.set("material", str(wool))
        mapped = self.shot(sb, "fig4_11_normal_mapped.png", normal_map=True)
        return Figure("4.11", "Plain vs normal-mapped rendering with the fitted maps", "The draped cloth with plain "
                      "texture mapping and with the fitted wool maps (normal map decoded by eq. 2.11, ambient map as "
                      "K_A·T_amb, specular map with the improved exponent), with the ambient and normal maps beside.",
                      [("plain texture", plain), ("fitted maps, normal mapped", mapped),
                       ("ambient map", self.copy(wool / "ambient.png", "fig4_11_ambient.png")),
                       ("normal map", self.copy(wool / "normal.png", "fig4_11_normal.png"))])


def write_index(out: Path, figs, quick):
    lines = ["# clothlab — the thesis's figures, regenerated", "",
             f"Made by `clothlab figures{' --quick' if quick else ''}` from the running simulator, renderer and fit. "
             "Equation numbers are the thesis's (see SPEC.md).", ""]
    for f in figs:
        lines += [f"## Fig. {f.key} — {f.title}" if not f.key.startswith("table") else f"## {f.key.capitalize()} — {f.title}", ""]
        panels = [(lab, p) for lab, p in f.panels if p]
        if panels:
            lines.append("| " + " | ".join(lab for lab, _ in panels) + " |")
            lines.append("|" + "---|" * len(panels))
            lines.append("| " + " | ".join(f"![{lab}]({p})" for lab, p in panels) + " |")
            lines.append("")
        if f.table:
            lines += [f.table, ""]
        lines += [f"*{f.caption}*", ""]
    (out / "index.md").write_text("\n".join(lines))


def make_figures(out, quick=False, log=print):
    """Build every figure into a temporary folder next to `out`, then move it into place."""
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise UserError(f"--out {out}: exists and is not a folder")
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name(f".{out.name}.partial")
    if tmp.exists():
        shutil.rmtree(tmp)
    tmp.mkdir()
    try:
        maker = FigureMaker(tmp, quick, log)
        figs = maker.all()
        write_index(tmp, figs, quick)
        for d in tmp.glob("fit_*"):        # fit folders re-made for their figures: only the copies are kept
            shutil.rmtree(d)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    if out.exists():
        shutil.rmtree(out)
    tmp.rename(out)
    return out / "index.md", figs
