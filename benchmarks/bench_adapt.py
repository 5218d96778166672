"""Step adaptation on the CP model, side by side in one run: push boundaries, the cost without
pushes, and the per-tick solve times of the QP, Gauss-Newton, IPOPT and sqpmethod (issue 9's
targets; location_timing's boundaries with the default mpc.nlp_solver, gauss_newton).

For design C (``--design``) and each ``mpc.adapt`` mode, a bisection finds the largest COM
velocity push [m/s] survived at mid single support of step 2 (t = 2.3 s, the right foot stands,
the left swings) in three directions: toward the swing leg (+y, where it can step), forward (+x)
and toward the stance leg (-y). The ratios are to the fixed design ("none") of the same run.
Then the nominal walk's CP error of each mode against "none", and the per-tick wall time of the
location QP, of Gauss-Newton, IPOPT and sqpmethod (location_timing) on the same pushed walk,
from Python.

    .venv/bin/python benchmarks/bench_adapt.py [--design C] [--iters 8] [--json PATH]

Results: benchmarks/results/bench_adapt.json (or --json PATH), see benchmarks/common.py.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
from common import Results, sig  # noqa: E402

from workbench.config import Design, Scenario  # noqa: E402
from workbench.sim.nominal import simulate_nominal  # noqa: E402

SCHEDULES = {"C": "table1", "D": "table2_3"}
WALK = {"walk.n_steps": 4, "walk.t_final": 1.0, "mpc.backend": "python"}
MODES = ("none", "location", "location_timing")
DIRECTIONS = {"+y (swing side)": (0.0, 1.0), "+x (forward)": (1.0, 0.0),
              "-y (stance side)": (0.0, -1.0)}
T_PUSH = 2.3


def survives(design: Design, v: float, u) -> bool:
    sc = Scenario.from_dict({"name": "p", "pushes": [{"t": T_PUSH, "dv": [v * u[0], v * u[1]]}]})
    return not simulate_nominal(design, sc).metrics["diverged"]


def boundary(design: Design, u, iters: int, hi: float = 2.0) -> float:
    lo = 0.0
    if survives(design, hi, u):
        return hi
    for _ in range(iters):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if survives(design, mid, u) else (lo, mid)
    return lo


def tick_times(design: Design) -> dict:
    sc = Scenario.from_dict({"name": "p", "pushes": [{"t": T_PUSH, "dv": [0.0, 0.3]}]})
    m = simulate_nominal(design, sc).metrics
    return {k: m.get(k) for k in ("qp_solve_median_us", "qp_solve_max_us",
                                  "nlp_solve_median_us", "nlp_solve_max_us", "nlp_iter_mean",
                                  "nlp_solves", "nlp_fallbacks", "diverged")}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--design", default="C", choices=sorted(SCHEDULES))
    ap.add_argument("--iters", type=int, default=8)
    ap.add_argument("--json", help="results file (default benchmarks/results/bench_adapt.json)")
    a = ap.parse_args()
    res = Results(__file__, a.json)
    btable = res.table(
        f"Push boundary [m/s] of design {a.design} at {T_PUSH} s (mid single support), bisection "
        f"of {a.iters} iterations", ["direction", *MODES,
                                     *(f"{m} / none" for m in MODES[1:])])
    base = Design.from_dict({**WALK, "name": a.design, "mpc.schedule": SCHEDULES[a.design]})
    designs = {m: base.with_updates(**{"mpc.adapt": m}) for m in MODES}
    out: dict = {"design": a.design, "t_push_s": T_PUSH, "boundary_m_s": {}, "cp_err_rms_mm": {},
                 "ticks": {}}
    t0 = time.perf_counter()
    print(f"design {a.design}, push at {T_PUSH} s (mid single support), bisection {a.iters} "
          "iterations [m/s]")
    print(f"{'direction':18s}" + "".join(f"{m:>18s}" for m in MODES) + "   ratios to none")
    for name, u in DIRECTIONS.items():
        b = {m: boundary(d, u, a.iters) for m, d in designs.items()}
        out["boundary_m_s"][name] = b
        ratios = "  ".join(f"{b[m] / b['none']:.2f}x" if b["none"] else "-" for m in MODES[1:])
        print(f"{name:18s}" + "".join(f"{b[m]:18.3f}" for m in MODES) + f"   {ratios}")
        btable.append([name, *(sig(b[m]) for m in MODES),
                       *(sig(b[m] / b["none"]) if b["none"] else None for m in MODES[1:])])
    e = {m: simulate_nominal(d).metrics["cp_err_rms_mm"] for m, d in designs.items()}
    out["cp_err_rms_mm"] = e
    print("nominal CP error rms [mm]: " + ", ".join(
        f"{m} {e[m]:.3f} ({e[m] / e['none'] - 1:+.1%})" for m in MODES))
    res.table("Nominal walk (no push): CP error rms", ["mode", "CP err rms [mm]", "vs none [%]"],
              [[m, sig(e[m]), sig((e[m] / e["none"] - 1) * 100, 2)] for m in MODES])
    ttable = res.table(
        "Per tick from Python, the walk pushed at 0.3 m/s toward the swing leg",
        ["solver", "step median [us]", "step max [us]", "NLP median [us]", "NLP max [us]",
         "NLP iterations (mean)", "NLP ticks", "NLP fallbacks", "diverged"],
        notes=["step: the whole solve of the tick (the location QP; for location_timing also "
               "the timing NLP); NLP: the timing solve alone."])
    runs = {"location QP": designs["location"]} | {
        f"location_timing {s}": designs["location_timing"].with_updates(
            **{"mpc.nlp_solver": s}) for s in ("gauss_newton", "ipopt", "sqpmethod")}
    print("per tick, pushed walk (0.3 m/s +y), from Python [us]:")
    for name, d in runs.items():
        t = tick_times(d)
        out["ticks"][name] = t
        nlp = "" if t["nlp_solve_median_us"] is None else (
            f"; NLP median {t['nlp_solve_median_us']:.0f}, max {t['nlp_solve_max_us']:.0f} "
            f"({t['nlp_iter_mean']:.1f} iterations, {t['nlp_solves']} NLP ticks, "
            f"{t['nlp_fallbacks']} fallbacks)")
        print(f"  {name:28s} step median {t['qp_solve_median_us']:.0f}, max "
              f"{t['qp_solve_max_us']:.0f}{nlp}")
        ttable.append([name, sig(t["qp_solve_median_us"]), sig(t["qp_solve_max_us"]),
                       sig(t["nlp_solve_median_us"]), sig(t["nlp_solve_max_us"]),
                       sig(t["nlp_iter_mean"]), t["nlp_solves"], t["nlp_fallbacks"],
                       bool(t["diverged"])])
    out["wall_s"] = time.perf_counter() - t0
    print(f"wall {out['wall_s']:.0f} s")
    res.write()


if __name__ == "__main__":
    main()
