"""TALOS push boundary of fixed and adapting designs, side by side in one run.

Design D on TALOS in DART (the dart stage's closed loop, Python MPC, solved every 5 ms), the
walk of studies/step_adaptation.toml (four forward steps, no terminal constraint): a lateral
push (over 0.1 s, on the torso) toward the swing leg's side at mid single support of step 2
(t = 2.3 s: the right foot stands, the left swings, the push is +y). For each ``mpc.adapt``
mode the boundary is the largest impulse [N s] of the ladder lo, lo + step, ... survived with
every smaller one (the study's definition; the ladder stops at the first fall or at hi), and
the table gives the ratio of each mode's boundary to that of the first mode. ``--bisect``
bisects [lo, hi] instead (``--iters`` runs after the two brackets). A mode ``location:0.08`` runs
``location`` with ``mpc.adapt_deviation_max = 0.08``; ``location_timing@ipopt`` sets
``mpc.nlp_solver`` (``location_timing`` alone: the default, gauss_newton); ``--set KEY=VALUE``
sets a design key for every mode; ``--direction in`` pushes toward the stance leg (-y). Every
run is listed (+ survived, x fell): on TALOS survival is not monotonic in the impulse, so a
bisection's bracket is that of its path, not a proof that every smaller push is survived (the
ladder is).

    .venv/bin/python benchmarks/bench_adapt_fullbody.py
        [--modes none,location,location_timing]
        [--lo 10] [--step 2] [--hi 40] [--bisect --iters 4] [--push-time 2.3] [--direction out|in]
        [--set mpc.t_touchdown_min=0.2] [--json PATH]

Results: benchmarks/results/bench_adapt_fullbody.json (or --json PATH), see
benchmarks/common.py.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
from common import Results, sig  # noqa: E402

from workbench.config import Design, Scenario  # noqa: E402
from workbench.sim.fullbody import run_fullbody  # noqa: E402

DESIGN = {"name": "D", "mpc.schedule": "table2_3", "mpc.solve_period": 0.005,
          "walk.stride": 0.2, "robot.model": "talos", "walk.n_steps": 4, "walk.t_final": 1.0,
          "mpc.terminal": "none", "mpc.backend": "python"}
PUSH_DURATION = 0.1


def mode_keys(mode: str) -> dict:
    """The design keys of a mode ``adapt[:deviation_max][@nlp_solver]``."""
    mode, _, nlp = mode.partition("@")
    name, _, dev = mode.partition(":")
    out = {"mpc.adapt": name}
    if dev:
        out["mpc.adapt_deviation_max"] = float(dev)
    if nlp:
        out["mpc.nlp_solver"] = nlp
    return out


def survives(mode: str, impulse: float, t_push: float, sign: float = 1.0,
             extra: dict | None = None) -> tuple[bool, dict]:
    """Whether the walk of `mode` (`mode_keys`) survives a lateral push of `impulse` [N s]
    at t_push, +y (sign 1) or -y (sign -1), with the design keys `extra`."""
    d = Design.from_dict({**DESIGN, **(extra or {}), **mode_keys(mode)}, source="bench")
    sc = Scenario.from_dict({"pushes": [{"t": t_push,
                                         "force": [0.0, sign * impulse / PUSH_DURATION],
                                         "duration": PUSH_DURATION}]})
    m = run_fullbody(d, sc).metrics
    return not m["fell"], m


def boundary(mode: str, lo: float, hi: float, iters: int, t_push: float, sign: float = 1.0,
             extra: dict | None = None) -> dict:
    """Bisection of the survived impulse in [lo, hi] [N s] (lo must be survived, hi not)."""
    runs = []
    for imp in (lo, hi):
        ok, m = survives(mode, imp, t_push, sign, extra)
        runs.append((imp, ok, m.get("footstep_dev_max_mm", 0.0)))
    if not runs[0][1]:
        return {"mode": mode, "lo": 0.0, "hi": lo, "runs": runs}
    if runs[1][1]:
        return {"mode": mode, "lo": hi, "hi": float("inf"), "runs": runs}
    for _ in range(iters):
        mid = 0.5 * (lo + hi)
        ok, m = survives(mode, mid, t_push, sign, extra)
        runs.append((mid, ok, m.get("footstep_dev_max_mm", 0.0)))
        lo, hi = (mid, hi) if ok else (lo, mid)
    return {"mode": mode, "lo": lo, "hi": hi, "runs": runs}


def ladder(mode: str, lo: float, step: float, hi: float, t_push: float, sign: float = 1.0,
           extra: dict | None = None) -> dict:
    """The impulses lo, lo + step, ... <= hi [N s] until the first fall: "lo" is the largest
    survived with every smaller one, "hi" the first that fell (inf if none did)."""
    runs, best, imp = [], 0.0, lo
    while imp <= hi + 1e-9:
        ok, m = survives(mode, imp, t_push, sign, extra)
        runs.append((imp, ok, m.get("footstep_dev_max_mm", 0.0)))
        if not ok:
            return {"mode": mode, "lo": best, "hi": imp, "runs": runs}
        best, imp = imp, imp + step
    return {"mode": mode, "lo": best, "hi": float("inf"), "runs": runs}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--modes", default="none,location,location_timing")
    ap.add_argument("--lo", type=float, default=10.0)
    ap.add_argument("--step", type=float, default=2.0)
    ap.add_argument("--hi", type=float, default=40.0)
    ap.add_argument("--bisect", action="store_true")
    ap.add_argument("--iters", type=int, default=4)
    ap.add_argument("--push-time", type=float, default=2.3)
    ap.add_argument("--direction", choices=("out", "in"), default="out",
                    help="out: +y, toward the swinging left leg; in: -y, toward the stance leg")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="a design key for every mode (a number or a string)")
    ap.add_argument("--json",
                    help="results file (default benchmarks/results/bench_adapt_fullbody.json)")
    a = ap.parse_args()
    res = Results(__file__, a.json)
    extra = {}
    for kv in a.set:
        k, _, v = kv.partition("=")
        for kind in (int, float, str):
            try:
                extra[k] = kind(v)
                break
            except ValueError:
                pass
    sign = 1.0 if a.direction == "out" else -1.0
    out = []
    for mode in a.modes.split(","):
        t0 = time.perf_counter()
        r = boundary(mode, a.lo, a.hi, a.iters, a.push_time, sign, extra) if a.bisect else \
            ladder(mode, a.lo, a.step, a.hi, a.push_time, sign, extra)
        r["wall_s"] = time.perf_counter() - t0
        out.append(r)
        print(f"{mode:16s} survives {r['lo']:6.2f} N s, falls at {r['hi']:6.2f} N s "
              f"({len(r['runs'])} runs, {r['wall_s']:.0f} s): "
              + ", ".join(f"{i:.2f}{'+' if ok else 'x'}" for i, ok, _ in r["runs"]), flush=True)
    base = out[0]["lo"]
    print(f"\n{'mode':16s} {'boundary [N s]':>15s} {'x ' + out[0]['mode']:>10s}")
    how = (f"bisection of [{a.lo}, {a.hi}] N s, {a.iters} iterations" if a.bisect else
           f"ladder {a.lo}, {a.lo + a.step}, ... <= {a.hi} N s to the first fall")
    table = res.table(
        f"TALOS push boundary, push {'+y (out)' if sign > 0 else '-y (in)'} at {a.push_time} s "
        f"over {PUSH_DURATION} s, {how}",
        ["mode", "boundary [N s]", "first fall [N s]", f"x {out[0]['mode']}", "runs",
         "wall [s]"],
        notes=["boundary: the largest impulse survived with every smaller one of the ladder "
               "(a bisection's: of its path); runs: each impulse, + survived, x fell."]
        + ([f"design keys set for every mode: {extra}"] if extra else []))
    for r in out:
        ratio = r["lo"] / base if base > 0 else float("nan")
        print(f"{r['mode']:16s} {r['lo']:15.2f} {ratio:10.2f}")
        table.append([r["mode"], sig(r["lo"]), sig(r["hi"]), sig(ratio),
                      ", ".join(f"{i:g}{'+' if ok else 'x'}" for i, ok, _ in r["runs"]),
                      sig(r["wall_s"])])
    res.write()


if __name__ == "__main__":
    main()
