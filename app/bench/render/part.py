"""Renderer benchmarks: ms per frame over shadow-map size x PCF taps x normal mapping, against the
shadow error (vs a 4096², 16-tap reference), and GGUI's own Lambert-only `scene.mesh` frame on the
same meshes, measured in the same run (render)."""
from clothlab.app.taichi_tuning.tiinit import current_arch
import dataclasses

import numpy as np

from clothlab.app.bench import common as B
from clothlab.app.bench.peers.ggui_compare import full_redraw_vs_ggui

SCENE = "terrain"            # the drape over the sphere, on the 256² height-map terrain
SHADOW_DIFF = 0.10           # a pixel's shadow differs: |s - s_ref| > 10 % of its unshadowed brightness
# defaults rule: <= 0.5 % of receiver pixels differ. The example was 1 %, but 512² with 1 tap (0.61 %)
# shows visible acne on the sphere and stair-stepped ground-shadow edges at 1280x720, and 1024² (0.33 %) does not
SHADOW_LIMIT_PCT = 0.5
TIE_PCT = 5.0                # timings within 5 % count as equal (then the smaller map / fewer taps wins)


def _lum(img):
    return img @ np.array([0.2126, 0.7152, 0.0722], np.float32)


class Bench:
    def __init__(self, mode):
        from clothlab.app.scene.scene_render import lights_for
        from clothlab.render.material import load_material
        from clothlab.render.renderer import Renderer
        from clothlab.app.scene.scene_render import camera_for
        from clothlab.app.scene.scene_render import settings_for_scene
        from clothlab.app.scene.scene_file import load_scene
        from clothlab.sim.world import World

        self.mode = mode
        self.res = mode.pick(64, 64, 16)
        self.scene = load_scene(SCENE, res=self.res)
        self.base = settings_for_scene(self.scene)
        if mode.tiny:
            self.base = dataclasses.replace(self.base, width=160, height=90)
        self.world = World(self.scene, arch=current_arch())
        self.world.advance(int(mode.pick(1.5, 1.5, 0.3) * self.world.params.rate))   # cloth lying on the sphere
        self.snap = (self.world.cloth.x.to_numpy(), self.world.cloth.x_prev.to_numpy())
        self.rig = lights_for(self.scene, self.base)
        self.camera = camera_for(self.scene, self.base)
        from clothlab.app.scene.bundled import bundled_material

        self.material = load_material(bundled_material("wool", size=mode.pick(256, 256, 32)))
        self.r = Renderer(dataclasses.replace(self.base))
        from clothlab.app.scene.world_view import bind_world
        bind_world(self.r, self.world)
        self.r.set_material(self.material)

    def restore(self):
        self.world.cloth.x.from_numpy(self.snap[0])
        self.world.cloth.x_prev.from_numpy(self.snap[1])

    def render(self, **kw):
        self.r.settings = dataclasses.replace(self.base, **kw)
        self.r.render(self.camera, self.rig)
        B.ti_sync()

    def still(self, **kw):
        """Image (H, W, 3) and geometry mask at the frozen cloth state."""
        from clothlab.render.raster import EMPTY_KEY

        self.restore()
        self.render(**kw)
        self.render(**kw)
        return self.r.pixels().copy(), (self.r.vis.to_numpy() != EMPTY_KEY).T[::-1]

    def timed(self, configs, rounds):
        """ms per frame of each config (dict of render kwargs). Configs are interleaved round-robin and the
        cloth moves between rounds (an untimed sim step), as in the app: a load spike from other processes
        on the shared machine hits every config alike. Median over rounds."""
        import time

        self.restore()
        for kw in configs.values():
            self.render(**kw)                   # warm-up: JIT, static caches
        ts = {k: [] for k in configs}
        for _ in range(max(rounds, B.MIN_RUNS)):
            self.world.step()
            B.ti_sync()
            for k, kw in configs.items():
                t0 = time.perf_counter()
                self.render(**kw)
                ts[k].append(time.perf_counter() - t0)
        self.restore()
        return {k: 1e3 * float(np.median(v)) for k, v in ts.items()}


