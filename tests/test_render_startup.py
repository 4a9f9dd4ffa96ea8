"""Start-up machinery: the cheaper front-end notes still name the error's place, the start-up
profile accounts for a real command's time, and the window's per-frame log (HUD, --profile CSV) adds up."""
import json

import pytest

from conftest import clothlab


def test_cheap_source_notes_still_name_file_line_and_source():
    import taichi as ti

    from clothlab.app.taichi_tuning.frontend import install

    assert install()                      # installed by init_taichi (conftest); a second call is a no-op
    x = ti.field(ti.f32, shape=4)

    @ti.kernel
    def broken():
        for i in x:
            x[i] = ti.Vector([1.0, 2.0]).cross_product_of_nothing()      # no such method: the error under test

    with pytest.raises(Exception) as e:
        broken()
    msg = str(e.value)
    assert __file__.split("/")[-1] in msg and "cross_product_of_nothing" in msg
    assert "line" in msg


def test_startup_profile_accounts_for_a_command(tmp_path):
    prof = tmp_path / "profile.json"
    r = clothlab("simulate", "--scene", "hang", "--seconds", "0.05", "--res", "8", "--out", tmp_path / "sim",
                 env={"CLOTHLAB_STARTUP_PROFILE": str(prof)})
    assert r.returncode == 0, r.stderr
    p = json.loads(prof.read_text())
    assert p["front_end_s"] > 0 and p["compile_s"] > 0 and p["init_s"] > 0
    assert p["kernels"] and all(k["launches"] >= 1 for k in p["kernels"].values() if k["first_launch_s"] > 0)
    # the parts are disjoint pieces of the process's life
    assert p["front_end_s"] + p["compile_s"] + p.get("launch_s", 0) + p["init_s"] + p.get("io_s", 0) <= p["process_s"]
    assert p.get("io_s", 0) > 0           # positions.npy was written
    import platform
    import sys

    linux_x64 = sys.platform.startswith("linux") and platform.machine() in ("x86_64", "AMD64")
    assert p["codegen"] == ("quick" if linux_x64 else "taichi")      # a short run: quick code generation


def test_frame_log_hud_and_csv(tmp_path):
    from clothlab.app.window.window import FrameLog

    log = FrameLog()
    for k in range(11):                   # 10 intervals of 20 ms: 50 fps; parts 2 + 10 + 5 ms
        log.add(0.02 * k, 2, 0.002, 0.010, 0.005)
    sim, ren, pre = log.means()
    assert (round(sim, 6), round(ren, 6), round(pre, 6)) == (2.0, 10.0, 5.0)
    hud = log.hud(4096, 0.5)
    assert "50.0 fps" in hud and "sim  2.0 ms" in hud and "render 10.0 ms" in hud and "present  5.0 ms" in hud
    assert "100 steps/s" in hud and "4096 particles" in hud
    assert log.hud(4096, 0.5) == ""      # nothing new since the last call
    out = tmp_path / "p.csv"
    log.write_csv(out)
    rows = out.read_text().splitlines()
    assert rows[0] == ",".join(FrameLog.COLUMNS) and len(rows) == 12
    f = [float(v) for v in rows[5].split(",")]
    assert f[0] == 4 and abs(f[3] - (f[4] + f[5] + f[6])) < 1e-2   # frame = sim + render + present
    assert f[7] == 1.0                                              # the render scale of the frame
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]   # written atomically, no temporaries


def test_profile_flag_refuses_a_non_csv_before_any_window(tmp_path):
    r = clothlab("run", "--profile", tmp_path / "p.txt", env={"DISPLAY": ""})
    assert r.returncode == 2 and "--profile" in r.stderr and len(r.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "p.txt").exists()


def test_render_scale_out_of_range_is_refused_before_any_window():
    for bad in ("2", "0.1", "nan"):
        r = clothlab("run", "--render-scale", bad, env={"DISPLAY": ""})
        assert r.returncode == 2 and "--render-scale" in r.stderr and len(r.stderr.strip().splitlines()) == 1


def test_hold_fps_out_of_range_is_refused_before_any_window():
    for bad in ("-1", "1000"):
        r = clothlab("run", "--hold-fps", bad, env={"DISPLAY": ""})
        assert r.returncode == 2 and "--hold-fps" in r.stderr and len(r.stderr.strip().splitlines()) == 1


def test_init_starts_no_online_version_check_thread():
    """Taichi's daily version check is a daemon thread still parsing TLS certificates when a short command
    exits without a network; OpenSSL's exit clean-up then crashes the process (app/taichi_tuning/tiinit.py)."""
    import os
    import subprocess
    import sys

    env = {k: v for k, v in os.environ.items() if k != "TI_SKIP_VERSION_CHECK"}
    code = ("import threading\nstarted = []\nstart = threading.Thread.start\n"
            "threading.Thread.start = lambda t: (started.append(t.name), start(t))[1]\n"
            "from app.taichi_tuning.tiinit import init_taichi\ninit_taichi('cpu')\nprint(started)\n")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=120,
                       cwd=os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    assert r.returncode == 0, r.stderr
    names = r.stdout.strip().splitlines()[-1]
    assert "[" in names and "try_check_version" not in names, names
