"""Walks per second of the 11 s nominal walk of designs A-D: the Python MPC against the compiled
C step (``mpc.backend``), side by side in one run, with the loop build's time.

    taskset -c 0 .venv/bin/python benchmarks/bench_walk.py [--repeat 3] [--designs C,D]

The C path's build is cached (``$CPMPC_CACHE_DIR`` or ~/.cache/cpmpc-workbench; a fresh
temporary cache with ``--cold``): its first use builds, which the "build s" column shows.

``--compare-before REV`` times instead this tree's `simulate_nominal` against the one of git
revision REV (its ``workbench/sim/nominal.py`` loaded beside this tree's other modules), on the
compiled C step, where the loop's own cost shows: each walk ``--repeat`` times, before and
after interleaved (the order swapped every repetition); medians of the wall and of the process's
CPU time (the CPU time leaves out what other processes of a shared machine take), the ratios
after / before, and whether the traces are bit-identical.

    taskset -c 0 .venv/bin/python benchmarks/bench_walk.py --compare-before HEAD~2 --repeat 21

Results: benchmarks/results/bench_walk.json (bench_walk_compare.json with --compare-before; or
--json PATH), see benchmarks/common.py.
"""

from __future__ import annotations

import argparse
import importlib.util
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from common import DESIGNS, PUSH, RESULTS, Results, machine, sig  # noqa: E402

from workbench.codegen.cache import BuildCache  # noqa: E402
from workbench.codegen.loop import CompiledLoopController  # noqa: E402
from workbench.config import Design  # noqa: E402
from workbench.mpc import MPCController  # noqa: E402
from workbench.sim.nominal import simulate_nominal  # noqa: E402


def _median_wall(run, repeat: int):
    walls, out = [], None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = run()
        walls.append(time.perf_counter() - t0)
    return float(np.median(walls)), out


def nominal_before(rev: str):
    """`simulate_nominal` of git revision rev: its nominal.py as a module of this tree's
    package (``workbench.sim._nominal_before``: its relative imports are this tree's)."""
    root = Path(__file__).resolve().parents[1]
    path = "workbench/sim/nominal.py"
    src = subprocess.run(["git", "-C", str(root), "show", f"{rev}:{path}"], check=True,
                         capture_output=True, text=True).stdout
    name = "workbench.sim._nominal_before"
    mod = importlib.util.module_from_spec(importlib.util.spec_from_loader(name, loader=None))
    mod.__package__ = "workbench.sim"
    sys.modules[name] = mod
    exec(compile(src, f"{rev}:{path}", "exec"), mod.__dict__)
    return mod.simulate_nominal


