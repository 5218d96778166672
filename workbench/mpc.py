"""Capture-Point MPC as a parametric QP built once in CasADi (eqs. 12-20).

The decision variables are the ZMPs of the M control samples of both axes,
P = (p_x,0 .. p_x,M-1, p_y,0 .. p_y,M-1). The CP is propagated over the Np prediction samples of
the schedule with the exact discretisation of eq. (10)-(11), the ZMP of a prediction sample being
the one of its control sample (control blocking). The cost is eq. (15) (with the factor 1/2 on
both terms, see the errata):

    J = 1/2 sum_j q_j |xi_j - xi_ref,j|^2 + 1/2 sum_i r_i |p_i - p_{i-1}|^2,   p_{-1} = p_prev

so that the condensed QP is  1/2 P' H P + g' P  with H constant (eq. 19) and g affine in the
parameters. Constraints per control sample (its support polygon at the sample's start time):
rows lb <= a . (p_x,i, p_y,i) <= ub whose coefficients a are parameters, so rotated feet couple
the axes (eq. 21). Terminal options (Sec. 3.4): "none", "weight" (the last q replaced by a
terminal weight, done in the schedule) or "hard" (xi_Np = xi_ref,Np as two equality rows).

On every solve the plugin's status is read and the solution checked (finite, constraints met).
Fallback when it fails (infeasible QP, e.g. the hard terminal equality after a large push):
1. re-solve without the terminal equality ("fallback_terminal");
2. re-solve with the ZMP constraints softened by slack variables s >= 0 penalised by
   rho (sum s + 1/2 sum s^2) ("fallback_soft"); this QP is always feasible;
3. if that too fails ("failed"), hold the previous ZMP projected onto the first control sample's
   constraints. An unverified ZMP is never returned.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import casadi as ca
import numpy as np

from .dynamics import cp_discrete
from .schedule import Schedule

#: CasADi conic plugins the MPC can use, with the options that make them quiet and accurate
#: enough to agree within 1e-6 m on these QPs (cond(H) ~ 1e6).
PLUGINS: dict[str, dict] = {
    "daqp": {},
    "qpoases": {"printLevel": "none"},
    "qrqp": {"print_iter": False, "print_header": False, "print_info": False,
             "max_iter": 2000},
    # OSQP (ADMM) needs unscaled, very tight termination to agree with the active-set plugins
    "osqp": {"osqp": {"verbose": False, "eps_abs": 1e-12, "eps_rel": 1e-12, "scaling": 0,
                      "check_termination": 5, "max_iter": 400000, "polishing": False,
                      "eps_prim_inf": 1e-9, "eps_dual_inf": 1e-9}},
    "proxqp": {"proxqp": {"eps_abs": 1e-11, "verbose": False}},
}
#: Plugins whose CasADi C code generation works (see DESIGN.md).
CODEGEN_PLUGINS = ("daqp", "qrqp")
STATUS_CODES = {"ok": 0, "fallback_terminal": 1, "fallback_soft": 2, "failed": 3}
FEAS_TOL = 1e-6


def available_plugins() -> list[str]:
    """Plugins of PLUGINS that this CasADi build can load."""
    return [p for p in PLUGINS if ca.has_conic(p)]


def make_conic(name: str, plugin: str, H: ca.DM, A_sp: ca.Sparsity, options: dict | None):
    """A CasADi conic solver of the plugin with this project's options merged with `options`."""
    if plugin not in PLUGINS:
        raise ValueError(f"unknown QP plugin {plugin!r}, expected one of {sorted(PLUGINS)}")
    opts = {"error_on_fail": False, **PLUGINS[plugin]}
    for k, v in (options or {}).items():
        if isinstance(v, dict) and isinstance(opts.get(k), dict):
            opts[k] = {**opts[k], **v}
        else:
            opts[k] = v
    return ca.conic(name, plugin, {"h": H.sparsity(), "a": A_sp}, opts)


@dataclass(frozen=True)
class Solution:
    """Result of one MPC solve: P (M, 2) planned ZMPs [m], status, QP solves made, time [s]."""

    P: np.ndarray
    status: str
    n_qp: int
    solve_time: float
    plugin_status: str

    @property
    def p(self) -> np.ndarray:
        return self.P[0]

    @property
    def ok(self) -> bool:
        return self.status == "ok"


