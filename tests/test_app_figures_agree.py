"""A figures page names one best value: table 4.1's chart and tables 4.1-4.3 come from the same fit and the same
definition of the best exponent (the swept curve's minimum)."""
import json
import re
from types import SimpleNamespace

import numpy as np


def _report(best_t, best_i, seed):
    """A report whose sweep has its minima at best_t / best_i, while its `exponent` field says otherwise."""
    n = list(range(1, 1025))
    rng = np.random.default_rng(seed)
    curve = lambda best: [0.3 + 0.01 * (np.log(k) - np.log(best)) ** 2 + 1e-6 * rng.random() for k in n]  # noqa: E731
    rings = {"0": 0.1, "15": 0.2}
    return {"exponent_sweep": {"n": n, "thesis": curve(best_t), "improved": curve(best_i)},
            "exponent": {"thesis": 604, "improved": 110},
            "total_deviation_pct": {"none": 0.31, "thesis": 0.3, "improved": 0.29},
            "per_ring_pct": {"none": rings, "thesis": rings, "improved": rings}}


def test_the_sweep_chart_and_tables_name_the_same_best_exponent_from_the_same_fit(tmp_path, monkeypatch):
    from app.figures import ch4
    from fit.synth import MATERIALS

    bests = {m: (7 + 10 * k, 50 + 3 * k) for k, m in enumerate(MATERIALS)}
    fits = {}
    for k, m in enumerate(MATERIALS):
        d = tmp_path / m
        d.mkdir()
        (d / "report.json").write_text(json.dumps(_report(*bests[m], k)))
        fits[m] = d
    charts = []
    real_chart = ch4.sweep_chart

    def chart(report, path):
        labels = real_chart(report, path)
        charts.append((report, labels))
        return labels

    monkeypatch.setattr(ch4, "sweep_chart", chart)
    fm = SimpleNamespace(sz=SimpleNamespace(table_size=16, fit_size=32), out=tmp_path,
                         fitted=lambda m, size, figures=False: fits[m] if size == 16 else tmp_path / "other_run")
    fig = ch4.tables_4_1_to_4_3(fm)
    assert (tmp_path / "table4_1_sweep.png").is_file() and fig.panels == [("deviation vs exponent (table 4.1)",
                                                                            "table4_1_sweep.png")]
    (report, labels), = charts
    assert report["exponent_sweep"]["thesis"] == _report(*bests["wool"], 0)["exponent_sweep"]["thesis"]   # the tables' fit
    t, i = bests["wool"]
    assert labels[:2] == [f"thesis eq. 4.29 (best n={t})", f"improved eq. 4.30 (best n={i})"]
    rows = dict(re.findall(r"^\| (thesis|improved) \(eq\. 4\.\d+\) \|.*\| (\d+) \|$", fig.table, re.M))
    assert rows == {"thesis": str(t), "improved": str(i)}                    # table 4.1's best n column
    for m, (bt, bi) in bests.items():                                          # table 4.3 names the same
        assert re.search(rf"^\| {m} \| .*\(n={bt}\) \| .*\(n={bi}\) \|$", fig.table, re.M), m