def full_redraw_ms(bench, rounds):
    """ms per frame with the camera orbiting (0.02 rad a frame) and the cloth moving, at the defaults: every
    frame re-rasterizes the static scene for the new view and shades every pixel (a full redraw)."""
    import time

    from clothlab.render.settings import RenderSettings

    d = RenderSettings()
    bench.r.settings = dataclasses.replace(bench.base, shadow_size=d.shadow_size, pcf=d.pcf, normal_map=d.normal_map)
    cam0 = bench.camera
    e, t = np.asarray(cam0.eye, float), np.asarray(cam0.target, float)
    v = e - t
    ts = []
    bench.restore()
    for k in range(max(rounds, B.MIN_RUNS) + 2):
        a = 0.02 * (k + 1)
        c, s = np.cos(a), np.sin(a)
        eye = t + np.array([c * v[0] - s * v[2], v[1], s * v[0] + c * v[2]])
        cam = dataclasses.replace(cam0, eye=tuple(eye))
        bench.world.step()
        B.ti_sync()
        t0 = time.perf_counter()
        bench.r.render(cam, bench.rig)
        B.ti_sync()
        if k >= 2:                       # the first frames build the caches' fields
            ts.append(time.perf_counter() - t0)
    bench.restore()
    return 1e3 * float(np.median(ts))


def look_cost(bench, rounds):
    """What the look beyond the thesis costs (hemisphere ambient, translucency, coverage samples at edges,
    docs/rendering.md): ms of the incremental still-camera frame and of the full redraw (orbiting camera) at the
    defaults and with the thesis's model (RenderSettings.thesis), in the same run, rounds interleaved (a load
    spike on the shared machine hits both alike). Incremental: per round and model two frames to build the
    caches, then three timed frames while the cloth moves. Returns the medians (also of the thesis's model with
    the anti-aliasing alone: what each part costs) and the ratios new / thesis."""
    import time

    from clothlab.render.settings import RenderSettings

    d = RenderSettings()
    look = dataclasses.replace(bench.base, shadow_size=d.shadow_size, pcf=d.pcf, normal_map=d.normal_map)
    models = {"thesis": look.thesis(), "thesis_antialiased": dataclasses.replace(look.thesis(), antialias=look.antialias),
              "look": look}
    inc = {k: [] for k in models}
    full = {k: [] for k in models}
    cam0 = bench.camera
    e, t = np.asarray(cam0.eye, float), np.asarray(cam0.target, float)
    v = e - t
    bench.restore()
    n = max(rounds, B.MIN_RUNS)
    for k in range(n + 1):
        for name, st in models.items():
            bench.r.settings = st
            for j in range(5):
                bench.world.step()
                B.ti_sync()
                t0 = time.perf_counter()
                bench.r.render(cam0, bench.rig)
                B.ti_sync()
                if j >= 2 and k > 0:              # round 0 compiles and builds the fields
                    inc[name].append(time.perf_counter() - t0)
        for i, (name, st) in enumerate(models.items()):
            bench.r.settings = st
            a = 0.02 * (2 * k + i + 1)
            c, s = np.cos(a), np.sin(a)
            cam = dataclasses.replace(cam0, eye=tuple(t + np.array([c * v[0] - s * v[2], v[1], s * v[0] + c * v[2]])))
            bench.world.step()
            B.ti_sync()
            t0 = time.perf_counter()
            bench.r.render(cam, bench.rig)
            B.ti_sync()
            if k > 0:
                full[name].append(time.perf_counter() - t0)
    bench.restore()
    med = {f"{kind}_ms": {m: 1e3 * float(np.median(ts[m])) for m in models} for kind, ts in (("incremental", inc),
                                                                                           ("full_redraw", full))}
    med["ratio_incremental"] = med["incremental_ms"]["look"] / med["incremental_ms"]["thesis"]
    med["ratio_full_redraw"] = med["full_redraw_ms"]["look"] / med["full_redraw_ms"]["thesis"]
    return med


