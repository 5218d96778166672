"""C code generation: packages built with their own Makefile, agreement with Python, fallback
statuses in C, no heap in the step, refusals. Needs a C compiler and make."""

from __future__ import annotations

import json
import re
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
from c_contexts import assert_each_alone, ctx_test
from c_symbols import check_library, have_nm

from workbench import codegen
from workbench.codegen.build import cflags
from workbench.config import Design, Scenario
from workbench.errors import SpecError
from workbench.mpc import MPCController, Status
from workbench.sim.nominal import simulate_nominal

pytestmark = pytest.mark.skipif(shutil.which("cc") is None or shutil.which("make") is None,
                                reason="needs a C compiler and make")

DOC = Path(__file__).resolve().parents[1] / "docs" / "c_api.md"
D_HARD = {"name": "D_hard", "mpc.schedule": "table2_3", "mpc.terminal": "hard"}


def design(solver: str, **kw) -> Design:
    return Design.from_dict({**D_HARD, "mpc.solver": solver, **kw}, "test_codegen")


@pytest.fixture(scope="module", params=["daqp", "qrqp"])
def pkg(request, tmp_path_factory):
    d = design(request.param)
    out = tmp_path_factory.mktemp("cg") / f"pkg_{request.param}"
    p = codegen.generate_package(d, out, request.param)
    return d, p


@pytest.fixture(scope="module")
def lib(pkg):
    return codegen.CompiledLibrary(pkg[1].path)


def make(path, target):
    r = subprocess.run(["make", "-s", f"CFLAGS={cflags()}", target], cwd=path,
                       capture_output=True, text=True, check=False)
    return r.returncode, r.stdout + r.stderr


def test_package_builds_and_passes_make_test(pkg):
    _, p = pkg
    files = {f.name for f in p.path.iterdir()}
    assert {"cpmpc.h", "cpmpc.c", "cpmpc_gen.c", "cpmpc_gen.h", "README.md", "Makefile",
            "CMakeLists.txt", "test_vectors.bin", codegen.MARKER} <= files
    assert not {f for f in files if f.endswith((".o", ".a"))}, "build output left behind"
    src = (p.path / "cpmpc_gen.c").read_text()
    assert "#error" not in src and "casadi.h" not in src
    if p.solver == "qrqp":
        assert "#include <daqp" not in src and not (p.path / "daqp").exists()
    rc, out = make(p.path, "test")
    n, m = map(int, re.search(r"(\d+) passed, (\d+) failed", out).groups())
    assert rc == 0 and m == 0 and n >= 1000, out
    make(p.path, "clean")


def test_vectors_cover_real_and_infeasible_ticks(pkg):
    _, p = pkg
    meta = json.loads((p.path / codegen.MARKER).read_text())
    c = meta["status_counts"]
    assert meta["n_vectors"] >= 1000 and meta["design_name"] == "D_hard"
    assert c["ok"] > 500 and c["fallback_terminal"] > 10  # pushed runs break the hard terminal
    assert c["fallback_soft"] > 0 and c["failed"] > 0
    assert meta["n_active"] > 100  # ticks with an active ZMP row
    tags = json.loads((p.path / "vector_tags.json").read_text())
    assert any(t.startswith("push_large") for t in tags) and any(t.startswith("nominal")
                                                                  for t in tags)


def test_loaded_library_agrees_with_python(pkg, lib):
    res = codegen.verify_package(pkg[1].path, lib)
    assert res["n"] >= 1000 and res["status_mismatches"] == 0
    assert res["max_zmp_diff_m"] <= 1e-9


def test_independent_python_solve_agrees(pkg, lib):
    """Not the stored solution: a fresh Python solve of ticks of a walk the vectors never saw."""
    d, p = pkg
    ctrl = MPCController(d, plugin=p.solver)
    rng = np.random.default_rng(7)
    for t in np.linspace(0.5, 9.0, 25):
        xi = ctrl.reference.xi([t])[0] + rng.normal(0, 0.03, 2)
        inp = ctrl.qp_inputs(t, xi, xi + rng.normal(0, 0.01, 2))
        ctrl.solver.reset()
        ref = ctrl.solver.solve(*inp)
        st, P = lib.step(*inp)
        assert Status(st) == ref.status
        assert np.max(np.abs(P - ref.P)) <= 1e-9


