"""`clothlab figures --quick` writes every figure it lists in index.md, each with its caption."""
import re

import numpy as np
from PIL import Image

REQUIRED = ["2.7", "2.9", "2.12", "2.14", "2.3", "3.6", "3.7", "3.8", "3.A", "3.B", "3.C", "3.D", "4.7", "4.9/4.13/4.17",
            "4.10", "4.14/4.15", "4.16", "4.11"]


def test_figures_quick_writes_every_listed_figure(run_cli, tmp_path):
    out = tmp_path / "figs"
    r = run_cli("figures", "--quick", "--out", out, timeout=900)
    assert r.returncode == 0, r.stderr[-3000:]
    index = (out / "index.md").read_text()
    heads = re.findall(r"^## (.+?) — ", index, flags=re.M)
    for key in REQUIRED:
        assert f"Fig. {key}" in heads, f"fig. {key} missing from index.md"
    assert any(h.startswith("Tables 4.1-4.3") for h in heads)
    # tables 4.1-4.3 as markdown: exponents n=1..1024 and the five materials
    for needle in ("| n=1 |", "n=1024", "| wool |", "| granite |", "θ=0"):
        assert needle in index, needle
    # every section has an image row and an italic caption citing an equation or a figure
    sections = re.split(r"^## ", index, flags=re.M)[1:]
    for sec in sections:
        assert re.search(r"^\*.+(eq\.|fig\.).+\*$", sec, flags=re.M), sec[:80]
    images = re.findall(r"!\[[^\]]*\]\(([^)]+)\)", index)
    assert len(images) >= 40
    for name in ("fig4_7_sample.png", "fig3_solvers.png", "fig3_stability.png", "table4_1_sweep.png",
                 "fig3_collisions_clearance.png", "fig3_collisions_box.png"):
        assert name in images, name
    for name in images:
        p = out / name
        assert p.is_file(), name
        a = np.asarray(Image.open(p).convert("RGB"), float)
        assert a.shape[0] >= 16 and a.shape[1] >= 16 and a.std() > 2.0, f"{name} is blank"
    # figure pairs that must differ: the toggles really change the picture
    def img(n):
        return np.asarray(Image.open(out / n).convert("RGB"), float)
    assert np.abs(img("fig2_12_off.png") - img("fig2_12_pcf16.png")).mean() > 1.0
    assert np.abs(img("fig2_14_no_holes.png") - img("fig2_14_holes.png")).mean() > 0.5
    assert np.abs(img("fig2_7_ambient.png") - img("fig2_7_diffuse.png")).mean() > 2.0
    assert not list(tmp_path.glob(".figs.*"))      # no temporaries left beside the output
    # the sweep chart and table 4.1 name the same best exponents (one fit, one definition of best)
    import json

    data = json.loads((out / "figures.json").read_text())["tables 4.1-4.3"]
    assert data["chart"]["best_n"] == data["table"]["best_n"]
    for v, n in data["chart"]["best_n"].items():
        assert re.search(rf"^\| {v} \(eq\. 4\.\d+\) \|.*\| {n} \|$", index, flags=re.M), (v, n)


# ---- recipes run in-process at the smallest sizes: the numbers each figure was drawn from (Figure.data)
import pytest  # noqa: E402

TINY = dict(width=96, height=64, res=12, shadow=256, fit_size=16)


@pytest.fixture(scope="module")
def tiny_maker(tmp_path_factory):
    from clothlab.app.figures import FigureMaker
    from clothlab.app.figures.common import Sizes

    fm = FigureMaker(tmp_path_factory.mktemp("figs"), quick=True, log=lambda m: None)
    fm.sz = Sizes(**TINY)
    return fm


def table_rows(md, title):
    """Rows (lists of cells) of the markdown table that follows the bold `title` in `md`."""
    block = md.split(f"**{title}**", 1)[1].split("\n\n", 2)[1]
    return [[c.strip() for c in ln.strip("|").split("|")] for ln in block.splitlines()[2:]]


