"""Start-up benchmark: how long each command takes against a minimal Taichi program, measured
in the same run, with a warm kernel cache and a cold one, and where the time goes.

Each command runs as its own process (what a user meets), round-robin with the minimal program
(`import taichi`, `ti.init(cpu)`, one trivial kernel) so that a load spike hits them alike; medians.
  - render:   clothlab render --scene drape --frames 1 --width 640 --height 360;
  - window:   clothlab run on the same scene and size until its first shaded frame is shown (the window
              prints the process's age then; needs a display or xvfb-run, else it is skipped);
  - fit:      clothlab fit of a small synthetic stack, counting only what lies beyond file I/O;
  - simulate: clothlab simulate of a small scene for 0.5 s, counting only what lies beyond file I/O.
"Warm" runs use the user's Taichi offline cache (CLOTHLAB_TI_CACHE or Taichi's default), filled by an
untimed run of each command first; every "cold" run gets an empty one. CLOTHLAB_STARTUP_PROFILE (app/taichi_tuning/startup_profile.py) splits every run into Taichi's front end, the
kernels' first launches (code generation or cache load), later launches, file I/O, ti.init and the rest.
"""
import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from clothlab.app.bench import common as B

MINIMAL = ("import taichi as ti\nti.init(arch=ti.cpu, log_level=ti.WARN)\n\n@ti.kernel\ndef k():\n    pass\n\n"
           "k()\nti.sync()\n")
TARGETS = {"render": 4.0, "window": 5.0, "fit": 4.0, "simulate": 4.0}
WIDTH, HEIGHT = 640, 360
PARTS = ("init_s", "front_end_s", "compile_s", "launch_s", "io_s")


def clothlab_cmd():
    exe = Path(sys.executable).with_name("clothlab")
    return [str(exe)] if exe.exists() else [sys.executable, "-m", "clothlab.app.commands.cli"]


def display_prefix():
    """How to reach a display for the window: the current one, xvfb-run, or None (skip)."""
    if os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"):
        return []
    if shutil.which("xvfb-run"):
        return ["xvfb-run", "-a", "-s", "-screen 0 1280x800x24"]
    return None


