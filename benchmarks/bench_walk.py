"""Wall time of the 11 s nominal walk of each design (target: design C under 3 s on one core).

    .venv/bin/python benchmarks/bench_walk.py [--repeat 3]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from common import DESIGNS, machine  # noqa: E402

from workbench.config import Design  # noqa: E402
from workbench.sim.nominal import simulate_nominal  # noqa: E402


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args(argv)
    print(f"# 11 s nominal walk, median of {args.repeat}, machine: {machine()}")
    print(f"{'design':6} {'solves':>7} {'wall s':>7} {'x real time':>12} {'us/solve':>9}")
    for name, table in DESIGNS.items():
        d = Design.from_dict({"mpc.schedule": table})
        walls = []
        for _ in range(args.repeat):
            t0 = time.perf_counter()
            r = simulate_nominal(d)
            walls.append(time.perf_counter() - t0)
        w = float(np.median(walls))
        n = r.metrics["n_solves"]
        print(f"{name:6} {n:7d} {w:7.3f} {11.0 / w:11.1f}x {w / n * 1e6:9.1f}")


if __name__ == "__main__":
    main()
