"""C step timing of generated packages, side by side with the Python solve, in one run.

For designs A-D (and D with the hard terminal) and the daqp and qrqp packages: the C step's
median / p99 / max microseconds per call over >= 100000 calls on the package's test vectors
(and p99 over the vectors whose status is ok), the ratio of the qpoases plugin called from
Python (`FallbackSolver.solve`, same vectors, same fallback chain) to the C median, and the
ratio of the C median to the unconstrained linear-feedback step P* = -H^-1 g in C (the lower
bound), measured by the same bench program in the same run.

    .venv/bin/python benchmarks/bench_codegen.py [--calls 100000] [--designs A,B,C,D,Dh]
        [--solvers daqp,qrqp] [--json out.json] [--max-seconds 40]

A package whose 100000 calls would take longer than --max-seconds (qrqp on design A) is
timed over fewer calls; the table's last column says how many. `make bench` in a package
always runs 100000.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from workbench import codegen
from workbench.config import Design
from workbench.mpc import MPCController
from workbench.mpc.problem import PARAM_NAMES

DESIGNS = {
    "A": {"mpc.schedule": "uniform_40ms_x40"},
    "B": {"mpc.schedule": "uniform_80ms_x20"},
    "C": {"mpc.schedule": "table1"},
    "D": {"mpc.schedule": "table2_3"},
    "Dh": {"mpc.schedule": "table2_3", "mpc.terminal": "hard"},
}


def _quiet(fn):
    """Run fn with the C-level stdout silenced (qpOASES prints its licence banner)."""
    sys.stdout.flush()
    fd = os.dup(1)
    try:
        with open(os.devnull, "w") as null:
            os.dup2(null.fileno(), 1)
            return fn()
    finally:
        os.dup2(fd, 1)
        os.close(fd)


def python_times(design: Design, vec: dict, plugin: str = "qpoases", reps: int = 1) -> np.ndarray:
    mpc = _quiet(lambda: MPCController(design, plugin=plugin).solver)
    out = []
    for _ in range(reps):
        for i in range(len(vec["xi"])):
            args = [vec[k][i] for k in PARAM_NAMES]
            mpc.reset()
            t0 = time.perf_counter()
            mpc.solve(*args)
            out.append(time.perf_counter() - t0)
    return np.array(out) * 1e6


def bench(path: Path, calls: int) -> dict:
    r = subprocess.run(["./cpmpc_bench", codegen.VECTORS, str(calls)], cwd=path,
                       capture_output=True, text=True, check=True)
    return codegen.parse_bench_output(r.stdout)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--calls", type=int, default=100000)
    ap.add_argument("--designs", default="A,B,C,D,Dh")
    ap.add_argument("--solvers", default="daqp,qrqp")
    ap.add_argument("--json", default=None)
    ap.add_argument("--max-seconds", type=float, default=40.0,
                    help="cap of the C timing loop per package (0: always --calls)")
    a = ap.parse_args(argv)
    rows = []
    hdr = (f"{'design':6} {'solver':6} {'vars':>4} {'C med':>7} {'C p99':>7} {'C max':>8} "
           f"{'okp99':>7} {'LFB med':>7} {'py qpOASES med':>14} {'x qpOASES':>9} "
           f"{'x LFB':>6} {'static B':>8} {'calls':>6}")
    print("microseconds per step; x qpOASES = qpoases from Python / C median; "
          "x LFB = C median / unconstrained C median", flush=True)
    print(hdr, flush=True)
    with tempfile.TemporaryDirectory(prefix="bench_codegen_") as tmp:
        for dn in a.designs.split(","):
            for solver in a.solvers.split(","):
                d = Design.from_dict({"name": dn, **DESIGNS[dn], "mpc.solver": solver},
                                     "bench_codegen")
                try:
                    pkg = codegen.generate_package(d, Path(tmp) / f"{dn}_{solver}", solver)
                except codegen.BuildError as e:
                    print(f"{dn:6} {solver:6} package not built: {e}", flush=True)
                    rows.append({"design": dn, "solver": solver, "error": str(e)})
                    continue
                codegen.make(pkg.path, "cpmpc_bench")
                calls = a.calls
                if a.max_seconds:  # slow packages (qrqp on A): fewer calls, said in the table
                    est = bench(pkg.path, 1000)["step_median_us"]
                    calls = int(min(a.calls, max(2000, a.max_seconds / (est * 1e-6))))
                b = bench(pkg.path, calls)
                vec = codegen.read_vectors(pkg.path / codegen.VECTORS)
                py = python_times(d, vec)
                row = {"design": dn, "solver": solver, "n_vars": d.schedule.n_vars,
                       **b, "py_qpoases_median_us": float(np.median(py)),
                       "py_qpoases_p99_us": float(np.percentile(py, 99)),
                       "x_qpoases": float(np.median(py)) / b["step_median_us"],
                       "x_lfb": b["step_median_us"] / b["unconstrained_median_us"],
                       "status_counts": pkg.status_counts}
                rows.append(row)
                print(f"{dn:6} {solver:6} {row['n_vars']:4d} {b['step_median_us']:7.2f} "
                      f"{b['step_p99_us']:7.2f} {b['step_max_us']:8.1f} "
                      f"{b.get('step_ok_p99_us', float('nan')):7.2f} "
                      f"{b['unconstrained_median_us']:7.3f} {row['py_qpoases_median_us']:14.1f} "
                      f"{row['x_qpoases']:9.1f} {row['x_lfb']:6.1f} {b['static_bytes']:8d} "
                      f"{b['calls']:6d}",
                      flush=True)
                codegen.make(pkg.path, "clean")
    if a.json:
        Path(a.json).write_text(json.dumps(rows, indent=1))
    d = [r for r in rows if r["design"] == "D" and r["solver"] == "daqp"]
    if d:
        r = d[0]
        ok = r["step_median_us"] <= 5 and r["step_p99_us"] <= 20 and r["x_qpoases"] >= 15
        print(f"target design D daqp (median <= 5 us, p99 <= 20 us, >= 15x qpOASES from "
              f"Python): {'met' if ok else 'NOT met'} (median {r['step_median_us']:.2f}, "
              f"p99 {r['step_p99_us']:.2f}, {r['x_qpoases']:.1f}x)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
