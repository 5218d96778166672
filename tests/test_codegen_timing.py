"""C code generation of step timing (``mpc.adapt = "location_timing"``, Gauss-Newton): the
package builds with its own Makefile and ``make test`` passes over closed-loop vectors of pushed
walks whose touchdowns move (and Gauss-Newton fallbacks), the C tick equals an independently
built Python tick at 1e-9 m, without heap; in the loops (``mpc.backend = "c"``) the compiled
tick walks as the Python one and survives a push the fixed design falls from; what the C path
cannot do is refused up front. Needs a C compiler and make."""

from __future__ import annotations

import json
import shutil
import subprocess

import numpy as np
import pytest
from c_contexts import assert_each_alone, ctx_test
from c_symbols import check_library, have_nm

from workbench import codegen
from workbench.codegen import loop
from workbench.codegen.adapt_library import CompiledAdaptLibrary
from workbench.codegen.adapt_vectors import (
    TIMING_FALLBACK,
    TIMING_NONE,
    TIMING_SOLVED,
    adapt_scenarios,
    read_adapt_vectors,
)
from workbench.codegen.build import cflags
from workbench.config import Design, Scenario
from workbench.errors import SpecError
from workbench.mpc import Status
from workbench.mpc.adapt import PARAM_NAMES, AdaptInputs, LocationQP, LocationSolver
from workbench.mpc.adapt_timing import TimingNLP
from workbench.sim.nominal import simulate_nominal

pytestmark = pytest.mark.skipif(shutil.which("cc") is None or shutil.which("make") is None,
                                reason="needs a C compiler and make")

#: design C (table1) on a 3-step walk, footprints and touchdown adapted (Gauss-Newton)
TIMING = {"name": "T", "mpc.schedule": "table1", "walk.n_steps": 3, "walk.t_final": 0.5,
          "mpc.adapt": "location_timing"}
N_VECTORS = 200
TOL = 1e-9


def design(**kw) -> Design:
    return Design.from_dict({**TIMING, **kw}, "test_codegen_timing")


@pytest.fixture(scope="module")
def pkg(tmp_path_factory):
    """A package of the design, vectors from its three pushed walks (the touchdown moves by
    up to 0.78 s in them; with a hard terminal it moves by 0.2 ms, and they fall)."""
    d = design()
    out = tmp_path_factory.mktemp("cgt") / "pkg"
    sc = [s for s in adapt_scenarios(d) if s.name in ("push_large", "push_left", "push_right")]
    return d, codegen.generate_package(d, out, "daqp", n_vectors=N_VECTORS, scenarios=sc)


@pytest.fixture(scope="module")
def lib(pkg):
    """The compiled step of the package's design: the loop build (`build_adapt`, the session's
    cache: the same generated sources as the package, which its own make test verified), one
    compilation less than building the package's again."""
    from workbench.codegen.loop_build import ADAPT_LIBRARY, build_adapt

    path, _ = build_adapt(pkg[0])
    return CompiledAdaptLibrary(path, path / ADAPT_LIBRARY)


def make(path, target):
    r = subprocess.run(["make", "-s", f"CFLAGS={cflags()}", target], cwd=path,
                       capture_output=True, text=True, check=False)
    return r.returncode, r.stdout + r.stderr