def test_warm_started_step_equals_cold_and_python_with_rotated_rows(pkg, lib):
    """The daqp step starts each main QP from the previous tick's working set: against a
    cold start (cpmpc_reset) and a fresh Python solve, also when the rows turn from tick to
    tick (a rotated polygon: A changes, the workspace refactorises)."""
    d, p = pkg
    ctrl = MPCController(d, plugin=p.solver)
    rng = np.random.default_rng(3)
    for k, t in enumerate(np.linspace(0.4, 8.0, 40)):
        xi = ctrl.reference.xi([t])[0] + rng.normal(0, 0.02, 2)
        inp = list(ctrl.qp_inputs(t, xi, ctrl.reference.zmp([t])[0]))
        if k % 3 == 2:  # rows turned by a small angle about their own sample's box
            th = rng.uniform(-0.3, 0.3)
            rot = np.array([[np.cos(th), -np.sin(th)], [np.sin(th), np.cos(th)]])
            inp[3] = inp[3] @ rot.T
        st_w, P_w = lib.step(*inp)
        lib.lib.cpmpc_reset()
        st_c, P_c = lib.step(*inp)
        ctrl.solver.reset()
        ref = ctrl.solver.solve(*inp)
        assert st_w == st_c == ref.status, t
        assert np.max(np.abs(P_w - P_c)) <= 1e-12 and np.max(np.abs(P_w - ref.P)) <= 1e-9, t


def test_soft_and_terminal_fallbacks_agree_split_or_coupled(pkg, lib):
    """The daqp step solves the main and the soft QP as x and y halves when every row touches
    one axis, the whole QP when rotated rows couple them, and keeps each workspace's factors
    while the rows' values stay (-0 equals 0): over infeasible ticks (crossed bounds: soft),
    far CPs (terminal fallback) and feasible ones, with rows rotated, mirrored to -0 and back,
    the plan and status equal the Python chain's (and a cold step's) on every tick."""
    d, p = pkg
    if p.solver != "daqp":  # qrqp: CasADi's generated call, unchanged; see the note below
        pytest.skip("the halves and persistent workspaces are the daqp step's; the qrqp step's "
                    "soft plan differs from Python's qrqp on some of these ticks (issue 11)")
    ctrl = MPCController(d, plugin=p.solver)
    rng = np.random.default_rng(5)
    seen = set()
    for k, t in enumerate(np.linspace(0.3, 8.0, 45)):
        xi = ctrl.reference.xi([t])[0] + rng.normal(0, 0.02, 2)
        inp = list(ctrl.qp_inputs(t, xi, ctrl.reference.zmp([t])[0]))
        if k % 4 == 1:  # coupled rows
            th = rng.uniform(-0.3, 0.3)
            inp[3] = inp[3] @ np.array([[np.cos(th), np.sin(th)], [-np.sin(th), np.cos(th)]])
        elif k % 4 == 2:  # the same rows with -0 for their zeros
            inp[3] = np.where(inp[3] == 0, -0.0, inp[3])
        if k % 3 == 0:  # crossed bounds on one row: only the soft QP solves
            lb, ub = inp[4].copy(), inp[5].copy()
            r = rng.integers(len(lb))
            lb[r], ub[r] = ub[r] + 0.01, lb[r] - 0.01
            inp[4], inp[5] = lb, ub
        elif k % 3 == 1 and d.mpc.terminal == "hard":  # far CP: the terminal fallback
            inp[0] = inp[0] + np.array([0.5, 0.3])
        st_w, P_w = lib.step(*inp)
        lib.lib.cpmpc_reset()
        st_c, P_c = lib.step(*inp)
        ctrl.solver.reset()
        ref = ctrl.solver.solve(*inp)
        seen.add(int(ref.status))
        assert st_w == st_c == ref.status, (k, t)
        assert np.max(np.abs(P_w - ref.P)) <= 1e-9 and np.max(np.abs(P_c - ref.P)) <= 1e-9, k
    assert {int(Status.OK), int(Status.FALLBACK_SOFT)} <= seen
    if d.mpc.terminal == "hard":
        assert int(Status.FALLBACK_TERMINAL) in seen


