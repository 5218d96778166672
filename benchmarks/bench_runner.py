"""Benchmark of the study runner (issue 5 targets).

1. A 40-design nominal study (walk "paper-forward", 11 s) with 1 and with 2 local workers: the
   wall-time ratio (target about 1.8x on 2 cores).
2. Runner overhead against the designs' compute: (run wall time x workers - sum of the jobs'
   own wall times) / sum of the jobs' wall times (target < 5 %); worker start-up included.
3. The same study on a 2-worker Dask LocalCluster on loopback: metrics identical to the local run
   (timing metrics excluded).

    .venv/bin/python benchmarks/bench_runner.py [--designs 40] [--no-dask]

4. With ``--cold-sweep STUDY``: the wall time of ``workbench run STUDY --workers 2`` (report
   included) of this tree with a fresh build cache (builds included) and again with that cache
   filled, side by side with the same command of each ``--tree LABEL=DIR`` (another checkout,
   e.g. the commit before the C backend: ``git worktree add /tmp/old <sha>``), each with a fresh
   cache too, in one run; ``--rounds`` alternates them and takes the median.

    .venv/bin/python benchmarks/bench_runner.py --cold-sweep studies/schedule_sweep.toml \
        --tree old=/tmp/old [--rounds 1]

Results: benchmarks/results/bench_runner.json (bench_runner_cold_sweep.json with --cold-sweep;
or --json PATH), see benchmarks/common.py.
"""

from __future__ import annotations

import argparse
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from common import RESULTS, Results, sig  # noqa: E402

from workbench.study import DaskExecutor, LocalExecutor, Store, parse_study, run_study  # noqa: E402

TIMING = ("qp_solve_median_us", "qp_solve_max_us", "wall_s")
SCHEDULES = ["uniform_40ms_x40", "uniform_80ms_x20", "table1", "table2_3"]


