"""Step timing adaptation (``mpc.adapt = "location_timing"``): the MPC also chooses when the
swing foot lands (Khadiv et al. 2020: the step duration enters through exp(omega T)).

During a single support, the remaining time r until the swing foot touches down becomes a
decision variable next to the ZMPs and the footprint deviations of `workbench.mpc.adapt`, within
``mpc.t_ss_min <= (single support) <= mpc.t_ss_max`` and r >= ``mpc.t_touchdown_min`` (and
the solve period + 10 ms): a touchdown closer than that is frozen. The
prediction becomes nonlinear in r, so the tick is an NLP built by CasADi, solved by
Gauss-Newton QPs (``mpc.nlp_solver = "gauss_newton"``, the default; below) or, as reference
solvers, by IPOPT (``nlpsol("ipopt")``) or CasADi's ``sqpmethod``, started at the tick's
location QP.

**Gauss-Newton (a real-time iteration).** The NLP's cost is a sum of squares, 1/2 |e(z, r)|^2
(`LocationQP.residuals` and the timing term), and for a fixed r its residuals are linear in z
and its rows independent of r. Each tick linearises e in x = (z, r) at the tick's location
plan: r_0 the executed touchdown (the previous tick's choice) and z_0 the location QP's
solution there, e ~ e(x_0) + de/dx (x - x_0). That is the location QP with one more
variable, the touchdown: Hessian (de/dx)^T de/dx, the same ZMP and kinematic rows (a zero
column for r; "hard" terminal rows linearised), r within the timing window and within
``step_max`` of r_0 (``mpc.nlp_options``, default 0.1 s), solved by the design's QP plugin
(``mpc.solver``, daqp) and accepted. With r held at r_0 it is the location QP exactly; its
gradient is the NLP's (the tests' finite differences), so ``max_iter`` > 1 (QPs from the new
point, until no variable moves by more than ``tol``) converges to the NLP's optimum (a fixed
point of Gauss-Newton is a KKT point of the least squares). A proximal 1/2 GN_PROX (r - r_0)^2
keeps the Hessian definite with ``mpc.adapt_time_weight = 0`` (zero at a fixed point). A QP
that fails (status, non-finite, a row or bound off by more than FEAS_TOL) falls back, like a
failed NLP, to the location QP at the executed timing (its own fallback chain included).
(Khadiv et al. 2020 make location and timing jointly linear with tau = exp(omega T); here
the touchdown's effect is linearised instead, which keeps the location QP's rows and the
warped schedule as they are.)

**How a moving touchdown maps onto the schedule.** The schedule's samples stay what they are on
the controller's own clock; the touchdown moves the time they stand for. With tau the time from
now on the schedule's grid, r_0 the touchdown of the walk as executed so far and delta the solve
period, the sample boundaries are warped by the piecewise-linear map

    phi(tau) = tau                                          tau <= delta (what is applied now)
    phi(tau) = delta + (tau - delta) (r - delta) / (r_0 - delta)   delta <= tau <= r_0
    phi(tau) = tau + r - r_0                                tau >= r_0 (later phases shift)

so every prediction sample keeps its control sample (blocking unchanged) and its support
(control samples before r_0 stand on the stance foot, later ones on what the walk has then),
and only its duration phi(tau_{j+1}) - phi(tau_j) changes, linearly in r. After the touchdown
the walk's phases, the CP reference and the ZMP rows are those of r = r_0 shifted in time, so
they stay as in the QP; before it, the reference is the current segment's
xi_ref(phi) = p_k + (xi_td - p_k) exp(omega (phi - r)) with xi_td the reference at touchdown
(linear in the footprints). With r = r_0 all of it is the QP of `workbench.mpc.adapt`.

The NLP's cost is the QP's plus 1/2 ``mpc.adapt_time_weight`` (touchdown - planned touchdown)^2.
A failed NLP (status, or a row or bound off by more than FEAS_TOL) falls back to the QP at the
executed timing, counted in ``nlp_fallbacks``.
"""

from __future__ import annotations

import time

import casadi as ca
import numpy as np

