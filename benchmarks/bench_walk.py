"""Walks per second of the 11 s nominal walk of designs A-D: the Python MPC against the compiled
C step (``mpc.backend``), side by side in one run, with the loop build's time.

    taskset -c 0 .venv/bin/python benchmarks/bench_walk.py [--repeat 3] [--designs C,D]

The C path's build is cached (``$CPMPC_CACHE_DIR`` or ~/.cache/cpmpc-workbench; a fresh
temporary cache with ``--cold``): its first use builds, which the "build s" column shows.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from common import DESIGNS, PUSH, machine  # noqa: E402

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


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--designs", default=",".join(DESIGNS))
    ap.add_argument("--cold", action="store_true", help="a fresh build cache (builds counted)")
    args = ap.parse_args(argv)
    cache = BuildCache(Path(tempfile.mkdtemp()) / "cache") if args.cold else BuildCache()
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
            build = 0.0
    print("# ratio = C walks/s / Python walks/s; the Python walk builds its CasADi QP each time")


if __name__ == "__main__":
    main()