def study_text(n_designs: int) -> str:
    per = max(1, n_designs // len(SCHEDULES))
    rs = ", ".join(f"{0.05 + 0.01 * i:.2f}" for i in range(per))
    return (f'[study]\nname = "bench_runner"\n[sweep]\nkind = "grid"\n[sweep.axes]\n'
            f'"mpc.schedule" = {SCHEDULES!r}\n"mpc.r" = [{rs}]\n').replace("'", '"')


def timed_run(study, out: Path, executor) -> tuple[float, dict]:
    t0 = time.perf_counter()
    summary = run_study(study, out, executor, progress=False)
    wall = time.perf_counter() - t0
    assert summary.failed == 0, f"{summary.failed} designs failed"
    with Store(out) as store:
        rows = {r.design: r for r in store.rows()}
    return wall, rows


RUN_CLI = "import sys; from workbench.cli import main; sys.exit(main())"


def cli_run_wall(tree: Path, study: Path, out: Path, cache: Path,
                 mpl: Path | None = None) -> tuple[float, float]:
    """Wall and CPU time [s] (user + system of the command and its workers) of ``workbench run
    study --out out --workers 2`` of the code of tree, its build cache in cache (both through
    the environment: older trees have no --cache-dir); matplotlib's configuration and font
    cache in mpl (shared by the runs: matplotlib builds its font cache once per machine, not
    per study)."""
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(
               str(p) for p in (tree / "_boot", tree) if p.is_dir()),
           "CPMPC_CACHE_DIR": str(cache), "XDG_CACHE_HOME": str(cache.parent / "xdg")}
    if mpl is not None:
        env["MPLCONFIGDIR"] = str(mpl)
    t0, r0 = time.perf_counter(), resource.getrusage(resource.RUSAGE_CHILDREN)
    # cwd outside every tree: ``python -c`` puts the working directory first on sys.path
    subprocess.run([sys.executable, "-c", RUN_CLI, "run", str(study.resolve()), "--out",
                    str(out), "--workers", "2", "--quiet"], env=env, cwd=out.parent,
                   check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    r1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    return (time.perf_counter() - t0,
            r1.ru_utime - r0.ru_utime + r1.ru_stime - r0.ru_stime)


def cold_sweep(study: Path, trees: list[str], rounds: int, res: Results) -> None:
    """Part 4 of the module docstring."""
    here = Path(__file__).resolve().parents[1]
    others = [(lb, Path(d).resolve()) for lb, d in (t.split("=", 1) for t in trees)]
    runs: dict[str, list[tuple[float, float]]] = {}
    with tempfile.TemporaryDirectory(prefix="bench-sweep-") as tmp:
        mpl = Path(tmp) / "matplotlib"  # built once here, as on a machine that has plotted
        subprocess.run([sys.executable, "-c", "import matplotlib.pyplot"], check=True,
                       env={**os.environ, "MPLCONFIGDIR": str(mpl)})
        for r in range(rounds):
            for label, tree in [*others, ("new", here)]:
                base = Path(tmp) / f"{label}{r}"
                base.mkdir()
                runs.setdefault(label, []).append(
                    cli_run_wall(tree, study, base / "cold", base / "cache", mpl))
                if label == "new":
                    runs.setdefault("new, builds cached", []).append(
                        cli_run_wall(tree, study, base / "cached", base / "cache", mpl))
                w, c = runs[label][-1]
                print(f"round {r + 1}: {label}: {w:.2f} s wall, {c:.2f} s CPU", flush=True)
    print(f"{study.name}, 2 workers, report included, median of {rounds} round(s) "
          "(CPU: user + system of the command and its workers; less sensitive to other load):")
    table = res.table(
        f"workbench run {study.name} --workers 2, report included, median of {rounds} round(s)",
        ["tree", "wall [s]", "CPU [s]"] + [f"{lb} / this, wall" for lb, _ in others]
        + [f"{lb} / this, CPU" for lb, _ in others],
        notes=["CPU: user + system of the command and its workers (less sensitive to other "
               "load); new: this tree with a fresh build cache, then with that cache filled."])
    med = [{k: float(np.median([x[i] for x in v])) for k, v in runs.items()} for i in (0, 1)]
    for i, what in ((0, "wall"), (1, "CPU")):
        for k, v in med[i].items():
            print(f"  {what:4} {k:22} {v:7.2f} s" + "".join(
                f"   {lb} / this: {med[i][lb] / v:.2f}x" for lb, _ in others if k != lb))
    for k in runs:
        table.append([k, sig(med[0][k]), sig(med[1][k])]
                     + [None if k == lb else sig(med[i][lb] / med[i][k])
                        for i in (0, 1) for lb, _ in others])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--designs", type=int, default=40)
    ap.add_argument("--no-dask", action="store_true")
    ap.add_argument("--cold-sweep", type=Path, default=None, metavar="STUDY",
                    help="time STUDY's cold run against --tree checkouts (part 4) instead")
    ap.add_argument("--tree", action="append", default=[], metavar="LABEL=DIR")
    ap.add_argument("--rounds", type=int, default=1)
    ap.add_argument("--json", help="results file (default benchmarks/results/bench_runner.json, "
                    "bench_runner_cold_sweep.json with --cold-sweep)")
    args = ap.parse_args()
    if args.cold_sweep:
        res = Results(__file__, args.json or RESULTS / "bench_runner_cold_sweep.json")
        cold_sweep(args.cold_sweep, args.tree, args.rounds, res)
        res.write()
        return
    res = Results(__file__, args.json)
    table = res.table(
        f"A {args.designs}-design nominal study (11 s walks), local workers and Dask",
        ["executor", "wall [s]", "designs' compute [s]", "overhead [%]", "speed-up vs 1 worker",
         "designs with results", "metrics differing from local"],
        notes=["overhead: (wall x workers - the jobs' own wall times) / the jobs' wall times, "
               "worker start-up included; metrics differing: the Dask run's metric values "
               "(timings excluded) against the 2-worker local run's."])
    study = parse_study(study_text(args.designs), "bench_runner")
    n = len(study.designs)
    print(f"{n} designs x 1 scenario (nominal 11 s walk); cores: {os.cpu_count()}; "
          f"load average before: {os.getloadavg()[0]:.2f}")
    with tempfile.TemporaryDirectory(prefix="bench-runner-") as tmp:
        tmp = Path(tmp)
        w1, rows1 = timed_run(study, tmp / "w1", LocalExecutor(1))
        w2, rows2 = timed_run(study, tmp / "w2", LocalExecutor(2))
        compute1 = sum(r.wall_s for r in rows1.values())
        compute2 = sum(r.wall_s for r in rows2.values())
        print(f"1 worker : {w1:7.2f} s wall, designs' compute {compute1:7.2f} s, "
              f"overhead {(w1 - compute1) / compute1 * 100:5.1f} %")
        print(f"2 workers: {w2:7.2f} s wall, designs' compute {compute2:7.2f} s, "
              f"overhead {(2 * w2 - compute2) / compute2 * 100:5.1f} % (of 2 x wall)")
        print(f"speed-up 2 vs 1 workers: {w1 / w2:.2f}x; worker utilisation "
              f"{compute1 / w1 * 100:.0f} % / {compute2 / (2 * w2) * 100:.0f} %; a design's "
              f"compute with 2 workers / with 1: {compute2 / compute1:.2f} (> 1: the cores are "
              "shared)")
        table.append(["local, 1 worker", sig(w1), sig(compute1),
                      sig((w1 - compute1) / compute1 * 100, 2), 1.0, f"{len(rows1)}/{n}", None])
        table.append(["local, 2 workers", sig(w2), sig(compute2),
                      sig((2 * w2 - compute2) / compute2 * 100, 2), sig(w1 / w2),
                      f"{len(rows2)}/{n}", None])
        if not args.no_dask:
            from distributed import LocalCluster

            with LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                              host="127.0.0.1", dashboard_address=None) as cluster:
                wd, rowsd = timed_run(study, tmp / "dask", DaskExecutor(cluster.scheduler_address))
            diffs = 0
            for name, row in rows2.items():
                for k, v in row.metrics.items():
                    if k not in TIMING and rowsd[name].metrics.get(k) != v:
                        diffs += 1
            print(f"Dask LocalCluster (2 workers): {wd:7.2f} s wall; designs with results: "
                  f"{len(rowsd)}/{n}; metric values differing from the local run: {diffs}")
            table.append(["Dask LocalCluster, 2 workers", sig(wd), None, None, sig(w1 / wd),
                          f"{len(rowsd)}/{n}", diffs])
    print(f"load average after: {os.getloadavg()[0]:.2f}")
    res.write()


if __name__ == "__main__":
    main()
