"""The thesis's figures, regenerated from the running code (`clothlab figures --out DIR [--quick]`).

Every figure is made by the real simulator, renderer and fit — nothing is drawn by hand — and
carries a caption naming what it shows and which equation it demonstrates. DIR/index.md collects
them with the images side by side. The recipes are grouped by thesis chapter (ch2.py rendering,
ch3.py simulation, ch3_solvers.py the solvers, iterations and explicit Euler against Verlet, ch3_collisions.py
contacts and clearance on sphere, terrain and box, ch4.py fitting); every recipe returns its Figure with the numbers its charts and tables were drawn from
(Figure.data); common.py holds the shared plumbing (`FigureMaker`).
"""
import json
import shutil
from pathlib import Path

from clothlab.app.figures import ch2
from clothlab.app.figures import ch3
from clothlab.app.figures import ch3_collisions
from clothlab.app.figures import ch3_solvers
from clothlab.app.figures import ch4
from clothlab.app.figures.common import Figure, FigureMaker

RECIPES = ch2.FIGURES + ch3.FIGURES + ch3_solvers.FIGURES + ch3_collisions.FIGURES + ch4.FIGURES   # index.md's order

__all__ = ["Figure", "FigureMaker", "RECIPES", "build_all", "make_figures", "write_index"]


def build_all(fm):
    """Run every recipe with one FigureMaker; -> [Figure]."""
    figs = []
    for fn in RECIPES:
        fm.log(f"figures: {fn.__name__.replace('_', ' ', 1).replace('_', '.')}")
        r = fn(fm)
        figs += r if isinstance(r, list) else [r]
    return figs


def write_index(out: Path, figs, quick):
    lines = ["# clothlab — the thesis's figures, regenerated", "",
             f"Made by `clothlab figures{' --quick' if quick else ''}` from the running simulator, renderer and fit. "
             "Equation and figure numbers are the thesis's; docs/theory.md writes out every equation cited.", ""]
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
    # the numbers behind the charts and tables, per figure key (what the tests compare)
    (out / "figures.json").write_text(json.dumps({f.key: f.data for f in figs if f.data}, indent=1))


def make_figures(out, quick=False, log=print):
    """Build every figure into a temporary folder beside `out`; it replaces `out` as a whole when complete
    (where the folder rule of app/offscreen/out_rule.py lets it)."""
    from clothlab.app.offscreen.atomic import atomic_dir, check_out_place
    from clothlab.app.offscreen.out_rule import cache_input

    out = Path(check_out_place(out, "--out", "dir", inputs=cache_input()))
    with atomic_dir(out) as tmp:
        figs = build_all(FigureMaker(tmp, quick, log))
        write_index(tmp, figs, quick)
        for d in tmp.glob("fit_*"):        # fit folders re-made for their figures: only the copies are kept
            shutil.rmtree(d)
    return out / "index.md", figs
