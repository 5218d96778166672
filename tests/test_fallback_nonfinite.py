"""The Python step under a non-finite CP, previous ZMP or CP reference (issue 11).

The generated C (`cpmpc_step`) goes to the hold at once when xi, p_prev or xi_ref is not finite:
the QP's gradient is then not finite and no QP has a meaningful solution. Python's chain does
the same before any QP, for every plugin: qrqp, asked anyway, reports "success" with x = 0 on a
NaN gradient, and that plan passed the row check (the C and Python then disagreed on 2 ticks of
the sanitizer corpus, `tests/test_c_sanitize.py`).
"""

from __future__ import annotations

import numpy as np
import pytest

from workbench.config import Design
from workbench.mpc import MPCController, Status


def design(plugin: str) -> Design:
    return Design.from_dict({"name": "D_nan", "mpc.schedule": "table1", "mpc.terminal": "hard",
                             "mpc.solver": plugin}, "test_fallback_nonfinite")


def tick(ctrl, t=0.1):
    """A real tick of the walk at time t, with the CP and ZMP on their references."""
    ref = ctrl.reference
    return [np.array(x, float) for x in ctrl.qp_inputs(t, ref.xi([t], t_now=t)[0],
                                                        ref.zmp([t], t_now=t)[0])]


@pytest.mark.parametrize("plugin", ["daqp", "qrqp"])
@pytest.mark.parametrize("arg", [0, 1, 2])
@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_a_non_finite_cp_or_reference_holds_without_a_qp(plugin, arg, bad):
    ctrl = MPCController(design(plugin))
    inp = tick(ctrl)
    a, lb, ub = inp[3][: ctrl.solver.problem.R], inp[4][:2], inp[5][:2]
    # the first control sample's rows at t = 0.1 s: the axis-aligned box of double support
    assert np.count_nonzero(a) == 2 and a[0, 0] > 0 and a[1, 1] > 0
    box_lo, box_hi = lb / np.diag(a), ub / np.diag(a)
    p_out = box_hi + np.array([0.05, -0.3])          # a previous ZMP outside the box
    for p_prev in (inp[1], p_out):
        x = [v.copy() for v in inp]
        x[1] = p_prev.copy()
        x[arg].reshape(-1)[0] = bad
        sol = ctrl.solver.solve(*x)
        assert sol.status == Status.FAILED and sol.n_qp == 0, (sol.status, sol.n_qp)
        assert sol.plugin_status == "non-finite input"
        if arg == 1:  # the held ZMP is the previous one: not finite itself
            assert not np.all(np.isfinite(sol.P))
            continue
        # the hold: p_prev clipped into the box (the projection onto an axis-aligned box)
        np.testing.assert_allclose(sol.P, np.tile(np.clip(p_prev, box_lo, box_hi),
                                                  (ctrl.solver.problem.M, 1)), atol=1e-12)
    # the warm start is forgotten, and the next finite tick solves as designed
    sol = ctrl.solver.solve(*inp)
    assert sol.status == Status.OK and sol.n_qp == 1


def test_qrqp_reports_success_on_a_nan_gradient():
    """Why the chain does not ask: qrqp's own answer to the QP of a NaN CP (with the terminal
    rows free, its NaN bounds removed) is "success" with a finite x, which passes the row
    check. If a CasADi release fixes this, the up-front hold is still what the C does."""
    ctrl = MPCController(design("qrqp"))
    pb, qp = ctrl.solver.problem, ctrl.solver.qp
    x = tick(ctrl)
    x[0][:] = np.nan
    with np.errstate(all="ignore"):
        q = pb.numeric(*x)
    assert np.all(np.isnan(q.g))
    lba, uba = q.lba.copy(), q.uba.copy()
    lba[-2:], uba[-2:] = -np.inf, np.inf
    res = qp.solve(q.g, q.A, lba, uba, check=(lba[:-2], uba[:-2]))
    assert res.x is not None and res.plugin_status == "success"


def test_holds_is_within_the_tolerance_and_a_nan_holds_nowhere():
    """workbench.mpc.status.holds, the check of every step's solutions (rows and bounds),
    against the interval written out: inside up to FEAS_TOL, outside beyond it, and a NaN value
    or bound anywhere makes the whole check fail (the rule of the generated C too)."""
    from workbench.mpc.status import FEAS_TOL, holds

    lo, hi = np.array([0.0, -1.0, -np.inf]), np.array([1.0, 1.0, np.inf])
    assert holds([0.5, 0.0, 3.0], lo, hi)
    assert holds([1.0 + 0.5 * FEAS_TOL, -1.0 - 0.5 * FEAS_TOL, -1e300], lo, hi)
    assert not holds([1.0 + 2 * FEAS_TOL, 0.0, 0.0], lo, hi)
    assert not holds([0.5, -1.0 - 2 * FEAS_TOL, 0.0], lo, hi)
    assert not holds([0.5, np.nan, 0.0], lo, hi)
    assert not holds([0.5, 0.0, 0.0], lo, np.array([1.0, np.nan, np.inf]))
    assert holds([], np.array([]), np.array([]))
