"""Step adaptation (mpc.adapt): the linear map of the CP reference, the reductions to the
fixed designs, push recovery on the CP model, the kinematic region, and bad input."""

from __future__ import annotations

import math
import subprocess
import sys

import numpy as np
import pytest

from workbench.config import Design, Scenario
from workbench.config.adapt import Region
from workbench.errors import SpecError
from workbench.model.reference import CPReference
from workbench.model.walk import turning_walk
from workbench.sim.nominal import simulate_nominal

SHORT = {"walk.n_steps": 3, "walk.t_final": 0.5, "mpc.backend": "python"}
#: design C (Table 1) on the short walk
C = {"name": "C", "mpc.schedule": "table1", **SHORT}


def mid_single_support(design: Design, k: int = 2) -> float:
    w = design.make_walk()
    return w.step_start(k) + w.t_ds + 0.5 * w.t_ss


def push(t: float, dv) -> Scenario:
    return Scenario.from_dict({"name": "push", "pushes": [{"t": t, "dv": list(dv)}]}, "test")


# --- the CP reference as a linear map --------------------------------------------------------
def recursion(walk, omega, preview, t, t_now):
    """The backward recursion of Sec. 3.5 written out for one time (independent of
    CPReference): the ZMP points, the window of t_now's segment, xi_ini backwards."""
    n = walk.n_steps
    f = [fp.center for fp in walk.footprints]
    starts = [0.0] + [walk.step_start(k) for k in range(1, n + 1)] + [walk.t_end_of_steps]
    seg = lambda s: max(0, min(n + 1, sum(1 for x in starts if x <= s) - 1))  # noqa: E731
    j = seg(t_now)
    last = n + 1 if preview == "all" else min(j + preview, n + 1)
    p = [None] + [f[k] for k in range(1, n + 1)] + [0.5 * (f[n] + f[n + 1])]
    T = [starts[i + 1] - starts[i] for i in range(n + 1)] + [math.inf]
    xi_ini = {last: p[last]}
    for i in range(last - 1, max(j, 1) - 1, -1):
        xi_ini[i] = p[i] + (xi_ini[i + 1] - p[i]) * math.exp(-omega * T[i])
    if j == 0:
        rest = 0.5 * (f[0] + f[1])
        e = math.exp(-omega * T[0])
        p[0] = (rest - e * xi_ini[1]) / (1 - e)
        xi_ini[0] = rest
    i = max(seg(t), j)
    if i >= last:
        return p[last]
    return p[i] + math.exp(omega * (t - starts[i])) * (xi_ini[i] - p[i])


@pytest.mark.parametrize("preview", [1, 3, "all"])
def test_reference_map_matches_the_backward_recursion_at_random_footprints(preview):
    rng = np.random.default_rng(7)
    omega = 3.5
    for trial in range(4):
        base = turning_walk(4, 0.2, 0.19, 0.15 * (trial - 1.5))
        moved = {f: base.footprints[f].center + rng.uniform(-0.1, 0.1, 2) for f in range(7)}
        walk = base.with_plan(moved, rng.uniform(0.4, 1.0, base.n_steps))
        ref = CPReference(walk, omega, preview)
        for t_now in rng.uniform(0, walk.duration, 5):
            ts = t_now + np.sort(rng.uniform(0, 1.2, 12))
            J = ref.jacobian(ts, t_now=t_now)
            want = np.array([recursion(walk, omega, preview, t, t_now) for t in ts])
            assert np.abs(J @ walk.centers() - want).max() < 1e-12
            assert np.abs(ref.xi(ts, t_now=t_now) - want).max() < 1e-12