class Runner:
    def __init__(self, work: Path):
        self.work = work
        self.n = 0
        self.env = dict(os.environ)
        self.env.setdefault("VK_ICD_FILENAMES", "/usr/share/vulkan/icd.d/lvp_icd.x86_64.json")
        self.env.pop("CLOTHLAB_TI_FULL_NOTES", None)
        self.env["TI_SKIP_VERSION_CHECK"] = "ON"     # as clothlab sets it (app/taichi_tuning/tiinit.py): no online check

    def commands(self):
        w = self.work
        cl = clothlab_cmd()
        cmds = {
            "render": cl + ["render", "--scene", "drape", "--frames", "1", "--width", str(WIDTH), "--height",
                            str(HEIGHT), "--out", str(w / "frame.png")],
            "fit": cl + ["fit", str(w / "stack"), "--out", str(w / "fit"), "--no-figures"],
            "simulate": cl + ["simulate", "--scene", "hang", "--seconds", "0.5", "--res", "32", "--out",
                              str(w / "sim")],
        }
        pre = display_prefix()
        if pre is not None:
            cmds["window"] = pre + cl + ["run", "--scene", "drape", "--width", str(WIDTH), "--height", str(HEIGHT),
                                         "--exit-after-frames", "1", "--max-fps", "0"]
        return cmds

    def prepare(self):
        """The small stack the fit reads (written once, untimed)."""
        p = subprocess.run(clothlab_cmd() + ["synth", "wool", "--size", "32", "--out", str(self.work / "stack")],
                           capture_output=True, text=True, env=self.env, timeout=600)
        if p.returncode != 0:
            raise RuntimeError(f"clothlab synth failed: {p.stderr.strip()[-300:]}")
        found = sorted((self.work / "stack").glob("*.zip"))
        if found:                       # a fabric is written as UBO_<NAME><size>.zip inside --out
            self.stack = found[0]

    def run(self, name, argv, cold):
        """One timed process -> {"wall_s", profile parts..., "first_frame_s" (window)}."""
        self.n += 1
        env = dict(self.env)
        cache = self.work / f"ticache_cold_{self.n}"
        if cold:
            env["CLOTHLAB_TI_CACHE"] = str(cache)     # warm runs use the user's own kernel cache
        prof = self.work / f"profile_{self.n}.json"
        env["CLOTHLAB_STARTUP_PROFILE"] = str(prof)
        if name == "fit" and getattr(self, "stack", None) is not None:
            argv = [str(self.stack) if a == str(self.work / "stack") else a for a in argv]
        t0 = time.perf_counter()
        p = subprocess.run(argv, capture_output=True, text=True, env=env, timeout=900)
        wall = time.perf_counter() - t0
        if cold:
            shutil.rmtree(cache, ignore_errors=True)
        if p.returncode != 0:
            return {"error": (p.stderr.strip().splitlines() or ["exit %d" % p.returncode])[-1]}
        rec = {"wall_s": wall}
        try:
            rec.update({k: v for k, v in json.loads(prof.read_text()).items() if k != "kernels"})
            rec["top_kernels"] = dict(list(json.loads(prof.read_text())["kernels"].items())[:6])
        except (OSError, ValueError, KeyError):
            pass
        if name == "window":
            ff = [ln for ln in p.stdout.splitlines() if "first shaded frame" in ln]
            if not ff:
                return {"error": "the window never reported its first shaded frame"}
            rec["first_frame_s"] = float(ff[0].split(" at ")[1].split()[0])
        return rec

    def minimal(self, tries=3):
        """Seconds of one run of the minimal program. A run killed by a signal is retried (it measures
        nothing), up to `tries` runs; any other failure is raised at once."""
        path = self.work / "minimal.py"         # a file: Taichi reads a kernel's source from it
        if not path.exists():
            path.write_text(MINIMAL)
        for _ in range(tries):
            t0 = time.perf_counter()
            p = subprocess.run([sys.executable, str(path)], capture_output=True, text=True, env=self.env,
                               timeout=300)
            if p.returncode == 0:
                return time.perf_counter() - t0
            if p.returncode > 0:
                break
            B.log(f"startup: the minimal Taichi program died of signal {-p.returncode}; running it again")
        raise RuntimeError(f"the minimal Taichi program failed (exit {p.returncode}): "
                           f"{(p.stderr.strip() or p.stdout.strip())[-300:]}")


def measure_of(name, rec):
    """The seconds a target compares: the first shaded frame (window), wall minus file I/O (fit,
    simulate), the wall time (render)."""
    if "error" in rec:
        return None
    if name == "window":
        return rec["first_frame_s"]
    if name in ("fit", "simulate"):
        return rec["wall_s"] - rec.get("io_s", 0.0)
    return rec["wall_s"]


