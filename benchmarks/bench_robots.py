"""Every shipped robot in one run: design D walks nominal and pushed in DART; real-time factor and
the controller / physics split, with the model check's numbers (COM height range, largest stride).

Per robot (`models/*.toml`): design D (Tables 2 and 3, MPC every 2 ms, the Python MPC step),
``walk.n_steps`` 8 at the robot's stride (`STRIDES`), nominal and pushed (a lateral push of
1 N s per kg of the robot's mass at 2 s, over 0.1 s: TALOS's 9 N s of paper_experiment scaled by
the mass). Printed: fell or not, CP error rms [mm], RTF = simulated time / loop wall time,
physics time (servo commands, push, DART step) and controller time (IK + COM reference + MPC)
per tick [us] and their ratio; then the model check's reachable standing COM height range and
largest stride of a four-step walk (IK, `workbench.report.model_check`). Each walk runs in a
fresh process one after the other (the machine is shared: the RTF is the wall clock's).

    .venv/bin/python benchmarks/bench_robots.py                 # all robots, nominal and push
    .venv/bin/python benchmarks/bench_robots.py --robots g1,icub --no-push

Results: benchmarks/results/bench_robots.json (or --json PATH), see benchmarks/common.py.
"""

import argparse
import json
import pathlib
import subprocess
import sys

ROOT = pathlib.Path(__file__).resolve().parents[1]
#: robot -> stride [m] of its 8-step walk (models/README.md, "The shipped robots")
STRIDES = {"talos": 0.2, "g1": 0.2, "romeo": 0.1, "icub": 0.1}
#: lateral push per kg of the robot [N s / kg] (paper_experiment: 9 N s on TALOS's ~90 kg)
PUSH_PER_KG = 0.1
CONTROLLER = ("ik", "com_ref", "mpc")


def worker(robot: str, push: bool, n_steps: int) -> None:
    from workbench.config import Design, Scenario
    from workbench.sim.fullbody import run_fullbody
    from workbench.sim.ik import KinematicModel
    from workbench.sim.robot import load_robot_spec

    d = Design.from_dict({"name": "D", "mpc.schedule": "table2_3", "mpc.terminal": "none",
                          "mpc.solve_period": 0.002, "walk.n_steps": n_steps,
                          "walk.stride": STRIDES[robot], "robot.model": robot},
                         source="benchmarks/bench_robots.py")
    sc = None
    if push:
        mass = KinematicModel(load_robot_spec(robot)).mass
        sc = Scenario.from_dict({"name": "push", "pushes": [
            {"t": 2.0, "force": [0.0, PUSH_PER_KG * mass / 0.1], "duration": 0.1}]})
    m = run_fullbody(d, sc).metrics
    keep = {k: v for k, v in m.items() if k.startswith("time_") or k in (
        "fell", "fall_reason", "cp_err_rms_mm", "rtf", "sim_time_s", "mass_kg")}
    print(json.dumps(keep))


def run_one(robot: str, push: bool, n_steps: int) -> dict:
    out = subprocess.run([sys.executable, __file__, "--worker", robot, "--n-steps", str(n_steps)]
                         + (["--push"] if push else []), capture_output=True, text=True,
                         cwd=ROOT, check=False)
    lines = [ln for ln in out.stdout.splitlines() if ln.startswith("{")]
    if out.returncode or not lines:
        return {"error": (out.stderr.strip().splitlines() or ["?"])[-1]}
    return json.loads(lines[-1])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--robots", default=",".join(STRIDES))
    ap.add_argument("--no-push", action="store_true")
    ap.add_argument("--n-steps", type=int, default=8)
    ap.add_argument("--worker")
    ap.add_argument("--push", action="store_true")
    ap.add_argument("--json", help="results file (default benchmarks/results/bench_robots.json)")
    a = ap.parse_args()
    if a.worker:
        worker(a.worker, a.push, a.n_steps)
        return
    # not at the top: a worker must not import this tree's package before its own (old trees)
    sys.path.insert(0, str(ROOT / "benchmarks"))
    from common import Results, sig
    res = Results(__file__, a.json)
    table = res.table(
        f"Design D, {a.n_steps} steps, each shipped robot in DART (Python MPC step, each walk in "
        f"a fresh process)", ["robot", "mass [kg]", "stride [m]", "scenario", "fell",
                              "CP err rms [mm]", "RTF", "physics [us/tick]",
                              "controller [us/tick]", "controller / physics"],
        notes=[f"push: {PUSH_PER_KG} N s per kg of the robot sideways at 2 s over 0.1 s; RTF: "
               "simulated time / loop wall time (the wall clock of a shared machine: compare "
               "within a run); controller: IK + COM reference + MPC."])
    model = res.table("The model check's numbers (IK, `workbench.report.model_check`)",
                      ["robot", "standing COM height reachable [m]", "model's COM height [m]",
                       "largest stride, 4 steps [m]"])
    from workbench.report.model_check import _design, com_range, largest_stride
    from workbench.sim.dart_world import DartWorld
    from workbench.sim.ik import KinematicModel
    from workbench.sim.robot import load_robot_spec

    head = (f"{'robot':<6} {'mass':>5} {'stride':>6} {'scenario':<8} {'fell':<5} "
            f"{'CP rms':>6} {'RTF':>5} {'phys us':>7} {'ctrl us':>7} {'ctrl/phys':>9}")
    print(head)
    facts = []
    for robot in a.robots.split(","):
        spec = load_robot_spec(robot)
        world = DartWorld(spec, KinematicModel(spec))
        rng = com_range(world, _design(robot, 0.1))
        big = largest_stride(world, robot)
        facts.append(f"{robot}: COM height reachable standing {rng[0]:.2f} - {rng[1]:.2f} m "
                     f"(model {spec.com_height} m), largest stride {big:.3f} m (IK, 4 steps)")
        model.append([robot, f"{rng[0]:.2f} - {rng[1]:.2f}", spec.com_height, sig(big)])
        for push in ((False,) if a.no_push else (False, True)):
            m = run_one(robot, push, a.n_steps)
            name = "push" if push else "nominal"
            if "error" in m:
                print(f"{robot:<6} {'':>5} {STRIDES[robot]:>6.2f} {name:<8} error: {m['error']}")
                table.append([robot, None, STRIDES[robot], name, f"error: {m['error']}"]
                             + [None] * 5)
                continue
            ticks = m["sim_time_s"] / 1e-3
            phys = m["time_physics_s"] / ticks * 1e6
            ctrl = sum(m[f"time_{k}_s"] for k in CONTROLLER) / ticks * 1e6
            fell = f"yes ({m['fall_reason']})" if m["fell"] else "no"
            print(f"{robot:<6} {m['mass_kg']:>5.1f} {STRIDES[robot]:>6.2f} {name:<8} {fell:<5} "
                  f"{m['cp_err_rms_mm']:>6.1f} {m['rtf']:>5.2f} {phys:>7.0f} {ctrl:>7.0f} "
                  f"{ctrl / phys:>9.2f}")
            table.append([robot, sig(m["mass_kg"]), STRIDES[robot], name, fell,
                          sig(m["cp_err_rms_mm"]), sig(m["rtf"]), sig(phys), sig(ctrl),
                          sig(ctrl / phys)])
    print()
    print("\n".join(facts))
    res.write()


if __name__ == "__main__":
    main()
