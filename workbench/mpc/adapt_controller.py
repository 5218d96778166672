"""The adapting CP-MPC tick by tick: it keeps the walk as executed and re-plans it.

`AdaptiveController` implements the `Controller` protocol of `workbench.mpc.controller`. Each
tick it builds the parameters from the executed walk (`AdaptInputs`), solves the location QP
(`workbench.mpc.adapt`) or the timing NLP (`workbench.mpc.adapt_timing`), and writes the plan
back: the footprints still in the air move to where the plan puts them (and, with timing, the
touchdown of the next one moves to the time the plan chose). A footprint on the ground stays
where it landed. ``walk`` is the walk as executed so far (the simulations read their support
polygons from it), ``reference`` its CP reference.
"""

from __future__ import annotations

import numpy as np

from ..model.walk import Walk
from .adapt import AdaptInputs, LocationQP, LocationSolver
from .status import Status
from .types import Plan


class AdaptiveController:
    """The MPC of a design whose ``mpc.adapt`` is "location" or "location_timing".

    Args:
        design: the design.
        walk: its planned walk (default ``design.make_walk()``).
        plugin: QP plugin (default the design's ``mpc.solver``).
    """

    adaptive = True

    def __init__(self, design, walk: Walk | None = None, plugin: str | None = None):
        self.design = design
        self.plan = walk if walk is not None else design.make_walk()
        self.walk = self.plan
        self.inputs = AdaptInputs(design, self.plan)
        self.schedule = design.schedule
        m = design.mpc
        plugin = plugin or m.solver
        self.problem = LocationQP.for_design(design)
        self.qp = LocationSolver(self.problem, plugin,
                                 m.solver_options if plugin == m.solver else {})
        self.timing = None
        if m.adapt == "location_timing":
            from .adapt_timing import TimingNLP

            self.timing = TimingNLP(design, self.problem, self.inputs)
        #: the compiled tick (`workbench.codegen.adapt_library.CompiledTimingStep`), or None:
        #: the location QP then the timing NLP in Python
        self.compiled = None
        self.reference = self.inputs.reference(self.walk)
        # per tick: (t, first footprint in the air, D (K, 2), touchdown chosen or None, NLP
        # iterations, NLP wall time [s] or None when the NLP did not solve the tick)
        self.log: list[tuple] = []
        # early touchdowns (`land`): (t, footprint, the executed walk's touchdown before it)
        self.landings: list[tuple] = []

    def step(self, t: float, xi, p_prev) -> Plan:
        params, d_lb, d_ub, first = self.inputs(self.walk, t, xi, p_prev)
        if self.compiled is not None:  # the same tick in C
            sol = self.compiled.solve(self, t, params, d_lb, d_ub, first)
            self._replan(first, sol.D, sol.t_touchdown)
            return self._plan(t, first, sol)
        sol = self.qp.solve(params, d_lb, d_ub)  # fixed timing: the plan, or the NLP's start
        if self.timing is not None and sol.status == Status.OK:
            # (the NLP's fallback, when it fails, is this QP's plan at the executed timing)
            sol = self.timing.solve(self.walk, t, params, d_lb, d_ub, first, sol) or sol
        self._replan(first, sol.D, sol.t_touchdown)
        return self._plan(t, first, sol)

    def _plan(self, t: float, first: int, sol) -> Plan:
        """The tick's log entry and its `Plan`."""
        nlp = sol.t_touchdown is not None  # the NLP solved this tick
        self.log.append((float(t), first, sol.D.copy(), sol.t_touchdown, sol.iterations,
                         sol.solve_time if nlp else None))
        tc = self.inputs.t_control if sol.t_control is None else sol.t_control
        return Plan(float(t), sol.p.copy(), sol.P, t + tc, sol.status, sol.solve_time, sol.n_qp)

    def _replan(self, first: int, D: np.ndarray, t_touchdown: float | None) -> None:
        n2 = self.walk.n_steps + 2
        plan = self.plan.footprints
        moved = {f: plan[f].center + D[k] for k, f in enumerate(range(first, first + len(D)))
                 if f < n2}
        ss = None
        if t_touchdown is not None and 2 <= first < n2 and \
                abs(t_touchdown - self.walk.touchdown(first)) > 1e-9:  # (not rounding noise)
            k = first - 1  # footprint `first` lands at the end of step first - 1
            ss = list(self.walk.single_supports)
            # (on the 1 ns grid: a touchdown at a bound, t + 0.1 = 2.4200000000000004, would
            # put its liftoff a rounding error after a tick, the support of the tick unclear)
            ss[k - 1] = round(float(t_touchdown) - (self.walk.step_start(k) + self.walk.t_ds), 9)
        self.walk = self.walk.with_plan(moved, ss)
        self.reference = self.inputs.reference(self.walk)

    def land(self, t: float, f: int, center, yaw: float | None = None) -> bool:
        """Footprint f touched down at t [s] before the executed walk's touchdown (a full-body
        run reads it from the contact forces): it stands where it landed, centre (x, y) [m]
        and yaw [rad], and the single support that ended with it is cut to end at t (later
        phases move earlier with it). Returns False, changing nothing, for a footprint that is
        not the next to land, a touchdown not earlier than the walk's, or one before its
        single support started."""
        w = self.walk
        if not 2 <= f < w.n_steps + 2 or f != self.inputs.first_variable(w, t) \
                or t >= w.touchdown(f):
            return False
        k = f - 1                       # footprint f lands at the end of step k
        ss = list(w.single_supports)
        ss[k - 1] = float(t) - (w.step_start(k) + w.t_ds)
        if ss[k - 1] <= 0.0:
            return False
        self.walk = w.with_plan({f: center}, ss, None if yaw is None else {f: yaw})
        self.reference = self.inputs.reference(self.walk)
        self.landings.append((float(t), f, w.touchdown(f)))
        return True

    def metrics(self, t_end: float) -> dict:
        """Max deviation from the plan of the footprints that landed by t_end [mm], max change
        of their touchdown times [ms], NLP iterations and solve times [us]."""
        w, n2 = self.walk, self.walk.n_steps + 2
        landed = [f for f in range(2, n2) if w.touchdown(f) <= t_end]
        dev = [0.0] + [float(np.linalg.norm(w.footprints[f].center
                                            - self.plan.footprints[f].center)) for f in landed]
        dt = [0.0] + [abs(w.touchdown(f) - self.plan.touchdown(f)) for f in landed]
        it = [e[4] for e in self.log if e[5] is not None]
        st = [e[5] for e in self.log if e[5] is not None]
        out = {"footstep_dev_max_mm": max(dev) * 1e3, "step_time_change_max_ms": max(dt) * 1e3,
               "touchdowns_early": sum(1 for e in self.landings if e[0] <= t_end)}
        if self.timing is not None:
            out.update({"nlp_solves": len(st), "nlp_fallbacks": self.timing.fallbacks,
                        "nlp_iter_max": int(max(it)) if it else 0,
                        "nlp_iter_mean": float(np.mean(it)) if it else 0.0,
                        "nlp_solve_median_us": float(np.median(st) * 1e6) if st else 0.0,
                        "nlp_solve_max_us": float(np.max(st) * 1e6) if st else 0.0})
        return out

    def trace(self) -> dict:
        """Trace keys: the footprints planned (n+2, 2) and executed (n+2, 2) [m], their
        touchdown times planned and executed (n+2,) [s], the early touchdowns (`land`) as
        rows (time [s], footprint)."""
        n2 = self.walk.n_steps + 2
        return {"feet_plan": self.plan.centers(), "feet_exec": self.walk.centers(),
                "touchdown_plan": np.array([self.plan.touchdown(f) for f in range(n2)]),
                "touchdown_exec": np.array([self.walk.touchdown(f) for f in range(n2)]),
                "touchdowns_early": np.array([(t, f) for t, f, _ in self.landings],
                                             float).reshape(-1, 2)}
