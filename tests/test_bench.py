"""Benchmarks: the peer cloth update is the same in every implementation, the analytic explicit bound,
the defaults rules, the shadow-error measure, and the JSON contract of `clothlab bench sim`."""
import json

import numpy as np
import pytest

from clothlab.app.bench.render import part as R
from clothlab.app.bench.sim import part as S
from clothlab.app.bench.peers import warp_cloth_setup as P


def _run(cloth, frames):
    for _ in range(frames):
        x = cloth.frame()
    return x


# lane layout: 2 blocks with 6 absent lanes / 3 blocks with 5; both modes (one launch per frame / per substep)
@pytest.mark.parametrize("dim,serial", [(10, True), (19, False)])
def test_peer_taichi_equals_numpy_and_pins_hold(dim, serial):
    x0, _, w = P.initial_state(dim)
    xt = _run(P.TaichiCloth(dim, serial=serial), 4)
    xn = _run(P.NumpyCloth(dim), 4)
    assert np.abs(xt - xn).max() < 1e-4                    # same update, f32 summation order aside
    pinned = w == 0
    assert pinned.sum() == 2 and pinned[0, 0] and pinned[dim - 1, 0]
    np.testing.assert_array_equal(xt[pinned], x0[pinned])  # kinematic corners stay exactly put
    assert xt[~pinned][:, 1].mean() < -0.01                # the rest falls under gravity (~g t²/2 = 2 cm)


def test_peer_plan_picks_a_mode_and_starts_from_rest():
    a = P.TaichiCloth(12)
    xa = a.frame()                                   # plans first (times both modes), then the real first frame
    assert a.serial in (True, False) and set(a.plan_ms) == {"serial", "parallel"}
    xb = P.TaichiCloth(12, serial=not a.serial).frame()
    np.testing.assert_allclose(xa, xb, atol=1e-6)    # the plan's frames left no trace; both modes agree


def test_peer_free_fall_is_semi_implicit_euler():
    """No spring is stretched by a rigid translation: a grid without pins falls exactly as
    semi-implicit Euler predicts, y_n = -g h^2 n(n+1)/2 after n substeps of size h."""
    c = P.NumpyCloth(6)
    c.w[:] = 1.0 / P.MASS
    c.g[:] = np.array([0.0, P.GRAVITY, 0.0], np.float32)
    x = c.frame()
    n, h = P.SUBSTEPS, 1.0 / P.FPS / P.SUBSTEPS
    np.testing.assert_allclose(x[..., 1], P.GRAVITY * h * h * n * (n + 1) / 2, rtol=1e-4, atol=1e-6)


def test_peer_warp_matches_when_installed():
    pytest.importorskip("warp")
    from clothlab.app.bench.peers.warp_cpu import WarpCloth

    xt = _run(P.TaichiCloth(8), 3)
    xw = _run(WarpCloth(8), 3)
    assert np.abs(xt - xw).max() < 1e-4


def test_spring_count_matches_stencil():
    # 6 one-sided offsets of the 12-link stencil on a d x d grid (Warp's spring list)
    d = 5
    assert P.spring_count(d) == 2 * d * (d - 1) + 2 * (d - 1) ** 2 + 2 * d * (d - 2)


def test_k_eff_is_the_largest_lattice_eigenvalue():
    """Closed form check: the stiffness matrix of a periodic 16 x 16 lattice of the 12-link stencil
    (springs at rest, in-plane) has plane-wave modes at q = 2 pi m / 16; k_eff is the supremum over all q,
    so it bounds every lattice eigenvalue and exceeds the 16-lattice's largest by < 2 %."""
    n, k = 16, 3.0
    K = np.zeros((2 * n * n, 2 * n * n))
    for i in range(n):
        for j in range(n):
            for a, b in [(1, 0), (0, 1), (1, 1), (1, -1), (2, 0), (0, 2)]:
                p, q = i * n + j, ((i + a) % n) * n + (j + b) % n
                d = np.array([a, b]) / np.hypot(a, b)
                blk = k * np.outer(d, d)
                for (r, c), sgn in (((p, p), 1), ((q, q), 1), ((p, q), -1), ((q, p), -1)):
                    K[2 * r:2 * r + 2, 2 * c:2 * c + 2] += sgn * blk
    lam = np.linalg.eigvalsh(K).max()
    assert lam - 1e-9 <= S.k_eff(k) <= 1.02 * lam
    m = 0.2
    assert S.explicit_bound_dt(k, m) == pytest.approx(2 * np.sqrt(m / lam), rel=0.01)


