"""Where the bundled assets are: the one place that locates them.

`assets/` (scenes, height maps, masks, gobos, defaults.json) ships inside the wheel as the package
`assets`, so `importlib.resources` finds it whether clothlab runs from a checkout, an editable
install or an installed wheel, from any working directory.
"""
from importlib.resources import files
from pathlib import Path

ASSETS = Path(str(files("clothlab.assets")))
SCENES_DIR = ASSETS / "scenes"


def asset_path(relative) -> Path:
    """A path inside the bundled assets (it need not exist)."""
    return ASSETS / relative
