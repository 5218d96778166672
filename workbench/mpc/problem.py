"""Capture-Point MPC as a parametric QP built once in CasADi (eqs. 12-20): the problem as data.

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

The soft variant (the fallback of `workbench.mpc.fallback`) adds one slack s_k >= 0 per ZMP row,
penalised by rho (sum s + 1/2 sum s^2), and drops the terminal equality: it is always feasible.

Parameters of a tick, in the row-per-point convention of `QPProblem.numeric`:
xi (2,) measured CP [m], p_prev (2,) ZMP applied since the last solve [m], xi_ref (Np, 2) CP
reference at the end of each prediction sample [m], con_a (M R, 2), con_lb, con_ub (M R,).
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from ..config.schedule import Schedule
from ..model.dynamics import cp_discrete

PARAM_NAMES = ("xi", "p_prev", "xi_ref", "con_a", "con_lb", "con_ub")
TERMINALS = ("none", "weight", "hard")


@dataclass(frozen=True)
class QPData:
    """The numeric QP of one tick: gradient g (2M,), dense A (rows, 2M), bounds lba, uba."""

    g: np.ndarray
    A: np.ndarray
    lba: np.ndarray
    uba: np.ndarray


def _soft_rows(Az, eye):
    """[[Az, I], [Az, -I]]: the softened ZMP rows (works on SX and DM alike)."""
    return ca.vertcat(ca.horzcat(Az, eye), ca.horzcat(Az, -eye))


class QPProblem:
    """The condensed parametric CP-MPC QP of one schedule (eqs. 12-20), built once.

    Args:
        schedule: horizon table (weights included; apply terminal weights beforehand).
        omega: LIPM natural frequency [1/s].
        rows_per_sample: constraint rows per control sample (2 for box/rectangle, 8 for hull).
        terminal: "none" / "weight" (no constraint) or "hard" (xi_Np = xi_ref,Np).
        slack_weight: rho of the soft variant.

    Attributes: ``H`` (CasADi DM) and ``A_sparsity``; ``qp_data`` the CasADi Function of the
    parameters (CasADi shapes: one point per column) -> (g, A, lba, uba); ``prediction`` the
    Function (xi, P) -> Xi (2, Np); ``F_xi``, ``F_p`` the prediction matrices of eqs. (12)-(13)
    for the stacked (x then y) CP sequence; ``H_soft`` and ``A_soft_sparsity`` of the soft QP.
    """

    def __init__(self, schedule: Schedule, omega: float, rows_per_sample: int = 2,
                 terminal: str = "none", slack_weight: float = 1e5):
        if terminal not in TERMINALS:
            raise ValueError(f"terminal must be 'none', 'weight' or 'hard', got {terminal!r}")
        self.schedule, self.omega, self.terminal = schedule, float(omega), terminal
        self.R = int(rows_per_sample)
        self.M, self.Np = schedule.n_vars_per_axis, schedule.n_pred
        self.n_rows = self.M * self.R
        self.n_term = 2 if terminal == "hard" else 0
        self.slack_weight = float(slack_weight)
        self._build()

    @classmethod
    def for_design(cls, design) -> QPProblem:
        """The QP of a `workbench.config.Design` (its schedule, omega and MPC options)."""
        m = design.mpc
        return cls(design.schedule, design.omega, m.rows_per_sample, m.terminal, m.slack_weight)

    # --- the symbolic QP -----------------------------------------------------------------
    def _build(self) -> None:
        M, Np, R, sched = self.M, self.Np, self.R, self.schedule
        xi, p_prev = ca.SX.sym("xi", 2), ca.SX.sym("p_prev", 2)
        xi_ref = ca.SX.sym("xi_ref", 2, Np)
        con_a = ca.SX.sym("con_a", 2, M * R)
        con_lb, con_ub = ca.SX.sym("con_lb", M * R), ca.SX.sym("con_ub", M * R)
        P = ca.SX.sym("P", 2 * M)
        self.param_syms = [xi, p_prev, xi_ref, con_a, con_lb, con_ub]
        self.param_names = list(PARAM_NAMES)
        Pm = ca.horzcat(P[:M], P[M:]).T  # 2 x M, column i = (p_x,i, p_y,i)

        # prediction, step by step (eq. 10); its Jacobians are F_xi and F_p of eqs. (12)-(13)
        x, Xi = xi, []
        for j in range(Np):
            a, b = cp_discrete(self.omega, sched.prediction_dts[j])
            x = a * x + b * Pm[:, int(sched.control_of_pred[j])]
            Xi.append(x)
        Xi = ca.horzcat(*Xi)  # 2 x Np
        err = Xi - xi_ref
        dP = Pm - ca.horzcat(p_prev, Pm[:, :-1])
        J = 0.5 * ca.sum2(ca.DM(sched.q).T * ca.sum1(err**2)) \
            + 0.5 * ca.sum2(ca.DM(sched.r).T * ca.sum1(dP**2))
        H, gP = ca.hessian(J, P)
        H = ca.evalf(H)
        g = ca.substitute(gP, P, ca.DM.zeros(2 * M))

        rows = [con_a[0, i * R + r] * Pm[0, i] + con_a[1, i * R + r] * Pm[1, i]
                for i in range(M) for r in range(R)]
        cons, lba, uba = ca.vertcat(*rows), con_lb, con_ub
        if self.n_term:
            term = Xi[:, -1] - xi_ref[:, -1]
            cons = ca.vertcat(cons, term)
            c0 = ca.substitute(term, P, ca.DM.zeros(2 * M))
            lba, uba = ca.vertcat(lba, -c0), ca.vertcat(uba, -c0)
        A = ca.jacobian(cons, P)

        self.H = H
        self.H_np = np.array(H)
        self.A_sparsity = A.sparsity()
        self.qp_data = ca.Function("cpmpc_qp_data", self.param_syms, [g, A, lba, uba],
                                   self.param_names, ["g", "a", "lba", "uba"])
        self.prediction = ca.Function("cpmpc_prediction", [xi, P], [Xi], ["xi", "P"], ["Xi"])
        self.F_xi = np.array(ca.evalf(ca.jacobian(ca.vec(Xi.T), xi)))
        self.F_p = np.array(ca.evalf(ca.jacobian(ca.vec(Xi.T), P)))
        self._build_affine(g, A, lba, uba)
        self._build_soft(ca.jacobian(ca.vertcat(*rows), P))

    def _build_affine(self, g, A, lba, uba) -> None:
        """(g, nonzeros of A, lba, uba) are affine in the parameters: the per-tick numeric path
        evaluates that affine map in numpy, derived exactly from the symbolic QP."""
        flat_p = ca.vertcat(*[ca.vec(v) for v in self.param_syms])
        out = ca.vertcat(g, ca.vertcat(*A.nonzeros()), lba, uba)
        lin = ca.Function("lin", [flat_p], [ca.jacobian(out, flat_p), out])
        J, c0 = lin(ca.DM.zeros(flat_p.numel()))
        self._affine_J, self._affine_c = np.array(J), np.array(c0).ravel()
        self._sizes = (2 * self.M, A.nnz(), A.size1())
        rr, cc = A.sparsity().get_triplet()
        self.A_rc = (np.array(rr), np.array(cc))
        self._A_shape = A.shape

    def _build_soft(self, A_z) -> None:
        nr = self.n_rows
        self.zmp_rows = ca.Function("cpmpc_zmp_rows", self.param_syms, [A_z])
        self.H_soft = ca.diagcat(self.H, self.slack_weight * ca.DM.eye(nr))
        self.A_soft_sparsity = _soft_rows(ca.DM(A_z.sparsity(), 1), ca.DM.eye(nr)).sparsity()
        self._eye = ca.DM.eye(nr)
        self._g_slack = self.slack_weight * ca.DM.ones(nr)

    # --- per tick ----------------------------------------------------------------------------
    def numeric(self, xi, p_prev, xi_ref, con_a, con_lb, con_ub) -> QPData:
        """The numeric QP of a tick (the exact affine map of ``qp_data``, in numpy).

        Args: xi (2,), p_prev (2,), xi_ref (Np, 2), con_a (M*R, 2), con_lb (M*R,),
            con_ub (M*R,) [m] (one point per row).
        """
        flat = np.concatenate([np.ravel(np.asarray(xi, float)),
                               np.ravel(np.asarray(p_prev, float)),
                               np.ravel(np.asarray(xi_ref, float)),      # = (2, Np) column-major
                               np.ravel(np.asarray(con_a, float)),
                               np.ravel(np.asarray(con_lb, float)),
                               np.ravel(np.asarray(con_ub, float))])
        out = self._affine_J @ flat + self._affine_c
        if not np.all(np.isfinite(flat)):
            out = self._structural_affine(flat)
        ng, nnz, nc = self._sizes
        A = np.zeros(self._A_shape)
        A[self.A_rc] = out[ng:ng + nnz]
        return QPData(out[:ng], A, out[ng + nnz:ng + nnz + nc].copy(), out[ng + nnz + nc:].copy())

    def _structural_affine(self, flat: np.ndarray) -> np.ndarray:
        """The affine map over its structural nonzeros only: a non-finite parameter reaches the
        outputs that depend on it, as in CasADi's evaluation of ``qp_data`` and the generated C,
        not every output through 0 * inf = NaN of the dense product (one -inf bound made every
        bound NaN, and the QP ill-posed, where the C solves). Finite parameters keep the dense
        product's bits (this is only called for non-finite ones)."""
        if not hasattr(self, "_affine_nz"):
            r, c = np.nonzero(self._affine_J)
            self._affine_nz = (r, c, self._affine_J[r, c])
        r, c, v = self._affine_nz
        out = self._affine_c.copy()
        with np.errstate(invalid="ignore", over="ignore"):
            np.add.at(out, r, v * flat[c])
        return out

    def affine_map(self) -> tuple[np.ndarray, np.ndarray]:
        """(J, c): the tick's (g, nonzeros of A, lba, uba) = J flat + c, flat the parameters in
        the order and layout of `numeric` (xi, p_prev, xi_ref, con_a, con_lb, con_ub)."""
        return self._affine_J, self._affine_c

    def A_dm(self, A: np.ndarray) -> ca.DM:
        """A dense A of this problem as a CasADi DM of its sparsity."""
        return ca.DM(self.A_sparsity, A[self.A_rc])

    def soft(self, A: np.ndarray, g: np.ndarray, lb: np.ndarray, ub: np.ndarray) -> dict:
        """Keyword arguments (h, g, a, lbx, lba, uba) of the soft QP of a tick, from the tick's
        numeric A (its ZMP rows), g and the ZMP rows' bounds lb, ub."""
        nr = self.n_rows
        Az = self.A_dm(A)[:nr, :]
        big = np.full(nr, np.inf)
        return {"h": self.H_soft, "g": ca.vertcat(g, self._g_slack),
                "a": _soft_rows(Az, self._eye),
                "lbx": np.concatenate([np.full(2 * self.M, -np.inf), np.zeros(nr)]),
                "lba": np.concatenate([lb, -big]), "uba": np.concatenate([big, ub])}

    def soft_a_function(self, name: str = "cpmpc_soft_a") -> ca.Function:
        """CasADi Function of the parameters -> the soft QP's constraint matrix (for C)."""
        nr = self.n_rows
        A_soft = _soft_rows(self.zmp_rows(*self.param_syms), ca.SX.eye(nr))
        if A_soft.sparsity() != self.A_soft_sparsity:
            A_soft = ca.project(A_soft, self.A_soft_sparsity)
        return ca.Function(name, self.param_syms, [A_soft], self.param_names, ["a_soft"])

    def __repr__(self) -> str:
        return (f"QPProblem({self.schedule.name!r}, vars={2 * self.M}, rows={self.n_rows}"
                f"+{self.n_term}, terminal={self.terminal!r})")