# --- reductions -------------------------------------------------------------------------------
@pytest.mark.parametrize("schedule", ["table1", "table2_3"])
@pytest.mark.parametrize("pushed", [False, True])
def test_location_with_a_zero_width_box_reproduces_the_fixed_design(schedule, pushed):
    fixed = Design.from_dict({**SHORT, "mpc.schedule": schedule})
    loc = fixed.with_updates(**{"mpc.adapt": "location", "mpc.adapt_deviation_max": 0.0})
    sc = push(mid_single_support(fixed), (0.0, 0.12)) if pushed else None
    a, b = simulate_nominal(fixed, sc), simulate_nominal(loc, sc)
    assert a.metrics["diverged"] == b.metrics["diverged"]
    for key in ("p", "xi", "x"):
        assert np.abs(a.trace[key] - b.trace[key]).max() < 1e-9, key
    assert b.metrics["footstep_dev_max_mm"] == 0.0


def test_location_timing_with_zero_width_timing_reproduces_location():
    loc = Design.from_dict({**SHORT, "mpc.adapt": "location"})
    tim = loc.with_updates(**{"mpc.adapt": "location_timing", "mpc.t_ss_min": 0.8,
                              "mpc.t_ss_max": 0.8})
    sc = push(mid_single_support(loc), (0.0, 0.2))
    a, b = simulate_nominal(loc, sc), simulate_nominal(tim, sc)
    assert b.metrics["nlp_solves"] > 100 and b.metrics["nlp_fallbacks"] == 0
    for key in ("p", "xi", "feet_exec"):
        assert np.abs(a.trace[key] - b.trace[key]).max() < 1e-6, key
    assert b.metrics["step_time_change_max_ms"] < 1e-6


# --- push recovery ----------------------------------------------------------------------------
def test_a_push_the_fixed_design_cannot_take_is_recovered_by_stepping():
    fixed = Design.from_dict(SHORT)
    sc = push(mid_single_support(fixed), (0.0, 0.3))  # outward, the swing leg's side
    assert fixed.make_walk().footprints[3].side == "left"
    r0 = simulate_nominal(fixed, sc)
    assert r0.metrics["diverged"]
    for mode in ("location", "location_timing"):
        r = simulate_nominal(fixed.with_updates(**{"mpc.adapt": mode}), sc)
        m = r.metrics
        assert not m["diverged"] and m["failed_count"] == 0, mode
        assert m["footstep_dev_max_mm"] > 20.0  # it did step out
        # the ZMP stayed inside the support of the feet actually on the ground
        assert m["zmp_violation_max_mm"] < 1e-3
        # the executed footprints respect the kinematic region and the deviation box
        w = Design.from_dict(SHORT).make_walk()
        exec_feet = w.with_plan(dict(enumerate(r.trace["feet_exec"])))
        region = Region.of(fixed.mpc)
        for f in range(2, len(exec_feet.footprints)):
            assert region.contains(exec_feet.footprints[f - 1], exec_feet.footprints[f])
        dev = np.abs(r.trace["feet_exec"] - r.trace["feet_plan"]).max()
        assert dev <= fixed.mpc.adapt_deviation_max + 1e-6


def test_without_pushes_adaptation_costs_little():
    fixed = Design.from_dict(SHORT)
    e0 = simulate_nominal(fixed).metrics["cp_err_rms_mm"]
    for mode in ("location", "location_timing"):
        m = simulate_nominal(fixed.with_updates(**{"mpc.adapt": mode})).metrics
        assert m["cp_err_rms_mm"] <= 1.10 * e0, (mode, m["cp_err_rms_mm"], e0)


def test_timing_moves_the_touchdown_within_its_bounds():
    d = Design.from_dict({**SHORT, "mpc.adapt": "location_timing"})
    r = simulate_nominal(d, push(mid_single_support(d), (0.0, 0.3)))
    td_plan, td_exec = r.trace["touchdown_plan"], r.trace["touchdown_exec"]
    assert r.metrics["step_time_change_max_ms"] > 5.0
    walk = d.make_walk()
    for f in range(2, len(td_exec)):
        ss = td_exec[f] - (td_exec[f - 1] if f > 2 else walk.t_init) - walk.t_ds
        assert d.mpc.t_ss_min - 1e-9 <= ss <= d.mpc.t_ss_max + 1e-9
    assert np.any(np.abs(td_exec - td_plan) > 1e-3)