def shadow_error(on, off, ref_on, geom):
    """Fraction (%) of receiver pixels whose shadow term s = L_on / L_off differs from the reference by
    more than SHADOW_DIFF. Receivers: geometry pixels with direct light (L_off > 0.02)."""
    lo = _lum(off)
    recv = geom & (lo > 0.02)
    if not recv.any():
        return 0.0
    s = _lum(on)[recv] / lo[recv]
    s_ref = _lum(ref_on)[recv] / lo[recv]
    return 100.0 * float(np.mean(np.abs(s - s_ref) > SHADOW_DIFF))


def choose_defaults(grid):
    """Cheapest (shadow_size, pcf) with normal mapping on whose shadow error <= SHADOW_LIMIT_PCT.
    A passing setting with no bigger map and no more taps than every other passing one does the least work by
    construction, so it wins whatever the clock says (full-redraw timings here scatter by +-20 %, more than
    the difference a map size makes: two runs of the grid ranked 512² and 1024² both ways). Only between
    settings that trade one for the other (a bigger map with fewer taps) do timings decide: within TIE_PCT of
    the fastest they tie, and then the smaller map / fewer taps wins."""
    ok = [g for g in grid if g["normal_map"] and g["shadow_error_pct"] <= SHADOW_LIMIT_PCT]
    if not ok:
        return None
    least = [g for g in ok if all(g["shadow_size"] <= h["shadow_size"] and g["pcf"] <= h["pcf"] for h in ok)]
    if least:
        g, how = least[0], "least work"
    else:
        best = min(g["ms_per_frame"] for g in ok)
        tied = [g for g in ok if g["ms_per_frame"] <= best * (1 + TIE_PCT / 100)]
        g, how = min(tied, key=lambda g: (g["shadow_size"], g["pcf"])), "timings"
    return {"rule": f"cheapest shadow_size x pcf (normal mapping on) with <= {SHADOW_LIMIT_PCT} % of receiver pixels "
                    f"whose shadow differs by > {int(SHADOW_DIFF * 100)} % from the 4096² 16-tap reference: a "
                    f"passing setting with no bigger map and no more taps than any other passing one wins outright; "
                    f"otherwise timings decide (within {TIE_PCT:g} % tie -> smaller map, fewer taps)",
            "decided_by": how, "shadow_size": g["shadow_size"], "pcf": g["pcf"], "normal_map": True,
            "ms_per_frame": g["ms_per_frame"], "shadow_error_pct": g["shadow_error_pct"]}


LOOK_LIMIT = 1.15            # the look's frames may cost at most 15 % more than the thesis's model's


def look_targets(lc):
    return {"look_incremental_le_1.15x_thesis": {"value": lc["ratio_incremental"],
                                                 "met": lc["ratio_incremental"] <= LOOK_LIMIT},
            "look_full_redraw_le_1.15x_thesis": {"value": lc["ratio_full_redraw"],
                                                 "met": lc["ratio_full_redraw"] <= LOOK_LIMIT}}


def run_look(mode, out_dir):
    """`clothlab bench render --only look`: look_cost alone -> DIR/render_look.json and its chart (a full run
    has the same figures in render.json)."""
    b = Bench(mode)
    lc = look_cost(b, mode.pick(15, 9, 5))
    B.log(f"render look vs thesis: incremental x{lc['ratio_incremental']:.3f}, full redraw x{lc['ratio_full_redraw']:.3f}")
    out = {"machine": B.machine_info(), "mode": mode.name,
           "setup": {"scene": SCENE, "cloth": f"{b.res}²", "width": b.base.width, "height": b.base.height,
                     "light": b.base.light},
           "look_cost": lc, "targets": look_targets(lc), "charts": ["render_look_cost.png"]}
    look_chart(lc, out["setup"], out_dir / "render_look_cost.png")
    out["machine"]["load_avg_1min_end"] = B.load_avg()
    B.write_json(out_dir / "render_look.json", out)
    return out


