"""C code generation of designs that adapt their footprints (``mpc.adapt = "location"``): the
package builds with its own Makefile, ``make test`` passes over closed-loop vectors (pushed,
moved footprints, fallbacks), the C step agrees with the Python `LocationSolver` at 1e-9 m
with the same statuses, in the closed loop too, without heap; ``location_timing`` on a reference
NLP solver (ipopt, sqpmethod) is refused up front (on Gauss-Newton it generates:
``tests/test_codegen_timing.py``). Needs a C compiler and make."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys

import numpy as np
import pytest
from c_contexts import assert_each_alone, ctx_test
from c_symbols import check_library, have_nm

from workbench import codegen
from workbench.codegen.adapt_library import (
    CompiledAdaptLibrary,
    CompiledLocationSolver,
    verify_adapt_package,
)
from workbench.codegen.adapt_vectors import adapt_scenarios, read_adapt_vectors
from workbench.codegen.build import cflags
from workbench.config import Design
from workbench.errors import SpecError
from workbench.mpc import Status
from workbench.mpc.adapt import PARAM_NAMES, LocationQP, LocationSolver
from workbench.mpc.adapt_controller import AdaptiveController
from workbench.sim.nominal import simulate_nominal

pytestmark = pytest.mark.skipif(shutil.which("cc") is None or shutil.which("make") is None,
                                reason="needs a C compiler and make")

#: design C's schedule on a short walk, footprints adapted
LOC = {"name": "C_loc", "mpc.schedule": "table1", "walk.n_steps": 4, "mpc.adapt": "location"}
N_VECTORS = 400
TOL = 1e-9


def design(**kw) -> Design:
    return Design.from_dict({**LOC, **kw}, "test_codegen_adapt")


@pytest.fixture(scope="module", params=["none", "hard"])
def pkg(request, tmp_path_factory):
    d = design(**{"mpc.terminal": request.param})
    out = tmp_path_factory.mktemp("cga") / f"pkg_{request.param}"
    return d, codegen.generate_package(d, out, "daqp", n_vectors=N_VECTORS)


@pytest.fixture(scope="module")
def lib(pkg):
    return CompiledAdaptLibrary(pkg[1].path)


def make(path, target):
    r = subprocess.run(["make", "-s", f"CFLAGS={cflags()}", target], cwd=path,
                       capture_output=True, text=True, check=False)
    return r.returncode, r.stdout + r.stderr


def test_package_builds_and_make_test_passes_over_closed_loop_vectors(pkg):
    d, p = pkg
    assert p.test_failed == 0 and p.test_passed == p.n_vectors >= N_VECTORS
    assert (p.path / "cpmpc_adapt.c").is_file() and not (p.path / "cpmpc.c").exists()
    meta = json.loads((p.path / codegen.MARKER).read_text())
    assert meta["adapt"] == "location" and meta["adapt_steps"] == 2
    rc, out = make(p.path, "test")  # the package's own target, again, from a clean tree
    assert rc == 0 and f"{p.n_vectors} passed, 0 failed" in out, out
    make(p.path, "clean")


def test_vectors_hold_pushed_ticks_moved_footprints_and_every_fallback(pkg):
    d, p = pkg
    v = read_adapt_vectors(p.path / codegen.VECTORS)
    tags = json.loads((p.path / "vector_tags.json").read_text())
    real = np.array([not t.startswith(("crossed_row", "nan_cp")) for t in tags])
    pushed = np.array([t.startswith("push") for t in tags])
    assert real.sum() >= 0.9 * N_VECTORS and pushed.sum() >= 100
    moved = np.max(np.abs(v["d_prev"]), axis=(1, 2)) > 1e-3  # a footprint in the air moved
    assert (moved & pushed).sum() >= 20
    assert np.max(np.abs(v["D"][real])) > 0.05  # the plan moves a foot by more than 5 cm
    st = v["status"]
    assert (st == Status.OK).sum() > 0.8 * len(st)
    assert np.any(real & (st == Status.FALLBACK_SOFT))  # a real push needs the soft QP
    assert np.any(st == Status.FAILED)
    if d.mpc.terminal == "hard":
        assert np.any(real & (st == Status.FALLBACK_TERMINAL))


def test_c_agrees_with_an_independent_python_location_solver(pkg, lib):
    """Every vector as read back from the file, solved again by a LocationSolver built here
    (not the generator's), against the compiled library: 1e-9 m on P and D, same status."""
    d, p = pkg
    v = read_adapt_vectors(p.path / codegen.VECTORS)
    py = LocationSolver(LocationQP.for_design(d), "daqp")
    worst, mism = 0.0, 0
    for i in range(len(v["xi"])):
        params = [v[k][i] for k in PARAM_NAMES]
        py.reset()
        ref = py.solve(params, v["d_lb"][i], v["d_ub"][i])
        lib.reset()
        st, P, D = lib.step(params, v["d_lb"][i], v["d_ub"][i])
        mism += int(st != ref.status)
        for a, e in ((P, ref.P), (D, ref.D)):
            assert np.array_equal(np.isnan(a), np.isnan(e))
            worst = max(worst, float(np.nanmax(np.abs(a - e))))
    assert mism == 0 and worst <= TOL
    ver = verify_adapt_package(p.path, lib)
    assert ver["status_mismatches"] == 0 and ver["n"] == len(v["xi"])
    assert max(ver["max_zmp_diff_m"], ver["max_footprint_diff_m"]) <= TOL


def test_hold_output_is_the_projected_previous_zmp_and_the_plan(pkg, lib):
    d, p = pkg
    v = read_adapt_vectors(p.path / codegen.VECTORS)
    i = int(np.flatnonzero(np.isnan(v["xi"][:, 0]))[0])
    params = [v[k][i] for k in PARAM_NAMES]
    lib.reset()
    st, P, D = lib.step(params, v["d_lb"][i], v["d_ub"][i])
    assert st == Status.FAILED
    a, lb, ub = v["con_a"][i].T[: d.mpc.rows_per_sample], v["con_lb"][i], v["con_ub"][i]
    assert np.all(a @ P[0] >= lb[: len(a)] - 1e-9) and np.all(a @ P[0] <= ub[: len(a)] + 1e-9)
    assert np.all(P == P[0]) and np.all(D == 0)


def test_a_nan_row_holds_nowhere_in_c_and_python(pkg, lib):
    """A NaN coefficient in the last ZMP row (con_a) of ticks the QP solves: DAQP never adds a
    NaN row to its working set (its slack test is false on NaN) and returns a finite plan.
    One rule for every step (cpmpc_check.h, workbench.mpc.status.holds): a NaN row holds
    nowhere, so neither the QP's plan nor the one without the terminal rows is applied; the
    soft QP (whose rows are not checked, as in the fixed step) answers. Before, the location
    check let the row pass in C and Python alike, and the plan was applied with status OK."""
    d, p = pkg
    v = read_adapt_vectors(p.path / codegen.VECTORS)
    py = LocationSolver(LocationQP.for_design(d), "daqp")
    j = PARAM_NAMES.index("con_a")
    ticks = np.flatnonzero(v["status"] == Status.OK)[:20]
    for i in ticks:
        params = [np.array(v[k][i], copy=True) for k in PARAM_NAMES]
        params[j][0, -1] = np.nan
        py.reset()
        ref = py.solve(params, v["d_lb"][i], v["d_ub"][i])
        lib.reset()
        st, P, D = lib.step(params, v["d_lb"][i], v["d_ub"][i])
        assert st == ref.status == Status.FALLBACK_SOFT, i
        assert np.all(np.isfinite(P)) and np.max(np.abs(P - ref.P)) <= TOL
        assert np.max(np.abs(D - ref.D)) <= TOL


@pytest.mark.parametrize("scenario", ["push_left", "push_large"])
def test_closed_loop_with_the_c_step_equals_python(pkg, lib, scenario):
    """The walk of an AdaptiveController with the compiled chain (ctrl.qp) is the Python one:
    CP, ZMP, executed footprints within 1e-9 m, the same statuses tick by tick."""
    d, p = pkg
    sc = next(s for s in adapt_scenarios(d) if s.name == scenario)
    rp = simulate_nominal(d, sc, controller=AdaptiveController(d, plugin="daqp"))
    ctrl = AdaptiveController(d, plugin="daqp")
    ctrl.qp = CompiledLocationSolver(lib)
    lib.reset()
    rc = simulate_nominal(d, sc, controller=ctrl)
    assert len(rc.trace["t"]) == len(rp.trace["t"])
    for k in ("xi", "p", "feet_exec"):
        assert np.max(np.abs(rc.trace[k] - rp.trace[k])) <= TOL, k
    assert np.array_equal(rc.trace["solve_status"], rp.trace["solve_status"])
    assert rp.metrics["footstep_dev_max_mm"] > 10  # the push moved a footprint


def test_no_heap_allocation_in_the_adapting_step(pkg):
    rc, out = make(pkg[1].path, "heapcheck")
    assert rc == 0, out
    assert "heap allocations inside the step: 0" in out
    make(pkg[1].path, "clean")


def test_bench_target_times_the_step(pkg):
    rc, out = make(pkg[1].path, "cpmpc_bench")
    assert rc == 0, out
    r = subprocess.run(["./cpmpc_bench", codegen.VECTORS, "3000"], cwd=pkg[1].path,
                       capture_output=True, text=True, check=True)
    b = codegen.parse_bench_output(r.stdout)
    assert 0 < b["step_median_us"] <= b["step_p99_us"] <= b["step_max_us"]
    assert "per step over 3000 calls" in r.stdout
    assert b["static_bytes"] > 0 and b["arena_high_water_bytes"] > 0
    make(pkg[1].path, "clean")


def test_location_timing_on_ipopt_is_refused_up_front_exit_2(tmp_path):
    """(location_timing on Gauss-Newton generates: tests/test_codegen_timing.py)"""
    cli = [sys.executable, "-c", "import sys; from workbench.cli import main; sys.exit(main())"]
    study = tmp_path / "timing.toml"
    study.write_text('[study]\nname = "t"\nstages = ["nominal", "codegen"]\n[base]\n'
                     'walk.n_steps = 2\n[[designs]]\nname = "T"\nmpc.adapt = "location_timing"\n'
                     'mpc.nlp_solver = "ipopt"\n')
    for args in (["run", str(study), "--out", str(tmp_path / "out")],
                 ["codegen", str(study), "--design", "T", "--out", str(tmp_path / "pkg")]):
        r = subprocess.run([*cli, *args], capture_output=True, text=True)
        assert r.returncode == 2, r.stderr
        line = r.stderr.strip()
        assert len(line.splitlines()) == 1 and "Traceback" not in line
        assert "mpc.nlp_solver" in line and "location_timing" in line and "timing.toml" in line
    assert not (tmp_path / "out").exists() and not (tmp_path / "pkg").exists()
    with pytest.raises(SpecError, match="mpc.nlp_solver"):
        codegen.generate_package(design(**{"mpc.adapt": "location_timing",
                                           "mpc.nlp_solver": "ipopt"}), tmp_path / "p")
    assert not (tmp_path / "p").exists()


def test_location_with_a_plugin_other_than_daqp_is_refused(tmp_path):
    with pytest.raises(SpecError, match="daqp for a design with mpc.adapt = location"):
        codegen.generate_package(design(), tmp_path / "q", "qrqp")
    assert not (tmp_path / "q").exists()


def test_codegen_stage_of_a_location_design(tmp_path):
    from workbench.study import stages as pipeline

    r = pipeline.run_stage({**LOC, "walk.n_steps": 2, "codegen.n_vectors": 200}, "codegen",
                           {"name": "push", "pushes": [{"t": 1.6, "dv": [0.0, 0.3]}]}, tmp_path)
    assert r.status == "ok", r.error
    m = r.metrics
    assert m["test_failed"] == 0 and m["test_passed"] >= 200 and m["status_mismatches"] == 0
    assert max(m["max_zmp_diff_m"], m["max_footprint_diff_m"]) <= TOL
    assert m["closed_loop_same_metrics"], m["closed_loop_diff_keys"]
    assert m["c_heap_allocs_in_step"] == 0 and m["c_step_median_us"] > 0
    assert (tmp_path / r.artifacts["package"] / "cpmpc_adapt.c").is_file()


def test_cmake_build_of_a_location_package(pkg, tmp_path):
    if shutil.which("cmake") is None:
        pytest.skip("cmake not installed")
    d, p = pkg
    if d.mpc.terminal != "none":
        pytest.skip("one CMake build is enough")
    b = tmp_path / "build"
    subprocess.run(["cmake", "-S", str(p.path), "-B", str(b)], check=True, capture_output=True)
    subprocess.run(["cmake", "--build", str(b)], check=True, capture_output=True)
    r = subprocess.run([str(b / "cpmpc_test"), str(p.path / codegen.VECTORS)],
                       capture_output=True, text=True, check=False)
    assert r.returncode == 0 and f"{p.n_vectors} passed, 0 failed" in r.stdout, r.stdout


SAN = "-O1 -g -fno-omit-frame-pointer -fsanitize=address,undefined -fno-sanitize-recover=all"


def test_sanitized_build_passes_and_survives_bad_input(pkg, tmp_path):
    """The package built with AddressSanitizer and UBSan (any error fatal): ``make test``
    passes on its vectors (every path of the chain), and the step runs through a corpus of
    NaN, +-inf and huge values in each input field (the bench program, which does not compare:
    only a sanitizer error or a crash fails here)."""
    d, p = pkg
    if d.mpc.terminal != "none":
        pytest.skip("one sanitized build is enough")
    work = tmp_path / "san"
    shutil.copytree(p.path, work)
    r = subprocess.run(["make", "-s", f"CFLAGS={SAN}", "cpmpc_test", "cpmpc_bench"], cwd=work,
                       capture_output=True, text=True, check=False)
    if r.returncode != 0 and "sanitize" in r.stderr:
        pytest.skip(f"this compiler has no sanitizers: {r.stderr.strip()[:200]}")
    assert r.returncode == 0, r.stderr
    t = subprocess.run(["./cpmpc_test", codegen.VECTORS], cwd=work, capture_output=True,
                       text=True, check=False)
    assert t.returncode == 0 and f"{p.n_vectors} passed, 0 failed" in t.stdout, t.stderr
    v = read_adapt_vectors(p.path / codegen.VECTORS)
    rows = {k: [] for k in v if isinstance(v[k], np.ndarray)}
    for i in range(0, 40, 4):
        for field in (*PARAM_NAMES, "d_lb", "d_ub"):
            for bad in (np.nan, np.inf, -np.inf, 1e300):
                for k in rows:
                    x = np.array(v[k][i], float, copy=True)
                    if k == field:
                        x.reshape(-1)[i % x.size] = bad
                    rows[k].append(x)
    corpus = {k: np.array(x) for k, x in rows.items()}
    corpus.update({n: v[n] for n in ("M", "Np", "NR", "K")})
    from workbench.codegen.adapt_vectors import write_adapt_vectors

    write_adapt_vectors(work / "bad.bin", corpus)
    b = subprocess.run(["./cpmpc_bench", "bad.bin", "3000"], cwd=work, capture_output=True,
                       text=True, check=False)
    assert b.returncode == 0 and "step: median" in b.stdout, b.stderr[-2000:]


@pytest.mark.skipif(not have_nm(), reason="needs nm (binutils)")
def test_library_exports_only_prefixed_names_declared_in_the_header(pkg):
    """libcpmpc.a, built with -std=c99 -Wall -Wextra -Werror (the session's flags), defines no
    global name outside cpmpc_ (DAQP's are cpmpc_daqp_<name>), and each function of the
    project's own sources is declared in cpmpc.h."""
    check_library(pkg[1].path, make)


def test_two_contexts_interleaved_equal_each_alone_and_python(pkg):
    """Two controllers of one package in one process (cpmpc_ctx; the location step): A
    runs the vectors in file order, B in reverse with resets; interleaved on their own
    contexts every call gives the bits of the same call alone (status, QPs, p, P, D)
    and Python's within 1e-9 (same status). The warm start is per context: each context's
    warm-started solves equal its count alone, and one shared state (the functions without
    ctx) running the same calls counts otherwise."""
    d, p = pkg
    r = ctx_test(p.path, make)
    assert_each_alone(r, p.n_vectors, TOL)
    assert r["warm_a"] > 0 and r["warm_b"] > 0 and r["warm_a"] != r["warm_b"]
    assert r["warm_shared"] != r["warm_a"] + r["warm_b"]  # starts from the other's ticks


def test_two_compiled_solvers_on_one_library_with_their_own_contexts(pkg, lib):
    """The Python bindings: two `CompiledLocationSolver`s on one loaded library, each on a
    context of its own (``own_context``), solve the vectors interleaved (A in file order, B in
    reverse): every plan and deviation the bits of the same solve on a fresh context alone,
    with the same warm-start count, Python's within 1e-9 m with the same status; the library's
    default context is not touched (its warm-start count stays)."""
    from workbench.codegen.library import max_diff

    _, p = pkg
    v = read_adapt_vectors(p.path / codegen.VECTORS)
    n = len(v["xi"])
    ticks = [([v[k][i] for k in PARAM_NAMES], v["d_lb"][i], v["d_ub"][i]) for i in range(n)]
    order = {"A": list(range(n)), "B": list(range(n))[::-1]}
    default_warm = lib.warm_solves()

    def alone(which):
        s = CompiledLocationSolver(lib, own_context=True)
        return [s.solve(*ticks[i]) for i in order[which]], lib.warm_solves(s.ctx)
    ref = {w: alone(w) for w in order}
    solvers = {w: CompiledLocationSolver(lib, own_context=True) for w in order}
    got = {w: [] for w in order}
    for k in range(n):
        for w in order:
            got[w].append(solvers[w].solve(*ticks[order[w][k]]))
    for w in order:
        for k, (a, b) in enumerate(zip(got[w], ref[w][0], strict=True)):
            i = order[w][k]
            assert a.status == b.status == Status(int(v["status"][i])), (w, k)
            assert a.P.tobytes() == b.P.tobytes() and a.D.tobytes() == b.D.tobytes(), (w, k)
            for got_x, want in ((a.P, v["P"][i]), (a.D, v["D"][i])):
                d, same_nan = max_diff(got_x, want)
                assert d <= TOL and same_nan, (w, k)
        assert lib.warm_solves(solvers[w].ctx) == ref[w][1] > 0
    assert lib.warm_solves() == default_warm