def _acc(points):
    """A speed_accuracy record with one scene/res and the given {method: [(level, stretch %, ms per sim s)]}."""
    curves = {}
    for method, pts in points.items():
        key = "substeps" if method == "xpbd" else "iterations"
        curves[method] = [{key: lv, "stretch_mean_pct": s, "ms_per_sim_s": ms, "finite": True} for lv, s, ms in pts]
    return {"levels": [1, 2, 4, 8], "seconds": 1.0, "results": {"drape": {"64": {"curves": curves}}}}


def test_sim_defaults_rule_cheapest_passing_setting():
    gs = [(1, 3.0, 50), (2, 1.2, 100), (4, 0.8, 200), (8, 0.3, 400)]
    jac = [(1, 9.0, 40), (2, 5.0, 80), (4, 2.0, 160), (8, 1.5, 320)]
    xp = [(1, 3.0, 60), (2, 0.9, 130), (4, 0.2, 260), (8, 0.1, 520)]
    d = S.choose_defaults(_acc({"gauss-seidel": gs, "jacobi": jac, "xpbd": xp}))
    assert (d["solver"], d["substeps"]) == ("xpbd", 2)            # 130 ms beats gauss-seidel 4 (200 ms)
    assert [c["solver"] for c in d["candidates"]] == ["gauss-seidel", "xpbd"]   # jacobi never reaches 1 %
    gs[2] = (4, 0.8, 125)                                          # within 10 %: tie -> fewer passes (xpbd 2)
    d = S.choose_defaults(_acc({"gauss-seidel": gs, "jacobi": jac, "xpbd": xp}))
    assert (d["solver"], d["substeps"]) == ("xpbd", 2)
    gs[2] = (4, 0.8, 100)                                          # clearly cheaper -> gauss-seidel 4
    d = S.choose_defaults(_acc({"gauss-seidel": gs, "jacobi": jac, "xpbd": xp}))
    assert (d["solver"], d["iterations"]) == ("gauss-seidel", 4)


def test_shadow_error_counts_receivers_that_differ():
    H, W = 4, 5
    off = np.full((H, W, 3), 0.8, np.float32)
    ref = off.copy()
    ref[:2] *= 0.3                    # top half shadowed in the reference
    on = ref.copy()
    on[0, 0] = off[0, 0]              # one pixel wrongly lit
    on[3, 4] *= 0.95                  # a 5 % change is below the 10 % threshold
    geom = np.ones((H, W), bool)
    geom[3, 3] = False                # sky: not a receiver
    assert R.shadow_error(on, off, ref, geom) == pytest.approx(100.0 / 19)


def test_render_defaults_rule_cheapest_passing_with_ties():
    grid = [
        {"shadow_size": 512, "pcf": 16, "normal_map": True, "ms_per_frame": 10.0, "shadow_error_pct": 3.0},
        {"shadow_size": 1024, "pcf": 9, "normal_map": True, "ms_per_frame": 12.0, "shadow_error_pct": 0.4},
        {"shadow_size": 2048, "pcf": 1, "normal_map": True, "ms_per_frame": 11.8, "shadow_error_pct": 0.45},
        {"shadow_size": 512, "pcf": 1, "normal_map": False, "ms_per_frame": 5.0, "shadow_error_pct": 0.1},
    ]
    d = R.choose_defaults(grid)
    assert (d["shadow_size"], d["pcf"]) == (1024, 9)   # 11.8 vs 12.0 ms tie -> the smaller map wins
    grid[1]["ms_per_frame"] = 20.0
    d = R.choose_defaults(grid)
    assert (d["shadow_size"], d["pcf"]) == (2048, 1) and d["decided_by"] == "timings"