def test_package_passes_make_test_and_heapcheck_on_vectors_with_moved_touchdowns(pkg):
    d, p = pkg
    assert p.test_failed == 0 and p.test_passed == p.n_vectors >= N_VECTORS
    assert (p.path / "cpmpc_timing.c").is_file() and (p.path / "cpmpc_adapt.c").is_file()
    meta = json.loads((p.path / codegen.MARKER).read_text())
    assert meta["adapt"] == "location_timing" and meta["nlp_solver"] == "gauss_newton"
    assert meta["n_moved_touchdown"] >= 20 and meta["n_timing_fallbacks"] >= 1
    assert "cpmpc_timing_step" in (p.path / "cpmpc.h").read_text()
    assert "cpmpc_timing_step" in (p.path / "README.md").read_text()
    rc, out = make(p.path, "test")  # the package's own target, again, from a clean tree
    assert rc == 0 and f"{p.n_vectors} passed, 0 failed" in out, out
    assert "timing: not attempted" in out
    rc, out = make(p.path, "heapcheck")  # (the same build) no heap allocation in the step
    assert rc == 0 and "heap allocations inside the step: 0" in out, out
    make(p.path, "clean")
    v = read_adapt_vectors(p.path / codegen.VECTORS)
    tags = json.loads((p.path / "vector_tags.json").read_text())
    real = np.array([t.startswith("push") for t in tags])  # closed-loop ticks, pushed walks
    solved = v["timing"] == TIMING_SOLVED
    moved = solved & (np.abs(v["r"] - v["t_r0"]) > 1e-6)   # this tick moves the touchdown
    # (t_extra ends with the planned touchdown from now: the walk as executed is off it)
    off_plan = solved & (np.abs(v["t_r0"] - v["t_extra"][:, -1]) > 0.01)
    assert (moved & real).sum() >= 20 and (off_plan & real).sum() >= 10
    assert np.any(v["timing"] == TIMING_FALLBACK)
    assert np.any(v["timing"] == TIMING_NONE) and np.any(v["t_active"] == 0)
    st = v["status"]
    assert np.any(st == Status.FALLBACK_SOFT) and np.any(st == Status.FAILED)  # (synthetic)


@pytest.mark.parametrize("keys", [{"mpc.nlp_options": {"max_iter": 3}},
                                  {"mpc.terminal": "hard"}], ids=["max_iter_3", "hard"])
def test_the_gauss_newton_qps_of_cpmpc_timing_gn_data_pass_make_test(keys, tmp_path):
    """The first Gauss-Newton QP of a tick comes from its location QP (gn_qp_first), the later
    ones (max_iter 3) and every one of a hard terminal from cpmpc_timing_gn_data: make test
    holds both packages to the Python ticks (1e-9 m, 1e-9 s, results and QP counts)."""
    d = design(**keys)
    sc = [s for s in adapt_scenarios(d) if s.name in ("push_large", "push_left")]
    p = codegen.generate_package(d, tmp_path / "pkg", "daqp", n_vectors=80, scenarios=sc)
    assert p.test_failed == 0 and p.test_passed == p.n_vectors
    v = read_adapt_vectors(p.path / codegen.VECTORS)
    solved = v["timing"] == TIMING_SOLVED
    assert solved.sum() >= 10
    if "mpc.nlp_options" in keys:  # ticks whose later QPs ran (the C step's second path)
        assert np.any(v["iterations"][solved] > 1)


def test_c_tick_equals_an_independently_built_python_tick(pkg, lib):
    """Every vector as read back from the file, solved by a LocationSolver and a TimingNLP
    built here (not the generator's): the location QP cold, then Gauss-Newton from it; against
    the compiled library: P, D and the touchdown within 1e-9, the same status, timing result
    and QP count."""
    d, p = pkg
    v = read_adapt_vectors(p.path / codegen.VECTORS)
    pb = LocationQP.for_design(d)
    qp = LocationSolver(pb, "daqp")
    tn = TimingNLP(d, pb, AdaptInputs(d, d.make_walk()))
    worst, moved, fell = 0.0, 0, 0
    for i in range(len(v["xi"])):
        params = [v[k][i] for k in PARAM_NAMES]
        qp.reset()
        ref = qp.solve(params, v["d_lb"][i], v["d_ub"][i])
        P, D, r, res = ref.P, ref.D, np.nan, TIMING_NONE
        its = 0
        if ref.status == Status.OK and v["t_active"][i] > 0.5:
            pv = np.concatenate([np.ravel(x, order="F") for x in params] + [v["t_extra"][i]])
            assert len(pv) == tn.n_p
            inf = np.full(2 * pb.M, np.inf)
            lbx = np.concatenate([-inf, v["d_lb"][i], [v["t_lo"][i]]])
            ubx = np.concatenate([inf, v["d_ub"][i], [v["t_hi"][i]]])
            x, its = tn.gauss_newton(pv, lbx, ubx, v["t_r0"][i], ref)
            res = TIMING_FALLBACK if x is None else TIMING_SOLVED
            if x is not None:
                M, K = pb.M, pb.K
                P, D, r = np.stack([x[:M], x[M:2 * M]], 1), \
                    np.stack([x[2 * M:2 * M + K], x[2 * M + K:2 * M + 2 * K]], 1), x[-1]
                moved += int(abs(r - v["t_r0"][i]) > 1e-6)
        fell += int(res == TIMING_FALLBACK)
        lib.reset()
        tim = None if v["t_active"][i] < 0.5 else (v["t_r0"][i], v["t_lo"][i], v["t_hi"][i],
                                                   v["t_extra"][i])
        st, Pc, Dc, rc, resc, itc = lib.timing_step(params, v["d_lb"][i], v["d_ub"][i], tim)
        assert (st, resc, itc) == (int(ref.status), res, its), i
        for a, e in ((Pc, P), (Dc, D), (np.array([rc]), np.array([r]))):
            assert np.array_equal(np.isnan(a), np.isnan(e)), i
            worst = max(worst, float(np.nanmax(np.abs(a - e), initial=0.0)))
    assert worst <= TOL and moved >= 20 and fell >= 1