from ..config.adapt import gn_options
from .adapt import AdaptInputs, AdaptSolution, LocationQP
from .solvers.casadi_conic import plugin_options
from .status import FEAS_TOL, Status

#: the NLP solvers a design may name, with the options this project sets (merged under the
#: design's ``mpc.nlp_options``)
NLP_OPTIONS = {
    # (show_eval_warnings off: a diverging walk's NaN is read from the status and counted as a
    # fallback, not printed on every tick)
    "ipopt": {"ipopt.print_level": 0, "print_time": False, "ipopt.sb": "yes",
              "show_eval_warnings": False,
              "ipopt.tol": 1e-10, "ipopt.acceptable_tol": 1e-8,
              "ipopt.warm_start_init_point": "yes", "ipopt.max_iter": 200},
    # full Newton steps (no line search): started at the tick's QP solution the NLP is a small
    # perturbation of a QP; the merit line search stalled ("search direction too small") away
    # from the optimum
    "sqpmethod": {"qpsol": "qrqp", "print_time": False, "print_header": False,
                  "print_iteration": False, "print_status": False, "max_iter": 50,
                  "max_iter_ls": 0, "show_eval_warnings": False,
                  "tol_pr": 1e-10, "tol_du": 1e-10,
                  "qpsol_options": {"print_iter": False, "print_header": False,
                                    "print_info": False, "error_on_fail": False}},
}
#: the NLP solvers a design may name
NLP_SOLVERS = ("gauss_newton", "ipopt", "sqpmethod")
#: the proximal weight on the touchdown change of a Gauss-Newton QP [1/s^2] (keeps its Hessian
#: positive definite with mpc.adapt_time_weight = 0; zero at a fixed point, so the optimum is
#: the NLP's)
GN_PROX = 1e-8
#: the shortest time to touchdown beyond the solve period [s]
MIN_AHEAD = 0.01


