"""`clothlab figures --quick` writes every figure it lists in index.md, each with its caption."""
import re

import numpy as np
from PIL import Image

REQUIRED = ["2.7", "2.9", "2.12", "2.14", "2.3", "3.6", "3.7", "3.8", "4.7", "4.9/4.13/4.17", "4.10",
            "4.14/4.15", "4.16", "4.11"]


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
    assert len(images) >= 30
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
