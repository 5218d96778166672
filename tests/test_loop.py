"""The compiled MPC step in the loops (mpc.backend = c): equal to the Python path over whole
walks, its inputs computed in C equal to the Python ones, the build cache under concurrency and
corruption, and the fall-back without a compiler."""

from __future__ import annotations

import ctypes
import multiprocessing as mp
import time
from pathlib import Path

import numpy as np
import pytest

from workbench.codegen import collect_vectors, loop, loop_build
from workbench.codegen.cache import MANIFEST, MARKER, BuildCache
from workbench.config import Design, Scenario
from workbench.errors import SpecError
from workbench.mpc import MPCController
from workbench.mpc.problem import PARAM_NAMES
from workbench.sim.nominal import simulate_nominal

PUSH = Scenario.from_dict({"name": "push", "pushes": [
    {"t": 1.7, "dv": [0.1, -0.15]}, {"t": 3.05, "force": [40.0, 60.0], "duration": 0.2}]})
SHORT = {"walk.n_steps": 3, "walk.t_final": 0.5}


@pytest.fixture(scope="module")
def cache(tmp_path_factory):
    return BuildCache(tmp_path_factory.mktemp("loop") / "cache")


@pytest.mark.parametrize("schedule", ["table1", "table2_3"])
@pytest.mark.parametrize("scenario", [Scenario(), PUSH], ids=["nominal", "push"])
def test_c_and_python_backends_walk_the_same(schedule, scenario, cache):
    d = Design.from_dict({"mpc.schedule": schedule, **SHORT})
    c = simulate_nominal(d, scenario, controller=loop.CompiledLoopController(d, cache=cache))
    py = simulate_nominal(d, scenario, controller=MPCController(d))
    for key in ("xi", "x", "p", "solve_P"):
        assert c.trace[key].shape == py.trace[key].shape
        assert np.max(np.abs(c.trace[key] - py.trace[key])) <= 1e-9, key
    np.testing.assert_array_equal(c.trace["solve_status"], py.trace["solve_status"])
    assert c.metrics["cp_err_rms_mm"] == pytest.approx(py.metrics["cp_err_rms_mm"], abs=1e-6)


def test_hard_terminal_fallbacks_agree(cache):
    # a large push: the hard terminal equality cannot hold, both paths fall back the same way
    d = Design.from_dict({"mpc.schedule": "table1", "mpc.terminal": "hard", **SHORT})
    big = Scenario.from_dict({"name": "big", "pushes": [{"t": 1.5, "dv": [0.5, 0.4]}]})
    c = simulate_nominal(d, big, controller=loop.CompiledLoopController(d, cache=cache))
    py = simulate_nominal(d, big)
    assert np.any(py.trace["solve_status"] != 0)
    np.testing.assert_array_equal(c.trace["solve_status"], py.trace["solve_status"])
    assert np.max(np.abs(c.trace["p"] - py.trace["p"])) <= 1e-9


def test_inputs_computed_in_c_equal_the_python_ones(cache, rng):
    # a turning walk (rotated feet), exact hull in double support, preview of all footprints
    d = Design.from_dict({"mpc.schedule": "table2_3", "walk.kind": "turning",
                          "walk.yaw_per_step": 0.3, "mpc.ds_polygon": "hull",
                          "mpc.preview": "all", **SHORT})
    c, py = loop.CompiledLoopController(d, cache=cache), MPCController(d)
    for t in np.concatenate([rng.uniform(0, d.duration, 40), [0.0, 0.9, 1.0, d.duration]]):
        a, b = c.qp_inputs(t, np.zeros(2), np.zeros(2)), py.qp_inputs(t, np.zeros(2), np.zeros(2))
        for x, y in zip(a, b):
            np.testing.assert_allclose(x, y, rtol=0, atol=1e-12)