def test_sweep_chart_and_tables_name_the_same_best_exponent(tiny_maker):
    from clothlab.app.figures import ch4
    from clothlab.app.figures import write_index

    fm = tiny_maker
    fig = ch4.tables_4_1_to_4_3(fm)
    chart = fig.data["chart"]
    # the chart's best n is where its own plotted curve is least
    for v in ("thesis", "improved"):
        assert chart["best_n"][v] == chart["n"][int(np.argmin(chart[v]))]
    # index.md's table 4.1 names the same best n, and its table 4.2 totals are the chart's minima
    write_index(fm.out, [fig], quick=True)
    index = (fm.out / "index.md").read_text()
    t41 = {r[0].split(" ")[0]: int(r[-1]) for r in table_rows(index, "Table 4.1")}
    assert t41 == chart["best_n"]
    t42 = {r[0]: float(r[1]) for r in table_rows(index, "Table 4.2")}
    for v in ("thesis", "improved"):
        assert t42[v] == pytest.approx(min(chart[v]), abs=6e-5)
        # the curve dips below the no-specular line exactly where table 4.2 says specular helps
        assert (min(chart[v]) < chart["none"]) == (t42[v] < t42["none"])
    assert t42["none"] == pytest.approx(chart["none"], abs=6e-5)
    # table 4.3's wool row is the same fit
    wool = next(r for r in table_rows(index, "Table 4.3") if r[0] == "wool")
    assert f"(n={chart['best_n']['thesis']})" in wool[2] and f"(n={chart['best_n']['improved']})" in wool[3]
    # the data written beside index.md is what the chart was drawn from
    import json

    saved = json.loads((fm.out / "figures.json").read_text())[fig.key]["chart"]
    assert saved["best_n"] == chart["best_n"]
    assert (fm.out / fig.panels[0][1]).is_file()


def test_more_passes_per_step_less_stretch_for_every_solver(tiny_maker):
    from clothlab.app.figures import ch3_solvers

    fig = ch3_solvers.fig_3_solvers(tiny_maker, passes=(1, 8), seconds=0.6)
    st = fig.data["stretch_mean_pct"]
    assert set(st) >= {"gauss-seidel", "gauss-seidel-chains", "jacobi", "xpbd"}
    for solver, (one, eight) in st.items():
        assert eight < 0.7 * one, (solver, one, eight)
    # Jacobi averages its corrections: at one pass it leaves more stretch than Gauss-Seidel
    assert st["jacobi"][0] > st["gauss-seidel"][0]


def test_explicit_euler_stable_step_falls_with_stiffness_verlet_stable_throughout(tiny_maker):
    from clothlab.app.figures import ch3_solvers

    fig = ch3_solvers.fig_3_stability(tiny_maker, seconds=0.2, n_k=3, n_dt=5)
    d = fig.data
    found = [b for b in d["max_stable_dt"] if b is not None]
    assert d["max_stable_dt"][0] is not None                  # soft springs: some step is stable
    assert found == sorted(found, reverse=True)               # stiffer springs: a smaller largest stable step
    for b, bound in zip(d["max_stable_dt"], d["bound_dt"]):
        if b is not None:
            assert b <= 2.0 * bound, (b, bound)               # never far past the linear bound 2 sqrt(m/k_eff)
    assert all(d["verlet_stable"])                            # constraints: stable at every step tried
    stiff = [b for k, b in zip(d["spring_k"], d["max_stable_dt"]) if k >= 1000.0]
    assert stiff and all(b is None or max(d["verlet_dt"]) > 10 * b for b in stiff)   # stiff springs: tiny steps