# --- the compiled step in the loops ------------------------------------------------------------
#: outward (toward the swing leg) at mid single support of step 2: the fixed design falls
PUSH_T, PUSH_DV = 2.3, (0.0, 0.4)


@pytest.fixture(scope="module")
def walks():
    """The pushed walk with the Python tick and with the compiled tick (mpc.backend = c, the
    session's build cache), and the fixed design's."""
    sc = Scenario.from_dict({"name": "push", "pushes": [{"t": PUSH_T, "dv": list(PUSH_DV)}]})
    dc = design(**{"mpc.backend": "c"})
    assert loop.choose(dc).backend == "c"
    ctrl = loop.compiled_controller(dc)
    assert ctrl.compiled is not None
    rc = simulate_nominal(dc, sc, controller=ctrl)
    rp = simulate_nominal(design(**{"mpc.backend": "python"}), sc)
    fixed = simulate_nominal(design(**{"mpc.adapt": "none", "mpc.backend": "python"}), sc)
    return rc, rp, fixed


def test_closed_loop_on_the_compiled_tick_equals_python(walks):
    rc, rp, _ = walks
    assert len(rc.trace["t"]) == len(rp.trace["t"])
    for k in ("xi", "p", "feet_exec", "touchdown_exec"):
        assert np.max(np.abs(rc.trace[k] - rp.trace[k])) <= TOL, k
    assert np.array_equal(rc.trace["solve_status"], rp.trace["solve_status"])
    for k in ("nlp_solves", "nlp_fallbacks", "nlp_iter_max"):
        assert rc.metrics[k] == rp.metrics[k], k
    assert rp.metrics["step_time_change_max_ms"] > 50.0   # the touchdown moved


def test_a_push_the_fixed_design_falls_from_is_survived_on_the_compiled_tick(walks):
    rc, _, fixed = walks
    assert fixed.metrics["diverged"]
    m = rc.metrics
    assert not m["diverged"] and m["failed_count"] == 0 and m["zmp_violation_max_mm"] < 1e-3


def test_nominal_stage_and_dart_factory_take_the_compiled_tick(walks, tmp_path):
    """The study's nominal stage with mpc.backend = c runs the compiled tick (the build the
    walks made), and the full-body run's controller factory gives the same controller."""
    from workbench.study import stages

    d = design(**{"mpc.backend": "c"})
    sc = {"name": "push", "pushes": [{"t": PUSH_T, "dv": list(PUSH_DV)}]}
    r = stages.run_stage(d.to_dict(), "nominal", sc, tmp_path)
    assert r.status == "ok", r.error
    assert r.metrics["mpc_backend"] == "c" and r.metrics["mpc_build_s"] == 0.0
    assert abs(r.metrics["cp_err_rms_mm"] - walks[1].metrics["cp_err_rms_mm"]) < 1e-6
    ctrl = loop.controller_factory()(d, d.make_walk())
    assert ctrl.adaptive and ctrl.compiled is not None


