"""Push ladders of the step-adaptation designs on the physical CP model: does the MPC ever
command a ZMP where no foot stands?

Design C of studies/step_adaptation.toml (Table 1, 4 steps, terminal "none"; ``--design D``:
Tables 2-3) with the exact double-support hull (``mpc.ds_polygon = "hull"``, ``--ds-polygon``
to change), a COM velocity push at mid single support of step 2 (t = 2.3 s, the right foot
stands, the left swings; ``--t-push``), outward (+y, toward the swing leg) and inward (-y)
(``--directions``, also fwd: +x), on a ladder of 0.05 m/s rungs (``--rung``) from one rung
up to the first rung that diverges (or ``--top``), for the fixed design ("none"), ``location``
and ``location_timing`` solved by Gauss-Newton QPs (``location_timing@gauss_newton``, the
default ``mpc.nlp_solver``) and by IPOPT (``location_timing@ipopt``, the reference). Per rung:
survived or not, the commanded ZMP's largest distance outside the true support
(``zmp_violation_max_mm``) and the time the plant saturated the applied ZMP on the support's
edge (``zmp_saturated_s``). The last line per mode and direction: the boundary (the largest
rung survived with every smaller one, and the largest survived at all when survival is not
monotonic) and the largest commanded violation of the survived rungs (the MPC must stay
within 1 mm of the support). Then the per-tick cost of each mode: the wall time of the whole
Python controller step (for location_timing the location QP and the timing solve) on the
walk pushed outward at 0.3 m/s, median and max [us], and the CP error of each mode's unpushed
walk against the first mode's (the cost of adapting without a push). Last, each boundary as a
fraction of the capture limit of the mode's freedom (`workbench.sim.capture.capture_limit_of`:
the LP of `workbench.model.capture`, the double supports as boxes, an upper bound).

``location_timing@c`` is Gauss-Newton on the compiled step (``mpc.backend = "c"``: the
location QP and the Gauss-Newton QPs in C, `workbench.codegen.loop.compiled_controller`; its
inputs stay Python): its ladders are those of ``location_timing@gauss_newton`` (the same walk
within 1e-9 m). Then the C step alone (``--c-step``, default on): the packages of the fixed
design, ``location`` and ``location_timing`` generated (``--vectors`` closed-loop test vectors
each, fallbacks included) and timed by their own ``make bench`` (100000 steps cycled over the
vectors): median and p99 [us] and both as a ratio of the fixed design's C step median. The
last table puts side by side, per mode, the boundaries, the Python controller tick and the C
step.

    .venv/bin/python benchmarks/bench_adapt_ladder.py [--modes none,location_timing@ipopt]
        [--design D] [--t-push 2.75] [--directions out,in,fwd] [--rung 0.02] [--top 1.2]
        [--no-c-step] [--json PATH]

Results: benchmarks/results/bench_adapt_ladder.json (or --json PATH), see benchmarks/common.py.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from common import Results, sig  # noqa: E402

from workbench.config import Design, Scenario  # noqa: E402
from workbench.mpc.controller import make_controller  # noqa: E402
from workbench.sim.capture import capture_limit_of  # noqa: E402
from workbench.sim.nominal import simulate_nominal  # noqa: E402

BASE = {"walk.n_steps": 4, "walk.t_final": 1.0, "mpc.terminal": "none", "mpc.backend": "python"}
SCHEDULES = {"C": "table1", "D": "table2_3"}
MODES = ("none", "location", "location_timing@ipopt", "location_timing@gauss_newton",
         "location_timing@c")
#: the packages whose C step `c_steps` times: the fixed design and the two adapting modes
C_MODES = ("none", "location", "location_timing")
DIRECTIONS = {"out": (0.0, 1.0), "in": (0.0, -1.0), "fwd": (1.0, 0.0)}
T_PUSH = 2.3
RUNG = 0.05


def ladder(design: Design, u, top: float, t_push: float = T_PUSH,
           rung: float = RUNG) -> list[dict]:
    """The rungs `rung`, 2 `rung`, ... [m/s] up to the first that diverges (included) or
    `top`."""
    rows, k = [], 1
    while k * rung <= top + 1e-9:
        v = round(k * rung, 4)
        sc = Scenario.from_dict({"name": "p", "pushes": [{"t": t_push,
                                                          "dv": [u[0] * v, u[1] * v]}]})
        m = simulate_nominal(design, sc, controller=controller(design)).metrics
        rows.append({"v": v, "survived": not m["diverged"],
                     "zmp_violation_max_mm": m["zmp_violation_max_mm"],
                     "zmp_saturated_s": m["zmp_saturated_s"]})
        if m["diverged"]:
            break
        k += 1
    return rows


def mode_keys(mode: str) -> dict:
    """The design keys of a mode ``adapt[@nlp_solver]`` (``@c``: Gauss-Newton, compiled)."""
    adapt, _, nlp = mode.partition("@")
    if nlp == "c":
        return {"mpc.adapt": adapt, "mpc.nlp_solver": "gauss_newton", "mpc.backend": "c"}
    return {"mpc.adapt": adapt, **({"mpc.nlp_solver": nlp} if nlp else {})}


def controller(design: Design):
    """The design's controller: the Python one, or the compiled step with mpc.backend = c."""
    if design.mpc.backend == "c":
        from workbench.codegen.loop import compiled_controller
        return compiled_controller(design)
    return make_controller(design)