def test_iteration_pictures_are_labelled_and_stretch_falls(tiny_maker):
    from PIL import Image

    from clothlab.app.figures import ch3_solvers

    fm = tiny_maker
    fig = ch3_solvers.fig_3_iterations(fm, counts=(1, 16), seconds=1.0)
    one, sixteen = fig.data["stretch_mean_pct"]
    assert sixteen < 0.7 * one
    a, b = (np.asarray(Image.open(fm.out / p).convert("RGB"), float) for _, p in fig.panels)
    assert np.abs(a - b).mean() > 0.5                         # the drapes differ
    for img in (a, b):                                        # the label: white text on a dark box, top left
        corner = img[: img.shape[0] // 4, : img.shape[1] // 2]
        assert (corner.min(axis=-1) > 240).any() and (corner.max(axis=-1) < 30).mean() > 0.1


def test_draw_label_writes_into_the_corner_only(tmp_path):
    from PIL import Image

    from clothlab.app.figures.common import draw_label

    p = tmp_path / "x.png"
    Image.new("RGB", (200, 120), (120, 160, 200)).save(p)
    draw_label(p, "16 iterations")
    a = np.asarray(Image.open(p).convert("RGB"), int)
    assert (a[:30, :100] != (120, 160, 200)).any()
    assert (a[60:, :] == (120, 160, 200)).all() and (a[:, 150:] == (120, 160, 200)).all()


def test_clearance_is_the_distance_to_the_nearest_collider_surface():
    from clothlab.app.figures.ch3_collisions import clearance
    from clothlab.sim.colliders import Box, Plane, Sphere

    cols = [Plane(0.0), Sphere((0.0, 1.0, 0.0), 0.5), Box((2.0, 0.0, 0.0), (3.0, 1.0, 1.0))]
    pts = [(0.0, 1.7, 0.0),      # 0.2 above the sphere (1.7 above the ground)
           (0.0, 1.0, 0.3),      # inside the sphere, 0.2 from its surface
           (1.5, 0.5, 0.5),      # 0.5 left of the box, 0.5 above the ground
           (2.5, 0.9, 0.5),      # inside the box, 0.1 below its top
           (4.0, 3.0, 2.0),      # off the box's corner (1, 2, 1) away; 3 above the ground
           (6.0, 0.02, 6.0)]     # just above the ground
    assert clearance(pts, cols) == pytest.approx([0.2, -0.2, 0.5, -0.1, min(3.0, np.sqrt(6.0)), 0.02])


def test_collisions_figure_holds_contacts_on_the_tolerance_shell_and_quads_sag_as_predicted(tiny_maker):
    from PIL import Image

    from clothlab.app.figures import ch3_collisions

    fm = tiny_maker
    fig = ch3_collisions.fig_3_collisions(fm)
    assert set(fig.data) == {"sphere", "sphere + terrain", "box"}
    for name, v in fig.data.items():
        # the projection is the last move of each pass: no particle inside the tolerance shell, some on it
        assert v["min_particle_clearance_m"] >= v["tolerance_m"] - 1e-5, name
        assert 0 < v["contact_particles"] < v["particles"], name
    sph = fig.data["sphere"]
    predicted = ch3_collisions.sphere_quad_clearance(sph["tolerance_m"], sph["rest_spacing_m"])
    assert sph["min_quad_centre_clearance_m"] == pytest.approx(predicted, abs=1e-3)    # the sag of a face
    assert fig.data["box"]["min_quad_centre_clearance_m"] < 0                             # past the box's edge
    assert f"{1e3 * predicted:.1f} mm" in fig.caption and "eq. 3.7" in fig.caption
    for (label, name), v in zip(fig.panels, fig.data.values()):
        img = np.asarray(Image.open(fm.out / name).convert("RGB"), int)
        assert f"{v['contact_particles']} particles in contact" in label
        marks = (np.abs(img - ch3_collisions.MARK).max(-1) == 0).sum()
        assert marks >= 9                                        # the contacts drawn (3×3 dots, some overlap)
        corner = img[: img.shape[0] // 4, : img.shape[1] // 2]
        assert (corner.min(axis=-1) > 240).any() and (corner.max(axis=-1) < 30).mean() > 0.1     # the label
    assert fig.panels[-1][1] == "fig3_collisions_clearance.png" and (fm.out / fig.panels[-1][1]).is_file()
