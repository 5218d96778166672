"""TALOS push boundary of fixed and adapting designs, side by side in one run.

Design D on TALOS in DART (the dart stage's closed loop, MPC solved every 5 ms, on the Python
step or with ``--backend c`` the compiled one), the walk of studies/step_adaptation.toml (four
forward steps, no terminal constraint): a push (over 0.1 s, on the torso) at mid single
support of step 2 (t = 2.3 s: the right foot stands, the left swings), by default lateral
toward the swing leg's side (+y; ``--direction`` in, forward, backward). For each ``mpc.adapt``
mode the boundary is the largest impulse [N s] of the ladder lo, lo + step, ... survived with
every smaller one (the study's definition; the ladder stops at the first fall or at hi), and
the table gives the ratio of each mode's boundary to that of the first mode. ``--bisect``
bisects [lo, hi] instead (``--iters`` runs after the two brackets). A mode ``location:0.08`` runs
``location`` with ``mpc.adapt_deviation_max = 0.08``; ``location_timing@ipopt`` sets
``mpc.nlp_solver`` (``location_timing`` alone: the default, gauss_newton); ``--set KEY=VALUE``
sets a design key for every mode. Every run is listed (+ survived, x fell): on TALOS survival
is not monotonic in the impulse, so a bisection's bracket is that of its path, not a proof
that every smaller push is survived (the ladder is). The impulses are also given as the
velocity change [m/s] of the whole robot (impulse / DART's mass).

``--nominal N`` runs instead the unpushed walk of every mode N times, interleaved (mode 1,
mode 2, ..., mode 1, ...) so that every mode sees the same machine load, and gives per mode
the CP error rms [mm] (the cost of adapting without pushes) and the median real-time factors,
each against the first mode: on the wall clock (the loop's, the run's ``rtf``) and on the
process's CPU clock (simulated time over the whole run's CPU time: on a machine shared with
other jobs the wall clock measures them too).

    .venv/bin/python benchmarks/bench_adapt_fullbody.py
        [--modes none,location,location_timing] [--backend python|c]
        [--lo 10] [--step 2] [--hi 40] [--bisect --iters 4] [--push-time 2.3]
        [--direction out|in|forward|backward] [--nominal 3]
        [--set mpc.t_touchdown_min=0.2] [--json PATH]

Results: benchmarks/results/bench_adapt_fullbody.json (or --json PATH; a --nominal run:
bench_adapt_fullbody_nominal.json), see benchmarks/common.py.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
from common import Results, sig  # noqa: E402

from workbench.codegen.loop import controller_factory  # noqa: E402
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


#: push direction -> unit force (x, y): out = +y, toward the swinging left leg; in = -y,
#: toward the stance leg; forward = +x, backward = -x
DIRECTIONS = {"out": (0.0, 1.0), "in": (0.0, -1.0), "forward": (1.0, 0.0),
              "backward": (-1.0, 0.0)}


def run(mode: str, scenario: Scenario, extra: dict | None = None) -> dict:
    """The metrics of the walk of `mode` (`mode_keys`, the design keys `extra`) under
    `scenario`; with ``mpc.backend = "c"`` on the compiled step (`controller_factory`: the
    run's MPC design, built once and cached)."""
    d = Design.from_dict({**DESIGN, **(extra or {}), **mode_keys(mode)}, source="bench")
    make = controller_factory() if d.mpc.backend == "c" else None
    return run_fullbody(d, scenario, controller=make).metrics


def survives(mode: str, impulse: float, t_push: float, sign=1.0,
             extra: dict | None = None) -> tuple[bool, dict]:
    """Whether the walk of `mode` (`mode_keys`) survives a push of `impulse` [N s] at
    t_push along `sign`: a `DIRECTIONS` name or unit (x, y), or a number s for (0, s) (lateral,
    +y for 1), with the design keys `extra`."""
    ux, uy = DIRECTIONS[sign] if isinstance(sign, str) else \
        (0.0, float(sign)) if isinstance(sign, (int, float)) else sign
    f = impulse / PUSH_DURATION
    sc = Scenario.from_dict({"pushes": [{"t": t_push, "force": [ux * f, uy * f],
                                         "duration": PUSH_DURATION}]})
    m = run(mode, sc, extra)
    return not m["fell"], m


def nominal(modes: list[str], repeat: int, extra: dict | None = None) -> list[dict]:
    """Each mode's unpushed walk `repeat` times, interleaved: per mode the CP error rms [mm]
    (the same every repeat: the run is deterministic), whether it fell, and per repeat the
    real-time factors: ``rtf`` of the loop on the wall clock (the run's metric) and
    ``rtf_cpu``, simulated time over the process's CPU time for the whole run (set-up
    included: on a machine shared with other jobs the wall clock measures them too)."""
    out = {m: {"mode": m, "rtf": [], "rtf_cpu": []} for m in modes}
    for _ in range(repeat):
        for mode in modes:
            c0 = time.process_time()
            m = run(mode, Scenario(), extra)
            cpu = time.process_time() - c0
            r = out[mode]
            r.update(cp_err_rms_mm=m["cp_err_rms_mm"], fell=bool(m["fell"]))
            r["rtf"].append(m["rtf"])
            r["rtf_cpu"].append(m["sim_time_s"] / cpu)
    return list(out.values())


def boundary(mode: str, lo: float, hi: float, iters: int, t_push: float, sign: float = 1.0,
             extra: dict | None = None) -> dict:
    """Bisection of the survived impulse in [lo, hi] [N s] (lo must be survived, hi not)."""
    runs = []
    for imp in (lo, hi):
        ok, m = survives(mode, imp, t_push, sign, extra)
        runs.append((imp, ok, m.get("footstep_dev_max_mm", 0.0)))
        mass = m["mass_kg"]
    if not runs[0][1]:
        return {"mode": mode, "lo": 0.0, "hi": lo, "runs": runs, "mass_kg": mass}
    if runs[1][1]:
        return {"mode": mode, "lo": hi, "hi": float("inf"), "runs": runs, "mass_kg": mass}
    for _ in range(iters):
        mid = 0.5 * (lo + hi)
        ok, m = survives(mode, mid, t_push, sign, extra)
        runs.append((mid, ok, m.get("footstep_dev_max_mm", 0.0)))
        lo, hi = (mid, hi) if ok else (lo, mid)
    return {"mode": mode, "lo": lo, "hi": hi, "runs": runs, "mass_kg": mass}


def ladder(mode: str, lo: float, step: float, hi: float, t_push: float, sign: float = 1.0,
           extra: dict | None = None) -> dict:
    """The impulses lo, lo + step, ... <= hi [N s] until the first fall: "lo" is the largest
    survived with every smaller one, "hi" the first that fell (inf if none did)."""
    runs, best, imp = [], 0.0, lo
    while imp <= hi + 1e-9:
        ok, m = survives(mode, imp, t_push, sign, extra)
        runs.append((imp, ok, m.get("footstep_dev_max_mm", 0.0)))
        mass = m["mass_kg"]
        if not ok:
            return {"mode": mode, "lo": best, "hi": imp, "runs": runs, "mass_kg": mass}
        best, imp = imp, imp + step
    return {"mode": mode, "lo": best, "hi": float("inf"), "runs": runs, "mass_kg": mass}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--modes", default="none,location,location_timing")
    ap.add_argument("--lo", type=float, default=10.0)
    ap.add_argument("--step", type=float, default=2.0)
    ap.add_argument("--hi", type=float, default=40.0)
    ap.add_argument("--bisect", action="store_true")
    ap.add_argument("--iters", type=int, default=4)
    ap.add_argument("--push-time", type=float, default=2.3)
    ap.add_argument("--direction", choices=tuple(DIRECTIONS), default="out",
                    help="out: +y, toward the swinging left leg; in: -y, toward the stance leg; "
                         "forward: +x; backward: -x")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="a design key for every mode (a number or a string)")
    ap.add_argument("--backend", choices=("python", "c"), default="python",
                    help="mpc.backend of every mode (c: the compiled step, built once, cached)")
    ap.add_argument("--nominal", type=int, default=0, metavar="N",
                    help="unpushed walks, N interleaved repeats: CP error and real-time factor")
    ap.add_argument("--json", help="results file (default benchmarks/results/"
                    "bench_adapt_fullbody.json, bench_adapt_fullbody_nominal.json with --nominal)")
    a = ap.parse_args()
    extra = {}
    for kv in a.set:
        k, _, v = kv.partition("=")
        for kind in (int, float, str):
            try:
                extra[k] = kind(v)
                break
            except ValueError:
                pass
    extra.setdefault("mpc.backend", a.backend)
    modes = a.modes.split(",")
    if a.nominal:
        res = nominal(modes, a.nominal, extra)
        e0 = res[0]["cp_err_rms_mm"]
        r0, c0 = (statistics.median(res[0][k]) for k in ("rtf", "rtf_cpu"))
        print(f"backend {a.backend}, {a.nominal} repeats, median real-time factors "
              f"(wall: the loop; CPU: the whole run)")
        print(f"{'mode':16s} {'CP err rms [mm]':>16s} {'x ' + modes[0]:>10s} {'RTF wall':>9s} "
              f"{'x ' + modes[0]:>10s} {'RTF CPU':>8s} {'x ' + modes[0]:>10s}  fell  "
              "RTF CPU per repeat")
        for r in res:
            rtf, rc = statistics.median(r["rtf"]), statistics.median(r["rtf_cpu"])
            print(f"{r['mode']:16s} {r['cp_err_rms_mm']:16.2f} {r['cp_err_rms_mm'] / e0:10.3f} "
                  f"{rtf:9.3f} {rtf / r0:10.3f} {rc:8.3f} {rc / c0:10.3f}  "
                  f"{'yes' if r['fell'] else 'no ':4s}  "
                  + ", ".join(f"{x:.3f}" for x in r["rtf_cpu"]))
        res_file = Results(__file__, a.json or Path(__file__).parent / "results"
                           / "bench_adapt_fullbody_nominal.json")
        table = res_file.table(
            f"TALOS unpushed walk per mode, backend {a.backend}, {a.nominal} interleaved repeats",
            ["mode", "CP err rms [mm]", f"x {modes[0]}", "RTF wall", f"x {modes[0]}",
             "RTF CPU", f"x {modes[0]}", "fell"],
            notes=["RTF wall: the loop's real-time factor on the wall clock (median); RTF CPU: "
                   "simulated time over the whole run's CPU time (median; the shared machine's "
                   "wall clock also measures the other jobs)."]
            + ([f"design keys set for every mode: {extra}"] if extra else []))
        for r in res:
            rtf, rc = statistics.median(r["rtf"]), statistics.median(r["rtf_cpu"])
            table.append([r["mode"], sig(r["cp_err_rms_mm"]), sig(r["cp_err_rms_mm"] / e0),
                          sig(rtf), sig(rtf / r0), sig(rc), sig(rc / c0),
                          "yes" if r["fell"] else "no"])
        res_file.write()
        return
    sign = a.direction
    out = []
    for mode in modes:
        t0 = time.perf_counter()
        r = boundary(mode, a.lo, a.hi, a.iters, a.push_time, sign, extra) if a.bisect else \
            ladder(mode, a.lo, a.step, a.hi, a.push_time, sign, extra)
        r["wall_s"] = time.perf_counter() - t0
        out.append(r)
        print(f"{mode:16s} survives {r['lo']:6.2f} N s, falls at {r['hi']:6.2f} N s "
              f"({len(r['runs'])} runs, {r['wall_s']:.0f} s): "
              + ", ".join(f"{i:.2f}{'+' if ok else 'x'}" for i, ok, _ in r["runs"]), flush=True)
    base = out[0]["lo"]
    print(f"\n{a.direction}, push at {a.push_time} s, backend {a.backend}")
    print(f"{'mode':16s} {'boundary [N s]':>15s} {'[m/s]':>6s} {'falls at [N s]':>15s} "
          f"{'x ' + out[0]['mode']:>10s}")
    for r in out:
        ratio = r["lo"] / base if base > 0 else float("nan")
        print(f"{r['mode']:16s} {r['lo']:15.2f} {r['lo'] / r['mass_kg']:6.3f} {r['hi']:15.2f} "
              f"{ratio:10.2f}")
    how = (f"bisection of [{a.lo}, {a.hi}] N s, {a.iters} iterations" if a.bisect else
           f"ladder {a.lo}, {a.lo + a.step}, ... <= {a.hi} N s to the first fall")
    res = Results(__file__, a.json)
    table = res.table(
        f"TALOS push boundary, push {a.direction} at {a.push_time} s over {PUSH_DURATION} s, "
        f"backend {a.backend}, {how}",
        ["mode", "boundary [N s]", "boundary [m/s]", "first fall [N s]", f"x {out[0]['mode']}",
         "runs", "wall [s]"],
        notes=["boundary: the largest impulse survived with every smaller one of the ladder "
               "(a bisection's: of its path), also as the whole robot's velocity change; "
               "runs: each impulse, + survived, x fell."]
        + ([f"design keys set for every mode: {extra}"] if extra else []))
    for r in out:
        ratio = r["lo"] / base if base > 0 else float("nan")
        table.append([r["mode"], sig(r["lo"]), sig(r["lo"] / r["mass_kg"]), sig(r["hi"]),
                      sig(ratio), ", ".join(f"{i:g}{'+' if ok else 'x'}" for i, ok, _ in r["runs"]),
                      sig(r["wall_s"])])
    res.write()

if __name__ == "__main__":
    main()