def c_steps(base: Design, n_vectors: int) -> dict:
    """`C_MODES` -> the C step's ``make bench`` over its package's vectors (median, p99, max
    [us], static bytes; `workbench.codegen.parse_bench_output`)."""
    from workbench import codegen

    out = {}
    with tempfile.TemporaryDirectory() as tmp:
        for mode in C_MODES:
            d = base.with_updates(**{"mpc.adapt": mode})
            pkg = codegen.generate_package(d, Path(tmp) / mode, "daqp", n_vectors=n_vectors)
            b = codegen.parse_bench_output(codegen.make(pkg.path, "bench"))
            out[mode] = {**b, "n_vectors": pkg.n_vectors, "status_counts": pkg.status_counts}
    return out


def tick_cost(design: Design, v: float = 0.3) -> dict:
    """Median and max wall time [us] of the controller's step, per tick, on the walk pushed
    outward at v [m/s] (from Python: the whole step, inputs, solves and write-back)."""
    ctrl = controller(design)
    step, times = ctrl.step, []

    def timed(*args):
        t0 = time.perf_counter()
        out = step(*args)
        times.append(time.perf_counter() - t0)
        return out

    ctrl.step = timed
    sc = Scenario.from_dict({"name": "p", "pushes": [{"t": T_PUSH, "dv": [0.0, v]}]})
    m = simulate_nominal(design, sc, controller=ctrl).metrics
    us = np.array(times) * 1e6
    return {"median_us": float(np.median(us)), "max_us": float(us.max()), "ticks": len(us),
            "diverged": bool(m["diverged"])}


def nominal_cost(design: Design) -> float:
    """The CP error rms [mm] of the design's unpushed walk (the cost of adapting without a
    push, against the fixed design's)."""
    return float(simulate_nominal(design, Scenario(), controller=controller(design))
                 .metrics["cp_err_rms_mm"])


