"""The physical CP-model plant (issue 18): the ZMP it applies is the commanded one projected onto
the true support polygon; the paper's walks (no violation) are unchanged; a location_timing
plan never stands on ground no foot covers after it moved a touchdown.

Every check here is against an independent computation: scipy's convex hull and optimiser, a
brute-force nearest point on the edges written out below, and the exact LIPM flow of
`workbench.model.dynamics.propagate` tick by tick."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import minimize
from scipy.spatial import ConvexHull

from workbench.config import Design, Scenario
from workbench.model.dynamics import propagate
from workbench.model.polygons import INSIDE_TOL, project_onto
from workbench.model.walk import Walk
from workbench.sim.nominal import simulate_nominal
from workbench.study.spec import load_study

#: design C (Table 1) on a short walk: the left foot swings during step 2 (mid single
#: support at 2.3 s), the right one stands
C = {"name": "C", "mpc.schedule": "table1", "walk.n_steps": 3, "walk.t_final": 0.5,
     "mpc.backend": "python"}


def push(t: float, dv) -> Scenario:
    return Scenario.from_dict({"name": "push", "pushes": [{"t": t, "dv": list(dv)}]}, "test")


# --- an independent geometry -------------------------------------------------------------
def sole_hull(walk: Walk, t: float) -> np.ndarray:
    """CCW vertices of the convex hull (scipy) of the soles on the ground at t, from the
    footprints' centres and the foot size (the walks here do not turn)."""
    hl, hw = 0.5 * walk.foot_length, 0.5 * walk.foot_width
    pts = np.array([f.center + [sx * hl, sy * hw] for f in walk.phase(t).feet
                    for sx in (-1, 1) for sy in (-1, 1)])
    return pts[ConvexHull(pts).vertices]


def nearest_on_edges(p: np.ndarray, verts: np.ndarray) -> np.ndarray:
    """Brute force: the nearest point to p of all the edges of a polygon, each written out."""
    best, out = np.inf, None
    for i in range(len(verts)):
        a, b = verts[i], verts[(i + 1) % len(verts)]
        s = min(max(float(np.dot(p - a, b - a) / np.dot(b - a, b - a)), 0.0), 1.0)
        q = a + s * (b - a)
        if np.linalg.norm(p - q) < best:
            best, out = float(np.linalg.norm(p - q)), q
    return out


def distance_outside(p: np.ndarray, verts: np.ndarray) -> float:
    """Distance of p outside a convex polygon (0 inside), by scipy's hull equations and the
    brute-force edges."""
    eq = ConvexHull(verts).equations
    if np.all(eq[:, :2] @ p + eq[:, 2] <= 0.0):
        return 0.0
    return float(np.linalg.norm(p - nearest_on_edges(p, verts)))


# --- the projection ------------------------------------------------------------------------
def test_projection_matches_scipy_on_random_convex_polygons():
    rng = np.random.default_rng(18)
    n_out = 0
    for _ in range(60):
        pts = rng.normal(size=(rng.integers(3, 12), 2)) * rng.uniform(0.05, 0.3, 2)
        hull = ConvexHull(pts)
        verts = pts[hull.vertices]  # counter-clockwise in 2-D
        eq = hull.equations
        P = rng.normal(size=(20, 2)) * 0.4
        got = project_onto(P, verts)
        for p, q in zip(P, got):
            if np.all(eq[:, :2] @ p + eq[:, 2] <= -1e-9):
                assert np.array_equal(q, p)  # inside: the same floats
                continue
            n_out += 1
            res = minimize(lambda z: np.sum((z - p) ** 2), nearest_on_edges(p, verts) * 0.9,
                           jac=lambda z: 2 * (z - p), method="SLSQP", options={"ftol": 1e-14},
                           constraints={"type": "ineq", "fun": lambda z: -(eq[:, :2] @ z
                                                                           + eq[:, 2]),
                                        "jac": lambda z: -eq[:, :2]})
            assert res.success
            np.testing.assert_allclose(q, res.x, atol=1e-6)
            np.testing.assert_allclose(q, nearest_on_edges(p, verts), atol=1e-12)
            assert np.all(eq[:, :2] @ q + eq[:, 2] <= 1e-12)  # on the polygon
    assert n_out > 200  # most random points lie outside: the projection was exercised