def summarise(recs):
    ok = [r for r in recs if "error" not in r]
    if not ok:
        return {"error": recs[0].get("error") if recs else "not run"}
    out = {k: statistics.median([r.get(k, 0.0) for r in ok]) for k in ("wall_s",) + PARTS + ("process_s",)}
    if "first_frame_s" in ok[0]:
        out["first_frame_s"] = statistics.median([r["first_frame_s"] for r in ok])
    out["runs"] = len(ok)
    out["codegen"] = ok[0].get("codegen")          # the code-generation level the command ran at (app/taichi_tuning/codegen.py)
    out["top_kernels"] = ok[len(ok) // 2].get("top_kernels", {})
    return out


def run(mode, out_dir):
    rounds = mode.pick(5, 3, 1)
    cold_rounds = mode.pick(2, 1, 0)
    cold_cmds = mode.pick(("render", "window", "fit", "simulate"), ("render",), ())   # a cold run costs ~15 s
    with tempfile.TemporaryDirectory(prefix="clothlab-startup-") as td:
        r = Runner(Path(td))
        r.prepare()
        cmds = r.commands()
        for name, argv in cmds.items():          # fill the warm cache (and the bundled material's cache)
            rec = r.run(name, argv, cold=False)
            if "error" in rec:
                B.log(f"startup {name}: {rec['error']}")
        minimal, warm, cold = [], {k: [] for k in cmds}, {k: [] for k in cmds}
        minimal.append(r.minimal())                 # warm-up of the interpreter's own caches
        minimal.clear()
        for i in range(rounds):
            minimal.append(r.minimal())
            for name, argv in cmds.items():
                warm[name].append(r.run(name, argv, cold=False))
                minimal.append(r.minimal())
        for i in range(cold_rounds):
            for name, argv in cmds.items():
                if name in cold_cmds:
                    cold[name].append(r.run(name, argv, cold=True))
            minimal.append(r.minimal())
    m = statistics.median(minimal)
    out = {"machine": B.machine_info(), "mode": mode.name, "minimal_s": m, "minimal_runs_s": minimal,
           "setup": {"render": f"drape, 1 frame, {WIDTH}x{HEIGHT}", "window": f"drape, {WIDTH}x{HEIGHT}, until the "
                     "first shaded frame is shown", "fit": "synthetic wool 32x32 stack", "simulate": "hang 32², 0.5 s",
                     "minimal": "import taichi, ti.init(cpu), one trivial kernel"},
           "warm": {k: summarise(v) for k, v in warm.items()},
           "cold": {k: summarise(v) for k, v in cold.items() if v} if cold_rounds else {}}
    targets, ratios = {}, {}
    for name, limit in TARGETS.items():
        s = out["warm"].get(name)
        if not s or "error" in s:
            targets[f"{name}_le_{limit:g}x_minimal"] = {"value": None, "met": False,
                                                       "note": (s or {}).get("error", "not run")}
            continue
        v = measure_of(name, s)
        ratios[name] = v / m
        targets[f"{name}_le_{limit:g}x_minimal"] = {"value": v / m, "met": v / m <= limit}
        if out["cold"].get(name) and "error" not in out["cold"][name]:
            ratios[f"{name}_cold"] = measure_of(name, out["cold"][name]) / m
    out["ratios"] = ratios
    out["targets"] = targets
    for k, v in ratios.items():
        B.log(f"startup {k}: {v:.2f}x the minimal Taichi program ({m:.2f} s)")
    chart(out, out_dir / "startup.png")
    out["charts"] = ["startup.png"]
    out["machine"]["load_avg_1min_end"] = B.load_avg()
    B.write_json(out_dir / "startup.json", out)
    return out


def chart(out, path):
    fig, ax = B.new_figure(size=(7.6, 4.4))
    a = ax[0, 0]
    labels, rows = [], []
    for temp in ("warm", "cold"):
        for name, s in out.get(temp, {}).items():
            if "error" in s:
                continue
            labels.append(f"{name}\n({temp})")
            rows.append(s)
    colours = {"init_s": "C7", "front_end_s": "C0", "compile_s": "C1", "launch_s": "C2", "io_s": "C4"}
    names = {"init_s": "ti.init", "front_end_s": "Taichi front end (AST -> IR)",
             "compile_s": "first launches (codegen / cache load)", "launch_s": "later launches", "io_s": "file I/O"}
    for i, s in enumerate(rows):
        base = 0.0
        for k in PARTS:
            v = s.get(k, 0.0)
            a.bar(i, v, bottom=base, color=colours[k], label=names[k] if i == 0 else None)
            base += v
        total = s.get("first_frame_s", s["wall_s"])
        a.bar(i, max(total - base, 0.0), bottom=base, color="0.85", label="the rest (imports, Python)" if i == 0 else None)
    m = out["minimal_s"]
    a.axhline(m, color="k", lw=0.8, ls=":", label=f"minimal Taichi program ({m:.2f} s)")
    a.axhline(4 * m, color="C3", lw=0.8, ls="--", label="4x minimal")
    a.set_xticks(range(len(labels)))
    a.set_xticklabels(labels, fontsize=7)
    a.set_ylabel("seconds (window: until its first shaded frame)")
    a.legend(fontsize=7)
    a.grid(True, axis="y", alpha=0.3)
    B.save_chart(fig, path)
