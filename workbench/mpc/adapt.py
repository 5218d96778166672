"""Step adaptation (Sec. 5 of the paper, its outlook): the MPC chooses where to step.

With ``mpc.adapt = "location"`` the next K footprints (``mpc.adapt_steps``) become variables of
the QP, next to the ZMPs: z = (p_x (M), p_y (M), d_x (K), d_y (K)), d_k the deviation of the k-th
adapted footprint from the walk's plan (Herdt et al. 2010; Griffin & Leonessa 2016). Everything
that depends on the footprints is linear in them for fixed timing, so this stays a QP on the
same schedule machinery (`QPProblem`'s prediction, weights and terminal options):

* **CP reference.** The backward recursion of Sec. 3.5 is linear in the footprint centres
  (`CPReference.jacobian`): xi_ref,j(d) = xi_ref,j(0) + sum_k G_jk d_k, the same G (Np, K) for
  x and y. The tracking term compares the predicted CP with this moving reference.
* **ZMP rows.** A control sample's support polygon is the one of the walk at its start time,
  but the first sample's is the support in force over the whole solve period it is applied
  for (`Walk.phase_in_force`: the single support when a touchdown or liftoff of the walk as
  executed falls inside it, off the solve grid after a touchdown moved in time or came early);
  each bound of its rows moves with the footprint whose corners attain it (half each on a tie:
  a double-support hull edge from one foot to the other; `Walk.row_attribution`). Each two-sided
  row becomes a lower and an upper row: a.p - sum_k w_lo,k a.d_k >= lb, a.p - sum_k w_hi,k
  a.d_k <= ub. Rows of feet already on the ground do not move (the first control sample always
  stands on them, so the ZMP applied now is always inside the real support).
* **Kinematic region.** Footprint k in the frame of the one it follows (the landed stance foot
  for k = 0): lo <= R(yaw)^T (c_k - c_{k-1}) <= hi (`workbench.config.adapt.Region`), linear in
  (d_k, d_{k-1}); the yaw of turning walks is kept. A box |d_k| <= ``adapt_deviation_max``
  bounds each deviation (zero width: the plan, exactly).
* **Cost.** J of `QPProblem` with the moving reference, plus 1/2 sum_k s_k |d_k|^2
  (``mpc.adapt_weight``, one weight per adapted footprint) and 1/2 c sum_k |d_k - d_k,prev|^2,
  the change from the previous tick's plan of the same footprints (``mpc.adapt_change_weight``:
  a support switch crossing a control sample moves the optimum in jumps a swing leg cannot
  follow).
* **Terminal.** "hard": xi_Np = xi_ref,Np(d), two equality rows (linear in z).

The Hessian depends on G, so H is a parameter of the tick here (it is a constant of
`QPProblem`). The soft fallback slackens the ZMP rows and keeps the kinematic rows and the
deviation box hard (the plan itself, d_k = d_{k-1}, always satisfies them).

Footprints past the walk's end are pinned (their box is zero width). A footprint stops being a
variable when its touchdown (`Walk.touchdown`) is closer than ``mpc.t_touchdown_min``: its box
is then the point the last plan put it at (a swing foot cannot follow a move in its last
instants: its horizontal motion ends before it lands, and a control sample boundary crossing
the touchdown moved TALOS's plan by 20 cm there); it lands where that plan put it.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import casadi as ca
import numpy as np

from ..config.adapt import Region
from ..config.schedule import Schedule
from ..model.dynamics import cp_discrete
from ..model.polygons import INACTIVE
from ..model.reference import CPReference
from ..model.walk import EPS_T, Walk
from .fallback import project_halfspaces
from .solvers.casadi_conic import plugin_options
from .status import Status, holds

#: the parameters of a tick, in the order of `LocationQP.qp_data`
PARAM_NAMES = ("xi", "p_prev", "xi_ref", "G", "con_a", "con_lb", "con_ub", "w_lo", "w_hi",
               "kin_a", "kin_lb", "kin_ub", "d_prev")


@dataclass(frozen=True)
class AdaptSolution:
    """A step of an adapting MPC: P (M, 2) ZMPs, D (K, 2) footprint deviations [m], the
    touchdown time chosen (None for fixed timing) [s], status, QPs (or NLPs) solved, wall
    time [s], solver iterations (NLP), the plugin's status text and the control samples'
    starts the plan stands for."""

    P: np.ndarray
    D: np.ndarray
    status: Status
    n_qp: int
    solve_time: float
    t_touchdown: float | None = None
    iterations: int = 0
    plugin_status: str = ""
    #: (M,) the start of each control sample from now [s] when a moved touchdown warps the
    #: schedule (`workbench.mpc.adapt_timing`); None: the schedule's own
    t_control: np.ndarray | None = None

    @property
    def p(self) -> np.ndarray:
        return self.P[0]


def _prediction(omega: float, sched: Schedule, xi, Pm, dts=None):
    """The CP at the end of each prediction sample (2, Np) under the ZMPs Pm (2, M) (eq. 10);
    ``dts`` the sample durations (default the schedule's; symbolic for moving timing)."""
    x, out = xi, []
    for j in range(sched.n_pred):
        dt = sched.prediction_dts[j] if dts is None else dts[j]
        if dts is None:
            a, b = cp_discrete(omega, dt)
        else:
            a = ca.exp(omega * dt)
            b = 1 - a
        x = a * x + b * Pm[:, int(sched.control_of_pred[j])]
        out.append(x)
    return ca.horzcat(*out)


class LocationQP:
    """The condensed parametric QP of a design with K adapted footprints (module docstring).

    Attributes: ``qp_data`` (parameters -> H, g, A, lba, uba), ``soft_data`` (the soft
    variant), ``n_z`` variables, ``n_zmp`` ZMP rows (lower then upper), ``n_kin`` kinematic rows,
    ``n_term`` terminal rows; the sparsities ``H_sparsity``, ``A_sparsity`` and their soft ones.
    """

    def __init__(self, schedule: Schedule, omega: float, rows_per_sample: int, terminal: str,
                 slack_weight: float, adapt_weights, change_weight: float = 0.0):
        self.schedule, self.omega, self.terminal = schedule, float(omega), terminal
        self.R, self.M, self.Np = int(rows_per_sample), schedule.n_vars_per_axis, \
            schedule.n_pred
        self.K = len(adapt_weights)
        self.adapt_weights = np.asarray(adapt_weights, float)
        self.change_weight = float(change_weight)
        self.slack_weight = float(slack_weight)
        self.n_z = 2 * self.M + 2 * self.K
        self.n_rows = self.M * self.R
        self.n_zmp, self.n_kin = 2 * self.n_rows, 2 * self.K
        self.n_term = 2 if terminal == "hard" else 0
        self._build()

    @classmethod
    def for_design(cls, design) -> LocationQP:
        m = design.mpc
        return cls(design.schedule, design.omega, m.rows_per_sample, m.terminal,
                   m.slack_weight, m.adapt_weights(), m.adapt_change_weight)

    def symbols(self) -> list:
        Np, K, nr = self.Np, self.K, self.n_rows
        return [ca.SX.sym("xi", 2), ca.SX.sym("p_prev", 2), ca.SX.sym("xi_ref", 2, Np),
                ca.SX.sym("G", Np, K), ca.SX.sym("con_a", 2, nr), ca.SX.sym("con_lb", nr),
                ca.SX.sym("con_ub", nr), ca.SX.sym("w_lo", K, nr), ca.SX.sym("w_hi", K, nr),
                ca.SX.sym("kin_a", 2, 2 * K), ca.SX.sym("kin_lb", 2 * K),
                ca.SX.sym("kin_ub", 2 * K), ca.SX.sym("d_prev", 2, K)]

    def cost_and_rows(self, z, params, dts=None, ref=None):
        """(J, rows, lba, uba, terminal error) of the decision vector z; ``dts`` and ``ref``
        replace the prediction's sample durations and the reference (moving timing)."""
        M, K, R, sched = self.M, self.K, self.R, self.schedule
        xi, p_prev, xi_ref, G, con_a, con_lb, con_ub, w_lo, w_hi, kin_a, kin_lb, kin_ub, \
            d_prev = params
        Pm = ca.horzcat(z[:M], z[M:2 * M]).T             # 2 x M
        Dm = ca.horzcat(z[2 * M:2 * M + K], z[2 * M + K:]).T  # 2 x K
        Xi = _prediction(self.omega, sched, xi, Pm, dts)
        ref = (xi_ref if ref is None else ref) + ca.mtimes(Dm, G.T)
        err = Xi - ref
        dP = Pm - ca.horzcat(p_prev, Pm[:, :-1])
        J = 0.5 * ca.sum2(ca.DM(sched.q).T * ca.sum1(err**2)) \
            + 0.5 * ca.sum2(ca.DM(sched.r).T * ca.sum1(dP**2)) \
            + 0.5 * ca.sum2(ca.DM(self.adapt_weights).T * ca.sum1(Dm**2))
        if self.change_weight:
            J = J + 0.5 * self.change_weight * ca.sumsqr(Dm - d_prev)
        lo, hi = [], []
        for i in range(M):
            for r in range(R):
                c = i * R + r
                a = con_a[:, c]
                ap = ca.dot(a, Pm[:, i])
                lo.append(ap - ca.dot(a, ca.mtimes(Dm, w_lo[:, c])))
                hi.append(ap - ca.dot(a, ca.mtimes(Dm, w_hi[:, c])))
        kin = []
        for k in range(K):
            rel = Dm[:, k] - (Dm[:, k - 1] if k else 0)
            kin += [ca.dot(kin_a[:, 2 * k + r], rel) for r in range(2)]
        big = INACTIVE * ca.DM.ones(self.n_rows)
        rows = ca.vertcat(*lo, *hi, *kin)
        lba = ca.vertcat(con_lb, -big, kin_lb)
        uba = ca.vertcat(big, con_ub, kin_ub)
        return J, rows, lba, uba, err[:, -1]

    def residuals(self, z, params, dts=None, ref=None):
        """The weighted residuals r(z) of the cost of `cost_and_rows`: J = 1/2 |r|^2 (the
        Gauss-Newton form of `workbench.mpc.adapt_timing`); ``dts`` and ``ref`` as there."""
        M, K, sched = self.M, self.K, self.schedule
        xi, p_prev, xi_ref, G = params[:4]
        d_prev = params[12]
        Pm = ca.horzcat(z[:M], z[M:2 * M]).T
        Dm = ca.horzcat(z[2 * M:2 * M + K], z[2 * M + K:]).T
        Xi = _prediction(self.omega, sched, xi, Pm, dts)
        err = Xi - ((xi_ref if ref is None else ref) + ca.mtimes(Dm, G.T))
        dP = Pm - ca.horzcat(p_prev, Pm[:, :-1])
        sq = np.sqrt
        out = [ca.vec(err * ca.repmat(ca.DM(sq(sched.q)).T, 2, 1)),
               ca.vec(dP * ca.repmat(ca.DM(sq(sched.r)).T, 2, 1)),
               ca.vec(Dm * ca.repmat(ca.DM(sq(self.adapt_weights)).T, 2, 1))]
        if self.change_weight:
            out.append(ca.vec(Dm - d_prev) * sq(self.change_weight))
        return ca.vertcat(*out)

    def _build(self) -> None:
        params = self.symbols()
        self.param_syms, self.param_names = params, list(PARAM_NAMES)
        z = ca.SX.sym("z", self.n_z)
        J, rows, lba, uba, term = self.cost_and_rows(z, params)
        zero = ca.DM.zeros(self.n_z)
        H, gz = ca.hessian(J, z)
        g = ca.substitute(gz, z, zero)
        cons = rows
        if self.n_term:
            c0 = ca.substitute(term, z, zero)
            cons = ca.vertcat(rows, term)
            lba, uba = ca.vertcat(lba, -c0), ca.vertcat(uba, -c0)
        A = ca.jacobian(cons, z)
        self.H_sparsity, self.A_sparsity = H.sparsity(), A.sparsity()
        # (common subexpressions shared: the same operations, 15 % fewer in the C step)
        self.qp_data = ca.Function("cpmpc_adapt_qp_data", params, [H, g, A, lba, uba],
                                   self.param_names, ["h", "g", "a", "lba", "uba"],
                                   {"cse": True})
        # the soft variant: one slack a ZMP row, kinematic rows hard, no terminal rows
        nz, nk = self.n_zmp, self.n_kin
        A_rows = ca.jacobian(rows, z)
        sign = ca.vertcat(ca.DM.ones(self.n_rows), -ca.DM.ones(self.n_rows))
        A_s = ca.vertcat(ca.horzcat(A_rows[:nz, :], ca.diag(sign)),
                         ca.horzcat(A_rows[nz:, :], ca.DM.zeros(nk, nz)))
        H_s = ca.diagcat(H, self.slack_weight * ca.DM.eye(nz))
        g_s = ca.vertcat(g, self.slack_weight * ca.DM.ones(nz))
        self.Hs_sparsity, self.As_sparsity = H_s.sparsity(), A_s.sparsity()
        self.soft_data = ca.Function("cpmpc_adapt_soft_data", params,
                                     [H_s, g_s, A_s, lba[:nz + nk], uba[:nz + nk]],
                                     self.param_names, ["h", "g", "a", "lba", "uba"])

    def __repr__(self) -> str:
        return (f"LocationQP({self.schedule.name!r}, vars={self.n_z}, K={self.K}, "
                f"rows={self.n_zmp}+{self.n_kin}+{self.n_term}, terminal={self.terminal!r})")


class LocationSolver:
    """The fallback chain of `workbench.mpc.fallback` for a `LocationQP` (CasADi conic plugin):
    the QP; without the terminal rows; the soft QP; the previous ZMP projected and held with the
    plan's footprints. Every solution is checked (finite, rows and bounds within FEAS_TOL)."""

    def __init__(self, problem: LocationQP, plugin: str = "daqp", options: dict | None = None):
        self.problem, self.plugin = problem, plugin
        opts = plugin_options(plugin, options)
        self.main = ca.conic("cpmpc_adapt_qp", plugin, {"h": problem.H_sparsity,
                                                        "a": problem.A_sparsity}, opts)
        self.soft = ca.conic("cpmpc_adapt_qp_soft", plugin, {"h": problem.Hs_sparsity,
                                                             "a": problem.As_sparsity}, opts)
        self._x0 = None

    def _solve(self, conic, data, lbx, ubx, n_check, x0=None):
        kw = {"h": data[0], "g": data[1], "a": data[2], "lba": data[3], "uba": data[4],
              "lbx": lbx, "ubx": ubx}
        if x0 is not None:
            kw["x0"] = x0
        try:
            sol = conic(**kw)
        except RuntimeError as e:
            return None, f"error: {str(e).splitlines()[-1][:120]}"
        stats = conic.stats()
        st = str(stats.get("return_status", ""))
        x = np.array(sol["x"]).ravel()
        if not stats.get("success", False) or not np.all(np.isfinite(x)):
            return None, st
        Ax = np.array(ca.mtimes(data[2], x)).ravel()[:n_check]
        lo, hi = np.array(data[3]).ravel()[:n_check], np.array(data[4]).ravel()[:n_check]
        if not (holds(Ax, lo, hi) and holds(x, lbx, ubx)):  # a NaN row holds nowhere
            return None, st + " (constraint check failed)"
        return x, st

    def solve(self, params: tuple, d_lb: np.ndarray, d_ub: np.ndarray) -> AdaptSolution:
        """One tick: ``params`` as `LocationQP.qp_data`, d_lb/d_ub (2K,) the deviation box."""
        t0 = time.perf_counter()
        pb = self.problem
        M, K = pb.M, pb.K
        free = np.full(2 * M, np.inf)
        lbx, ubx = np.concatenate([-free, d_lb]), np.concatenate([free, d_ub])
        data = pb.qp_data(*params)
        n_main = pb.n_zmp + pb.n_kin
        x, st = self._solve(self.main, data, lbx, ubx, n_main + pb.n_term, self._x0)
        status, n_qp = Status.OK, 1
        if x is None and pb.n_term:
            lba, uba = np.array(data[3]).ravel(), np.array(data[4]).ravel()
            lba[-2:], uba[-2:] = -np.inf, np.inf
            x, st = self._solve(self.main, (*data[:3], lba, uba), lbx, ubx, n_main, self._x0)
            status, n_qp = Status.FALLBACK_TERMINAL, 2
        if x is None:
            nz = pb.n_zmp
            sl = np.concatenate([lbx, np.zeros(nz)])
            su = np.concatenate([ubx, np.full(nz, np.inf)])
            x, st = self._solve(self.soft, pb.soft_data(*params), sl, su, 0)
            status, n_qp = Status.FALLBACK_SOFT, n_qp + 1
            if x is not None:
                x = x[:pb.n_z]
        if x is None:
            status = Status.FAILED
            a = np.asarray(params[4]).T[:pb.R]  # con_a is (2, M R): rows of the first sample
            p = project_halfspaces(np.asarray(params[1], float), a,
                                   np.asarray(params[5])[:pb.R], np.asarray(params[6])[:pb.R])
            x = np.concatenate([np.full(M, p[0]), np.full(M, p[1]),
                                np.clip(np.zeros(2 * K), d_lb, d_ub)])
        self._x0 = x if status == Status.OK else None
        P = np.stack([x[:M], x[M:2 * M]], axis=1)
        D = np.stack([x[2 * M:2 * M + K], x[2 * M + K:]], axis=1)
        return AdaptSolution(P, D, status, n_qp, time.perf_counter() - t0, plugin_status=st)

    def reset(self) -> None:
        self._x0 = None


#: CP references `AdaptInputs.reference` keeps (least recently used out first)
REF_CACHE = 4


class AdaptInputs:
    """The parameters of a tick of an adapting MPC from the walk as executed so far.

    Args:
        design: the design (schedule, omega, ``mpc.*``).
        plan: the walk as planned (the deviations are measured from it).
    """

    def __init__(self, design, plan: Walk):
        m = design.mpc
        self.plan, self.schedule, self.mode = plan, design.schedule, m.ds_polygon
        self.omega, self.preview, self.K = design.omega, m.preview, m.adapt_steps
        self.region, self.dev_max = Region.of(m), float(m.adapt_deviation_max)
        self.freeze = float(m.t_touchdown_min)
        self.solve_period = float(m.solve_period)
        self.t_control = self.schedule.control_starts()
        self.t_pred = self.schedule.prediction_times()
        self._attr: dict = {}
        self._refs: dict = {}

    def first_variable(self, walk: Walk, t: float) -> int:
        """The first footprint still in the air at time t (n + 2 when none is): one that lands
        within `EPS_T` after t stands at t (the convention of `Walk.phase_in_force_at`)."""
        seg = int(np.searchsorted([walk.touchdown(f) for f in range(2, walk.n_steps + 2)],
                                  t + EPS_T, side="right"))
        return seg + 2

    def linearisation_walk(self, walk: Walk, first: int) -> Walk:
        """The executed walk with the footprints in the air put back on the plan."""
        plan = self.plan.footprints
        return walk.with_plan({f: plan[f].center for f in range(first, walk.n_steps + 2)})

    def reference(self, walk: Walk) -> CPReference:
        """The CP reference of `walk`, cached by its footprints and timing: a tick asks for
        two walks, the linearisation walk (`__call__`, the same from one landing to the next)
        and the executed walk after the re-plan (`AdaptiveController._replan`), so the cache
        keeps the last `REF_CACHE` of them."""
        key = (walk.footprints, walk.t_ss_steps)
        ref = self._refs.pop(key, None)
        if ref is None:
            ref = CPReference(walk, self.omega, self.preview)
            if len(self._refs) >= REF_CACHE:
                self._refs.pop(next(iter(self._refs)))
        self._refs[key] = ref  # (last: the most recently used)
        return ref

    def __call__(self, walk: Walk, t: float, xi, p_prev):
        """(params of `LocationQP.qp_data` as numpy arrays, d_lb, d_ub (2K,), first)."""
        first = self.first_variable(walk, t)
        lin = self.linearisation_walk(walk, first)
        ref = self.reference(lin)
        J = ref.jacobian(t + self.t_pred, t_now=t)            # (Np, n+2)
        xi_ref = J @ lin.centers()
        K, n2 = self.K, walk.n_steps + 2
        idx = [first + k for k in range(K)]
        G = np.stack([J[:, f] if f < n2 else np.zeros(len(J)) for f in idx], axis=1)
        ts = t + self.t_control
        phases = np.maximum(lin.phase_index(ts), 0)
        # the first sample's ZMP is applied until the next solve: its rows are those of the
        # support in force all that time (a liftoff off the solve grid, after a touchdown that
        # moved or came early, ends a double support inside it)
        phases[0] = lin.phase_in_force(t, t + self.solve_period)
        c = lin.constraints_of_phases(phases, self.mode)
        con_a = c.a.reshape(-1, 2)
        R = c.a.shape[1]
        w_lo, w_hi = np.zeros((K, len(ts) * R)), np.zeros((K, len(ts) * R))
        for i, ph in enumerate(phases):
            feet, lo, hi = self._attribution(lin, int(ph))
            for j, f in enumerate(feet):
                if first <= f < first + K:
                    w_lo[f - first, i * R:(i + 1) * R] = lo[:, j]
                    w_hi[f - first, i * R:(i + 1) * R] = hi[:, j]
        kin_a, kin_lb, kin_ub = np.zeros((2 * K, 2)), np.full(2 * K, -INACTIVE), \
            np.full(2 * K, INACTIVE)
        d_lb, d_ub = np.zeros((2, K)), np.zeros((2, K))
        fp = lin.footprints
        for k, f in enumerate(idx):
            if f >= n2:
                continue  # past the walk's end: pinned to the plan
            a, lo, hi = self.region.rows(fp[f - 1], fp[f].side)
            off = a @ (fp[f].center - fp[f - 1].center)
            kin_a[2 * k:2 * k + 2], kin_lb[2 * k:2 * k + 2] = a, lo - off
            kin_ub[2 * k:2 * k + 2] = hi - off
            d_lb[:, k], d_ub[:, k] = -self.dev_max, self.dev_max
        d_prev = self.previous_plan(walk, first)
        if first < n2 and walk.touchdown(first) - t < self.freeze:
            # landing now: where the last plan put it (inside the box: exactly 0 for a zero box)
            d_lb[:, 0] = d_ub[:, 0] = np.clip(d_prev[:, 0], -self.dev_max, self.dev_max)
        params = (np.asarray(xi, float), np.asarray(p_prev, float), xi_ref.T, G, con_a.T,
                  c.lb.ravel(), c.ub.ravel(), w_lo, w_hi, kin_a.T, kin_lb, kin_ub, d_prev)
        return params, d_lb.ravel(), d_ub.ravel(), first

    def previous_plan(self, walk: Walk, first: int) -> np.ndarray:
        """(2, K): the deviations the walk as executed has for footprints first .. first+K-1
        (the last plan of each; 0 past the walk's end or not planned yet)."""
        n2, plan = walk.n_steps + 2, self.plan.footprints
        out = np.zeros((2, self.K))
        for k, f in enumerate(range(first, first + self.K)):
            if f < n2:
                out[:, k] = walk.footprints[f].center - plan[f].center
        return out

    def _attribution(self, walk: Walk, phase: int):
        feet = walk.phase_feet_index(phase)
        key = (phase, tuple(walk.footprints[f] for f in feet))
        if key not in self._attr:
            self._attr[key] = walk.row_attribution(phase, self.mode)
        return self._attr[key]