def test_a_point_just_outside_within_the_tolerance_is_left_alone():
    sq = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])
    p = np.array([[1.0 + 0.5 * INSIDE_TOL, 0.5], [1.0 + 2 * INSIDE_TOL, 0.5]])
    got = project_onto(p, sq)
    assert np.array_equal(got[0], p[0])
    np.testing.assert_allclose(got[1], [1.0, 0.5], atol=1e-15)


# --- the paper's walks do not change -------------------------------------------------------
def flow_error(tr: dict, omega: float, dt: float, p: np.ndarray, jumps: dict) -> float:
    """Largest difference [m] of the trace's states from the exact flow tick by tick under the
    ZMP p (n, 2) held over each tick, with the CP jumps {tick: dxi} of velocity pushes."""
    x, xi = propagate(omega, tr["x"][:-1], tr["xi"][:-1], p[:-1], dt)
    for i, dxi in jumps.items():
        xi[i - 1] += dxi
    return max(np.abs(x - tr["x"][1:]).max(), np.abs(xi - tr["xi"][1:]).max())


@pytest.mark.parametrize("name", ["A", "C"])  # A: solves every 40 ms, supports change inside
def test_paper_nominal_walks_apply_the_commanded_zmp_unchanged(name, monkeypatch):
    study = load_study("studies/paper_nominal.toml")
    design = Design.from_dict(next(d for d in study.designs if d.name == name).params)
    for sp in study.scenarios:
        sc = Scenario.from_dict(sp.params)
        r = simulate_nominal(design, sc)
        tr, m = r.trace, r.metrics
        assert not m["diverged"] and m["zmp_violation_max_mm"] == 0.0
        assert m["zmp_saturated_s"] == 0.0
        np.testing.assert_array_equal(tr["p_applied"], tr["p"])
        jumps = {int(round(p.t / design.sim.dt)): np.asarray(p.dv) / design.omega
                 for p in sc.pushes}
        assert flow_error(tr, design.omega, design.sim.dt, tr["p"], jumps) < 1e-9
        # the same run on a plant that applies any ZMP (the model before issue 18)
        with monkeypatch.context() as mp:
            mp.setattr(Walk, "apply_zmp", lambda self, index, p: (tuple(p), False))
            free = simulate_nominal(design, sc).trace
        for k in ("x", "xi", "p"):
            assert np.abs(free[k] - tr[k]).max() <= 1e-9, k


# --- a commanded ZMP off the feet saturates on their edge -----------------------------------
def check_applied_inside(walk: Walk, tr: dict) -> None:
    for t, q in zip(tr["t"], tr["p_applied"]):
        assert distance_outside(q, sole_hull(walk, t)) <= INSIDE_TOL * 1.5, t


def test_a_zmp_commanded_off_the_feet_is_applied_on_their_edge():
    # the paper's double-support box covers ground no foot stands on: pushed inward at mid
    # single support, the fixed design commands the ZMP 90 mm off the hull of the feet
    d = Design.from_dict({**C, "mpc.ds_polygon": "box"})
    r = simulate_nominal(d, push(2.3, (0.0, -0.2)))
    tr, m = r.trace, r.metrics
    assert m["zmp_violation_max_mm"] > 50.0
    off = np.linalg.norm(tr["p"] - tr["p_applied"], axis=1) > INSIDE_TOL
    assert off.sum() > 10
    # the saturated time is the time the held commands were projected (on the tick grid here)
    assert m["zmp_saturated_s"] == pytest.approx(off.sum() * d.sim.dt, abs=1e-9)
    walk = d.make_walk()
    check_applied_inside(walk, tr)
    # the commanded ZMP did leave the soles where it was projected
    i = int(np.argmax(np.linalg.norm(tr["p"] - tr["p_applied"], axis=1)))
    assert distance_outside(tr["p"][i], sole_hull(walk, tr["t"][i])) > 0.05
    # and the plant moved by the exact flow of the applied ZMP
    assert flow_error(tr, d.omega, d.sim.dt, tr["p_applied"], {2300: [0, -0.2 / d.omega]}) \
        < 1e-12