class CPMPC:
    """The condensed parametric CP-MPC QP of one design (eqs. 12-20), built once.

    Args:
        schedule: horizon table (weights included; apply terminal weights beforehand).
        omega: LIPM natural frequency [1/s].
        rows_per_sample: constraint rows per control sample (2 for box/rectangle, 8 for hull).
        terminal: "none" / "weight" (no constraint) or "hard" (xi_Np = xi_ref,Np).
        solver: conic plugin name; solver_options: passed to casadi.conic (merged).
        slack_weight: rho of the soft-constraint fallback QP.

    Parameters of a solve (CasADi shapes, column-major, i.e. one point per column):
        xi (2,), p_prev (2,), xi_ref (2, Np), con_a (2, M*R), con_lb (M*R,), con_ub (M*R,).
    """

    def __init__(self, schedule: Schedule, omega: float, rows_per_sample: int = 2,
                 terminal: str = "none", solver: str = "daqp",
                 solver_options: dict | None = None, slack_weight: float = 1e5):
        if terminal not in ("none", "weight", "hard"):
            raise ValueError(f"terminal must be 'none', 'weight' or 'hard', got {terminal!r}")
        self.schedule, self.omega, self.terminal = schedule, float(omega), terminal
        self.solver_name, self.R = solver, int(rows_per_sample)
        M, Np, R = schedule.n_vars_per_axis, schedule.n_pred, self.R
        self.M, self.Np = M, Np
        self.n_rows = M * R
        self.n_term = 2 if terminal == "hard" else 0

        xi = ca.SX.sym("xi", 2)
        p_prev = ca.SX.sym("p_prev", 2)
        xi_ref = ca.SX.sym("xi_ref", 2, Np)
        con_a = ca.SX.sym("con_a", 2, M * R)
        con_lb = ca.SX.sym("con_lb", M * R)
        con_ub = ca.SX.sym("con_ub", M * R)
        P = ca.SX.sym("P", 2 * M)
        self.param_syms = [xi, p_prev, xi_ref, con_a, con_lb, con_ub]
        self.param_names = ["xi", "p_prev", "xi_ref", "con_a", "con_lb", "con_ub"]
        Pm = ca.horzcat(P[:M], P[M:]).T  # 2 x M, column i = (p_x,i, p_y,i)

        # prediction, step by step (eq. 10); its Jacobians are F_xi and F_p of eqs. (12)-(13)
        x = xi
        Xi = []
        for j in range(Np):
            a, b = cp_discrete(self.omega, schedule.prediction_dts[j])
            x = a * x + b * Pm[:, int(schedule.control_of_pred[j])]
            Xi.append(x)
        Xi = ca.horzcat(*Xi)  # 2 x Np
        err = Xi - xi_ref
        dP = Pm - ca.horzcat(p_prev, Pm[:, :-1])
        J = 0.5 * ca.sum2(ca.DM(schedule.q).T * ca.sum1(err**2)) \
            + 0.5 * ca.sum2(ca.DM(schedule.r).T * ca.sum1(dP**2))
        H, gP = ca.hessian(J, P)
        H = ca.evalf(H)
        g = ca.substitute(gP, P, ca.DM.zeros(2 * M))

        rows = []
        for i in range(M):
            for r in range(R):
                c = i * R + r
                rows.append(con_a[0, c] * Pm[0, i] + con_a[1, c] * Pm[1, i])
        cons = ca.vertcat(*rows)
        lba, uba = con_lb, con_ub
        if self.n_term:
            term = Xi[:, -1] - xi_ref[:, -1]
            cons = ca.vertcat(cons, term)
            c0 = ca.substitute(term, P, ca.DM.zeros(2 * M))
            lba, uba = ca.vertcat(lba, -c0), ca.vertcat(uba, -c0)
        A = ca.jacobian(cons, P)

        self.H = H
        self.qp_data = ca.Function("cpmpc_qp_data", self.param_syms, [g, A, lba, uba],
                                   self.param_names, ["g", "a", "lba", "uba"])
        # (g, nonzeros of A, lba, uba) are affine in the parameters: the per-tick numeric path
        # evaluates that affine map in numpy, derived exactly from the symbolic QP above
        flat_p = ca.vertcat(*[ca.vec(v) for v in self.param_syms])
        out = ca.vertcat(g, ca.vertcat(*A.nonzeros()), lba, uba)
        lin = ca.Function("lin", [flat_p], [ca.jacobian(out, flat_p), out])
        J, c0 = lin(ca.DM.zeros(flat_p.numel()))
        self._affine_J, self._affine_c = np.array(J), np.array(c0).ravel()
        self._sizes = (2 * M, A.nnz(), A.size1())
        rr, cc = A.sparsity().get_triplet()
        self._A_rc = (np.array(rr), np.array(cc))
        self._A_shape = A.shape
        self.prediction = ca.Function("cpmpc_prediction", [xi, P], [Xi], ["xi", "P"], ["Xi"])
        self.F_xi = np.array(ca.evalf(ca.jacobian(ca.vec(Xi.T), xi)))
        self.F_p = np.array(ca.evalf(ca.jacobian(ca.vec(Xi.T), P)))
        self.A_sparsity = A.sparsity()
        self.solver = make_conic("cpmpc_qp", solver, H, A.sparsity(), solver_options)

        # fallback 2: ZMP rows softened with slack s >= 0 (no terminal equality)
        nr = self.n_rows
        A_z = ca.jacobian(ca.vertcat(*rows), P)
        self.zmp_rows = ca.Function("cpmpc_zmp_rows", self.param_syms, [A_z])
        Hs = ca.diagcat(H, slack_weight * ca.DM.eye(nr))
        A_soft_sp = ca.horzcat(ca.DM(A_z.sparsity(), 1), ca.DM.eye(nr))
        A_soft_sp = ca.vertcat(A_soft_sp, ca.horzcat(ca.DM(A_z.sparsity(), 1), -ca.DM.eye(nr)))
        self.slack_weight = slack_weight
        self.soft_solver = make_conic("cpmpc_qp_soft", solver, Hs, A_soft_sp.sparsity(),
                                  solver_options)
        self.H_soft = Hs
        self._x0 = None

    # --- symbolic step for code generation -------------------------------------------------
    def step_function(self, name: str = "cpmpc_step") -> ca.Function:
        """CasADi Function (xi, p_prev, xi_ref, con_a, con_lb, con_ub) -> (p, P) with the QP
        solver embedded (the main path without fallback), for code generation."""
        syms = self.param_syms
        g, A, lba, uba = self.qp_data(*syms)
        sol = self.solver(h=self.H, g=g, a=A, lba=lba, uba=uba)
        x = sol["x"]
        Pm = ca.horzcat(x[: self.M], x[self.M:]).T
        return ca.Function(name, syms, [Pm[:, 0], Pm], self.param_names, ["p", "P"])

    # --- numeric solve -----------------------------------------------------------------------
    def solve(self, xi, p_prev, xi_ref, con_a, con_lb, con_ub) -> Solution:
        """Solve one tick.

        Args (numpy): xi (2,), p_prev (2,), xi_ref (Np, 2), con_a (M*R, 2), con_lb (M*R,),
            con_ub (M*R,) [m].
        """
        t0 = time.perf_counter()
        args = (np.asarray(xi, float), np.asarray(p_prev, float), np.asarray(xi_ref, float).T,
                np.asarray(con_a, float).T, np.asarray(con_lb, float),
                np.asarray(con_ub, float))
        g, A, lba, uba = self.qp_numeric(*args)
        x, st = self._try(self.solver, g, A, lba, uba)
        status, n_qp = "ok", 1
        if x is None and self.n_term:
            lba2, uba2 = lba.copy(), uba.copy()
            lba2[-2:], uba2[-2:] = -np.inf, np.inf
            x, st = self._try(self.solver, g, A, lba2, uba2, check=(lba2[:-2], uba2[:-2]))
            status, n_qp = "fallback_terminal", 2
        if x is None:
            x, st = self._solve_soft(A, g, lba[: self.n_rows], uba[: self.n_rows])
            status, n_qp = "fallback_soft", n_qp + 1
        if x is None:
            status = "failed"
            p = project_halfspaces(args[1], np.asarray(con_a)[: self.R],
                                   np.asarray(con_lb)[: self.R], np.asarray(con_ub)[: self.R])
            x = np.concatenate([np.full(self.M, p[0]), np.full(self.M, p[1])])
        self._x0 = x if status == "ok" else None
        P = np.stack([x[: self.M], x[self.M:]], axis=1)
        return Solution(P, status, n_qp, time.perf_counter() - t0, st)

    def qp_numeric(self, xi, p_prev, xi_ref, con_a, con_lb, con_ub):
        """Numeric (g, A, lba, uba) of a tick from CasADi-shaped parameters (same as
        ``qp_data``, evaluated as the exact affine map in numpy)."""
        flat = np.concatenate([np.ravel(xi), np.ravel(p_prev), np.ravel(xi_ref, order="F"),
                               np.ravel(con_a, order="F"), np.ravel(con_lb), np.ravel(con_ub)])
        out = self._affine_J @ flat + self._affine_c
        ng, nnz, nc = self._sizes
        A = np.zeros(self._A_shape)
        A[self._A_rc] = out[ng:ng + nnz]
        return (out[:ng], A, out[ng + nnz:ng + nnz + nc].copy(),
                out[ng + nnz + nc:].copy())

    def _try(self, solver, g, A, lba, uba, check=None):
        kw = {"h": self.H, "g": g, "a": ca.DM(self.A_sparsity, A[self._A_rc]), "lba": lba,
              "uba": uba}
        if self._x0 is not None:
            kw["x0"] = self._x0
        try:
            sol = solver(**kw)
        except RuntimeError as e:  # ill-posed input (e.g. lb > ub): a failed solve
            return None, f"error: {str(e).splitlines()[-1][:120]}"
        stats = solver.stats()
        st = str(stats.get("return_status", ""))
        x = np.array(sol["x"]).ravel()
        if not stats.get("success", False) or not np.all(np.isfinite(x)):
            return None, st
        Ax = A @ x
        lo, hi = (lba, uba) if check is None else check
        n = len(lo)
        if np.any(Ax[:n] < lo - FEAS_TOL) or np.any(Ax[:n] > hi + FEAS_TOL):
            return None, st + " (constraint check failed)"
        return x, st

    def _solve_soft(self, A, g, lb, ub):
        nr = self.n_rows
        Az = ca.DM(self.A_sparsity, A[self._A_rc])[:nr, :]  # the ZMP rows of this tick's A
        A_soft = ca.vertcat(ca.horzcat(Az, ca.DM.eye(nr)), ca.horzcat(Az, -ca.DM.eye(nr)))
        gs = ca.vertcat(g, self.slack_weight * ca.DM.ones(nr))
        big = np.full(nr, np.inf)
        lbx = np.concatenate([np.full(2 * self.M, -np.inf), np.zeros(nr)])
        try:
            sol = self.soft_solver(h=self.H_soft, g=gs, a=A_soft, lbx=lbx,
                                   lba=np.concatenate([lb, -big]), uba=np.concatenate([big, ub]))
        except RuntimeError as e:
            return None, f"error: {str(e).splitlines()[-1][:120]}"

        stats = self.soft_solver.stats()
        x = np.array(sol["x"]).ravel()
        st = str(stats.get("return_status", ""))
        if not stats.get("success", False) or not np.all(np.isfinite(x)):
            return None, st
        return x[: 2 * self.M], st

    def reset(self):
        """Forget the warm start."""
        self._x0 = None

    def __repr__(self) -> str:
        return (f"CPMPC({self.schedule.name!r}, vars={2 * self.M}, rows={self.n_rows}"
                f"+{self.n_term}, terminal={self.terminal!r}, solver={self.solver_name!r})")


