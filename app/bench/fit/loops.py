"""`clothlab bench fit --only loops`: what each loop idiom of fit.loop_steer buys over the plain loop, per kernel.

On one synthetic stack (128^2 x 81; tiny mode 32^2), each fit runs with BTFFit.steer set to the idioms it has and
to the same without one idiom, all variants interleaved in one run (B.time_interleaved), median of RUNS. The maps
of every variant are compared with the default's (the largest absolute difference of n, a and T): the idioms change
how the loops compile, not what they compute.
"""
import numpy as np

from clothlab.app.bench import common as B

RUNS = 15
N = 128


def _cases():
    from clothlab.fit import loop_steer as L

    return [
        ("thesis", "fit.lstsq_rings.fit_thesis_rings + fit.lstsq_clipped (the default thesis path)",
         lambda fit, fr: fit.fit_thesis(fr),
         {"steered": L.STEER, "plain_index": L.ONCE, "plain_once": L.INDEX, "plain": L.PLAIN}),
        ("thesis_exact", "fit.lstsq._fit_thesis (every sample reconstructed) + fit.lstsq_clipped",
         lambda fit, fr: fit.fit_thesis(fr, exact=True),
         {"steered": L.STEER, "plain_index": L.ONCE}),
        ("trimmed_irls", "fit.robust_trimmed.fit_trimmed_blocks (trimmed start + IRLS: --method robust)",
         lambda fit, fr: fit.fit_trimmed(fr, irls_iters=_irls_iters()),
         {"steered": L.STEER, "plain_index": L.ONCE}),
    ]


def _irls_iters():
    from clothlab.fit.pipeline import FitParams

    return FitParams().trimmed_irls_iters


def _maps(fit):
    return [fit.n.to_numpy(), fit.amb.to_numpy(), fit.T.to_numpy()]


def run(mode, out_dir):
    from clothlab.app.bench.fit.part import material_stack
    from clothlab.fit.lstsq import BTFFit

    n = mode.pick(N, N, 32)
    material = "wool"
    stack, _ = material_stack(material, n)
    H, W = stack.size
    fr = stack.frontal_index()
    fit = BTFFit(H, W, stack.samples)
    fit.load(stack)
    default = fit.steer
    res = {}
    for name, label, call, variants in _cases():
        maps = {}

        def make(steer, call=call):
            def go():
                fit.steer = steer
                call(fit, fr)
            return go

        for v, steer in variants.items():          # compile every variant and keep its maps
            make(steer)()
            B.ti_sync()
            maps[v] = _maps(fit)
        t = B.time_interleaved({v: make(s) for v, s in variants.items()}, mode.pick(RUNS, RUNS, 5), sync=B.ti_sync)
        first = next(iter(variants))
        med = {v: t[v].median_s for v in variants}
        ratio = {v: float(np.median(np.array(t[v].runs_s) / np.array(t[first].runs_s))) for v in variants}
        diff = {v: max(float(np.max(np.abs(a - b))) for a, b in zip(maps[v], maps[first])) for v in variants}
        res[name] = {"label": label, "steer": {v: int(s) for v, s in variants.items()}, "seconds": med,
                     "ratio_over_first": ratio, "max_abs_map_diff_vs_first": diff}
        B.log(f"fit loops {name}: " + ", ".join(f"{v} {med[v] * 1e3:.2f} ms (x{ratio[v]:.3f})" for v in variants))
    fit.steer = default
    out = {"machine": B.machine_info(), "mode": mode.name, "material": material, "size": [H, W],
           "samples": int(stack.samples), "runs": mode.pick(RUNS, RUNS, 5),
           "rule": "ratio = median over rounds of (variant / first variant), variants interleaved in one run",
           "loops": res}
    out["machine"]["load_avg_1min_end"] = B.load_avg()
    B.write_json(out_dir / "fit_loops.json", out)
    return out