def test_daqp_designs_of_every_shape_share_one_sized_library(cache):
    a = Design.from_dict({"mpc.schedule": "uniform_80ms_x20", "walk.n_steps": 2})
    first = loop_build.build_loop(a, cache=cache)
    # another walk: the same numbers and library, nothing built
    walk = loop_build.build_loop(a.with_updates(**{"walk.n_steps": 5, "walk.t_ss": 0.7}),
                                 cache=cache)
    assert walk.library_dir == first.library_dir and walk.build_s == 0.0
    # other weights and another omega: other numbers, the same library (its numbers are data)
    other = a.with_updates(**{"mpc.r": 0.5, "model.z_com": 0.9})
    assert loop_build.design_key(other) != loop_build.design_key(a)
    again = loop_build.build_loop(other, cache=cache)
    assert again.library_dir == first.library_dir
    assert not np.allclose(again.numbers["h_nz"], first.numbers["h_nz"])
    # other shapes (control and prediction samples, the hard terminal rows): the same library,
    # its sizes and A's sparsity are data too
    shapes = [a.with_updates(**{"mpc.schedule": s}) for s in ("table1", "table2_3")]
    hard = a.with_updates(**{"mpc.terminal": "hard"})
    for d in (*shapes, hard):
        b = loop_build.build_loop(d, cache=cache)
        assert b.library_dir == first.library_dir
        assert list(b.numbers["sizes"][:4]) != list(first.numbers["sizes"][:4])
    # the exact hull in double support (8 rows per sample, not 2): another library
    hull = loop_build.build_loop(a.with_updates(**{"mpc.ds_polygon": "hull"}), cache=cache)
    assert hull.library_dir != first.library_dir
    # and the one library walks each design as its own Python path does, alternating
    for d in (a, other, *shapes, hard, a):
        c = simulate_nominal(d, PUSH, controller=loop.CompiledLoopController(d, cache=cache))
        py = simulate_nominal(d, PUSH)
        assert np.max(np.abs(c.trace["xi"] - py.trace["xi"])) <= 1e-9
        np.testing.assert_array_equal(c.trace["solve_status"], py.trace["solve_status"])


def test_the_sized_build_solves_the_package_vectors(cache):
    # a hard terminal and pushes: the main QP, the terminal and the soft fallbacks and the
    # hold-previous projection of the sized build, each against the cold Python solution of
    # the package's test vectors (the package's own `make test` rule: status equal, P within
    # 1e-9 m)
    d = Design.from_dict({"mpc.schedule": "table1", "mpc.terminal": "hard"})
    v = collect_vectors(d, n_vectors=300)
    assert set(np.unique(v["status"])) == {0, 1, 2, 3}
    c = loop.CompiledLoopController(d, cache=cache)
    assert c.lib.sized
    c.qp_inputs(0.0, np.zeros(2), np.zeros(2))  # makes d the library's design
    step = c.lib.lib.cpmpc_step
    step.argtypes, step.restype = [ctypes.c_void_p] * 8, ctypes.c_int
    p, P = np.zeros(2), np.zeros((d.schedule.n_vars_per_axis, 2))
    for k in range(len(v["status"])):
        args = [np.ascontiguousarray(v[n][k], dtype=float) for n in PARAM_NAMES]
        st = step(*(a.ctypes.data for a in args), p.ctypes.data, P.ctypes.data)
        assert st == v["status"][k], k
        assert np.max(np.abs(P - v["P"][k])) <= 1e-9, k


def test_numbers_past_the_maxima_are_refused_by_the_c_side(cache):
    d = Design.from_dict({"mpc.schedule": "table1", **SHORT})
    c = loop.CompiledLoopController(d, cache=cache)
    good = loop_build.build_loop(d, cache=cache).numbers
    xi = np.zeros(2)
    c.step(0.0, xi, xi)
    for k, v in ((0, c.lib.M + 1), (4, 10 ** 6)):  # control samples, A's nonzeros
        bad = {**good, "sizes": good["sizes"].copy()}
        bad["sizes"][k] = v
        c._set_design(bad)
        with pytest.raises(RuntimeError, match="do not fit the loop library"):
            c.step(0.0, xi, xi)
    c._set_design(good)  # and the library still runs the design that fits
    got = simulate_nominal(d, PUSH, controller=c).trace["p"]
    assert np.max(np.abs(got - simulate_nominal(d, PUSH).trace["p"])) <= 1e-9