@pytest.mark.parametrize("terminal", ["none", "hard"])
def test_sparse_map_of_the_qp_data_after_g_equals_casadis(terminal, rng):
    # the package's A nonzeros and row bounds (cpmpc_data.c) against CasADi's qp_data
    from workbench.codegen.emit import rest_map
    from workbench.mpc import QPProblem

    pb = QPProblem.for_design(design("daqp", **{"mpc.terminal": terminal}))
    rm = rest_map(pb)
    shapes = [(2,), (2,), (2, pb.Np), (2, pb.n_rows), (pb.n_rows,), (pb.n_rows,)]
    for _ in range(3):
        args = [rng.normal(size=s) for s in shapes]
        outs = pb.qp_data(*args)
        want = np.concatenate([np.array(outs[1].nonzeros()), np.ravel(outs[2]),
                               np.ravel(outs[3])])
        flat = [np.ravel(a, order="F") for a in args]  # the C layout of each argument
        got = np.array(rm["c"], dtype=float)
        for r in range(len(got)):
            for k in range(rm["rowptr"][r], rm["rowptr"][r + 1]):
                got[r] += rm["val"][k] * flat[rm["arg"][k]][rm["off"][k]]
        assert len(got) == pb.A_sparsity.nnz() + 2 * (pb.n_rows + pb.n_term)
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-12)
    # the ZMP rows' coefficients and bounds are copies: one coefficient 1 each
    one = np.flatnonzero(np.diff(rm["rowptr"]) == 1)
    copies = one[(rm["val"][rm["rowptr"][one]] == 1) & (rm["c"][one] == 0)]
    assert len(copies) >= 4 * pb.n_rows


def test_c_reference_matches_python(pkg, lib):
    d, p = pkg
    ctrl = MPCController(d, plugin=p.solver)
    for t in np.r_[0.0, np.linspace(0.003, d.duration - 0.01, 60), 0.9, 1.0, 1.8]:
        ref = ctrl.reference.xi(t + ctrl.inputs.t_pred, t_now=t)
        assert np.max(np.abs(lib.reference(t) - ref)) <= 1e-12, t


def test_no_heap_allocation_in_step(pkg):
    rc, out = make(pkg[1].path, "heapcheck")
    assert rc == 0, out
    assert "heap allocations inside the step: 0" in out
    make(pkg[1].path, "clean")


def test_infeasible_and_nan_ticks_are_flagged(pkg, lib):
    d, p = pkg
    ctrl = MPCController(d, plugin=p.solver)
    t = 1.0  # on the reference: the nominal QP is feasible
    inp = ctrl.qp_inputs(t, ctrl.reference.xi([t])[0], ctrl.reference.zmp([t])[0])
    st, P = lib.step(*inp)
    assert st == 0 and np.all(np.isfinite(P))
    assert ctrl.solver.solve(*inp).status == Status.OK
    # the CP far off: the hard terminal equality cannot hold within the support
    far = (np.array([0.5, 0.3]),) + inp[1:]
    st, P = lib.step(*far)
    assert st == Status.FALLBACK_TERMINAL
    ctrl.solver.reset()
    assert np.max(np.abs(P - ctrl.solver.solve(*far).P)) <= 1e-9
    # crossed bounds: no ZMP meets them; the soft fallback answers
    lb, ub = inp[4].copy(), inp[5].copy()
    lb[0], ub[0] = ub[0] + 0.02, lb[0] - 0.02
    st, P = lib.step(*inp[:4], lb, ub)
    assert st == Status.FALLBACK_SOFT and np.all(np.isfinite(P))
    # a NaN measurement: nothing solvable, the previous ZMP held (projected onto sample 0)
    p_prev = np.array([0.3, 0.5])  # outside the support: the projection moves it
    st, P = lib.step(np.array([np.nan, 0.0]), p_prev, *inp[2:])
    assert st == Status.FAILED
    a, lo, hi = inp[3][:2], inp[4][:2], inp[5][:2]
    assert np.all(np.isfinite(P)) and np.allclose(P, P[0])
    assert np.all(a @ P[0] >= lo - 1e-9) and np.all(a @ P[0] <= hi + 1e-9)
    assert not np.allclose(P[0], p_prev)


