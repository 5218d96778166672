"""Full-body benchmark: the 11 s walk of design D on TALOS in DART.

Prints the real-time factor, the time split (physics / IK / MPC / rest) and whether the walk
completes, without and with the lateral push of 9 N s (90 N for 0.1 s on the torso at 2 s).

    .venv/bin/python benchmarks/bench_fullbody.py            # both runs
    .venv/bin/python benchmarks/bench_fullbody.py --no-push  # nominal only
    .venv/bin/python benchmarks/bench_fullbody.py --ablation # + the pushed walk with the previous
                                                             #   open-loop COM reference etc.
    .venv/bin/python benchmarks/bench_fullbody.py --boundary # + push boundary (bisection, ~6 min)
"""

import argparse
import json

from workbench.config import Design, Scenario
from workbench.sim.fullbody import run_fullbody
from workbench.study.push_boundary import push_boundary

DESIGN_D = {"name": "D", "mpc.schedule": "table2_3", "mpc.solve_period": 0.002,
            "walk.n_steps": 8, "walk.stride": 0.2, "robot.model": "talos"}
PUSH = {"name": "push9Ns", "pushes": [{"t": 2.0, "force": [0, 90], "duration": 0.1}]}
#: controller variants of the pushed walk (scenario options of workbench.sim.fullbody.OPTIONS)
ABLATION = {
    "open-loop COM reference (previous)": {"com_ref": "feedforward", "zmp_gain": 1e-4},
    "LIPM reference, no sync": {"com_sync_tau": 0.0, "com_vsync_tau": 0.0},
    "synced reference, no eq. (24)": {"zmp_gain": 0.0},
}


def report(name, m):
    rest = m["wall_s"] - m["time_setup_s"] - m["time_physics_s"] - m["time_ik_s"] - m["time_mpc_s"]
    print(f"[{name}] fell={m['fell']} reason={m['fall_reason'] or '-'} "
          f"fall_t={m['fall_time_s']} steps={m['steps_completed']}/{m['n_steps']} "
          f"ended_standing={m['ended_standing']}")
    print(f"[{name}] sim {m['sim_time_s']:.3f} s, wall {m['wall_s']:.2f} s: RTF {m['rtf']:.2f} "
          f"(loop), {m['rtf_with_setup']:.2f} (with setup)")
    print(f"[{name}] split: setup {m['time_setup_s']:.2f} s, physics {m['time_physics_s']:.2f} s,"
          f" IK+COM ref {m['time_ik_s']:.2f} s, MPC {m['time_mpc_s']:.2f} s, rest {rest:.2f} s")
    print(f"[{name}] CP err rms {m['cp_err_rms_mm']:.1f} mm max {m['cp_err_max_mm']:.1f} mm, "
          f"ZMP track rms {m['zmp_track_rms_mm']:.1f} mm ({m['zmp_track_rms_20ms_mm']:.1f} mm "
          f"on 20 ms averages), ZMP margin min "
          f"{m['zmp_margin_min_mm']:.1f} mm, slip {m['foot_slip_max_mm']:.2f} mm, "
          f"QP median {m['qp_solve_median_us']:.0f} us, solves {m['n_solves']}, "
          f"fallbacks {m['fallback_count']}")


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--no-push", action="store_true")
    ap.add_argument("--boundary", action="store_true")
    ap.add_argument("--ablation", action="store_true")
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args()
    d = Design.from_dict(DESIGN_D, source="benchmarks/bench_fullbody.py")
    out = {}
    m = run_fullbody(d, Scenario()).metrics
    report("nominal", m)
    out["nominal"] = m
    if not a.no_push:
        m = run_fullbody(d, Scenario.from_dict(PUSH)).metrics
        report("push 9 N s", m)
        out["push"] = m
    if a.ablation:
        for name, ex in ABLATION.items():
            m = run_fullbody(d, Scenario.from_dict({**PUSH, **ex})).metrics
            report(f"push 9 N s, {name}", m)
            out[f"push, {name}"] = m
    if a.boundary:
        # the whole walk: a large push can end in a fall seconds later (-y, 18.75 N s: at 7.9 s)
        for name, u in (("lateral +y", (0, 1)), ("forward +x", (1, 0)), ("lateral -y", (0, -1))):
            b = push_boundary(d, u, t_push=2.0, duration=0.1, lo=0.0, hi=30.0, tol=0.25,
                              sim_duration=None)
            print(f"[boundary {name}] survives {b['impulse_Ns']} N s, falls at "
                  f"{b.get('fall_impulse_Ns')} N s; runs {b['runs']}")
            out[f"boundary {name}"] = b
    if a.json:
        print(json.dumps(out, default=str))


if __name__ == "__main__":
    main()