def test_render_defaults_rule_least_work_wins_over_noisy_timings():
    grid = [
        {"shadow_size": 512, "pcf": 1, "normal_map": True, "ms_per_frame": 25.8, "shadow_error_pct": 0.3},
        {"shadow_size": 1024, "pcf": 1, "normal_map": True, "ms_per_frame": 22.0, "shadow_error_pct": 0.2},
        {"shadow_size": 512, "pcf": 9, "normal_map": True, "ms_per_frame": 21.0, "shadow_error_pct": 1.7},  # fails
    ]
    d = R.choose_defaults(grid)
    assert (d["shadow_size"], d["pcf"], d["decided_by"]) == (512, 1, "least work")
    grid[0]["shadow_error_pct"] = 0.6          # now 512² fails too: 1024² is the least work that passes
    d = R.choose_defaults(grid)
    assert (d["shadow_size"], d["pcf"], d["decided_by"]) == (1024, 1, "least work")


def test_bench_sim_tiny_writes_the_contract(run_cli, tmp_path):
    out = tmp_path / "bench"
    r = run_cli("bench", "sim", "--tiny", "--out", out)
    assert r.returncode == 0, r.stderr[-2000:]
    j = json.loads((out / "sim.json").read_text())
    peer = j["peer"]
    dims = peer["dims"]
    for name in ("clothlab", "numpy"):
        assert len(peer["ms_per_frame"][name]) == len(dims) and all(v > 0 for v in peer["ms_per_frame"][name])
    if "warp_cpu" in peer["ms_per_frame"]:
        assert len(peer["ms_per_frame"]["warp_cpu"]) == len(dims)
    assert all(max(d.values()) < 1e-3 for d in peer["max_abs_diff_vs_clothlab_m"])   # peers ran the same update
    for scene in j["speed_accuracy"]["results"].values():
        for r_ in scene.values():
            assert set(r_["curves"]) == {"gauss-seidel", "jacobi", "xpbd", "explicit"}
            for p in r_["curves"]["gauss-seidel"]:
                assert {"ms_per_sim_s", "stretch_mean_pct", "stretch_max_pct", "rms_dev_mm"} <= set(p)
    st = j["stability"]["explicit"]
    assert np.array(st["stable"]).shape == (len(st["spring_k"]), len(st["dt"]))
    assert len(j["scaling"]["ms_per_step"]) == len(j["scaling"]["res"])
    for c in j["charts"]:
        assert (out / c).stat().st_size > 1000
    d = json.loads((out / "defaults.json").read_text())
    assert d["sim"]["solver"] in ("gauss-seidel", "jacobi", "xpbd", None) and "rule" in d["sim"]


def test_bench_out_that_is_a_file_is_one_line_error(run_cli, tmp_path):
    f = tmp_path / "taken"
    f.write_text("x")
    r = run_cli("bench", "sim", "--tiny", "--out", f)
    assert r.returncode == 2
    assert "--out" in r.stderr and "Traceback" not in r.stderr and len(r.stderr.strip().splitlines()) == 1
    assert f.read_text() == "x"