def test_sqpmethod_agrees_with_ipopt_on_one_tick():
    from workbench.mpc.adapt_controller import AdaptiveController

    out = []
    for solver in ("ipopt", "sqpmethod"):
        d = Design.from_dict({**SHORT, "mpc.adapt": "location_timing",
                              "mpc.nlp_solver": solver})
        c = AdaptiveController(d)
        t = mid_single_support(d)
        params, lo, hi, first = c.inputs(c.walk, t, [0.27, 0.03], [0.2, -0.09])
        sol = c.timing.solve(c.walk, t, params, lo, hi, first, c.qp.solve(params, lo, hi))
        assert sol is not None, solver
        out.append(sol)
    assert abs(out[0].t_touchdown - c.walk.touchdown(first)) > 1e-3  # the timing moved
    assert abs(out[0].t_touchdown - out[1].t_touchdown) < 1e-6
    assert np.abs(out[0].P - out[1].P).max() < 1e-6
    assert np.abs(out[0].D - out[1].D).max() < 1e-6


# --- bad input --------------------------------------------------------------------------------
@pytest.mark.parametrize("extra, key", [
    ({"mpc.step_width_min": 0.5, "mpc.step_width_max": 0.3}, "mpc.step_width_min"),
    ({"mpc.t_ss_min": 1.0, "mpc.t_ss_max": 0.5}, "mpc.t_ss_min"),
    ({"mpc.adapt_steps": 9}, "mpc.adapt_steps"),
    ({"mpc.step_length_max": 0.1}, "mpc.step_length_min"),   # excludes the 0.2 m stride
    ({"mpc.adapt_weight": [1.0, 2.0, 3.0]}, "mpc.adapt_weight"),
    ({"mpc.backend": "c", "mpc.nlp_solver": "ipopt"}, "mpc.backend"),  # (C: Gauss-Newton)
])
def test_bad_adapt_keys_are_refused_naming_the_key(extra, key):
    with pytest.raises(SpecError) as e:
        Design.from_dict({**SHORT, "mpc.adapt": "location_timing", **extra}, "s.toml")
    assert e.value.key == key and "s.toml" in str(e.value)


def test_an_explicit_walk_that_crosses_the_legs_is_refused(tmp_path):
    feet = [[0, -0.1, 0], [0, 0.1, 0], [0.2, -0.1, 0], [0.4, 0.1, 0], [0.6, -0.1, 0],
            [0.6, -0.25, 0]]  # footprint 5 (left) lands right of footprint 4 (right)
    study = tmp_path / "cross.toml"
    study.write_text("[study]\nname = \"cross\"\nstages = [\"nominal\"]\n[base]\n"
                     "walk.kind = \"footprints\"\n"
                     f"walk.footprints = {feet}\n")
    r = subprocess.run([sys.executable, "-c", "import sys; from workbench.cli import main; "
                        "sys.exit(main())", "run", str(study), "--out",
                        str(tmp_path / "out")], capture_output=True, text=True)
    assert r.returncode == 2, r.stderr
    assert "walk.footprints[5]" in r.stderr and "cross.toml" in r.stderr
    assert "Traceback" not in r.stderr and not (tmp_path / "out").exists()
    feet[5][1] = 0.1  # on its own side: accepted, the walk those footprints, sides alternating
    walk = Design.from_dict({"walk.kind": "footprints", "walk.footprints": feet}).make_walk()
    assert [[f.x, f.y, f.yaw] for f in walk.footprints] == feet
    assert [f.side for f in walk.footprints] == ["right", "left"] * 3
    feet[5] = [0.8, -0.1, 0]  # straight ahead of footprint 4 (on the line): refused
    with pytest.raises(SpecError) as e:
        Design.from_dict({"walk.kind": "footprints", "walk.footprints": feet})
    assert e.value.key == "walk.footprints[5]"


