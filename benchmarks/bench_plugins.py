"""Per-solve time of each available CasADi conic plugin on designs A-D, called from Python.

The QPs are the ones of real closed-loop runs (nominal and pushed walk). Plugins are measured
round-robin on the same sequence of QPs in one run and reported as a ratio to qpoases, so the
shared machine's noise affects them alike. Two figures per plugin: the bare conic call on
prepared CasADi inputs, and the whole `FallbackSolver.solve` (QP data, status check, verification).

    .venv/bin/python benchmarks/bench_plugins.py [--vectors 300] [--repeat 3] [--json PATH]

Results: benchmarks/results/bench_plugins.json (or --json PATH), see benchmarks/common.py.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import casadi as ca
import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from common import DESIGNS, Results, closed_loop_inputs, machine, sig  # noqa: E402

from workbench.config import Design  # noqa: E402
from workbench.mpc import MPCController, available_plugins  # noqa: E402


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--vectors", type=int, default=300)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--json", help="results file (default benchmarks/results/bench_plugins.json)")
    args = ap.parse_args(argv)
    res = Results(__file__, args.json, argv)
    out = res.table(
        f"Per-solve time of each QP plugin, {args.vectors} closed-loop QPs x {args.repeat}",
        ["design", "plugin", "conic call [us]", "x qpoases", "FallbackSolver.solve [us]",
         "x qpoases", "max abs(dP) vs daqp [m]"],
        notes=["x qpoases = qpoases time / plugin time (higher is faster); conic call: the "
               "bare CasADi conic call on prepared inputs; FallbackSolver.solve: the whole "
               "Python step (QP data, status check, verification)."])
    plugins = available_plugins()  # the plugins of workbench.config.plugins this CasADi loads
    print(f"# conic plugins on closed-loop QPs, {args.vectors} QPs x {args.repeat}, "
          f"machine: {machine()}")
    print(f"{'design':6} {'plugin':8} {'conic us':>9} {'ratio':>7} {'solve us':>9} {'ratio':>7} "
          f"{'max |dP| vs daqp m':>19}")
    for name, table in DESIGNS.items():
        d = Design.from_dict({"mpc.schedule": table})
        inputs = closed_loop_inputs(d, args.vectors)
        mpcs = {p: MPCController(d, plugin=p).solver for p in plugins}
        conic_t = {p: [] for p in plugins}
        solve_t = {p: [] for p in plugins}
        sols = {p: [] for p in plugins}
        for rep in range(args.repeat):
            for inp in inputs:
                for p, m in mpcs.items():
                    qp = m.problem.numeric(*inp)
                    kw = {"h": m.problem.H, "g": ca.DM(qp.g), "a": m.problem.A_dm(qp.A),
                          "lba": ca.DM(qp.lba), "uba": ca.DM(qp.uba)}
                    t0 = time.perf_counter()
                    m.qp.main(**kw)
                    conic_t[p].append(time.perf_counter() - t0)
                    t0 = time.perf_counter()
                    s = m.solve(*inp)
                    solve_t[p].append(time.perf_counter() - t0)
                    if rep == 0:
                        sols[p].append(s.P)
        ref_c = np.median(conic_t.get("qpoases", conic_t[plugins[0]]))
        ref_s = np.median(solve_t.get("qpoases", solve_t[plugins[0]]))
        for p in plugins:
            c, s = np.median(conic_t[p]), np.median(solve_t[p])
            dev = max(np.abs(a - b).max() for a, b in zip(sols[p], sols["daqp"]))
            print(f"{name:6} {p:8} {c * 1e6:9.1f} {ref_c / c:6.2f}x {s * 1e6:9.1f} "
                  f"{ref_s / s:6.2f}x {dev:19.2e}")
            out.append([name, p, sig(c * 1e6), sig(ref_c / c), sig(s * 1e6), sig(ref_s / s),
                        sig(dev, 2)])
    print("# ratio = qpoases time / plugin time (higher is faster)")
    res.write()


if __name__ == "__main__":
    main()
