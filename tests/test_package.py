"""clothlab is a package: the wheel holds every subpackage and every asset, the libraries stand alone.

- pyproject's package discovery finds every folder with an __init__.py of app/, sim/, render/, fit/ and
  assets/, and its package-data patterns cover every file in assets/ (a new asset kind must be listed).
- A wheel built from a copy of the checkout holds all of them; installed into a throwaway venv it runs the
  CI smoke test (.ci/smoke) from outside the checkout (slow: it installs the dependencies).
- Layout: sim/, render/ and fit/ import nothing from app/ nor from each other; no module imports another
  module's private `_name`.
"""
import ast
import fnmatch
import os
import shutil
import subprocess
import sys
import tomllib
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
TOP = ("app", "sim", "render", "fit", "assets")
LIBRARIES = ("sim", "render", "fit")
COPY_IGNORE = shutil.ignore_patterns(".git", ".venv", "out", "build", "dist", "*.egg-info", "__pycache__",
                                     ".pytest_cache")


def pyproject():
    return tomllib.loads((ROOT / "pyproject.toml").read_text())


def package_dirs():
    """Every package folder in the checkout, as the dotted names it installs under (clothlab.app.bench, ...)."""
    found = {"clothlab"}
    for top in TOP:
        for init in (ROOT / top).rglob("__init__.py"):
            if "__pycache__" not in init.parts:
                found.add(".".join(("clothlab",) + init.parent.relative_to(ROOT).parts))
    return found


def asset_files():
    """Every data file under assets/ (modules are shipped as code), relative to assets/."""
    base = ROOT / "assets"
    return sorted(str(p.relative_to(base)) for p in base.rglob("*")
                  if p.is_file() and p.suffix not in (".py", ".pyc") and "__pycache__" not in p.parts)


def test_pyproject_lists_every_package_under_one_namespace_and_every_asset():
    cfg = pyproject()
    st = cfg["tool"]["setuptools"]
    assert st["package-dir"] == {"clothlab": "."}          # the folders stay; the import name is clothlab
    assert set(st["packages"]) == package_dirs(), sorted(set(st["packages"]) ^ package_dirs())
    assert all(p == "clothlab" or p.startswith("clothlab.") for p in st["packages"])
    patterns = st["package-data"]["clothlab.assets"]
    files = asset_files()
    assert {"defaults.json", "scenes/drape.toml", "heightmaps/hills.png", "masks/holes.png"} <= set(files)
    for f in files:
        assert any(fnmatch.fnmatch(f, pat) for pat in patterns), f"assets/{f} matches no package-data pattern"
    # tomllib is imported by the scene reader: Python 3.11 at least, and the project says so
    assert cfg["project"]["requires-python"] == ">=3.11"
    assert cfg["project"]["scripts"]["clothlab"] == "clothlab.app.commands.cli:main"
    taichi = [d for d in cfg["project"]["dependencies"] if d.startswith("taichi")]
    assert taichi and "<" in taichi[0], "the Taichi requirement has an upper bound (the tuning was checked on 1.7)"


def build_wheel(dest: Path) -> Path:
    """A wheel built from a copy of the checkout (no stale build/ folder of the checkout can leak in)."""
    src = dest / "src"
    shutil.copytree(ROOT, src, ignore=COPY_IGNORE)
    r = subprocess.run([sys.executable, "-m", "pip", "wheel", "-q", "--no-deps", "-w", str(dest / "dist"), str(src)],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-2000:]
    (wheel,) = (dest / "dist").glob("clothlab-*.whl")
    return wheel


@pytest.fixture(scope="module")
def wheel(tmp_path_factory):
    return build_wheel(tmp_path_factory.mktemp("wheel"))


def test_wheel_installs_only_clothlab_with_every_subpackage_asset_and_the_console_script(wheel):
    z = zipfile.ZipFile(wheel)
    names = set(z.namelist())
    tops = {n.split("/")[0] for n in names if not n.split("/")[0].endswith(".dist-info")}
    assert tops == {"clothlab"}, f"the wheel claims import names {sorted(tops)}"
    (tl,) = [n for n in names if n.endswith(".dist-info/top_level.txt")] or [None]
    if tl:
        assert z.read(tl).decode().split() == ["clothlab"]
    for pkg in package_dirs():
        assert f"{pkg.replace('.', '/')}/__init__.py" in names, pkg
    for top in ("app", "sim", "render", "fit"):
        for mod in (ROOT / top).rglob("*.py"):
            assert "clothlab/" + str(mod.relative_to(ROOT)) in names, mod
    for f in asset_files():
        assert f"clothlab/assets/{f}" in names, f"assets/{f} is not in the wheel"
    assert not any(n.startswith(("clothlab/tests/", "clothlab/docs/")) for n in names)
    (ep,) = [n for n in names if n.endswith(".dist-info/entry_points.txt")]
    assert "clothlab = clothlab.app.commands.cli:main" in z.read(ep).decode()