def test_a_design_past_the_maxima_gets_a_larger_sized_build(cache):
    # 70 control samples per axis: past the smallest maxima (64), into the next (128)
    rows = [{"control_period": 0.02, "control_samples": 70, "prediction_dt": 0.02}]
    d = Design.from_dict({"mpc.schedule": {"rows": rows}, **SHORT})
    small = loop_build.build_loop(Design.from_dict({"mpc.schedule": "table1", **SHORT}),
                                  cache=cache)
    big = loop_build.build_loop(d, cache=cache)
    assert big.library_dir != small.library_dir
    lib_small, lib_big = (loop.LoopLibrary.load(b.library_dir) for b in (small, big))
    assert (lib_small.M, lib_small.Np) == (64, 256) and lib_small.sized
    assert (lib_big.M, lib_big.Np) == (128, 256) and lib_big.fits(70, 70, 2)
    assert not lib_small.fits(70, 70, 2)
    c = simulate_nominal(d, PUSH, controller=loop.CompiledLoopController(d, cache=cache))
    assert np.max(np.abs(c.trace["p"] - simulate_nominal(d, PUSH).trace["p"])) <= 1e-9


def test_a_daqp_sized_build_compiles_no_casadi_code(cache):
    # its QPs go to DAQP directly and its QP data come from cpmpc_rt.c: no cpmpc_gen.c
    d = Design.from_dict({"mpc.schedule": "table1", "walk.n_steps": 2})
    lib = loop.LoopLibrary.load(loop_build.build_loop(d, cache=cache).library_dir).lib
    assert hasattr(lib, "cpmpc_loop_tick") and hasattr(lib, "cpmpc_step")
    for sym in ("cpmpc_qp", "cpmpc_qp_soft", "cpmpc_soft_a", "cpmpc_qp_checkout"):
        assert not hasattr(lib, sym), sym


def test_a_new_controller_at_a_freed_ones_address_sets_the_solver_up_again(cache):
    # jobs in one worker: the next design's numbers may sit where the last one's were
    designs = [Design.from_dict({"mpc.schedule": s, **SHORT}) for s in
               ("table1", "table1", "table2_3")]
    designs[1] = designs[1].with_updates(**{"mpc.r": 5.0})
    for d in designs * 2:
        c = loop.CompiledLoopController(d, cache=cache)
        got = simulate_nominal(d, PUSH, controller=c).trace["p"]
        del c
        assert np.max(np.abs(got - simulate_nominal(d, PUSH).trace["p"])) <= 1e-9


def test_controllers_of_one_library_alternate_in_one_process(cache):
    a = Design.from_dict({"mpc.schedule": "table1", **SHORT})
    b = a.with_updates(**{"mpc.r": 2.0})
    ca, cb = (loop.CompiledLoopController(d, cache=cache) for d in (a, b))
    assert ca.lib is cb.lib
    first = simulate_nominal(a, PUSH, controller=ca)
    simulate_nominal(b, PUSH, controller=cb)
    again = simulate_nominal(a, PUSH, controller=ca)
    np.testing.assert_array_equal(first.trace["p"], again.trace["p"])


def _count_builds(root: str, log: str, key: str) -> None:
    def build(tmp: Path):
        with open(log, "a") as f:
            f.write("built\n")
        time.sleep(0.5)  # long enough for the other process to arrive during the build
        (tmp / "lib.so").write_bytes(b"\x7fELF" + bytes(100))
    BuildCache(root).get(key, build)


def test_concurrent_builders_of_one_key_build_it_once(tmp_path):
    root, log, key = tmp_path / "c", tmp_path / "builds.log", "ab" + "0" * 62
    ctx = mp.get_context("spawn")
    procs = [ctx.Process(target=_count_builds, args=(str(root), str(log), key)) for _ in range(3)]
    for p in procs:
        p.start()
    for p in procs:
        p.join(60)
        assert p.exitcode == 0
    assert log.read_text().count("built") == 1
    assert BuildCache(root).lookup(key) is not None


