"""Simulator benchmarks (`clothlab bench sim`): peers side by side, speed vs accuracy, stability maps, scaling,
tethers, where each solver fails, cloth resolution per scene and the defaults rule. One module per part:
sim_peer, sim_accuracy, sim_stability, sim_scaling, sim_tethers, sim_failure_map, sim_resolution, sim_defaults
(helpers: sim_worlds)."""

from clothlab.app.bench import common as B
from clothlab.app.bench.sim.accuracy import bench_accuracy, chart_accuracy
from clothlab.app.bench.sim.defaults_rule import bench_settled, choose_defaults, targets
from clothlab.app.bench.sim.failure_map import bench_failure_map, chart_failure_map
from clothlab.app.bench.peers.sim_peer import bench_peer, chart_peer
from clothlab.app.bench.sim.resolution import bench_resolution, scene_res_record
from clothlab.app.bench.sim.scaling import bench_scaling, chart_scaling
from clothlab.app.bench.sim.stability import bench_stability, chart_stability, explicit_bound_dt, k_eff
from clothlab.app.bench.sim.tethers import bench_tethers, chart_tethers, tether_targets

__all__ = ["ONLY", "choose_defaults", "explicit_bound_dt", "k_eff", "run"]

ONLY = ("resolution",)          # parts `clothlab bench sim --only PART` runs alone


def run(mode, out_dir, only=None):
    if only == "resolution":
        return run_resolution(mode, out_dir)
    out = {"machine": B.machine_info(), "mode": mode.name}
    out["peer"] = bench_peer(mode)
    chart_peer(out["peer"], out_dir / "sim_peer.png")
    out["speed_accuracy"] = bench_accuracy(mode)
    charts = ["sim_peer.png"] + chart_accuracy(out["speed_accuracy"], out_dir)
    out["stability"] = bench_stability(mode)
    chart_stability(out["stability"], out_dir / "sim_stability.png")
    out["scaling"] = bench_scaling(mode)
    chart_scaling(out["scaling"], out_dir / "sim_scaling.png")
    out["tethers"] = bench_tethers(mode)
    chart_tethers(out["tethers"], out_dir / "sim_tethers.png")
    out["failure_map"] = bench_failure_map(mode)
    chart_failure_map(out["failure_map"], out_dir / "sim_failure_map.png")
    out["resolution"] = bench_resolution(mode)
    out["charts"] = charts + ["sim_stability.png", "sim_scaling.png", "sim_tethers.png", "sim_failure_map.png"]
    out["targets"] = targets(out["speed_accuracy"], out["peer"])
    out["targets"].update(tether_targets(out["tethers"]))
    out["settled"] = bench_settled(mode)
    out["defaults"] = choose_defaults(out["settled"], out["resolution"])
    out["machine"]["load_avg_1min_end"] = B.load_avg()
    B.write_json(out_dir / "sim.json", out)
    B.merge_defaults(out_dir, "sim", out["defaults"])
    return out



def run_resolution(mode, out_dir):
    """`clothlab bench sim --only resolution`: the scene sizes alone -> DIR/sim_resolution.json; a full run also
    puts its pick into the sim record of DIR/defaults.json (the rest of that record is kept: from an earlier run
    into DIR, else the bundled assets/defaults.json)."""
    from clothlab.app.scene.assets import ASSETS

    out = {"machine": B.machine_info(), "mode": mode.name, "resolution": bench_resolution(mode)}
    out["machine"]["load_avg_1min_end"] = B.load_avg()
    B.write_json(out_dir / "sim_resolution.json", out)
    if all("pick" in v for v in out["resolution"]["scenes"].values()):
        rec = (B.read_defaults(out_dir / "defaults.json").get("sim")
               or B.read_defaults(ASSETS / "defaults.json").get("sim") or {})
        rec = {k: v for k, v in rec.items() if not k.startswith("scene_res")}     # no stale scene-size keys
        rec.update(scene_res_record(out["resolution"]))
        B.merge_defaults(out_dir, "sim", rec)
    return out