# --- what the C path still refuses ---------------------------------------------------------------
def test_a_reference_nlp_solver_is_refused_for_codegen_and_the_c_backend(tmp_path):
    from conftest import WORKBENCH

    study = tmp_path / "ipopt.toml"
    study.write_text('[study]\nname = "t"\nstages = ["nominal", "codegen"]\n[base]\n'
                     'walk.n_steps = 2\n[[designs]]\nname = "T"\nmpc.adapt = "location_timing"\n'
                     'mpc.nlp_solver = "ipopt"\n')
    for args in (["run", str(study), "--out", str(tmp_path / "out")],
                 ["codegen", str(study), "--design", "T", "--out", str(tmp_path / "pkg")]):
        r = subprocess.run([*WORKBENCH, *args], capture_output=True, text=True)
        assert r.returncode == 2, r.stderr
        line = r.stderr.strip()
        assert len(line.splitlines()) == 1 and "Traceback" not in line
        assert "mpc.nlp_solver" in line and "ipopt" in line and "ipopt.toml" in line
    assert not (tmp_path / "out").exists() and not (tmp_path / "pkg").exists()
    with pytest.raises(SpecError, match="mpc.backend"):
        design(**{"mpc.nlp_solver": "sqpmethod", "mpc.backend": "c"})
    with pytest.raises(SpecError, match="daqp for a design with mpc.adapt = location_timing"):
        codegen.generate_package(design(), tmp_path / "q", "qrqp")
    assert not (tmp_path / "q").exists()


def test_auto_backend_of_location_timing_by_the_loop_rules(walks, tmp_path):
    """``mpc.backend = "auto"``: the compiled tick when its build is cached (the walks made it)
    or when the walks sharing it save more Python time than the build costs, else Python."""
    from workbench.codegen.cache import BuildCache

    d = design(**{"mpc.backend": "auto"})
    assert loop.choose(d).reason == "auto: the build is cached"
    empty = BuildCache(tmp_path / "cache")
    one = loop.choose(d, n_walks=1, cache=empty)
    assert one.backend == "python" and "would save only" in one.reason
    assert loop.choose(d, n_walks=1000, cache=empty).backend == "c"
    assert loop.choose(design(**{"mpc.backend": "python"})).backend == "python"


def test_the_codegen_stage_compares_no_nlp_wall_times():
    """(the stage's closed loop, C against Python, of a location_timing design: its NLP solve
    times are wall-clock times, as the QP's)"""
    a = {"nlp_solve_median_us": 310.0, "nlp_solve_max_us": 900.0, "nlp_solves": 281}
    assert codegen.compare_metrics(a, {**a, "nlp_solve_median_us": 3000.0,
                                       "nlp_solve_max_us": 1.0}) == []
    assert codegen.compare_metrics(a, {**a, "nlp_solves": 280}) == ["nlp_solves"]


@pytest.mark.skipif(not have_nm(), reason="needs nm (binutils)")
def test_library_exports_only_prefixed_names_declared_in_the_header(pkg):
    """libcpmpc.a, built with -std=c99 -Wall -Wextra -Werror (the session's flags), defines no
    global name outside cpmpc_ (DAQP's are cpmpc_daqp_<name>), and each function of the
    project's own sources is declared in cpmpc.h."""
    check_library(pkg[1].path, make)


def test_two_contexts_interleaved_equal_each_alone_and_python(pkg):
    """Two controllers of one package in one process (cpmpc_ctx; the location step, then the
    Gauss-Newton QPs: both parts of the context): A runs the vectors in file order, B in
    reverse with resets; interleaved on their own contexts every call gives the bits of the
    same call alone (status, QPs, p, P, D, r, the timing result and its QPs) and Python's
    within 1e-9 (same status). The warm start is per context: each context's
    warm-started solves equal its count alone, and one shared state (the functions without
    ctx) running the same calls counts otherwise."""
    d, p = pkg
    r = ctx_test(p.path, make)
    assert_each_alone(r, p.n_vectors, TOL)
    assert r["warm_a"] > 0 and r["warm_b"] > 0 and r["warm_a"] != r["warm_b"]
    assert r["warm_shared"] != r["warm_a"] + r["warm_b"]  # starts from the other's ticks