def test_time_interleaved_runs_round_robin_and_takes_medians():
    from clothlab.app.bench import common as B

    calls = []
    t = B.time_interleaved({"a": lambda: calls.append("a"), "b": lambda: calls.append("b")}, runs=B.MIN_RUNS,
                           warmup=1)
    assert calls == ["a", "b"] * (1 + B.MIN_RUNS)        # warm-up round, then the timed rounds, alternating
    assert set(t) == {"a", "b"} and all(len(v.runs_s) == B.MIN_RUNS for v in t.values())
    assert t["a"].median_s == sorted(t["a"].runs_s)[B.MIN_RUNS // 2]


def test_summary_shows_the_defaults_as_tables_without_run_notes(tmp_path):
    """summary.md: the defaults record as tables (settings, candidates, the scene sizes and the picks behind them);
    no JSON dumps, and the record's free-text notes and run labels stay out of it."""
    from clothlab.app.bench.summary import summary

    rec = {"sim": {"rule": "cheapest passing setting", "solver": "xpbd", "substeps": 3,
                   "candidates": [{"solver": "gauss-seidel", "iterations": 4, "passes": 4, "ms_per_sim_s": 402.7},
                                  {"solver": "xpbd", "substeps": 3, "passes": 3, "ms_per_sim_s": 332.9}],
                   "scene_res": {"drape": 64, "tear": 32}, "scene_res_rule": "per scene, smooth enough and affordable",
                   "scene_res_primary": {"drape": 128, "tear": 32},
                   "scene_res_facet_deg": {"drape": {"32": 6.8, "64": 5.5}, "tear": {"32": 2.9, "64": 3.7}},
                   "scene_res_ms_per_step": {"drape": {"32": 0.2, "64": 0.73}, "tear": {"32": 0.37, "64": 1.08}},
                   "source": "clothlab bench sim --out out/bench-s9, 2026-01-02 (session 4)"},
           "render": {"rule": "cheapest passing map", "decided_by": "least work", "shadow_size": 1024, "pcf": 1,
                      "normal_map": True, "ms_per_frame": 28.43, "shadow_error_pct": 0.333,
                      "superseded_pick": {"shadow_size": 2048, "note": "an older run"}}}
    (tmp_path / "defaults.json").write_text(json.dumps(rec))
    text = summary(tmp_path)
    assert (tmp_path / "summary.md").read_text() == text
    for row in ("| solver | xpbd |", "| substeps per step | 3 |", "| gauss-seidel | 4 | 403 |", "| xpbd | 3 | 333 |",
                "| drape | 64² | 128² | 6.80 | 5.50 | 0.20 | 0.73 |", "| tear | 32² | 32² | 2.90 | 3.70 | 0.37 | 1.08 |",
                "| shadow map size | 1024² |", "| PCF taps | 1 |", "| normal mapping | on |", "| decided by | least work |"):
        assert row in text.splitlines(), row
    assert "Rule: cheapest passing setting." in text and "Rule: per scene, smooth enough and affordable." in text
    for gone in ("{", "}", "bench-s", "2026", "session", "older run", "2048"):
        assert gone not in text, gone


def test_summary_without_a_run_record_shows_the_bundled_defaults(tmp_path):
    from clothlab.app.scene.assets import asset_path
    from clothlab.app.bench.summary import summary

    text = summary(tmp_path)
    rec = json.loads(asset_path("defaults.json").read_text())
    assert "`assets/defaults.json`" in text
    assert f"| solver | {rec['sim']['solver']} |" in text.splitlines()
    assert f"| shadow map size | {rec['render']['shadow_size']}² |" in text.splitlines()


def test_full_redraw_against_ggui_is_interleaved_and_takes_the_median_ratio(monkeypatch):
    """GGUI's scene.mesh frame (its own process, kept open) and our full redraw alternate in rounds; the ratio
    is the median of the rounds' ratios. Without a working Vulkan driver the GGUI side reports its error and
    no ratio, and the benchmark goes on."""
    from clothlab.app.bench import common as B
    from clothlab.app.bench.peers.ggui_compare import full_redraw_vs_ggui

    b = R.Bench(B.Mode("tiny"))
    out = full_redraw_vs_ggui(b, 3, 5)
    rounds = out["rounds"]
    assert len(rounds) == 3 and out["ggui"]["interleaved_rounds"] == 3
    for r in rounds:
        assert r["full_redraw_ms"] > 0 and r["ggui_ms"] > 0 and r["ratio"] == r["full_redraw_ms"] / r["ggui_ms"]
    assert out["ratio_full_redraw_over_ggui"] == float(np.median([r["ratio"] for r in rounds]))
    assert out["ggui"]["ms_per_frame"] == float(np.median([r["ggui_ms"] for r in rounds]))
    assert out["ggui"]["triangles"] > 2 * (b.res - 1) ** 2
    monkeypatch.setenv("VK_ICD_FILENAMES", "/nonexistent/icd.json")
    out = full_redraw_vs_ggui(b, 2, 5)
    assert out["ggui"]["ms_per_frame"] is None and out["ggui"]["error"]
    assert "ratio_full_redraw_over_ggui" not in out and out["full_redraw_ms"] > 0