def test_compiled_controller_closed_loop_same_metrics(pkg, lib):
    d, p = pkg
    if p.solver != "daqp":
        pytest.skip("one plugin is enough for the closed loop (qrqp: vectors above)")
    sc = Scenario.from_dict({"name": "push", "pushes": [{"t": 3.0, "dv": [0.3, 0.3]}]})
    py = simulate_nominal(d, sc).metrics
    cm = simulate_nominal(d, sc, controller=codegen.CompiledController(d, p.path, lib)).metrics
    assert py["infeasible_count"] > 0  # the loop went through the C fallback
    assert codegen.compare_metrics(py, cm) == []
    assert cm["cp_err_rms_mm"] == pytest.approx(py["cp_err_rms_mm"], rel=1e-9)


def _doc_example() -> str:
    blocks = re.findall(r"```c\n(.*?)```", DOC.read_text(), re.DOTALL)
    assert len(blocks) == 1
    return blocks[0]


def test_documented_example_compiles_and_matches_python(pkg, tmp_path):
    d, p = pkg
    assert make(p.path, "libcpmpc.a")[0] == 0
    ex = tmp_path / "example.c"
    ex.write_text(_doc_example())
    cmd = ["cc", "-I", str(p.path), str(ex), str(p.path / "libcpmpc.a")]  # DAQP inside
    subprocess.run(cmd + ["-lm", "-o", str(tmp_path / "example")], check=True)
    out = subprocess.run([str(tmp_path / "example")], capture_output=True, text=True,
                         check=True).stdout
    make(p.path, "clean")
    m = re.search(r"status (\d) p (\S+) (\S+) last (\S+) (\S+)", out)
    step = MPCController(d, plugin=p.solver).solver
    M, Np, R = step.problem.M, step.problem.Np, step.problem.R
    a = np.tile(np.eye(2), (M, 1))
    lim = np.tile([0.095, 0.1425], M)
    sol = step.solve(np.zeros(2), np.zeros(2), np.tile([0.02, 0.0], (Np, 1)), a, -lim, lim)
    assert R == 2 and int(m.group(1)) == sol.status
    got = np.array([float(x) for x in m.groups()[1:]])
    assert np.max(np.abs(got - np.r_[sol.P[0], sol.P[-1]])) <= 1e-9


def test_cmake_build(pkg, tmp_path):
    if shutil.which("cmake") is None:
        pytest.skip("cmake not installed")
    _, p = pkg
    if p.solver != "daqp":
        pytest.skip("one CMake build is enough")
    b = tmp_path / "build"
    subprocess.run(["cmake", "-S", str(p.path), "-B", str(b)], check=True, capture_output=True)
    subprocess.run(["cmake", "--build", str(b)], check=True, capture_output=True)
    r = subprocess.run([str(b / "cpmpc_test"), str(p.path / "test_vectors.bin")],
                       capture_output=True, text=True, check=False)
    assert r.returncode == 0 and re.search(r"\d+ passed, 0 failed", r.stdout)


# --- refusals and bad input ----------------------------------------------------------------
@pytest.mark.parametrize("plugin", ["qpoases", "proxqp", "osqp", "nonsense"])
def test_non_generatable_plugin_refused_up_front(plugin, tmp_path):
    with pytest.raises(SpecError) as e:
        codegen.generate_package(design("daqp"), tmp_path / "out", plugin)
    msg = str(e.value)
    assert "daqp" in msg and "qrqp" in msg and plugin in msg and "\n" not in msg
    assert not (tmp_path / "out").exists() and list(tmp_path.iterdir()) == []


def test_existing_foreign_dir_refused_unless_force(tmp_path, pkg):
    out = tmp_path / "mine"
    out.mkdir()
    (out / "notes.txt").write_text("precious")
    with pytest.raises(SpecError, match="--force"):
        codegen.generate_package(design("daqp"), out, "daqp")
    assert (out / "notes.txt").read_text() == "precious"
    # a previous package is replaced only with --force (fast: the copy of a built one)
    prev = tmp_path / "prev"
    shutil.copytree(pkg[1].path, prev)
    with pytest.raises(SpecError, match="--force replaces the files the tool wrote"):
        codegen.check_out_dir(prev, force=False)
    codegen.check_out_dir(prev, force=True)  # no error


def test_missing_or_failing_compiler_one_line_nothing_left(tmp_path, monkeypatch):
    monkeypatch.setenv("CC", "/nonexistent/cc")
    with pytest.raises(codegen.BuildError) as e:
        codegen.generate_package(design("qrqp"), tmp_path / "out", "qrqp")
    assert "not found" in str(e.value) and "\n" not in str(e.value)
    assert list(tmp_path.iterdir()) == []
    monkeypatch.setenv("CC", "false")  # a compiler that fails
    with pytest.raises(codegen.BuildError) as e:
        codegen.generate_package(design("qrqp"), tmp_path / "out", "qrqp", n_vectors=50)
    assert "\n" not in str(e.value)
    assert list(tmp_path.iterdir()) == []  # no half-written package, no temp dir