def compare_before(rev: str, designs: list, repeat: int, cache, res: Results) -> None:
    """This tree's walk against rev's on the C step, interleaved; medians and the ratio."""
    before = nominal_before(rev)
    table = res.table(
        f"11 s walks on the C step, simulate_nominal of this tree against {rev}'s, median of "
        f"{repeat} interleaved",
        ["walk", "before [ms]", "after [ms]", "after / before", "CPU before [ms]",
         "CPU after [ms]", "CPU after / before", "traces bit-identical"])
    print(f"# 11 s walks on the C step, simulate_nominal now against {rev}, median of {repeat} "
          f"interleaved, machine: {machine()}")
    print(f"{'design':6} {'before ms':>9} {'after ms':>9} {'ratio':>6} {'CPU before':>10} "
          f"{'CPU after':>9} {'ratio':>6} {'identical':>9}")
    ratios, cpu_ratios = [], []
    for name in designs:
        d = Design.from_dict({"name": name, "mpc.schedule": DESIGNS[name]})
        c = CompiledLoopController(d, cache=cache)
        for sc in (None, PUSH):
            walls, cpus = {"before": [], "after": []}, {"before": [], "after": []}
            out = {}
            for fn in (before, simulate_nominal):   # warm: the walk's caches, the C step
                fn(d, sc, c)
            for k in range(repeat):
                order = (("before", before), ("after", simulate_nominal))
                for label, fn in order if k % 2 == 0 else order[::-1]:
                    t0, c0 = time.perf_counter(), time.process_time()
                    out[label] = fn(d, sc, c)
                    walls[label].append(time.perf_counter() - t0)
                    cpus[label].append(time.process_time() - c0)
            a, b = (out[k].trace for k in ("before", "after"))
            same = a.keys() == b.keys() and all(
                np.asarray(a[k]).tobytes() == np.asarray(b[k]).tobytes()
                for k in a if "time" not in k)
            wb, wa = (float(np.median(walls[k])) for k in ("before", "after"))
            cb, ca = (float(np.median(cpus[k])) for k in ("before", "after"))
            ratios.append(wa / wb)
            cpu_ratios.append(ca / cb)
            label = name + ("+push" if sc else "")
            print(f"{label:6} {wb * 1e3:9.2f} {wa * 1e3:9.2f} {wa / wb:6.3f} {cb * 1e3:10.2f} "
                  f"{ca * 1e3:9.2f} {ca / cb:6.3f} {str(same):>9}")
            table.append([label, sig(wb * 1e3), sig(wa * 1e3), sig(wa / wb), sig(cb * 1e3),
                          sig(ca * 1e3), sig(ca / cb), same])
    line = (f"median of the ratios after / before: wall {float(np.median(ratios)):.3f}, CPU "
            f"{float(np.median(cpu_ratios)):.3f} (ms: medians per walk)")
    print(f"# {line}")
    res.note(line)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--designs", default=",".join(DESIGNS))
    ap.add_argument("--cold", action="store_true", help="a fresh build cache (builds counted)")
    ap.add_argument("--compare-before", metavar="REV",
                    help="time simulate_nominal against git revision REV's (C step) instead")
    ap.add_argument("--json", help="results file (default benchmarks/results/bench_walk.json, "
                    "bench_walk_compare.json with --compare-before)")
    args = ap.parse_args(argv)
    cache = BuildCache(Path(tempfile.mkdtemp()) / "cache") if args.cold else BuildCache()
    if args.compare_before:
        res = Results(__file__, args.json or RESULTS / "bench_walk_compare.json", argv)
        compare_before(args.compare_before, args.designs.split(","), args.repeat, cache, res)
        res.write()
        return
    res = Results(__file__, args.json, argv)
    table = res.table(
        f"11 s nominal (and pushed) walk, Python MPC against the compiled C step, median of "
        f"{args.repeat}" + (", a fresh build cache" if args.cold else ""),
        ["walk", "solves", "Python [s]", "Python walks/s", "C [s]", "C walks/s", "C / Python",
         "build [s]", "C tick [us]", "max abs(dxi) [m]"],
        notes=["C / Python: walks per second of the C step over the Python MPC's (the Python "
               "walk builds its CasADi QP each time); build: the loop build of the design, "
               "shown on its first walk; C tick: median of the whole C tick (reference, rows, "
               "QP); max abs(dxi): the largest CP difference between the two walks."])
    print(f"# 11 s nominal walk (and pushed), median of {args.repeat}, machine: {machine()}")
    print(f"{'design':6} {'solves':>6} {'python s':>9} {'walks/s':>8} {'C s':>7} {'walks/s':>8} "
          f"{'ratio':>6} {'build s':>8} {'C tick us':>9} {'max |dxi| m':>11}")
    for name in args.designs.split(","):
        d = Design.from_dict({"name": name, "mpc.schedule": DESIGNS[name]})
        t0 = time.perf_counter()
        c = CompiledLoopController(d, cache=cache)
        build = time.perf_counter() - t0
        for sc in (None, PUSH):
            wp, rp = _median_wall(lambda d=d, sc=sc: simulate_nominal(d, sc, MPCController(d)),
                                  args.repeat)
            wc, rc = _median_wall(lambda d=d, sc=sc, c=c: simulate_nominal(d, sc, c), args.repeat)
            dxi = float(np.max(np.abs(rc.trace["xi"] - rp.trace["xi"])))
            label = name + ("+push" if sc else "")
            print(f"{label:6} {rp.metrics['n_solves']:6d} {wp:9.3f} {1 / wp:8.2f} {wc:7.3f} "
                  f"{1 / wc:8.2f} {wp / wc:5.1f}x {build:8.2f} "
                  f"{np.median(rc.trace['solve_time']) * 1e6:9.1f} {dxi:11.1e}")
            table.append([label, int(rp.metrics["n_solves"]), sig(wp), sig(1 / wp), sig(wc),
                          sig(1 / wc), sig(wp / wc), sig(build),
                          sig(np.median(rc.trace["solve_time"]) * 1e6), sig(dxi, 2)])
            build = 0.0
    print("# ratio = C walks/s / Python walks/s; the Python walk builds its CasADi QP each time")
    res.write()


if __name__ == "__main__":
    main()
