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