def test_regenerates_over_its_own_package(tmp_path):
    """What ``workbench codegen`` calls: a package of another design and plugin, then the same
    again over it without --force (the design resolution is the study layer's, see the CLI)."""
    d = Design.from_dict({"name": "B", "mpc.schedule": "uniform_80ms_x20"}, "test_codegen")
    out = tmp_path / "o"
    with pytest.raises(SpecError, match="qrqp"):
        codegen.generate_package(d, out, "qpoases")
    pkg = codegen.generate_package(d, out, codegen.check_solver("qrqp"))
    assert pkg.test_failed == 0 and pkg.test_passed == pkg.n_vectors >= 1000
    assert sum(pkg.status_counts.values()) == pkg.n_vectors
    meta = json.loads((out / codegen.MARKER).read_text())
    assert meta["design_name"] == "B" and meta["solver"] == "qrqp"
    assert meta["status_counts"] == pkg.status_counts
    (out / "cpmpc_gen.c").write_text("stale")
    with pytest.raises(SpecError, match="--force"):
        codegen.generate_package(d, out, "qrqp", n_vectors=50)
    assert (out / "cpmpc_gen.c").read_text() == "stale"
    codegen.generate_package(d, out, "qrqp", n_vectors=50, force=True)
    assert "stale" not in (out / "cpmpc_gen.c").read_text()


def test_default_solver():
    def solver(**kw):
        return codegen.default_solver(Design.from_dict(kw, "test_codegen"))
    assert solver(**{"mpc.solver": "qrqp"}) == "qrqp"  # the design's own plugin generates C
    assert solver(**{"mpc.solver": "qpoases"}) == "daqp"
    assert solver(**{"mpc.solver": "qrqp", "codegen.solver": "daqp"}) == "daqp"
    with pytest.raises(SpecError, match="daqp, qrqp"):
        codegen.default_solver(Design.from_dict({"mpc.solver": "osqp"}, "t"), fallback=None)


def _defines(path: Path) -> dict[str, str]:
    return dict(re.findall(r"^#define CPMPC_(\w+) (\S+)", path.read_text(), re.MULTILINE))


def test_generated_codes_and_tolerances_are_the_python_ones(pkg):
    """The C API's status codes and the C step's tolerances, read from the generated files."""
    from workbench.mpc.status import FEAS_TOL, PROJECTION_ITERS

    d, p = pkg
    header = _defines(p.path / "cpmpc.h")
    assert {k: int(header[k]) for k in header if k in Status.__members__} == \
        {s.name: int(s) for s in Status}
    config = _defines(p.path / "cpmpc_config.h")
    assert float(config["FEAS_TOL"]) == FEAS_TOL
    assert int(config["PROJECTION_ITERS"]) == PROJECTION_ITERS
    assert "< 200;" not in (p.path / "cpmpc.c").read_text()
    step = MPCController(d, plugin=p.solver).solver
    assert int(header["R"]) == d.mpc.rows_per_sample == step.problem.R
    assert int(header["NR"]) == step.problem.n_rows == int(header["M"]) * int(header["R"])
    assert float(config["SLACK_WEIGHT"]) == d.mpc.slack_weight


def test_pipeline_codegen_stage(tmp_path):
    from workbench.study import stages as pipeline

    r = pipeline.run_stage({"name": "D", "mpc.schedule": "table2_3"}, "codegen",
                           {"name": "push", "pushes": [{"t": 3.0, "dv": [0.2, 0.1]}]}, tmp_path)
    assert r.status == "ok", r.error
    m = r.metrics
    assert m["test_failed"] == 0 and m["test_passed"] >= 1000 and m["status_mismatches"] == 0
    assert m["max_zmp_diff_m"] <= 1e-9 and m["closed_loop_same_metrics"]
    assert m["c_heap_allocs_in_step"] == 0 and m["c_step_median_us"] > 0
    assert (tmp_path / r.artifacts["package"] / "cpmpc.h").is_file()
    bad = pipeline.run_stage({"mpc.solver": "qpoases"}, "codegen", None, tmp_path / "q")
    assert bad.status == "failed" and "daqp, qrqp" in bad.error


