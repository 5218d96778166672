"""The study stage ``codegen``: package, C test, ctypes agreement, C timing, heap check and the
closed loop with the C step compared with the Python one."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..config import Design, Scenario
from ..mpc.adapt_controller import AdaptiveController
from ..sim.nominal import simulate_nominal
from .adapt_library import (
    CompiledAdaptLibrary,
    CompiledLocationSolver,
    CompiledTimingStep,
    verify_adapt_package,
)
from .build import build_shared, make, parse_bench_output, parse_heapcheck_output
from .checks import default_solver
from .library import SHARED_LIBRARY, CompiledController, CompiledLibrary, verify_package
from .package import TAGS, generate_package
from .vectors import DART_TAG

#: metrics that are wall-clock times (never compared between runs)
TIMING_KEYS = ("qp_solve_median_us", "qp_solve_max_us", "wall_s", "nlp_solve_median_us",
               "nlp_solve_max_us")
#: stage metric -> key of `parse_bench_output`
BENCH_METRICS = {"c_step_median_us": "step_median_us", "c_step_p99_us": "step_p99_us",
                 "c_step_max_us": "step_max_us",
                 "c_unconstrained_median_us": "unconstrained_median_us",
                 "c_step_ok_p99_us": "step_ok_p99_us", "c_static_bytes": "static_bytes"}

#: ``codegen.<key>`` of a design -> (default, type, description): the keys this stage reads
KEYS = {
    "solver": (None, "string", "QP plugin to generate C for (default: mpc.solver if it "
               "generates C, else daqp in `workbench codegen`; the stage needs one)"),
    "n_vectors": (1000, "integer", "test vectors of the package, verified against Python"),
}


def compare_metrics(a: dict, b: dict, rtol: float = 1e-6, atol: float = 1e-6) -> list[str]:
    """Keys whose values differ (timings ignored)."""
    bad = []
    for k, x in a.items():
        if k in TIMING_KEYS:
            continue
        y = b.get(k)
        if isinstance(x, float) and isinstance(y, float):
            if not np.isclose(x, y, rtol=rtol, atol=atol):
                bad.append(k)
        elif x != y:
            bad.append(k)
    return bad


def _measure_c(pkg_path: Path) -> tuple[dict, int | None]:
    """``make bench`` and ``make heapcheck`` of a package (then ``make clean``)."""
    bench = parse_bench_output(make(pkg_path, "bench"))
    heap = parse_heapcheck_output(make(pkg_path, "heapcheck"))
    make(pkg_path, "clean")
    return bench, heap


def _compiled_loop(design: Design, solver: str, pkg_path: Path, lib_path: Path):
    """(verification of the vectors through ctypes, the closed-loop controller on the C step)
    of a package: the fixed step (`CompiledController`) or, for a location design, an
    `AdaptiveController` whose QP chain is the C step (`CompiledLocationSolver`; for a
    location_timing design its whole tick, `CompiledTimingStep`)."""
    if design.mpc.adapt in ("location", "location_timing"):
        alib = CompiledAdaptLibrary(pkg_path, lib_path)
        ctrl = AdaptiveController(design, plugin=solver)
        if alib.timed:
            ctrl.compiled = CompiledTimingStep(alib)
        else:
            ctrl.qp = CompiledLocationSolver(alib)
        ver = verify_adapt_package(pkg_path, alib)
        alib.reset()
        return ver, ctrl
    lib = CompiledLibrary(pkg_path, lib_path)
    return verify_package(pkg_path, lib), CompiledController(design, pkg_path, lib)


def _dart_check(design: Design, pkg_path: Path, lib_path: Path) -> dict:
    """``n_dart_vectors`` and ``dart_max_zmp_diff_m``: the package's vectors recorded in a DART
    walk of the design (a design with a robot), run through the C step against Python."""
    import json

    tags = json.loads((pkg_path / TAGS).read_text())
    idx = [i for i, t in enumerate(tags) if t.startswith(DART_TAG + "@")]
    if not idx or design.mpc.adapt != "none":
        return {}
    ver = verify_package(pkg_path, CompiledLibrary(pkg_path, lib_path), indices=idx)
    return {"n_dart_vectors": len(idx), "dart_max_zmp_diff_m": ver["max_zmp_diff_m"],
            "dart_status_mismatches": ver["status_mismatches"]}


def run_stage(design: Design, scenario: Scenario, workdir: Path) -> tuple[dict, dict]:
    """Stage ``codegen``: package, C test, ctypes agreement, C timing, closed loop with the C
    step compared with the Python one. Keys of ``design.codegen``: solver, n_vectors."""
    solver = default_solver(design, fallback=None)
    workdir = Path(workdir)
    pkg = generate_package(design, workdir / "package", solver, force=True,
                           n_vectors=int(design.codegen.get("n_vectors", KEYS["n_vectors"][0])))
    lib_path = build_shared(pkg.path, workdir / "build" / SHARED_LIBRARY)
    ver, ctrl = _compiled_loop(design, solver, pkg.path, lib_path)
    dart = _dart_check(design, pkg.path, lib_path)
    bench, heap = _measure_c(pkg.path)
    py = simulate_nominal(design, scenario).metrics
    cm = simulate_nominal(design, scenario, controller=ctrl)
    diff = compare_metrics(py, cm.metrics)
    adapt = {k: ver[k] for k in ("max_footprint_diff_m", "max_touchdown_diff_s") if k in ver}
    metrics = {"solver": solver, "n_vectors": pkg.n_vectors, "test_passed": pkg.test_passed,
               "test_failed": pkg.test_failed, "max_zmp_diff_m": ver["max_zmp_diff_m"],
               "status_mismatches": ver["status_mismatches"], **adapt, **dart,
               **{k: bench.get(b) for k, b in BENCH_METRICS.items()},
               "c_heap_allocs_in_step": heap,
               "closed_loop_same_metrics": not diff,
               "closed_loop_diff_keys": ",".join(diff),
               "closed_loop_c_solve_median_us": cm.metrics["qp_solve_median_us"],
               **{f"vectors_{k}": v for k, v in pkg.status_counts.items()}}
    return metrics, {"package": "package"}