def test_a_support_change_between_ticks_projects_each_stretch():
    """Phases off the tick grid (every support change at x.xxx5 s): inside a tick whose
    support changes, the held command is projected onto each support in turn and the state
    follows the exact flow of each stretch."""
    d = Design.from_dict({**C, "mpc.ds_polygon": "box", "walk.t_init": 0.9005})
    r = simulate_nominal(d, push(2.3, (0.0, -0.2)))
    tr, m = r.trace, r.metrics
    walk, w, dt = d.make_walk(), d.omega, d.sim.dt
    assert m["zmp_saturated_s"] > 0.05
    check_applied_inside(walk, tr)
    cuts = [c for c in walk.phase_starts() if c > 0]
    n_split = 0
    for i in range(len(tr["t"]) - 1):
        t0 = tr["t"][i]
        inside = [c for c in cuts if t0 < c < t0 + dt]
        x, xi = tr["x"][i], tr["xi"][i]
        if i + 1 == 2300:
            continue  # the push jumps the CP at the start of tick 2300
        if not inside:
            x, xi = propagate(w, x, xi, tr["p_applied"][i], dt)
        else:
            c = inside[0]
            a = nearest_or_self(tr["p"][i], sole_hull(walk, 0.5 * (t0 + c)))
            b = nearest_or_self(tr["p"][i], sole_hull(walk, 0.5 * (c + t0 + dt)))
            n_split += int(np.any(a != b))
            x, xi = propagate(w, x, xi, a, c - t0)
            x, xi = propagate(w, x, xi, b, t0 + dt - c)
        assert np.abs(x - tr["x"][i + 1]).max() < 1e-12, t0
        assert np.abs(xi - tr["xi"][i + 1]).max() < 1e-12, t0
    assert n_split >= 1  # a tick whose two supports applied two different ZMPs


def nearest_or_self(p: np.ndarray, verts: np.ndarray) -> np.ndarray:
    return p if distance_outside(p, verts) <= INSIDE_TOL else nearest_on_edges(p, verts)


# --- location_timing: the plan follows the touchdown it moves --------------------------------
def check_plan_on_the_feet(ctrl, plan, period: float) -> None:
    """Every planned ZMP within 1 mm of the soles on the ground at its sample's time (the walk
    the tick planned), the first one all the time it is applied."""
    w = ctrl.walk
    for i, (tc, q) in enumerate(zip(plan.t_control, plan.P)):
        spans = np.linspace(tc, tc + period, 11) if i == 0 else [tc]
        for s in spans:
            assert distance_outside(q, sole_hull(w, s)) <= 1e-3, (i, s)


def test_location_timing_plans_on_the_feet_after_it_moved_a_touchdown():
    from workbench.mpc.adapt_controller import AdaptiveController

    d = Design.from_dict({**C, "mpc.adapt": "location_timing", "mpc.ds_polygon": "hull"})
    ctrl = AdaptiveController(d)
    period = d.mpc.solve_period
    # a tick in single support that moves the touchdown: the samples stand for warped times
    t = 2.3
    plan = ctrl.step(t, np.array([0.27, 0.03]), np.array([0.2, -0.09]))
    td = ctrl.walk.touchdown(3)
    assert abs(td - ctrl.plan.touchdown(3)) > 1e-3          # the timing moved
    assert np.any(np.abs(plan.t_control - t - d.schedule.control_starts()) > 1e-3)
    check_plan_on_the_feet(ctrl, plan, period)
    # the touchdown 6.16 ms off the solve grid (where an inward push put it): the double
    # support that follows ends inside the first sample of the solve at 2.80 s
    ss = list(ctrl.plan.single_supports)
    ss[1] += 0.00616
    ctrl.walk = ctrl.plan.with_plan(None, ss)
    ctrl.reference = ctrl.inputs.reference(ctrl.walk)
    t = 2.80
    assert t < ctrl.walk.touchdown(3) + d.walk.t_ds < t + period
    xi = ctrl.reference.xi(t)[0] + [0.0, -0.02]
    plan = ctrl.step(t, xi, ctrl.reference.zmp(t)[0])
    check_plan_on_the_feet(ctrl, plan, period)