@pytest.mark.slow
def test_installed_wheel_runs_the_smoke_test_outside_the_checkout(wheel, tmp_path):
    venv = tmp_path / "venv"
    subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True, timeout=120)
    r = subprocess.run([str(venv / "bin" / "python"), "-m", "pip", "install", "-q", str(wheel)],
                       capture_output=True, text=True, timeout=900)
    assert r.returncode == 0, r.stderr[-3000:]
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")}
    r = subprocess.run(["bash", str(ROOT / ".ci" / "smoke"), str(venv), str(tmp_path / "run")], cwd=tmp_path,
                       capture_output=True, text=True, timeout=900, env=env)
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    assert "[smoke] passed" in r.stdout


# ---------------------------------------------------------------------------------------------- layout

def modules(*tops):
    for top in tops:
        for p in sorted((ROOT / top).rglob("*.py")):
            if "__pycache__" not in p.parts:
                yield p


def imports(path: Path):
    """(line, imported module, [names]) of every import statement in a file, relative imports resolved."""
    tree = ast.parse(path.read_text(), str(path))
    pkg = list(path.relative_to(ROOT).with_suffix("").parts)[:-1]
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for a in node.names:
                yield node.lineno, a.name.removeprefix("clothlab."), []
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                base = ".".join(pkg[:len(pkg) - node.level + 1] + ([base] if base else []))
            yield node.lineno, base.removeprefix("clothlab."), [a.name for a in node.names]


def test_libraries_import_nothing_from_the_app_nor_from_each_other():
    bad = []
    for path in modules(*LIBRARIES):
        own = path.relative_to(ROOT).parts[0]
        for line, mod, _ in imports(path):
            top = mod.split(".")[0]
            if top in ("app", *LIBRARIES) and top != own:
                bad.append(f"{path.relative_to(ROOT)}:{line} imports {mod}")
    assert not bad, "\n".join(bad)


# Private names still imported across modules, each to be made public by the module that defines it; this
# list only shrinks.
KNOWN = set()


def test_no_module_imports_a_private_name_of_another():
    """`from m import _x` (or `import m` ... `m._x`) across modules; dunder names are public."""
    bad = []
    ours = {p.relative_to(ROOT).with_suffix("").as_posix().replace("/", ".") for p in modules(*TOP, "tests")}
    for path in modules(*TOP, "tests"):
        me = path.relative_to(ROOT).with_suffix("").as_posix().replace("/", ".")
        for line, mod, names in imports(path):
            if mod == me:
                continue
            for n in names:
                if n.startswith("_") and not n.startswith("__"):
                    bad.append((path.relative_to(ROOT), line, f"imports {mod}.{n}"))
        aliases = {}
        tree = ast.parse(path.read_text())
        for node in ast.walk(tree):
            if isinstance(node, ast.Import):
                for a in node.names:
                    name = a.name.removeprefix("clothlab.")
                    if name in ours or name.split(".")[0] in TOP:
                        aliases[a.asname or a.name] = name
            elif isinstance(node, ast.ImportFrom) and node.module:
                for a in node.names:                         # `from clothlab.render import mesh as M`
                    full = f"{node.module.removeprefix('clothlab.')}.{a.name}"
                    if full in ours:
                        aliases[a.asname or a.name] = full
        for node in ast.walk(tree):
            if (isinstance(node, ast.Attribute) and node.attr.startswith("_") and not node.attr.startswith("__")
                    and isinstance(node.value, ast.Name) and node.value.id in aliases):
                bad.append((path.relative_to(ROOT), node.lineno, f"uses {aliases[node.value.id]}.{node.attr}"))
    bad = [f"{f}:{line} {what}" for f, line, what in bad if f"{f} {what}" not in KNOWN]
    assert not bad, "\n".join(bad)


def test_ci_runs_the_readme_test_command_the_benchmarks_and_the_wheel_smoke_test():
    import re

    ci = (ROOT / ".ci" / "run").read_text()
    readme = (ROOT / "README.md").read_text()
    cmd = re.search(r"(\.venv/bin/python -m pytest[^\n`]*)", readme)
    assert cmd, "the README names no test command"
    assert cmd[1].strip() in ci, f"{cmd[1]!r} is not what .ci/run runs"
    assert "clothlab bench all --tiny" in ci   # every benchmark part end to end
    assert re.search(r"pip wheel .*--no-deps", ci) and "pip install" in ci and ".ci/smoke" in ci
    assert '-eq 5' in ci                       # pytest's "no tests collected" fails the run
    smoke = (ROOT / ".ci" / "smoke").read_text()
    for step in ("simulate --scene drape --seconds 0.5", "--width 160 --height 90", "synth", "fit ", "bench --help"):
        assert step in smoke, step
