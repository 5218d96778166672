"""The fallback chain of a tick: never an unverified ZMP.

1. the QP as designed (`Status.OK`);
2. if it fails and has the hard terminal equality: the QP without it (`FALLBACK_TERMINAL`);
3. the soft QP, ZMP rows with penalised slack, always feasible (`FALLBACK_SOFT`);
4. if that too fails: the previous ZMP projected onto the first control sample's rows by
   Dykstra's method, held over the horizon (`FAILED`). A non-finite CP, previous ZMP or CP
   reference (a NaN measurement) goes there at once, without a QP: its gradient is not finite,
   so no QP has a meaningful solution (qrqp reports "success" on a NaN gradient, with x = 0).

The generated C step (`workbench.codegen`) does the same in the same order with the same
tolerances (`workbench.mpc.status`).
"""

from __future__ import annotations

import time

import numpy as np

from .problem import QPProblem
from .solvers.casadi_conic import ConicQP
from .status import PROJECTION_ITERS, Status
from .types import Solution


def project_halfspaces(p, a, lb, ub, iters: int = PROJECTION_ITERS) -> np.ndarray:
    """Project the point p (2,) onto {lb <= a p <= ub} (rows of a (R, 2)) by Dykstra's method.

    A NaN bound is no bound (as in the generated C, whose comparisons ignore it); a crossed row
    (lb > ub) clips to ub, as ``np.clip`` and the C do.
    """
    p = np.asarray(p, float).copy()
    lb = np.where(np.isnan(lb), -np.inf, np.asarray(lb, float))
    ub = np.where(np.isnan(ub), np.inf, np.asarray(ub, float))
    corr = np.zeros((len(a), 2))
    for _ in range(iters):
        for k, (ak, lo, hi) in enumerate(zip(a, lb, ub)):
            nn = ak @ ak
            if nn == 0:
                continue
            y = p + corr[k]
            v = ak @ y
            z = y - ak * ((v - np.clip(v, lo, hi)) / nn)
            corr[k] = y - z
            p = z
    return p


class FallbackSolver:
    """The MPC step of a problem in Python: a `ConicQP` inside the fallback chain.

    Implements the `workbench.mpc.solvers.StepSolver` protocol. The last ``ok`` solution warm
    starts the next main QP (qpOASES also hot-starts internally; daqp starts cold).
    """

    def __init__(self, problem: QPProblem, qp: ConicQP):
        self.problem, self.qp = problem, qp
        self._x0 = None

    @property
    def name(self) -> str:
        return f"python/{self.qp.plugin}"

    def solve(self, xi, p_prev, xi_ref, con_a, con_lb, con_ub) -> Solution:
        """Solve one tick (arguments as `QPProblem.numeric`)."""
        t0 = time.perf_counter()
        pb = self.problem
        if not all(np.all(np.isfinite(v)) for v in (xi, p_prev, xi_ref)):
            return self._hold(p_prev, con_a, con_lb, con_ub, t0)
        qp = pb.numeric(xi, p_prev, xi_ref, con_a, con_lb, con_ub)
        res = self.qp.solve(qp.g, qp.A, qp.lba, qp.uba, self._x0)
        status, n_qp = Status.OK, 1
        if res.x is None and pb.n_term:
            lba, uba = qp.lba.copy(), qp.uba.copy()
            lba[-2:], uba[-2:] = -np.inf, np.inf
            res = self.qp.solve(qp.g, qp.A, lba, uba, self._x0, check=(lba[:-2], uba[:-2]))
            status, n_qp = Status.FALLBACK_TERMINAL, 2
        if res.x is None:
            res = self.qp.solve_soft(qp.g, qp.A, qp.lba[: pb.n_rows], qp.uba[: pb.n_rows])
            status, n_qp = Status.FALLBACK_SOFT, n_qp + 1
        x = res.x
        if x is None:
            status = Status.FAILED
            p = project_halfspaces(np.asarray(p_prev, float), np.asarray(con_a)[: pb.R],
                                   np.asarray(con_lb)[: pb.R], np.asarray(con_ub)[: pb.R])
            x = np.concatenate([np.full(pb.M, p[0]), np.full(pb.M, p[1])])
        self._x0 = x if status == Status.OK else None
        P = np.stack([x[: pb.M], x[pb.M:]], axis=1)
        return Solution(P, status, n_qp, time.perf_counter() - t0, res.plugin_status)

    def _hold(self, p_prev, con_a, con_lb, con_ub, t0) -> Solution:
        """The hold of a tick whose CP, previous ZMP or reference is not finite, before any QP
        (as the generated C's ``cpmpc_step``: no QP solved, ``n_qp`` 0)."""
        pb = self.problem
        with np.errstate(invalid="ignore"):  # a non-finite p_prev is held as it is
            p = project_halfspaces(np.asarray(p_prev, float), np.asarray(con_a)[: pb.R],
                                   np.asarray(con_lb)[: pb.R], np.asarray(con_ub)[: pb.R])
        self._x0 = None
        P = np.tile(p, (pb.M, 1))
        return Solution(P, Status.FAILED, 0, time.perf_counter() - t0, "non-finite input")

    def reset(self) -> None:
        """Forget the warm start."""
        self._x0 = None

    def __repr__(self) -> str:
        return f"FallbackSolver({self.problem!r}, plugin={self.qp.plugin!r})"


def make_step_solver(design, plugin: str | None = None) -> FallbackSolver:
    """The Python step of a design: its `QPProblem` and a CasADi conic plugin in the fallback
    chain. ``plugin`` None means the design's ``mpc.solver``; the design's
    ``mpc.solver_options`` apply only to its own plugin, never to another one."""
    m = design.mpc
    plugin = plugin or m.solver
    options = m.solver_options if plugin == m.solver else {}
    problem = QPProblem.for_design(design)
    return FallbackSolver(problem, ConicQP(problem, plugin, options))
