"""The capture limit (`workbench.model.capture`) against closed forms of the CP dynamics."""

from __future__ import annotations

import numpy as np
import pytest

from workbench.model.capture import capture_limit

OMEGA, HALF = 3.5, (0.1, 0.05)


@pytest.mark.parametrize("y0", [0.0, 0.02])
def test_one_sole_no_step_the_cp_may_start_at_most_at_its_edge(y0):
    # xi(t) = p + exp(omega t) (xi_0 + v / omega - p): held iff xi_0 + v / omega <= edge
    lim = capture_limit(OMEGA, (0.0, y0), (0.0, 1.0), (0.0, 0.0), HALF)
    assert lim.v == pytest.approx(OMEGA * (HALF[1] - y0), abs=1e-9)
    assert lim.t_touchdown is None


def test_one_step_the_limit_grows_by_the_reach_discounted_to_the_push():
    # ZMP on the stance edge a until T, xi(T) = a + exp(omega T)(v / omega - a); the next sole
    # at most hi further out holds a CP up to hi + a: v = omega (a + hi exp(-omega T))
    a, hi = HALF[1], 0.3
    boxes = [((-1.0, -1.0), (1.0, hi))]
    for T in (0.2, 0.4):
        lim = capture_limit(OMEGA, (0.0, 0.0), (0.0, 1.0), (0.0, 0.0), HALF, boxes, (T,))
        assert lim.v == pytest.approx(OMEGA * (a + hi * np.exp(-OMEGA * T)), abs=1e-7)
        assert lim.footprints[0, 1] == pytest.approx(hi, abs=1e-7)
    # the sooner touchdown of the two candidates is the limit
    both = capture_limit(OMEGA, (0.0, 0.0), (0.0, 1.0), (0.0, 0.0), HALF, boxes, (0.4, 0.2))
    assert both.t_touchdown == 0.2


def test_two_soles_side_by_side_in_double_support_hold_up_to_the_outer_edge():
    # both feet stay (a push after the last touchdown): their box is their hull here
    y0 = 0.01
    lim = capture_limit(OMEGA, (0.0, y0), (0.0, 1.0), (0.0, -0.1), HALF, (),
                        lifting=(0.0, 0.1), t_liftoff=np.inf)
    assert lim.v == pytest.approx(OMEGA * (0.1 + HALF[1] - y0), abs=1e-9)


def test_a_double_support_after_the_touchdown_adds_nothing_along_the_step():
    # the box of both soles reaches no further along +y than the new sole: the closed form of
    # the single step holds with any double support
    a, hi, T = HALF[1], 0.3, 0.3
    boxes = [((-1.0, 0.05), (1.0, hi))]
    for t_ds in (0.0, 0.1, 0.25):
        lim = capture_limit(OMEGA, (0.0, 0.0), (0.0, 1.0), (0.0, 0.0), HALF, boxes, (T,),
                            t_ds=t_ds)
        assert lim.v == pytest.approx(OMEGA * (a + hi * np.exp(-OMEGA * T)), abs=1e-7)


def test_the_limit_of_a_design_bounds_what_its_controllers_survive():
    """Physics against the program: on the CP model the fixed design diverges a little above
    the limit of its own footprints and timing, and location_timing survives a push below its
    limit (which is above the fixed design's)."""
    from workbench.config import Design, Scenario
    from workbench.sim.capture import capture_limit_of
    from workbench.sim.nominal import simulate_nominal

    base = {"name": "C", "mpc.schedule": "table1", "walk.n_steps": 3, "walk.t_final": 0.5,
            "mpc.backend": "python", "mpc.ds_polygon": "hull"}
    fixed = Design.from_dict(base)
    t, u = 2.3, (0.0, 1.0)   # mid single support of step 2, outward (the swing leg's side)
    lim_fixed = capture_limit_of(fixed, t, u).v
    timing = fixed.with_updates(**{"mpc.adapt": "location_timing"})
    lim_timing = capture_limit_of(timing, t, u).v
    assert 0.1 < lim_fixed < 0.5 * lim_timing

    def run(design, v):
        sc = Scenario.from_dict({"name": "p", "pushes": [{"t": t, "dv": [0.0, v]}]}, "test")
        return simulate_nominal(design, sc).metrics["diverged"]

    assert run(fixed, 1.05 * lim_fixed)
    assert not run(timing, 0.4) and 0.4 < lim_timing