def boundary(rows: list[dict]) -> tuple[float, float]:
    """(largest rung survived with every smaller one, largest survived at all) [m/s]."""
    mono = 0.0
    for r in rows:
        if not r["survived"]:
            break
        mono = r["v"]
    return mono, max((r["v"] for r in rows if r["survived"]), default=0.0)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--modes", default=",".join(MODES))
    ap.add_argument("--ds-polygon", default="hull", choices=("hull", "box"))
    ap.add_argument("--top", type=float, default=1.2, help="highest rung [m/s]")
    ap.add_argument("--rung", type=float, default=RUNG, help="the ladder's step [m/s]")
    ap.add_argument("--design", default="C", choices=sorted(SCHEDULES))
    ap.add_argument("--t-push", type=float, default=T_PUSH, help="push time [s]")
    ap.add_argument("--directions", default="out,in", help="of out (+y), in (-y), fwd (+x)")
    ap.add_argument("--c-step", action=argparse.BooleanOptionalAction, default=True,
                    help="time the C step of the packages (fixed, location, location_timing)")
    ap.add_argument("--vectors", type=int, default=1000, help="test vectors of each package")
    ap.add_argument("--json",
                    help="results file (default benchmarks/results/bench_adapt_ladder.json)")
    a = ap.parse_args()
    res = Results(__file__, a.json)
    base = Design.from_dict({**BASE, "name": a.design, "mpc.schedule": SCHEDULES[a.design],
                             "mpc.ds_polygon": a.ds_polygon})
    out: dict = {"design": a.design, "t_push_s": a.t_push, "ds_polygon": a.ds_polygon,
                 "ladders": {}}
    t0 = time.perf_counter()
    print(f"design {a.design}, ds_polygon {a.ds_polygon}, push at {a.t_push} s, rungs of "
          f"{a.rung} m/s: v [m/s]  survived  zmp_violation_max_mm  zmp_saturated_s")
    for mode in a.modes.split(","):
        d = base.with_updates(**mode_keys(mode))
        for name in a.directions.split(","):
            t1 = time.perf_counter()
            rows = ladder(d, DIRECTIONS[name], a.top, a.t_push, a.rung)
            out["ladders"][f"{mode} {name}"] = rows
            print(f"{mode} {name}:")
            for r in rows:
                print(f"  {r['v']:5.2f}  {'yes' if r['survived'] else 'NO ':3s}  "
                      f"{r['zmp_violation_max_mm']:10.3f}  {r['zmp_saturated_s']:8.3f}")
            ok = [r["zmp_violation_max_mm"] for r in rows if r["survived"]]
            mono, best = boundary(rows)
            out["boundaries"] = {**out.get("boundaries", {}), f"{mode} {name}": mono}
            print(f"  boundary {mono:.2f} m/s (survived up to {best:.2f}); commanded violation "
                  f"of survived rungs max {max(ok, default=0.0):.6f} mm "
                  f"({time.perf_counter() - t1:.0f} s)")
    print("per tick, pushed walk (0.3 m/s out), whole controller step from Python [us]:")
    out["ticks"] = {}
    for mode in a.modes.split(","):
        c = tick_cost(base.with_updates(**mode_keys(mode)))
        out["ticks"][mode] = c
        print(f"  {mode:30s} median {c['median_us']:8.0f}  max {c['max_us']:8.0f}  "
              f"({c['ticks']} ticks{', diverged' if c['diverged'] else ''})")
    out["nominal_cp_err_rms_mm"] = {mode: nominal_cost(base.with_updates(**mode_keys(mode)))
                                    for mode in a.modes.split(",")}
    e0 = next(iter(out["nominal_cp_err_rms_mm"].values()))
    print("unpushed walk, CP error rms [mm] (and against the first mode):")
    for mode, e in out["nominal_cp_err_rms_mm"].items():
        print(f"  {mode:30s} {e:8.3f}  {e / e0:6.3f}x")
    dirs = a.directions.split(",")
    # each mode's capture limit: the freedom of its mpc.adapt (workbench.sim.capture)
    lim = {mode: {n: capture_limit_of(base.with_updates(**mode_keys(mode)), a.t_push,
                                      DIRECTIONS[n]).v for n in dirs}
           for mode in a.modes.split(",")}
    out["capture_limit_m_s"] = lim
    cs = {}
    if a.c_step:
        cs = out["c_step"] = c_steps(base, a.vectors)
        ref = cs["none"]["step_median_us"]
        print(f"C step alone (make bench of each package, {a.vectors} closed-loop vectors, "
              "fallbacks included) [us], and as a ratio of the fixed design's C step median:")
        for mode, b in cs.items():
            b["median_ratio"] = b["step_median_us"] / ref
            b["p99_ratio"] = b["step_p99_us"] / ref
            print(f"  {mode:16s} median {b['step_median_us']:9.3f}  p99 {b['step_p99_us']:9.3f}"
                  f"  max {b['step_max_us']:9.1f}  median {b['median_ratio']:6.1f}x  p99 "
                  f"{b['p99_ratio']:6.1f}x  ({b['n_vectors']} vectors: {b['status_counts']})")
    print("side by side, boundary [m/s] (" + ", ".join(dirs) + ": boundary / capture limit "
          "of the mode's freedom, workbench.sim.capture), Python controller tick median / max "
          "[us], C step median / p99 [us] (ratio to the fixed design's C step median):")
    for mode in a.modes.split(","):
        b = "  ".join(f"{out['boundaries'][f'{mode} {n}']:.2f} / {lim[mode][n]:.3f} "
                      f"({out['boundaries'][f'{mode} {n}'] / lim[mode][n]:.0%})" for n in dirs)
        c = out["ticks"][mode]
        adapt, _, nlp = mode.partition("@")
        step = cs.get(adapt) if nlp in ("", "gauss_newton", "c") else None
        cstep = "" if not step else (
            f"   C {step['step_median_us']:.2f} / {step['step_p99_us']:.2f} "
            f"({step['median_ratio']:.1f}x / {step['p99_ratio']:.1f}x)")
        print(f"  {mode:30s} {b}   {c['median_us']:.0f} / {c['max_us']:.0f}{cstep}")
    out["wall_s"] = time.perf_counter() - t0
    print(f"wall {out['wall_s']:.0f} s")
    record(res, out, a, lim, cs)
    res.write()


