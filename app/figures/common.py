"""What every figure recipe shares: the `Figure` record, the sizes, and `FigureMaker`'s plumbing.

One Renderer is shared by all render figures (its kernels are compiled once); variants of a scene
reuse one World through set_params/reset; fitted materials come from app.scene.bundled's cache. The
recipes themselves live in ch2.py, ch3.py and ch4.py, one module per thesis chapter.
"""
import dataclasses
import shutil
import zipfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from clothlab.app.errors import UserError


@dataclass
class Figure:
    key: str                 # "2.7"
    title: str
    caption: str
    panels: list = field(default_factory=list)   # [(label, file name in DIR)]
    table: str = ""          # markdown (tables 4.1-4.3)
    data: dict = field(default_factory=dict)     # the numbers the charts and tables were drawn from


@dataclass
class Sizes:
    width: int
    height: int
    res: int                 # cloth particles per side
    shadow: int
    fit_size: int            # texels of the synthetic materials behind every chapter-4 figure and table


QUICK = Sizes(256, 160, 24, 512, 32)
FULL = Sizes(640, 400, 40, 2048, 128)


def draw_label(path, text):
    """Write `text` into the top-left corner of the PNG at `path` (white on a dark box), so the picture
    says what it shows wherever it is viewed."""
    from PIL import Image, ImageDraw, ImageFont

    img = Image.open(path).convert("RGB")
    d = ImageDraw.Draw(img)
    size = max(10, img.height // 14)
    try:
        font = ImageFont.load_default(size=size)
    except TypeError:                      # Pillow < 10.1: the fixed bitmap font
        font = ImageFont.load_default()
    x0, y0, x1, y1 = d.textbbox((4, 3), text, font=font)
    d.rectangle((x0 - 3, y0 - 2, x1 + 3, y1 + 2), fill=(20, 20, 24))
    d.text((4, 3), text, fill=(255, 255, 255), font=font)
    img.save(path)


class FigureMaker:
    """Worlds, the renderer and fitted materials for the recipes; writes images into `out`."""

    def __init__(self, out: Path, quick: bool, log=print):
        from clothlab.app.taichi_tuning.tiinit import current_arch, init_taichi, is_initialised

        if not is_initialised():
            init_taichi("cpu")
        self.arch = current_arch()
        self.out = Path(out)
        self.sz = QUICK if quick else FULL
        self.quick = quick
        self.log = log
        self._renderer = None
        self._worlds = {}
        self._fits = {}

    @property
    def renderer(self):
        if self._renderer is None:
            from clothlab.render.renderer import Renderer
            from clothlab.render.settings import RenderSettings

            self._renderer = Renderer(RenderSettings(width=self.sz.width, height=self.sz.height,
                                                     shadow_size=self.sz.shadow))
        return self._renderer

    def sandbox(self, scene_name, material="plain", lights_fn=None, camera=None, scene=None, **sim):
        """A Sandbox on a (cached) World of the scene, sharing the one renderer; the world is reset. scene: a
        Scene made here (e.g. a bundled one with other colliders) instead of loading `scene_name`."""
        from clothlab.app.sandbox.actions import Sandbox
        from clothlab.app.sandbox.setup import camera_for
        from clothlab.app.scene.scene_file import load_scene
        from clothlab.app.scene.scene_render import lights_for
        from clothlab.app.scene.world_view import bind_world
        from clothlab.sim.world import World

        if scene_name not in self._worlds:
            scene = scene or load_scene(scene_name, res=self.sz.res)
            self._worlds[scene_name] = (scene, World(scene, arch=self.arch))
        scene, world = self._worlds[scene_name]
        base = dataclasses.asdict(scene.params)
        base.update(sim)
        world.set_params(**{k: base[k] for k in ("solver", "iterations", "substeps", "bend_distance", "extra_ring",
                                                  "wind_strength", "wind_direction", "tear_threshold", "tethers",
                                                  "direct_chains")})
        world.release()
        world.reset()
        world.set_pins(scene.pin_ids())
        r = self.renderer
        r.settings = dataclasses.replace(r.settings, shadows=True, pcf=16, normal_map=True, light="all",
                                         time_of_day=15.0)
        bind_world(r, world)
        sb = Sandbox(scene, world, r, camera or camera_for(scene, r.settings), lights_fn=lights_fn or lights_for)
        sb.set("material", str(material))
        return sb

    def settled_drape(self, material="plain", seconds=2.0, camera=None, **sim):
        sb = self.sandbox("drape", material, camera=camera, **sim)
        sb.advance(int(round(seconds * sb.rate)))
        return sb

    @staticmethod
    def close_camera():
        from clothlab.render.camera import Camera

        return Camera((0.0, 1.55, 1.25), (0.0, 0.95, 0.1), fov_deg=40.0)

    def shot(self, sb, name, label=None, **settings):
        """Change the sandbox's panel values (shadows, pcf, normal_map, light, time_of_day), render, save DIR/name
        with `label` drawn into its corner."""
        for k, v in settings.items():
            sb.set(k, v, where="figures")
        sb.render()
        sb.renderer.save_png(self.out / name)
        if label:
            draw_label(self.out / name, label)
        return name

    def chart(self, name, draw, size=(5.2, 3.4)):
        """A matplotlib chart drawn by draw(fig, ax), saved as DIR/name."""
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, ax = plt.subplots(figsize=size)
        draw(fig, ax)
        fig.tight_layout()
        fig.savefig(self.out / name, dpi=100)
        plt.close(fig)
        return name

    def copy(self, src, name):
        shutil.copyfile(src, self.out / name)
        return name

    # ------------------------------------------------------------------ fitted materials
    def fitted(self, material, size, figures=False):
        """Fit folder of a bundled synthetic material (the synth zip comes from app.scene.bundled's cache)."""
        key = (material, size, figures)
        if key in self._fits:
            return self._fits[key]
        from clothlab.app.scene.bundled import bundled_material

        d = bundled_material(material, size=size)
        if figures and not (d / "fig_reconstruction.png").is_file():
            # the cached fit was written without its figures: fit the same synthetic stack again, with them
            d = self.fit_with_figures(d, material, size)
        self._fits[key] = d
        return d

    def wool_fit(self):
        """The one wool fit (with its figures) behind every chapter-4 figure and table and fig. 2.9."""
        return self.fitted("wool", self.sz.fit_size, figures=True)

    def fit_with_figures(self, bundled_dir, material, size):
        from clothlab.fit.loader import load_stack
        from clothlab.fit.pipeline import FitParams, fit_stack
        from clothlab.fit.report import write_output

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

    def frontal_sample(self, material, name):
        """The frontal sample (light and view at theta 0) of a bundled material's synthetic stack (the one its
        fits read), as DIR/name."""
        from PIL import Image

        from clothlab.app.scene.bundled import bundled_material

        zips = sorted((bundled_material(material, size=self.sz.fit_size).parent / "synth").glob("*.zip"))
        if not zips:
            return None
        with zipfile.ZipFile(zips[0]) as z:
            names = sorted(n for n in z.namelist() if n.lower().endswith((".jpg", ".png")))
            front = [n for n in names if "tl000" in n.replace(" ", "").replace("_", "") and
                     "tv000" in n.replace(" ", "").replace("_", "")] or names
            with z.open(front[0]) as f:
                Image.open(f).convert("RGB").save(self.out / name)
        return name
