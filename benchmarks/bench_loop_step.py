"""The step of a sized loop build (sizes and sparsity as run-time data, `loop_build`) against the
step of the design's robot package (everything compiled in), on the same inputs, in one run.

The inputs are the QP inputs of the design's nominal and pushed 11 s walks (`closed_loop_inputs`,
in solve order, so the warm starts are the walk's); each library's ``cpmpc_step`` is called on
them through ctypes, the two libraries alternating round by round. Per-call time includes the
ctypes call, the same for both.

    taskset -c 1 .venv/bin/python benchmarks/bench_loop_step.py [--designs C,D] [--rounds 5]

Results: benchmarks/results/bench_loop_step.json (or --json PATH), see benchmarks/common.py.
"""

from __future__ import annotations

import argparse
import ctypes
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from common import DESIGNS, Results, closed_loop_inputs, machine, sig  # noqa: E402

from workbench.codegen import generate_package  # noqa: E402
from workbench.codegen.cache import BuildCache  # noqa: E402
from workbench.codegen.library import CompiledLibrary  # noqa: E402
from workbench.codegen.loop import CompiledLoopController  # noqa: E402
from workbench.config import Design  # noqa: E402


def _args(inputs) -> list[list[np.ndarray]]:
    return [[np.ascontiguousarray(x, dtype=np.float64) for x in inp] for inp in inputs]


def replay(step, inputs, m: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(per-call ns, statuses, plans) of ``step`` over the inputs in order."""
    p, P = np.zeros(2), np.zeros((m, 2))
    ptr = [[a.ctypes.data for a in inp] for inp in inputs]
    out, pp = p.ctypes.data, P.ctypes.data
    ns, st, plans = np.zeros(len(ptr), np.int64), np.zeros(len(ptr), int), []
    clock = time.perf_counter_ns
    for i, a in enumerate(ptr):
        t0 = clock()
        st[i] = step(*a, out, pp)
        ns[i] = clock() - t0
        plans.append(P.copy())
    return ns, st, np.array(plans)


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--designs", default="C,D")
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--json", help="results file (default benchmarks/results/bench_loop_step.json)")
    args = ap.parse_args(argv)
    results = Results(__file__, args.json, argv)
    table = results.table(
        f"cpmpc_step of the sized loop build against the design's package, median over "
        f"{args.rounds} alternating rounds",
        ["design", "ticks", "package [us]", "sized [us]", "sized / package", "p99 package [us]",
         "p99 sized [us]", "max abs(dP) [m]"],
        notes=["Per call, ctypes included, on the QP inputs of the design's nominal and pushed "
               "11 s walks in solve order; sized / package near 1: the run-time sizes cost the "
               "step nothing measurable. The statuses of both are equal (checked)."])
    print(f"# machine: {machine()}; median over {args.rounds} alternating rounds")
    print(f"{'design':6} {'ticks':>6} {'package us':>10} {'sized us':>9} {'sized/pkg':>9} "
          f"{'p99 pkg':>8} {'p99 sized':>9} {'max |dP| m':>10}")
    with tempfile.TemporaryDirectory(prefix="bench-loop-step-") as tmp:
        cache = BuildCache(Path(tmp) / "cache")
        for name in args.designs.split(","):
            d = Design.from_dict({"name": name, "mpc.schedule": DESIGNS[name]})
            inputs = _args(closed_loop_inputs(d))
            pkg = CompiledLibrary(generate_package(d, Path(tmp) / name, solver="daqp",
                                                   n_vectors=20, verify=False).path)
            loop = CompiledLoopController(d, cache=cache)
            loop.qp_inputs(0.0, np.zeros(2), np.zeros(2))  # makes this design the library's
            steps = {}
            for lib, key in ((pkg.lib, "package"), (loop.lib.lib, "sized")):
                fn = lib.cpmpc_step
                fn.argtypes, fn.restype = [ctypes.c_void_p] * 8, ctypes.c_int
                steps[key] = fn
            m = d.schedule.n_vars_per_axis
            times = {k: [] for k in steps}
            res = {}
            for _ in range(args.rounds):
                for k, fn in steps.items():
                    ns, st, plans = replay(fn, inputs, m)
                    times[k].append(ns)
                    res[k] = (st, plans)
            assert np.array_equal(res["package"][0], res["sized"][0]), "statuses differ"
            dP = float(np.max(np.abs(res["package"][1] - res["sized"][1])))
            med = {k: float(np.median([np.median(t) for t in v])) / 1e3 for k, v in times.items()}
            p99 = {k: float(np.median([np.percentile(t, 99) for t in v])) / 1e3
                   for k, v in times.items()}
            print(f"{name:6} {len(inputs):6d} {med['package']:10.2f} {med['sized']:9.2f} "
                  f"{med['sized'] / med['package']:8.3f}x {p99['package']:8.2f} "
                  f"{p99['sized']:9.2f} {dP:10.1e}")
            table.append([name, len(inputs), sig(med["package"]), sig(med["sized"]),
                          sig(med["sized"] / med["package"]), sig(p99["package"]),
                          sig(p99["sized"]), sig(dP, 2)])
    print("# per call, ctypes included; sized/pkg near 1: the run-time sizes cost the step "
          "nothing measurable")
    results.write()


if __name__ == "__main__":
    main()
