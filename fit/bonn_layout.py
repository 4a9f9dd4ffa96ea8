"""Is the chosen view of a Bonn-layout stack complete? A view that lacks light directions is refused.

The layout's light directions: Bonn's 81 (fit.synth.bonn_angles) when every light angle in the file is one of
them, else every (tl, pl) that occurs in any view of the file. A view holding fewer is a partial download or an
export that lost files: fitting it anyway fits a different, thinner light set without a word (5 lights pass every
per-texel check on a flat texel and report a tiny deviation). `--allow-partial` fits it anyway.
"""
from .errors import FitError


def layout_lights(parsed):
    """-> (set of (tl, pl) of the layout, its name) for [(tl, pl, tv, pv, entry)]."""
    from .synth import bonn_angles

    bonn = {(int(t), int(p)) for t, p in bonn_angles()}
    seen = {(int(p[0]), int(p[1])) for p in parsed}
    if seen <= bonn:
        return bonn, "Bonn UBO2003 layout"
    return seen, "light directions of the file's views"


def check_full_view(parsed, stack, where):
    """Refuse (FitError naming `where`) a view of a Bonn capture that lacks some of its layout's light
    directions (parsed: the file names' angles); --allow-partial skips this check."""
    layout, name = layout_lights(parsed)
    tv, pv = stack.view
    have = {(int(round(t)), int(round(p))) for t, p in zip(stack.theta, stack.phi)}
    if len(have & layout) < len(layout):
        raise FitError(f"{where}: {len(have & layout)} of {len(layout)} light directions of view tv{tv:03d} "
                        f"pv{pv:03d} ({name}); the others are missing from the file: pass --allow-partial to fit "
                        "the view anyway")
