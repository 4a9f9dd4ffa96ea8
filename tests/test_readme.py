"""The README is short, its Python example runs as written, and the docs say what is true now.

- The README's one ```python block is run exactly as written, in a subprocess from an empty temporary folder
  (so it can only use the installed packages and bundled assets), and its outputs are checked: the PNG it
  writes shows a lit scene, the printed stretch and fit deviation are physically sensible.
- The README holds at most 200 lines.
- No README/docs file refers to material a user's clone does not have (thesis notes kept outside the
  checkout) or to history (dates, session or run names, "previous version").
- Every equation number cited in the code (`eq. 3.4`, `eq. 4.21-4.27`) is written out in docs/theory.md.
"""
import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
README = ROOT / "README.md"
DOCS = ROOT / "docs"
EQ = re.compile(r"\beqs?\.\s*((?:[A-Z\d]\d*\.\d+)(?:\s*(?:[-–/,]|and)\s*(?:[A-Z]\.)?\d+(?:\.\d+)?)*)")
NUM = re.compile(r"(?:[A-Z]|\d+)\.\d+")


def readme_example() -> str:
    blocks = re.findall(r"^```python\n(.*?)^```", README.read_text(encoding="utf-8"), re.S | re.M)
    assert len(blocks) == 1, f"README.md should hold exactly one ```python block, found {len(blocks)}"
    return blocks[0]


def test_readme_example_runs_as_written(tmp_path):
    script = tmp_path / "example.py"
    script.write_text(readme_example(), encoding="utf-8")
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    r = subprocess.run([sys.executable, str(script)], cwd=tmp_path, env=env, capture_output=True, text=True,
                       timeout=900)
    assert r.returncode == 0, f"README example failed:\n{r.stdout}\n{r.stderr[-4000:]}"

    # the simulation: after 1 s of drape the rigid links are nearly inextensible (default solver: <= 1 %)
    m = re.search(r"mean stretch ([0-9.]+) %", r.stdout)
    assert m, r.stdout
    assert 0.0 <= float(m.group(1)) <= 1.0

    # the frame: a 320x180 PNG of a lit scene (the cloth, the sphere, the ground and sky differ in colour)
    from PIL import Image

    png = tmp_path / "drape.png"
    assert png.is_file()
    with Image.open(png) as im:
        assert im.format == "PNG" and im.size == (320, 180)
        px = np.asarray(im.convert("RGB"), np.float32) / 255.0
    assert np.isfinite(px).all()
    assert px.std(axis=(0, 1)).max() > 0.05, "the rendered frame is (nearly) one flat colour"
    assert px.mean() > 0.05, "the rendered frame is black"
    # ... and it is the frame the command draws of the same second (the scene's camera, lights and material)
    from conftest import clothlab

    c = clothlab("render", "--scene", "drape", "--frames", "30", "--width", "320", "--height", "180",
                 "--out", tmp_path / "cli.png", cwd=tmp_path)
    assert c.returncode == 0, c.stderr[-2000:]
    with Image.open(tmp_path / "cli.png") as im:
        cli = np.asarray(im.convert("RGB"), np.float32) / 255.0
    # (the command runs on the tuned Taichi, the example on stock Taichi: the cloth may differ in its last bits,
    # which moves a few edge pixels; another camera, light or material would change most of them)
    off = np.abs(cli - px).max(axis=2)
    assert (off > 16 / 255).mean() <= 0.01 and off.mean() < 1 / 255, \
        f"{(off > 16 / 255).mean():.2%} of the pixels differ from `clothlab render` (mean {off.mean() * 255:.2f}/255)"
    obj = (tmp_path / "drape.obj").read_text()
    n_v = obj.count("\nv ")
    assert n_v >= 16 * 16 and n_v == obj.count("\nvt ") and "\nf " in obj, "export_cloth wrote no cloth mesh"
    assert (tmp_path / "wool-fitted" / "normal.png").is_file(), "write_fit wrote no material folder"

    # the fit: a normal map of the stack's size; the model explains the synthetic wool to well under 1 %
    m = re.search(r"normal map \((\d+), (\d+), 3\), total deviation ([0-9.]+) %", r.stdout)
    assert m, r.stdout
    assert (int(m.group(1)), int(m.group(2))) == (64, 64)
    assert 0.0 < float(m.group(3)) < 1.0
    assert list((tmp_path / "btf").glob("UBO_WOOL64.zip")), "write_bonn wrote no Bonn zip"


def test_readme_is_short():
    n = len(README.read_text(encoding="utf-8").splitlines())
    assert n <= 200, f"README.md has {n} lines; keep it at most 200 and move the rest to docs/"


def doc_files():
    files = [README] + sorted(DOCS.rglob("*.md"))
    assert len(files) > 3, "docs/ is missing"
    return files