def test_a_corrupted_entry_is_detected_and_rebuilt(tmp_path):
    d = Design.from_dict({"mpc.schedule": "uniform_80ms_x20", **SHORT})
    cache = BuildCache(tmp_path / "c")
    build = loop_build.build_loop(d, cache=cache)
    lib = build.library_dir / loop_build.LIBRARY
    lib.write_bytes(lib.read_bytes()[: len(lib.read_bytes()) // 2])  # a half-written library
    assert not loop_build.library_cached(d, cache=cache)
    again = loop_build.build_loop(d, cache=cache)
    assert again.build_s > 0 and cache.valid(again.library_dir)
    (again.library_dir / MANIFEST).write_text("{not json")  # a damaged manifest
    assert loop_build.build_loop(d, cache=cache).build_s > 0
    r = simulate_nominal(d, controller=loop.CompiledLoopController(d, cache=cache))
    assert not r.metrics["diverged"] and r.metrics["failed_count"] == 0


def test_the_cache_refuses_a_directory_it_did_not_create(tmp_path):
    user = tmp_path / "thesis"
    user.mkdir()
    (user / "thesis.tex").write_text("mine")
    with pytest.raises(SpecError, match="refusing to write there"):
        BuildCache(user).get("cd" + "0" * 62, lambda tmp: (tmp / "x").write_text("x"))
    assert sorted(p.name for p in user.iterdir()) == ["thesis.tex"]
    ok = BuildCache(tmp_path / "new")
    ok.get("cd" + "0" * 62, lambda tmp: (tmp / "x").write_text("x"))
    assert (tmp_path / "new" / MARKER).is_file()


def test_without_a_compiler_the_python_mpc_runs_and_says_why(monkeypatch, cache):
    monkeypatch.setenv("CC", "/nonexistent/cc")
    for backend in ("auto", "c"):
        d = Design.from_dict({"mpc.schedule": "table1", "mpc.backend": backend, **SHORT})
        choice = loop.choose(d, cache=cache)
        assert choice.backend == "python" and "compiler" in choice.reason


def test_c_backend_with_a_plugin_without_c_is_refused(cache):
    d = Design.from_dict({"mpc.schedule": "table1", "mpc.backend": "c", "mpc.solver": "qpoases"},
                         source="study.toml")
    with pytest.raises(SpecError, match="mpc.backend"):
        loop.choose(d, cache=cache)
    auto = loop.choose(d.with_updates(**{"mpc.backend": "auto"}), cache=cache)
    assert auto.backend == "python" and "qpoases" in auto.reason


def test_auto_takes_c_when_the_build_pays_or_is_cached(tmp_path):
    cache = BuildCache(tmp_path / "c")
    d = Design.from_dict({"mpc.schedule": "uniform_80ms_x20", "walk.n_steps": 1,
                          "walk.t_final": 0.2})
    assert loop.choose(d, n_walks=1, cache=cache).backend == "python"  # 2 s of walk: no gain
    many = loop.choose(d, n_walks=10_000, cache=cache)
    assert many.backend == "c" and "saved" in many.reason
    loop_build.build_loop(d, cache=cache)
    assert loop.choose(d, n_walks=1, cache=cache).reason == "auto: the build is cached"


def test_study_stage_reports_the_backend(tmp_path):
    from workbench.study.stages import run_stage

    d = {"mpc.schedule": "table1", "mpc.backend": "c", **SHORT}
    r = run_stage(d, "nominal", None, tmp_path / "job")
    assert r.ok, r.error
    assert r.metrics["mpc_backend"] == "c" and r.metrics["mpc_backend_reason"] == "mpc.backend = c"
    py = run_stage({**d, "mpc.backend": "python"}, "nominal", None, tmp_path / "job2")
    assert py.metrics["mpc_backend"] == "python"
    assert r.metrics["cp_err_rms_mm"] == pytest.approx(py.metrics["cp_err_rms_mm"], abs=1e-6)


def test_the_dependency_free_qrqp_step_walks_the_same(cache):
    d = Design.from_dict({"mpc.schedule": "table1", "mpc.solver": "qrqp", **SHORT})
    c = simulate_nominal(d, PUSH, controller=loop.CompiledLoopController(d, cache=cache))
    py = simulate_nominal(d, PUSH)
    assert np.max(np.abs(c.trace["p"] - py.trace["p"])) <= 1e-9
    np.testing.assert_array_equal(c.trace["solve_status"], py.trace["solve_status"])
