"""One default look: `clothlab render` draws the bundled fitted wool (as the window and the demo do), so
turning normal mapping off visibly changes the default render, while `--material plain` (a flat normal
map) gives the same picture with and without it.

One render run holds all four pictures (one Renderer, compiled once): an input script pauses the
simulation at t = 0, then switches normal mapping off, the material to plain, normal mapping on, off."""
import json

import numpy as np
from PIL import Image

EVENTS = [{"t": 0.0, "set": {"paused": True}},                            # frame k is drawn at t = (k + 1)/30
          {"t": 0.05, "set": {"normal_map": False}},                      # frame 1: the default, no normal map
          {"t": 0.085, "set": {"material": "plain", "normal_map": True}},  # frame 2: plain, normal mapped
          {"t": 0.115, "set": {"normal_map": False}}]                     # frame 3: plain, no normal map


def test_default_render_is_the_fitted_wool_and_normal_mapping_shows(tmp_path):
    from clothlab.app.scene.bundled import default_material
    from clothlab.app.commands.cli import main
    from clothlab.app.scene.view import material_for
    from clothlab.app.scene.scene_file import load_scene

    m = material_for(load_scene("drape"), None)                 # what `render` loads without --material
    assert m.source and str(default_material()) in str(m.source), m.source
    assert m.normal is not None and np.abs(m.normal[..., :2]).mean() > 0.02   # a real (not flat) normal map

    script = tmp_path / "look.json"
    script.write_text(json.dumps({"events": EVENTS}))
    out = tmp_path / "frames"
    assert main(["render", "--scene", "drape", "--frames", "4", "--width", "160", "--height", "90",
                 "--shadow-size", "256", "--time-of-day", "10", "--light", "sun", "--script", str(script),
                 "--out", f"{out}/"]) == 0
    wool_nm, wool_flat, plain_nm, plain_flat = (np.asarray(Image.open(out / f"frame_{k:05d}.png").convert("RGB"),
                                                           float) for k in range(4))
    cloth = np.abs(wool_nm - plain_nm).max(-1) > 2.0       # the cloth's pixels: where the material shows
    assert cloth.mean() > 0.02, f"the cloth covers only {cloth.mean():.1%} of the picture"
    changed = np.abs(wool_nm - wool_flat).max(-1)[cloth]
    assert (changed > 8).mean() > 0.3 and changed.mean() > 8, \
        f"normal mapping changes {(changed > 8).mean():.0%} of the cloth's pixels, by {changed.mean():.1f} / 255"
    assert np.abs(wool_nm - wool_flat).max(-1)[~cloth].max() <= 2.0   # and nothing else
    assert np.abs(plain_nm - plain_flat).max() <= 2.0        # plain: nothing for the normal map to change