def run(mode, out_dir, only=None):
    from clothlab.render.settings import RenderSettings

    if only == "look":
        return run_look(mode, out_dir)
    b = Bench(mode)
    sizes = mode.pick([512, 1024, 2048, 4096], [512, 2048, 4096], [512, 4096])
    pcfs = mode.pick([1, 9, 16], [1, 16], [1, 16])
    # shadow error at one frozen cloth state: references per normal-map setting
    refs = {}
    for nm in (True, False):
        ref_on, geom = b.still(shadow_size=4096, pcf=16, normal_map=nm)
        off, _ = b.still(shadows=False, normal_map=nm)
        refs[nm] = (ref_on, off, geom)
    d = RenderSettings()
    rounds = mode.pick(15, 7, 5)
    grid = []
    for size in sizes:                      # size outermost: one shadow-map allocation (and JIT) per size
        configs = {(pcf, nm): dict(shadow_size=size, pcf=pcf, normal_map=nm) for pcf in pcfs for nm in (True, False)}
        ms = b.timed(configs, rounds)
        for (pcf, nm), t in ms.items():
            on, _ = b.still(shadow_size=size, pcf=pcf, normal_map=nm)
            ref_on, off, geom = refs[nm]
            err = shadow_error(on, off, ref_on, geom)
            grid.append({"shadow_size": size, "pcf": pcf, "normal_map": nm, "ms_per_frame": t,
                         "shadow_error_pct": err})
            B.log(f"render {size}² pcf {pcf} nm {int(nm)}: {t:.1f} ms, shadow error {err:.2f} %")
    # The app's frame at the defaults: settings constant while the cloth moves, so the renderer's
    # incremental path runs. Timed alone: interleaved configs change the settings every frame, which makes
    # every grid frame a full redraw (as with a moving camera).
    default_ms = b.timed({"default": dict(shadow_size=d.shadow_size, pcf=d.pcf, normal_map=d.normal_map)},
                         rounds)["default"]
    no_shadow = b.timed({"off": dict(shadow_size=d.shadow_size, shadows=False)}, rounds)["off"]
    cmp = full_redraw_vs_ggui(b, mode.pick(7, 5, 3), mode.pick(7, 5, 5))
    full_ms, gg = cmp["full_redraw_ms"], cmp["ggui"]
    B.log(f"render default {default_ms:.1f} ms, GGUI scene.mesh {gg.get('ms_per_frame')} ms")
    out = {"machine": B.machine_info(), "mode": mode.name,
           "setup": {"scene": SCENE, "cloth": f"{b.res}²", "width": b.base.width, "height": b.base.height,
                     "light": b.base.light, "material": "bundled wool (synthesised + fitted)",
                     "colliders": "sphere + 256² height-map terrain", "reference": "shadow_size 4096, pcf 16",
                     "shadow_diff": SHADOW_DIFF},
           "grid": grid, "no_shadows_ms": no_shadow,
           "default": {"shadow_size": d.shadow_size, "pcf": d.pcf, "normal_map": d.normal_map, "ms_per_frame": default_ms},
           "ggui": gg}
    out["full_redraw_ms"] = full_ms
    lc = look_cost(b, rounds)
    out["look_cost"] = lc
    B.log(f"render look vs thesis: incremental x{lc['ratio_incremental']:.3f}, full redraw x{lc['ratio_full_redraw']:.3f}")
    t = {"render_default_le_16.7ms": {"value": default_ms, "met": default_ms <= 16.7}, **look_targets(lc)}
    if gg.get("ms_per_frame"):
        r = default_ms / gg["ms_per_frame"]
        out["ratio_default_over_ggui"] = r
        t["render_default_le_0.75x_ggui"] = {"value": r, "met": r <= 0.75}
        rf = cmp["ratio_full_redraw_over_ggui"]          # the median of interleaved rounds' ratios
        out["ratio_full_redraw_over_ggui"] = rf
        out["full_redraw_rounds"] = cmp["rounds"]
        t["full_redraw_le_0.3x_ggui"] = {"value": rf, "met": rf <= 0.3}
    out["targets"] = t
    out["defaults"] = choose_defaults(grid)
    chart(out, out_dir / "render_speed_shadow_error.png")
    look_chart(lc, out["setup"], out_dir / "render_look_cost.png")
    out["charts"] = ["render_speed_shadow_error.png", "render_look_cost.png"]
    out["machine"]["load_avg_1min_end"] = B.load_avg()
    B.write_json(out_dir / "render.json", out)
    if out["defaults"]:
        B.merge_defaults(out_dir, "render", out["defaults"])
    return out