def test_codegen_stage_in_a_relative_workdir(tmp_path, monkeypatch):
    """Studies pass relative run directories (reports/<study>/runs/...): the stage must work."""
    from workbench.study.stages import run_stage

    monkeypatch.chdir(tmp_path)
    r = run_stage({"mpc.schedule": "table2_3", "walk.n_steps": 1, "walk.t_final": 0.3,
                   "codegen.n_vectors": 1000}, "codegen", {"name": "nominal"}, "runs/d/codegen")
    assert r.status == "ok", r.error
    assert r.metrics["test_failed"] == 0 and r.metrics["max_zmp_diff_m"] <= 1e-9


@pytest.mark.skipif(not have_nm(), reason="needs nm (binutils)")
def test_library_exports_only_prefixed_names_declared_in_the_header(pkg):
    """libcpmpc.a, built with -std=c99 -Wall -Wextra -Werror (the session's flags), defines no
    global name outside cpmpc_ (DAQP's are cpmpc_daqp_<name>), and each function of the
    project's own sources is declared in cpmpc.h."""
    check_library(pkg[1].path, make)


def test_two_contexts_interleaved_equal_each_alone_and_python(pkg):
    """Two controllers of one package in one process (cpmpc_ctx): A runs the vectors in file
    order, B in reverse with resets; interleaved on their own contexts every call gives the
    bits of the same call alone and Python's plan within 1e-9 m (same status). The warm start
    is per context: each context's warm-started solves equal its count alone, and one shared
    state (the functions without ctx) running the same interleaved calls counts otherwise."""
    d, p = pkg
    r = ctx_test(p.path, make)
    assert_each_alone(r, p.n_vectors, 1e-9)
    if p.solver == "daqp":  # warm starts from the last tick's working set
        assert r["warm_a"] > r["n"] // 2 and r["warm_b"] > r["n"] // 2
        assert r["warm_a"] != r["warm_b"]  # B's order and resets
        assert r["warm_shared"] != r["warm_a"] + r["warm_b"]  # the other's ticks
    else:  # qrqp: no warm start, nothing carried but the counters
        assert r["warm_a"] == r["warm_b"] == r["warm_shared"] == 0


def test_two_compiled_steps_on_one_library_with_their_own_contexts(pkg, lib):
    """The Python bindings: two `CompiledStep`s on one loaded library, each on a context of its
    own (``own_context``), step the vectors interleaved (A in file order, B in reverse): every
    plan the bits of the same step on a fresh context alone, with the same warm-start count,
    Python's within 1e-9 m with the same status; the library's default context is not touched
    (its warm-start count stays)."""
    from workbench.codegen.library import max_diff
    from workbench.codegen.vectors import VECTORS, read_vectors
    from workbench.mpc.problem import PARAM_NAMES

    _, p = pkg
    v = read_vectors(p.path / VECTORS)
    n = len(v["xi"])
    ticks = [[v[k][i] for k in PARAM_NAMES] for i in range(n)]
    order = {"A": list(range(n)), "B": list(range(n))[::-1]}
    default_warm = lib.warm_solves()

    def alone(which):
        s = codegen.CompiledStep(lib, own_context=True)
        return [s.solve(*ticks[i]) for i in order[which]], lib.warm_solves(s.ctx)
    ref = {w: alone(w) for w in order}
    steps = {w: codegen.CompiledStep(lib, own_context=True) for w in order}
    got = {w: [] for w in order}
    for k in range(n):
        for w in order:
            got[w].append(steps[w].solve(*ticks[order[w][k]]))
    for w in order:
        for k, (a, b) in enumerate(zip(got[w], ref[w][0], strict=True)):
            i = order[w][k]
            assert a.status == b.status == Status(int(v["status"][i])), (w, k)
            assert a.P.tobytes() == b.P.tobytes() and a.n_qp == b.n_qp, (w, k)
            d, same_nan = max_diff(a.P, v["P"][i])
            assert d <= 1e-9 and same_nan, (w, k)
        assert lib.warm_solves(steps[w].ctx) == ref[w][1]
        assert ref[w][1] > n // 2 if p.solver == "daqp" else ref[w][1] == 0
    assert lib.warm_solves() == default_warm