class TimingNLP:
    """The NLP of a location_timing design (module docstring), built once."""

    def __init__(self, design, problem: LocationQP, inputs: AdaptInputs):
        m = design.mpc
        self.problem, self.inputs, self.omega = problem, inputs, design.omega
        self.delta = float(m.solve_period)
        self.t_ss_min, self.t_ss_max = float(m.t_ss_min), float(m.t_ss_max)
        self.weight = float(m.adapt_time_weight)
        self.ahead = max(float(m.t_touchdown_min), self.delta + MIN_AHEAD)
        self.tau = np.concatenate([[0.0], design.schedule.prediction_times()])
        self.solver_name = m.nlp_solver
        if m.nlp_solver == "gauss_newton":
            self.gn = gn_options(m.nlp_options)
            self._build_gn(m.solver, m.solver_options)
        else:
            self._build(m.nlp_solver, m.nlp_options)
        self._x0 = None
        self.fallbacks = 0

    def _symbols(self):
        """(x = (z, r), p, J, residuals, rows, lba, uba, terminal error) of the NLP."""
        pb = self.problem
        Np, K = pb.Np, pb.K
        qp = pb.symbols()
        alpha, beta = ca.SX.sym("alpha", Np + 1), ca.SX.sym("beta", Np + 1)
        pre = ca.SX.sym("pre", Np)
        p_k, xi_td, G_td = ca.SX.sym("p_k", 2), ca.SX.sym("xi_td", 2), ca.SX.sym("G_td", K)
        r_plan = ca.SX.sym("r_plan")
        z, r = ca.SX.sym("z", pb.n_z), ca.SX.sym("r")
        phi = alpha + beta * r
        dts = phi[1:] - phi[:-1]
        grow = ca.exp(self.omega * (phi[1:] - r))                  # (Np,)
        xi_ref, G = qp[2], qp[3]
        pre_row = ca.repmat(pre.T, 2, 1)
        ref = pre_row * (ca.repmat(p_k, 1, Np) + ca.mtimes(xi_td - p_k, grow.T)) \
            + (1 - pre_row) * xi_ref
        Gw = ca.repmat(pre, 1, K) * ca.mtimes(grow, G_td.T) + (1 - ca.repmat(pre, 1, K)) * G
        params = list(qp)
        params[2], params[3] = ca.DM.zeros(2, Np), Gw
        J, rows, lba, uba, term = pb.cost_and_rows(z, params, dts=dts, ref=ref)
        J = J + 0.5 * self.weight * (r - r_plan) ** 2
        res = ca.vertcat(pb.residuals(z, params, dts=dts, ref=ref),
                         np.sqrt(self.weight) * (r - r_plan))
        p = ca.vertcat(*[ca.vec(s) for s in qp], alpha, beta, pre, p_k, xi_td, G_td, r_plan)
        x = ca.vertcat(z, r)
        self.n_p = p.numel()
        #: the NLP's cost J(x, p) (the tests' finite differences)
        self.cost = ca.Function("cpmpc_timing_cost", [x, p], [J])
        return x, p, J, res, rows, lba, uba, term

    def _build_gn(self, plugin: str, options: dict) -> None:
        """The Gauss-Newton QP of a tick in x = (z, r), linearised at x_lin: the residuals
        r(x_lin) + dr/dx (x - x_lin), the ZMP and kinematic rows (linear in z, independent of
        r), the terminal rows linearised; the touchdown bounds are set per solve."""
        pb = self.problem
        x, p, _, res, rows, lba, uba, term = self._symbols()
        n = x.numel()
        xl = ca.SX.sym("x_lin", n)
        Jr = ca.substitute(ca.jacobian(res, x), x, xl)
        r0 = ca.substitute(res, x, xl)
        A = ca.jacobian(rows, x)
        if pb.n_term:
            Jt = ca.substitute(ca.jacobian(term, x), x, xl)
            c = ca.substitute(term, x, xl) - ca.mtimes(Jt, xl)
            A = ca.vertcat(A, Jt)
            lba, uba = ca.vertcat(lba, -c), ca.vertcat(uba, -c)
        # H = Jr' Jr from the sparse columns of Jr, each product once (H is symmetric; the
        # dense product of CasADi wrote out 43k instructions, a casadi_mtimes of the sparse
        # Jacobian cost 5x more at run time), and CSE (the two axes' identical derivatives)
        cols = [Jr[:, i] for i in range(n)]
        H = ca.SX.zeros(n, n)
        for i in range(n):
            for j in range(i + 1):
                H[i, j] = H[j, i] = ca.dot(cols[i], cols[j])
        H[n - 1, n - 1] = H[n - 1, n - 1] + GN_PROX
        g = ca.mtimes(Jr.T, r0 - ca.mtimes(Jr, xl))
        g[n - 1] = g[n - 1] - GN_PROX * xl[n - 1]
        A = ca.densify(A)
        self.gn_data = ca.Function("cpmpc_timing_gn_data", [p, xl], [H, g, A, lba, uba],
                                   ["p", "x_lin"], ["h", "g", "a", "lba", "uba"], {"cse": True})
        self.conic = ca.conic("cpmpc_timing_gn", plugin, {"h": H.sparsity(),
                                                          "a": A.sparsity()},
                              plugin_options(plugin, options))
        self.constraints = None

    def _build(self, solver: str, options: dict) -> None:
        pb = self.problem
        x, p, J, _, rows, lba, uba, term = self._symbols()
        g = rows
        if pb.n_term:
            g = ca.vertcat(rows, term)
            lba, uba = ca.vertcat(lba, ca.DM.zeros(2)), ca.vertcat(uba, ca.DM.zeros(2))
        opts = {**NLP_OPTIONS[solver], **(options or {})}
        self.nlp = ca.nlpsol("cpmpc_timing", solver, {"x": x, "p": p, "f": J, "g": g}, opts)
        self.bounds = ca.Function("cpmpc_timing_bounds", [p], [lba, uba])
        self.constraints = ca.Function("cpmpc_timing_g", [x, p], [g])

    def window(self, walk, t: float, first: int):
        """(r_0, r_min, r_max, stance k) when the touchdown of footprint `first` can move at
        time t (its step is in single support and it is far enough ahead), else None."""
        n2 = walk.n_steps + 2
        if not 2 <= first < n2:
            return None
        k = first - 1
        ss_start = walk.step_start(k) + walk.t_ds
        r0 = walk.touchdown(first) - t
        lo = max(ss_start + self.t_ss_min - t, self.ahead)
        hi = ss_start + self.t_ss_max - t
        if t < ss_start - 1e-12 or r0 <= self.ahead or hi < lo:
            return None
        return r0, lo, hi, k

    def tick(self, walk, t: float, params: tuple, d_lb, d_ub, first: int):
        """(p, lbx, ubx, r_0) of the tick's NLP (parameters, bounds of x = (z, r), the
        executed touchdown from now), or None when the timing cannot move now."""
        win = self.window(walk, t, first)
        if win is None:
            return None
        r0, lo, hi, k = win
        pb, d = self.problem, self.delta
        tau = self.tau
        s = np.clip((tau - d) / (r0 - d), 0.0, 1.0)
        alpha = np.where(tau <= d, tau, np.where(tau <= r0, d * (1 - s), tau - r0))
        beta = np.where(tau <= d, 0.0, np.where(tau <= r0, s, 1.0))
        pre = (tau[1:] < r0).astype(float)
        lin = self.inputs.linearisation_walk(walk, first)
        ref = self.inputs.reference(lin)
        J_td = ref.jacobian([t + r0], t_now=t)[0]
        xi_td = J_td @ lin.centers()
        G_td = np.array([J_td[f] if f < walk.n_steps + 2 else 0.0
                         for f in range(first, first + pb.K)])
        r_plan = self.inputs.plan.touchdown(first) - t
        p = np.concatenate([np.ravel(np.asarray(v, float), order="F") for v in params]
                           + [alpha, beta, pre, lin.footprints[k].center, xi_td, G_td,
                              [r_plan]])
        free = np.full(2 * pb.M, np.inf)
        lbx = np.concatenate([-free, d_lb, [lo]])
        ubx = np.concatenate([free, d_ub, [hi]])
        return p, lbx, ubx, r0

    def solve(self, walk, t: float, params: tuple, d_lb, d_ub, first: int, start=None):
        """One tick's NLP (Gauss-Newton QPs or the nlpsol solver), or None when the timing
        cannot move now or the solve failed (the caller then uses the QP at the executed
        timing). ``start``: the QP's solution of the tick (`AdaptSolution`), the NLP's initial
        point (feasible at r = r_0), Gauss-Newton's linearisation point (required)."""
        t0 = time.perf_counter()
        data = self.tick(walk, t, params, d_lb, d_ub, first)
        if data is None:
            self._x0 = None
            return None
        p, lbx, ubx, r0 = data
        pb, d = self.problem, self.delta
        if self.solver_name == "gauss_newton":
            if start is None:
                return self._failed()
            x, its = self.gauss_newton(p, lbx, ubx, r0, start)
            if x is None:
                return self._failed()
            return self._solution(x, t, r0, t0, its, "gauss_newton")
        lbg, ubg = (np.array(b).ravel() for b in self.bounds(p))
        if start is not None:
            x0 = np.concatenate([start.P[:, 0], start.P[:, 1], start.D[:, 0], start.D[:, 1],
                                 [r0]])
        elif self._x0 is not None:
            x0 = self._x0
        else:
            pp = np.asarray(params[1], float)
            x0 = np.concatenate([np.full(pb.M, pp[0]), np.full(pb.M, pp[1]),
                                 np.zeros(2 * pb.K), [r0]])
        x0 = np.clip(x0, lbx, ubx)
        try:
            sol = self.nlp(x0=x0, p=p, lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg)
        except RuntimeError:
            return self._failed()
        stats = self.nlp.stats()
        x = np.array(sol["x"]).ravel()
        gv = np.array(self.constraints(x, p)).ravel()
        if not stats.get("success", False) or not np.all(np.isfinite(x)) or \
                np.any(gv < lbg - FEAS_TOL) or np.any(gv > ubg + FEAS_TOL) or \
                np.any(x < lbx - FEAS_TOL) or np.any(x > ubx + FEAS_TOL):
            return self._failed()
        self._x0 = x.copy()
        self._x0[-1] = x[-1] - d  # the next tick is one solve period later
        return self._solution(x, t, r0, t0, int(stats.get("iter_count", 0)),
                              str(stats.get("return_status", "")))

    def _solution(self, x, t: float, r0: float, t0: float, its: int, st: str):
        M, K = self.problem.M, self.problem.K
        P = np.stack([x[:M], x[M:2 * M]], axis=1)
        D = np.stack([x[2 * M:2 * M + K], x[2 * M + K:2 * M + 2 * K]], axis=1)
        r = float(x[-1])
        return AdaptSolution(P, D, Status.OK, 1, time.perf_counter() - t0,
                             t_touchdown=t + r, iterations=its, plugin_status=st,
                             t_control=self.warp(self.inputs.t_control, r0, r))

    def gn_qp(self, p, x_lin, lbx, ubx):
        """The Gauss-Newton QP at x_lin as arrays (H, g, A, lba, uba, lbx, ubx): the touchdown
        bounded within [lbx, ubx] and within step_max of x_lin's."""
        H, g, A, lba, uba = (np.array(v) for v in self.gn_data(p, x_lin))
        lo, hi = np.array(lbx, float), np.array(ubx, float)
        step = self.gn["step_max"]
        lo[-1] = max(lo[-1], x_lin[-1] - step)
        hi[-1] = min(hi[-1], x_lin[-1] + step)
        return H, g.ravel(), A, lba.ravel(), uba.ravel(), lo, hi

    def gauss_newton(self, p, lbx, ubx, r0: float, start):
        """(x, QPs solved) of the Gauss-Newton iterations of a tick's data (`tick`) from the
        tick's location QP solution ``start`` (`AdaptSolution`) at the executed touchdown r0;
        x None when the first QP failed (the caller falls back to ``start``). What the C step
        of a location_timing package computes (``templates/adapt/cpmpc_timing.c``)."""
        x0 = np.concatenate([start.P[:, 0], start.P[:, 1], start.D[:, 0], start.D[:, 1],
                             [r0]])
        return self._gauss_newton(p, x0, lbx, ubx)

    def _gauss_newton(self, p, x_lin, lbx, ubx):
        """(x, QPs solved): Gauss-Newton QPs from x_lin (module docstring), at most max_iter,
        until no variable moves by more than tol; (None, n) when the first QP failed (a later
        failure keeps the last accepted iterate)."""
        x, its = None, 0
        for its in range(1, int(self.gn["max_iter"]) + 1):
            H, g, A, lba, uba, lo, hi = self.gn_qp(p, x_lin, lbx, ubx)
            try:
                sol = self.conic(h=H, g=g, a=A, lba=lba, uba=uba, lbx=lo, ubx=hi, x0=x_lin)
            except RuntimeError:
                return x, its
            xn = np.array(sol["x"]).ravel()
            Ax = A @ xn if np.all(np.isfinite(xn)) else xn
            if not self.conic.stats().get("success", False) or \
                    not np.all(np.isfinite(xn)) or np.any(Ax < lba - FEAS_TOL) or \
                    np.any(Ax > uba + FEAS_TOL) or np.any(xn < lo - FEAS_TOL) or \
                    np.any(xn > hi + FEAS_TOL):
                return x, its
            moved = float(np.max(np.abs(xn - x_lin)))
            x = x_lin = xn
            if moved <= self.gn["tol"]:
                break
        return x, its

    def warp(self, tau, r0: float, r: float) -> np.ndarray:
        """phi(tau) of the module docstring: the time from now [s] a schedule time tau stands
        for when the touchdown r_0 ahead moves to r ahead."""
        tau, d = np.asarray(tau, float), self.delta
        mid = d + (tau - d) * (r - d) / (r0 - d)
        return np.where(tau <= d, tau, np.where(tau <= r0, mid, tau + r - r0))

    def _failed(self):
        self.fallbacks += 1
        self._x0 = None
        return None