def test_c_code_generation_of_an_adapting_design_on_a_reference_nlp_solver_is_refused(tmp_path):
    cli = [sys.executable, "-c", "import sys; from workbench.cli import main; sys.exit(main())"]
    study = tmp_path / "adapt.toml"
    study.write_text('[study]\nname = "adapt"\nstages = ["nominal", "codegen"]\n[base]\n'
                     'walk.n_steps = 2\n[[designs]]\nname = "L"\nmpc.adapt = "location_timing"\n'
                     'mpc.nlp_solver = "sqpmethod"\n')
    for args in (["run", str(study), "--out", str(tmp_path / "out")],
                 ["codegen", str(study), "--design", "L", "--out", str(tmp_path / "pkg")]):
        r = subprocess.run([*cli, *args], capture_output=True, text=True)
        assert r.returncode == 2, r.stderr
        assert "mpc.nlp_solver" in r.stderr and "Traceback" not in r.stderr
        assert len(r.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "out").exists() and not (tmp_path / "pkg").exists()


def test_the_documented_adapt_keys_load_with_their_documented_defaults():
    import re
    from pathlib import Path

    from workbench.config.design import KEYS
    from workbench.tomlio import tomllib

    text = (Path(__file__).parents[1] / "studies" / "README.md").read_text()
    block = text.split("### Step adaptation", 1)[1]
    example = re.findall(r"```toml\n(.*?)```", block, re.DOTALL)[0]
    base = tomllib.loads(example)["base"]
    flat = {f"mpc.{k}": v for k, v in base["mpc"].items()}
    assert {k for k in KEYS if k.startswith(("mpc.adapt", "mpc.step_", "mpc.t_ss", "mpc.nlp",
                                             "mpc.t_touchdown"))} == set(flat)
    for k, v in flat.items():
        if k != "mpc.adapt":
            assert KEYS[k][0] == v, k  # the example shows the defaults
    d = Design.from_dict({**SHORT, **flat}, "studies/README.md")
    assert d.mpc.adapt == "location_timing" and d.mpc.adapt_weights() == (100.0, 100.0)


@pytest.mark.parametrize("extra", [{"mpc.terminal": "hard"},
                                   {"mpc.terminal": "weight", "mpc.ds_polygon": "hull"},
                                   {"mpc.schedule": "table2_3", "mpc.ds_polygon": "hull"}])
def test_location_works_with_terminal_options_and_both_polygons(extra):
    fixed = Design.from_dict({**SHORT, **extra})
    loc = fixed.with_updates(**{"mpc.adapt": "location"})
    sc = push(mid_single_support(fixed), (0.0, 0.3))
    assert simulate_nominal(fixed, sc).metrics["diverged"]
    r = simulate_nominal(loc, sc)
    assert not r.metrics["diverged"] and r.metrics["failed_count"] == 0
    assert r.metrics["zmp_violation_max_mm"] < 1e-3 and r.metrics["footstep_dev_max_mm"] > 20
    # and without the push it stays near the plan (design D's schedule tracks its CP loosely,
    # 13 mm rms, and moves its feet by about 11 mm to track better)
    assert simulate_nominal(loc).metrics["footstep_dev_max_mm"] < 20.0