def project_halfspaces(p, a, lb, ub, iters: int = 200) -> np.ndarray:
    """Project the point p (2,) onto {lb <= a p <= ub} (rows of a (R, 2)) by Dykstra's method."""
    p = np.asarray(p, float).copy()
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


@dataclass(frozen=True)
class Plan:
    """One controller tick: the ZMP to apply and the whole plan."""

    t: float
    p: np.ndarray          # (2,) desired ZMP [m]
    P: np.ndarray          # (M, 2) planned ZMPs [m]
    t_control: np.ndarray  # (M,) start time of each control sample [s]
    status: str
    solve_time: float      # [s]
    n_qp: int

    @property
    def status_code(self) -> int:
        return STATUS_CODES[self.status]


class MPCController:
    """The CP-MPC of a design on a walk: CP reference, support constraints, QP, per tick.

    Args:
        design: a `workbench.design.Design`.
        walk: its walk (default ``design.make_walk()``).
    """

    def __init__(self, design, walk=None, solver: str | None = None):
        from .reference import CPReference

        self.design = design
        self.walk = walk if walk is not None else design.make_walk()
        m = design.mpc
        self.schedule = design.schedule
        self.mode = m.ds_polygon
        self.reference = CPReference(self.walk, design.omega, m.preview)
        self.mpc = CPMPC(self.schedule, design.omega, 2 if self.mode == "box" else 8,
                         m.terminal, solver or m.solver, m.solver_options, m.slack_weight)
        self._tc = self.schedule.control_starts()
        self._tp = self.schedule.prediction_times()

    def qp_inputs(self, t: float, xi, p_prev) -> tuple:
        """The QP parameters at time t: (xi, p_prev, xi_ref (Np,2), con_a, con_lb, con_ub)."""
        xi_ref = self.reference.xi(t + self._tp, t_now=t)
        c = self.walk.constraints(t + self._tc, self.mode)
        return (np.asarray(xi, float), np.asarray(p_prev, float), xi_ref,
                c.a.reshape(-1, 2), c.lb.ravel(), c.ub.ravel())

    def step(self, t: float, xi, p_prev) -> Plan:
        """Solve at time t [s] from the measured CP xi (2,) and the last applied ZMP p_prev."""
        sol = self.mpc.solve(*self.qp_inputs(t, xi, p_prev))
        return Plan(float(t), sol.p.copy(), sol.P, t + self._tc, sol.status, sol.solve_time,
                    sol.n_qp)