def test_the_support_in_force_over_a_span_is_the_single_support_inside_it():
    """`Walk.phase_in_force` against the walk's timing written out: phases 3 (DS of step 2,
    feet 1 and 2), 4 (SS on foot 2), 5 (DS, feet 2 and 3), 6 (SS on foot 3)."""
    from workbench.model.walk import straight_walk

    w = straight_walk(3, t_ss_steps=(0.8, 0.80616, 0.8, 0.8))
    ss_end = 0.9 + 0.9 + 0.1 + 0.80616          # foot 3 lands 6.16 ms off the 10 ms grid
    assert w.touchdown(3) == pytest.approx(ss_end, abs=1e-12)
    lift = ss_end + 0.1
    assert w.phase_in_force(lift - 0.006, lift + 0.004) == 6     # liftoff inside: the SS after
    assert w.phase_in_force(ss_end - 0.004, ss_end + 0.006) == 4  # touchdown inside: SS before
    assert w.phase_in_force(ss_end + 0.01, ss_end + 0.02) == 5    # inside one DS: it
    assert w.phase_in_force(2.0, 2.01) == 4
    # a span over SS, DS and SS has no common support: the first single support
    assert w.phase_in_force(ss_end - 0.01, lift + 0.01) == 4
    # the feet of the phase in force stand all along the span (their soles are in every hull)
    for t0 in np.arange(ss_end - 0.02, lift + 0.02, 0.003):
        f = set(w.phase_feet_index(w.phase_in_force(t0, t0 + 0.01)))
        for s in np.linspace(t0, t0 + 0.01, 7):
            assert f <= set(w.phase_feet_index(int(w.phase_index(s)))) or \
                (t0 < ss_end < t0 + 0.01 and t0 < lift < t0 + 0.01), (t0, s)


# --- one convention at a support change a rounding error after a tick ------------------------
def test_a_support_change_one_ulp_after_a_tick_is_in_force_at_the_tick_everywhere():
    """A liftoff a rounding error after a tick (an adapted touchdown on the 1 ns grid, summed
    with the double support): the command of that tick is applied over the single support that
    follows. The MPC's applied sample (`phase_in_force_at`, `phase_in_force`), the plant's
    projection (`_Support`) and the violation metric all take that support, checked here against
    the phase at the middle of the tick (no rounding convention at all) and the soles written
    out; a footprint landing one ulp after t stands at t (`first_variable`)."""
    from workbench.model.walk import straight_walk
    from workbench.mpc.adapt import AdaptInputs
    from workbench.sim.nominal import _Support

    dt, i = 0.001, 2808
    walk = None
    ss1 = 0.808
    for _ in range(200):  # a single support whose liftoff lands 1..a few ulps after tick i
        ss1 = float(np.nextafter(ss1, np.inf))
        w = straight_walk(3, t_ss_steps=(0.8, ss1, 0.8, 0.8))
        lift = w.touchdown(3) + w.t_ds
        if 0.0 < lift - i * dt < 1e-12 and abs(float(w.phase_starts()[6]) - lift) < 1e-15:
            walk = w
            break
    assert walk is not None
    t = i * dt
    starts = walk.phase_starts()
    mid = int(np.searchsorted(starts, t + 0.5 * dt, side="right") - 1)  # SS on foot 3
    assert len(walk.phase_feet_index(mid)) == 1 and walk.phase_feet_index(mid) == (3,)
    assert int(walk.phase_in_force_at(t)) == mid
    assert walk.phase_in_force(t, t + 0.01) == mid
    # a command inside the double support's hull (between the feet), off foot 3
    p = 0.5 * (walk.footprints[2].center + walk.footprints[3].center)
    foot3 = sole_hull(walk, t + 0.5 * dt)
    assert distance_outside(p, sole_hull(walk, t - 0.5 * dt)) == 0.0 and \
        distance_outside(p, foot3) > 0.04
    assert walk.violation([t], [p])[0] == pytest.approx(distance_outside(p, foot3), abs=1e-12)
    applied, pieces = _Support(walk, dt).stretch(i, i + 10, tuple(p.tolist()))
    assert pieces is None
    np.testing.assert_allclose(applied, nearest_on_edges(p, foot3), atol=1e-12)
    # the footprint that lands one ulp after t is no longer a variable of the location QP
    d = Design.from_dict({**C, "mpc.adapt": "location"})
    inputs = AdaptInputs(d, walk)
    td = walk.touchdown(3)
    assert inputs.first_variable(walk, np.nextafter(td, -np.inf)) == 4
    assert inputs.first_variable(walk, td - 1e-6) == 3