def test_an_early_touchdown_replans_the_walk_from_where_and_when_the_foot_landed():
    """`AdaptiveController.land` (what a full-body run calls when the swing sole carries
    weight early): the footprint stands where it landed, its step's single support ends then,
    every later phase moves earlier by the same time, the ones before stay; only the next
    footprint to land, only early and only after its single support started is accepted."""
    from workbench.mpc.adapt_controller import AdaptiveController

    d = Design.from_dict({**C, "mpc.adapt": "location"})
    ctrl = AdaptiveController(d)
    w0 = ctrl.walk
    f = 3                                        # lands at the end of step 2
    t = w0.touchdown(f) - 0.083
    assert not ctrl.land(t, f + 1, (0.4, 0.1))   # not the next to land
    assert not ctrl.land(w0.touchdown(f) + 0.01, f, (0.4, 0.1))   # not early
    assert ctrl.walk is w0
    assert ctrl.land(t, f, (0.41, 0.12), 0.05)
    w = ctrl.walk
    assert w.footprints[f].center.tolist() == [0.41, 0.12] and w.footprints[f].yaw == 0.05
    assert w.footprints[f].side == w0.footprints[f].side
    for g in range(w.n_steps + 2):
        if g != f:
            assert w.footprints[g] == w0.footprints[g]
    assert w.touchdown(f) == pytest.approx(t, abs=1e-12)
    for g in range(2, w.n_steps + 2):
        shift = -0.083 if g >= f else 0.0
        assert w.touchdown(g) == pytest.approx(w0.touchdown(g) + shift, abs=1e-12)
    assert w.duration == pytest.approx(w0.duration - 0.083, abs=1e-12)
    ph = w.phase(t)                              # double support on the feet f-1 and f
    assert ph.kind == "ds" and [x.center.tolist() for x in ph.feet][1] == [0.41, 0.12]
    assert ctrl.landings == [(t, f, w0.touchdown(f))]
    assert not ctrl.land(t + 0.01, f, (0.5, 0.1))   # landed already
    # the next footprint cannot land before its own single support started
    assert not ctrl.land(t + 0.05, f + 1, (0.6, -0.1))
    # the reference follows the executed walk: at the end it is at the final feet's midpoint
    assert ctrl.reference.xi([w.duration])[0] == pytest.approx(
        0.5 * (w.footprints[-1].center + w.footprints[-2].center), abs=1e-9)


def test_the_touchdown_detector_reads_the_swing_soles_force_late_in_single_support():
    """`TouchdownDetector`: the swing side's force above 20 % of the weight in the second half
    of a single support is a landing of the footprint that step carries; the stance side's
    force, the first half, double support and light contact are not."""
    from workbench.sim.fullbody.swing import TouchdownDetector

    walk = Design.from_dict(C).make_walk()
    det = TouchdownDetector(1000.0)
    ph = walk.phase(mid_single_support(Design.from_dict(C)))
    assert ph.kind == "ss"
    f = ph.index // 2 + 1
    swing = walk.footprints[f].side
    late = ph.t_start + 0.75 * (ph.t_end - ph.t_start)
    early = ph.t_start + 0.25 * (ph.t_end - ph.t_start)
    heavy = {"left": (300.0, 700.0), "right": (700.0, 300.0)}[swing]
    light = {"left": (150.0, 850.0), "right": (850.0, 150.0)}[swing]
    stance_only = {"left": (0.0, 1000.0), "right": (1000.0, 0.0)}[swing]
    assert det.landed(late, walk, ph, *heavy) == f
    assert det.landed(early, walk, ph, *heavy) is None
    assert det.landed(late, walk, ph, *light) is None
    assert det.landed(late, walk, ph, *stance_only) is None
    ds = walk.phase(ph.t_end + 0.01)
    assert ds.kind == "ds" and det.landed(ph.t_end + 0.01, walk, ds, 500.0, 500.0) is None


def test_the_reference_cache_serves_two_alternating_walks_and_equals_a_fresh_reference():
    """A tick asks AdaptInputs.reference for the linearisation walk and then for the executed
    walk: with the two alternating, each is built once (the same object comes back), and each
    equals a CPReference built here from scratch (the cache changes no number)."""
    from workbench.mpc.adapt import AdaptInputs

    d = Design.from_dict({"name": "L", "mpc.schedule": "table1", "mpc.adapt": "location"},
                         "test_adapt")
    walk = d.make_walk()
    moved = walk.with_plan({3: walk.footprints[3].center + np.array([0.02, 0.03])})
    inputs = AdaptInputs(d, walk)
    a, b = inputs.reference(walk), inputs.reference(moved)
    for _ in range(3):
        assert inputs.reference(walk) is a and inputs.reference(moved) is b
    ts = np.linspace(0.0, walk.duration - 0.1, 50)
    for w, ref in ((walk, a), (moved, b)):
        fresh = CPReference(w, d.omega, d.mpc.preview)
        assert np.array_equal(ref.xi(ts), fresh.xi(ts))
    assert not np.allclose(a.xi(ts), b.xi(ts))