FORBIDDEN = [
    (re.compile(r"\bS[P]EC\b"), "notes outside the checkout (the S-P-E-C file)"),
    (re.compile(r"\.\./share[d]|\bshare[d]/"), "a path outside the checkout"),
    (re.compile(r"\b(19|20)\d\d-[01]\d-[0-3]\d\b"), "a date"),
    (re.compile(r"\bsessions?\b", re.I), "session wording"),
    (re.compile(r"\bprevious (version|run|session)s?\b|\bold version\b|\bsuperseded\b", re.I), "history wording"),
    (re.compile(r"\bbench-s\d"), "a run name"),
]


def test_docs_say_what_is_true_now():
    bad = []
    for f in doc_files():
        for no, line in enumerate(f.read_text(encoding="utf-8").splitlines(), 1):
            for pat, what in FORBIDDEN:
                if pat.search(line):
                    bad.append(f"{f.relative_to(ROOT)}:{no}: {what}: {line.strip()[:100]}")
    assert not bad, "docs refer to things a user's clone lacks or to history:\n" + "\n".join(bad)


def test_docs_links_resolve():
    missing = []
    for f in doc_files():
        for target in re.findall(r"\]\(([^)#\s]+)(?:#[^)]*)?\)", f.read_text(encoding="utf-8")):
            if "://" in target:
                continue
            if not (f.parent / target).exists():
                missing.append(f"{f.relative_to(ROOT)} -> {target}")
    assert not missing, "broken links:\n" + "\n".join(missing)


def cited(text):
    out = set()
    for m in EQ.finditer(text):
        out.update(NUM.findall(m.group(1)))
    return out


def test_every_cited_equation_is_in_theory_md():
    code = set()
    where = {}
    for pkg in ("app", "sim", "render", "fit"):
        for f in sorted((ROOT / pkg).rglob("*.py")):
            for n in cited(f.read_text(encoding="utf-8")):
                code.add(n)
                where.setdefault(n, f.relative_to(ROOT))
    assert len(code) > 20, "no equation citations found in the code"
    theory = cited((DOCS / "theory.md").read_text(encoding="utf-8"))
    missing = sorted(code - theory)
    assert not missing, "cited in the code but not written out in docs/theory.md: " + ", ".join(
        f"eq. {n} ({where[n]})" for n in missing)


def test_code_cites_theory_md_not_outside_notes():
    pat = re.compile(r"\bS[P]EC\b|\.\./share[d]")
    bad = []
    for pkg in ("app", "sim", "render", "fit", "tests", "assets", ".ci"):
        for f in sorted((ROOT / pkg).rglob("*")):
            if f.is_file() and f.suffix in (".py", ".toml", ".json", ".md", ".txt", "") and "__pycache__" not in f.parts:
                for no, line in enumerate(f.read_text(encoding="utf-8", errors="replace").splitlines(), 1):
                    if pat.search(line):
                        bad.append(f"{f.relative_to(ROOT)}:{no}: {line.strip()[:100]}")
    assert not bad, "cite docs/theory.md instead:\n" + "\n".join(bad)


def test_files_the_docs_name_exist():
    """A doc naming `sim/world.py` or `docs/bench/` names something that is there."""
    path = re.compile(r"`((?:app|sim|render|fit|tests|assets|docs|\.ci)/[A-Za-z0-9_./-]*)`")
    missing = []
    for f in doc_files():
        for p in set(path.findall(f.read_text(encoding="utf-8"))):
            if not (ROOT / p).exists():
                missing.append(f"{f.relative_to(ROOT)}: {p}")
    assert not missing, "docs name files that do not exist:\n" + "\n".join(sorted(missing))


def test_command_table_lists_every_command(run_cli):
    """The README's table has one row per `clothlab` subcommand, and each row's example uses real flags."""
    import argparse

    from clothlab.app.commands.cli import build_parser

    r = run_cli("--help")                       # the real console script
    assert r.returncode == 0, r.stderr
    commands = set(re.findall(r"^    ([a-z]+)\s", r.stdout, re.M))
    assert {"simulate", "render", "fit", "synth", "demo", "run", "figures", "bench"} <= commands, r.stdout
    rows = dict(re.findall(r"^\| `([a-z]+)` \|.*\| `(clothlab [^`]+)` \|$", README.read_text(encoding="utf-8"), re.M))
    assert set(rows) == commands, f"README command table {sorted(rows)} != clothlab --help {sorted(commands)}"
    sub = next(a for a in build_parser()._actions if isinstance(a, argparse._SubParsersAction)).choices
    for name, example in rows.items():
        words = example.split()
        assert words[:2] == ["clothlab", name], example
        flags = {o for a in sub[name]._actions for o in a.option_strings}
        for flag in (w.split("=")[0] for w in words[2:] if w.startswith("--")):
            assert flag in flags, f"README example `{example}` uses {flag}, which `clothlab {name}` does not take"


def test_readme_python_version_is_the_package_s():
    want = re.search(r'requires-python\s*=\s*">=\s*([0-9.]+)"', (ROOT / "pyproject.toml").read_text()).group(1)
    got = re.search(r"Python ≥ ([0-9.]+)", README.read_text(encoding="utf-8"))
    assert got and got.group(1) == want, f"README says Python ≥ {got and got.group(1)}, pyproject.toml >={want}"
