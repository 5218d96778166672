"""Push ladders of the step-adaptation designs on the physical CP model: does the MPC ever
command a ZMP where no foot stands?

Design C of studies/step_adaptation.toml (Table 1, 4 steps, terminal "none"; ``--design D``:
Tables 2-3) with the exact double-support hull (``mpc.ds_polygon = "hull"``, ``--ds-polygon``
to change), a COM velocity push at mid single support of step 2 (t = 2.3 s, the right foot
stands, the left swings; ``--t-push``), outward (+y, toward the swing leg) and inward (-y)
(``--directions``, also fwd: +x), on a ladder of 0.05 m/s rungs from 0.05 m/s
up to the first rung that diverges (or ``--top``), for the fixed design ("none"), ``location``
and ``location_timing`` (IPOPT). Per rung: survived or not, the commanded ZMP's largest
distance outside the true support (``zmp_violation_max_mm``) and the time the plant saturated
the applied ZMP on the support's edge (``zmp_saturated_s``). The last line per mode and
direction: the largest commanded violation of the survived rungs (the MPC must stay within
1 mm of the support).

    .venv/bin/python benchmarks/bench_adapt_ladder.py [--modes none,location] [--design D]
        [--t-push 2.75] [--directions out,in,fwd] [--json out.json]
"""

from __future__ import annotations

import argparse
import json
import time

from workbench.config import Design, Scenario
from workbench.sim.nominal import simulate_nominal

BASE = {"walk.n_steps": 4, "walk.t_final": 1.0, "mpc.terminal": "none", "mpc.backend": "python"}
SCHEDULES = {"C": "table1", "D": "table2_3"}
MODES = ("none", "location", "location_timing")
DIRECTIONS = {"out": (0.0, 1.0), "in": (0.0, -1.0), "fwd": (1.0, 0.0)}
T_PUSH = 2.3
RUNG = 0.05


def ladder(design: Design, u, top: float, t_push: float = T_PUSH) -> list[dict]:
    """The rungs 0.05, 0.10, ... m/s up to the first that diverges (included) or `top`."""
    rows, k = [], 1
    while k * RUNG <= top + 1e-9:
        v = round(k * RUNG, 3)
        sc = Scenario.from_dict({"name": "p", "pushes": [{"t": t_push,
                                                          "dv": [u[0] * v, u[1] * v]}]})
        m = simulate_nominal(design, sc).metrics
        rows.append({"v": v, "survived": not m["diverged"],
                     "zmp_violation_max_mm": m["zmp_violation_max_mm"],
                     "zmp_saturated_s": m["zmp_saturated_s"]})
        if m["diverged"]:
            break
        k += 1
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--modes", default=",".join(MODES))
    ap.add_argument("--ds-polygon", default="hull", choices=("hull", "box"))
    ap.add_argument("--top", type=float, default=1.2, help="highest rung [m/s]")
    ap.add_argument("--design", default="C", choices=sorted(SCHEDULES))
    ap.add_argument("--t-push", type=float, default=T_PUSH, help="push time [s]")
    ap.add_argument("--directions", default="out,in", help="of out (+y), in (-y), fwd (+x)")
    ap.add_argument("--json")
    a = ap.parse_args()
    base = Design.from_dict({**BASE, "name": a.design, "mpc.schedule": SCHEDULES[a.design],
                             "mpc.ds_polygon": a.ds_polygon})
    out: dict = {"design": a.design, "t_push_s": a.t_push, "ds_polygon": a.ds_polygon,
                 "ladders": {}}
    t0 = time.perf_counter()
    print(f"design {a.design}, ds_polygon {a.ds_polygon}, push at {a.t_push} s, rungs of "
          f"{RUNG} m/s: v [m/s]  survived  zmp_violation_max_mm  zmp_saturated_s")
    for mode in a.modes.split(","):
        d = base.with_updates(**{"mpc.adapt": mode})
        for name in a.directions.split(","):
            t1 = time.perf_counter()
            rows = ladder(d, DIRECTIONS[name], a.top, a.t_push)
            out["ladders"][f"{mode} {name}"] = rows
            print(f"{mode} {name}:")
            for r in rows:
                print(f"  {r['v']:5.2f}  {'yes' if r['survived'] else 'NO ':3s}  "
                      f"{r['zmp_violation_max_mm']:10.3f}  {r['zmp_saturated_s']:8.3f}")
            ok = [r["zmp_violation_max_mm"] for r in rows if r["survived"]]
            best = max((r["v"] for r in rows if r["survived"]), default=0.0)
            print(f"  survived up to {best:.2f} m/s; commanded violation of survived rungs "
                  f"max {max(ok, default=0.0):.6f} mm ({time.perf_counter() - t1:.0f} s)")
    out["wall_s"] = time.perf_counter() - t0
    print(f"wall {out['wall_s']:.0f} s")
    if a.json:
        with open(a.json, "w") as f:
            json.dump(out, f, indent=1)


if __name__ == "__main__":
    main()
