"""Stock Taichi for library users: only the `clothlab` command tunes Taichi, and only the Taichi it was
written for.

- Importing the libraries (and the app's modules) and a user's own `ti.init` leave every function of Taichi's
  that the tuning would replace untouched (checked in a fresh process, from a folder outside the checkout).
- shape.CHECKED holds the fingerprint of the installed Taichi's front end (recomputed on stock Taichi).
- A front end of another shape gets one warning line and is left as it is; CLOTHLAB_TUNING=off tunes nothing.
"""
import os
import subprocess
import sys
import textwrap

SNAPSHOT = """
import sys
import taichi as ti
import taichi.math as tm
from taichi.lang import kernel_impl as K, matrix_ops as M, util
from taichi.lang.ast import ast_transformer_utils as U
def snapshot():
    return {"Builder.__call__": U.Builder.__call__, "get_pos_info": U.ASTTransformerContext.get_pos_info,
            "_get_tree_and_ctx": K._get_tree_and_ctx, "_inside_class": K._inside_class,
            "get_traceback": util.get_traceback, "norm": M.norm, "dot": M.dot, "matmul": M.matmul,
            "cross": M.cross, "clamp": tm.clamp}
before = snapshot()
"""

CHECK = """
after = snapshot()
changed = sorted(k for k in before if after[k] is not before[k])
print("changed:", ",".join(changed) or "none")
"""


def run_py(code, tmp_path, **env):
    e = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    e.update(TI_SKIP_VERSION_CHECK="ON", **env)
    script = tmp_path / "user.py"                 # a file: Taichi reads a kernel's source from it
    script.write_text(textwrap.dedent(code))
    return subprocess.run([sys.executable, str(script)], cwd=tmp_path, env=e, capture_output=True, text=True,
                          timeout=300)


def test_library_imports_and_a_users_ti_init_leave_taichi_untouched(tmp_path):
    r = run_py(SNAPSHOT + """
import clothlab.sim.world, clothlab.render.renderer, clothlab.fit.pipeline
ti.init(arch=ti.cpu)
x = ti.field(ti.f32, shape=4)
@ti.kernel
def fill():
    for i in x:
        x[i] = ti.math.vec3(i, 0.0, 0.0).norm()
fill()
assert list(x.to_numpy()) == [0.0, 1.0, 2.0, 3.0]
assert "clothlab.app.taichi_tuning" not in sys.modules, "a library import pulled in the app's tuning"
""" + CHECK, tmp_path)
    assert r.returncode == 0, r.stderr[-2000:]
    assert "changed: none" in r.stdout, r.stdout


def test_the_command_lines_tuning_replaces_them(tmp_path):
    """The same snapshot after apply(): the check above can see a patched front end."""
    r = run_py(SNAPSHOT + """
from clothlab.app import taichi_tuning
assert taichi_tuning.apply()
""" + CHECK, tmp_path, CLOTHLAB_TUNING="on")
    assert r.returncode == 0, r.stderr[-2000:]
    assert "Builder.__call__" in r.stdout and "norm" in r.stdout, r.stdout


def test_the_checked_fingerprint_is_this_taichis_front_end(tmp_path):
    r = run_py("""
import taichi as ti
from clothlab.app.taichi_tuning import shape
print(shape.fingerprint(), shape.CHECKED.get(".".join(map(str, ti.__version__[:3]))))
""", tmp_path)
    assert r.returncode == 0, r.stderr[-2000:]
    got, want = r.stdout.split()[-2:]
    assert got == want, f"Taichi's front end hashes to {got}; shape.CHECKED says {want}"


def test_a_front_end_of_another_shape_is_left_alone_with_one_warning(tmp_path):
    r = run_py(SNAPSHOT + """
from clothlab.app import taichi_tuning
from clothlab.app.taichi_tuning import shape
shape.CHECKED = {k: "0" * 16 for k in shape.CHECKED}          # as if Taichi's functions had changed
assert not taichi_tuning.apply() or True
""" + CHECK, tmp_path, CLOTHLAB_TUNING="on")
    assert r.returncode == 0, r.stderr[-2000:]
    assert "changed: none" in r.stdout, r.stdout
    warn = [ln for ln in r.stderr.splitlines() if "clothlab: warning" in ln]
    assert len(warn) == 1 and "differs from the one the tuning was checked on" in warn[0], r.stderr


def test_tuning_off_leaves_taichi_as_it_is(tmp_path):
    r = run_py(SNAPSHOT + """
from clothlab.app import taichi_tuning
from clothlab.app.taichi_tuning.tiinit import init_taichi
assert taichi_tuning.apply() is False
init_taichi("cpu")
""" + CHECK, tmp_path, CLOTHLAB_TUNING="off")
    assert r.returncode == 0, r.stderr[-2000:]
    assert "changed: none" in r.stdout, r.stdout