def record(res: Results, out: dict, a, lim: dict, cs: dict) -> None:
    """Per mode and direction the boundary, the commanded violation and saturation of the
    survived rungs, the capture limit; the ticks; the C step."""
    table = res.table(
        f"Push ladders of design {a.design} (ds_polygon {a.ds_polygon}) at {a.t_push} s, rungs "
        f"of {a.rung} m/s", ["mode", "direction", "boundary [m/s]", "survived up to [m/s]",
                           "capture limit [m/s]", "boundary / limit",
                           "max commanded violation, survived [mm]",
                           "max saturated, survived [s]", "rungs"],
        notes=["boundary: the largest rung survived with every smaller one; violation: the "
               "commanded ZMP's largest distance outside the true support on the survived "
               "rungs; saturated: the time the plant held the applied ZMP on the support's "
               "edge; capture limit: `workbench.sim.capture.capture_limit_of` for the mode's "
               "freedom (an upper bound).",
               f"A ladder stops at the first rung that diverges or at --top ({a.top} m/s): a "
               "boundary at the top is at least that."])
    for key, rows in out["ladders"].items():
        mode, name = key.rsplit(" ", 1)
        mono, best = boundary(rows)
        ok = [r for r in rows if r["survived"]]
        table.append([mode, name, mono, best, sig(lim[mode][name]),
                      sig(mono / lim[mode][name]) if lim[mode][name] else None,
                      sig(max((r["zmp_violation_max_mm"] for r in ok), default=0.0), 2),
                      sig(max((r["zmp_saturated_s"] for r in ok), default=0.0), 2), len(rows)])
    res.table("Whole controller step from Python per tick, the walk pushed out at 0.3 m/s",
              ["mode", "median [us]", "max [us]", "ticks", "diverged"],
              [[m, sig(c["median_us"]), sig(c["max_us"]), c["ticks"], c["diverged"]]
               for m, c in out["ticks"].items()])
    nom = out["nominal_cp_err_rms_mm"]
    e0 = next(iter(nom.values()))
    res.table("The unpushed walk: CP error rms (the cost of adapting without a push)",
              ["mode", "CP error rms [mm]", f"x {next(iter(nom))}"],
              [[m, sig(e), sig(e / e0)] for m, e in nom.items()])
    if cs:
        res.table(f"C step alone (make bench of each package, {a.vectors} closed-loop vectors, "
                  "fallbacks included)",
                  ["mode", "median [us]", "p99 [us]", "max [us]", "median / fixed median",
                   "p99 / fixed median", "vectors", "statuses"],
                  [[m, sig(b["step_median_us"]), sig(b["step_p99_us"]), sig(b["step_max_us"]),
                    sig(b["median_ratio"]), sig(b["p99_ratio"]), b["n_vectors"],
                    ", ".join(f"{k} {v}" for k, v in b["status_counts"].items())]
                   for m, b in cs.items()])


if __name__ == "__main__":
    main()