def chart(out, path):
    fig, ax = B.new_figure(size=(7.0, 4.6))
    a = ax[0, 0]
    mk = {1: "o", 9: "s", 16: "^"}
    sizes = sorted({g["shadow_size"] for g in out["grid"]})
    for g in out["grid"]:
        a.plot(g["ms_per_frame"], max(g["shadow_error_pct"], 1e-3), mk[g["pcf"]], color=f"C{sizes.index(g['shadow_size'])}",
               mfc=None if g["normal_map"] else "none", ms=7)
    for i, s in enumerate(sizes):
        a.plot([], [], "o", color=f"C{i}", label=f"shadow map {s}²")
    for p, m in mk.items():
        a.plot([], [], m, color="k", label=f"PCF {p}")
    a.plot([], [], "o", color="k", mfc="none", label="normal map off (hollow)")
    a.axhline(SHADOW_LIMIT_PCT, color="grey", ls="--", lw=0.8)
    a.axvline(16.7, color="grey", ls=":", lw=0.8, label="16.7 ms (60 Hz)")
    if out["ggui"].get("ms_per_frame"):
        a.axvline(out["ggui"]["ms_per_frame"], color="C3", ls="-.", lw=1.0, label="GGUI scene.mesh (Lambert)")
    dflt = out["default"]
    a.plot([dflt["ms_per_frame"]], [SHADOW_LIMIT_PCT * 0.5], "*", color="k", ms=12, label="code default (x only)")
    a.set_xscale("log")
    a.set_yscale("log")
    a.set_xlabel(f"ms per frame ({out['setup']['width']}x{out['setup']['height']})")
    a.set_ylabel("% receiver pixels whose shadow differs from the reference")
    a.grid(True, which="both", alpha=0.3)
    a.legend(fontsize=7, ncol=2)
    B.save_chart(fig, path)


def look_chart(lc, setup, path):
    """ms per frame of the thesis's model, the thesis's with the anti-aliasing, and the defaults, for the
    incremental and the full-redraw frame, each titled with its ratio defaults / thesis against LOOK_LIMIT."""
    fig, ax = B.new_figure(ncols=2, size=(4.6, 3.6))
    names = {"thesis": "thesis (eq. 2.10)", "thesis_antialiased": "thesis + anti-aliasing", "look": "defaults (look)"}
    for a, kind, ratio, label in ((ax[0, 0], "incremental_ms", "ratio_incremental", "incremental (still camera)"),
                                  (ax[0, 1], "full_redraw_ms", "ratio_full_redraw", "full redraw (orbiting camera)")):
        ms = lc[kind]
        a.bar(range(len(names)), [ms[k] for k in names], color=["C7", "C0", "C3"])
        a.set_xticks(range(len(names)), list(names.values()), fontsize=7)
        a.axhline(ms["thesis"] * LOOK_LIMIT, color="grey", ls="--", lw=0.8, label=f"{LOOK_LIMIT:g} x thesis")
        r = lc[ratio]
        a.set_title(f"{label}: {ratio} = {r:.3f} ({'met' if r <= LOOK_LIMIT else 'NOT met'})", fontsize=8)
        a.set_ylabel(f"ms per frame ({setup['width']}x{setup['height']}, median)")
        a.legend(fontsize=7)
    B.save_chart(fig, path)
