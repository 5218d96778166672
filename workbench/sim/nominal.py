"""Closed loop of the CP-MPC on the nominal model (Sec. 4.1).

The plant is the LIPM in (x, xi) coordinates (eqs. 7-8), integrated exactly under the
piecewise-constant ZMP and sampled every ``sim.dt``. The ZMP it applies is the one the MPC
commands projected onto the true support polygon of the moment (the sole in contact in single
support, the exact convex hull of both soles in double support; `Walk.apply_zmp`): a foot's
centre of pressure cannot leave it, so a commanded ZMP outside the feet saturates on their edge
(``zmp_saturated_s``) and a run survives only if physics allows it. Where the support changes
between two solves (a touchdown or liftoff of an adapted walk off the solve grid) the held
command is projected per stretch of constant support, and the flow stays exact on each.
``zmp_violation_max_mm`` measures the commanded ZMP. The MPC re-solves every
``mpc.solve_period`` (by default the first control period of its schedule) from the measured CP
and holds its first ZMP until the next solve. Pushes are an instantaneous COM velocity change
(the CP jumps by dv / omega) or a force over a duration (an extra COM acceleration F / m,
equivalent to shifting the ZMP by -F / (m omega^2)). Metrics are sampled every ``sim.dt``.

An adapting controller (``mpc.adapt``, `workbench.mpc.adapt_controller`) re-plans the walk
while it runs: the feet land where and when its plan says, the run is checked against the CP
reference of the walk as executed so far, and the metrics (support polygons, CP reference) are
those of the walk as it was executed.
"""

from __future__ import annotations

import bisect
import math
import time
from typing import NamedTuple

import numpy as np

from ..config.design import Design
from ..config.scenario import Scenario
from ..model.dynamics import zmp_equivalent_of_force
from ..model.walk import EPS_T
from ..mpc.controller import Controller, make_controller
from .common import RunResult, SolveLog, cp_metrics, push_ticks

__all__ = ["RunResult", "simulate_nominal"]



def _events(n_ticks: int, per_solve: int, pushes, force: np.ndarray) -> np.ndarray:
    """Ticks where something changes: solves, velocity pushes, force changes, the end."""
    change = np.flatnonzero(np.any(np.diff(force, axis=0) != 0.0, axis=1)) + 1
    ev = np.concatenate([np.arange(0, n_ticks, per_solve), list(pushes.dv), change, [n_ticks]])
    return np.unique(ev[(ev >= 0) & (ev <= n_ticks)].astype(int))


class _Flow:
    """The exact (x, xi) flow under a constant ZMP (eqs. 7-8, 22), k ticks of dt after the
    start of a stretch: e^{omega k dt}, e^{-omega k dt} and sinh(omega k dt)."""

    def __init__(self, omega: float, dt: float):
        self.omega, self.dt, self._end = omega, dt, {}

    def coefficients(self, k: np.ndarray):
        T = (np.asarray(k) * self.dt)[..., None]
        ep, em = np.exp(self.omega * T), np.exp(-self.omega * T)
        return ep, em, 0.5 * (ep - em)

    def end(self, x0, xi0, pe, L: int, T: float | None = None):
        """(x, xi) L ticks after (x0, xi0) under the equivalent ZMP pe (each an (x, y) pair of
        floats: the same operations as `fill`'s on arrays, without a numpy call per solve);
        T [s] instead of L ticks for a stretch off the tick grid."""
        if T is None:
            c = self._end.get(L)
            if c is None:
                c = self._end[L] = tuple(float(v.item()) for v in self.coefficients(L))
            ep, em, sh = c
        else:
            ep, em = math.exp(self.omega * T), math.exp(-self.omega * T)
            sh = 0.5 * (ep - em)
        (x0x, x0y), (xi0x, xi0y), (px, py) = x0, xi0, pe
        return ((px + em * (x0x - px) + sh * (xi0x - px), py + em * (x0y - py) + sh * (xi0y - py)),
                (px + ep * (xi0x - px), py + ep * (xi0y - py)))

    def fill(self, segments: list, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The states (x, xi) and the applied ZMP p at every tick of the stretches
        (i0, L, o, x0, xi0, pe, p), NaN after them; arrays of n + 1 rows. A stretch starts o
        [s] before its first tick i0 (0 on the tick grid) in the state (x0, xi0) and covers
        L ticks."""
        X, XI, Pz = (np.full((n + 1, 2), np.nan) for _ in range(3))
        segments = [sg for sg in segments if sg[1] > 0]
        if not segments:
            return X, XI, Pz
        i0, L = (np.array([sg[j] for sg in segments], dtype=int) for j in (0, 1))
        o = np.array([sg[2] for sg in segments], float)
        x0, xi0, pe, p = (np.array([sg[j] for sg in segments]) for j in (3, 4, 5, 6))
        s = np.repeat(np.arange(len(segments)), L)
        k = np.arange(L.sum()) - np.repeat(np.cumsum(L) - L, L)  # ticks into each stretch
        ticks = k + i0[s]
        if o.any():
            T = (k * self.dt + o[s])[:, None]
            ep, em = np.exp(self.omega * T), np.exp(-self.omega * T)
            sh = 0.5 * (ep - em)
        else:
            ep, em, sh = self.coefficients(k)
        pes, xi0s = pe[s], xi0[s]
        X[ticks] = pes + em * (x0[s] - pes) + sh * (xi0s - pes)
        XI[ticks] = pes + ep * (xi0s - pes)
        Pz[ticks] = p[s]
        on = o == 0.0
        X[i0[on]], XI[i0[on]] = x0[on], xi0[on]  # the exact states at the starts
        return X, XI, Pz


class _Support:
    """The support the plant stands on: the true polygons of the walk as executed after each
    solve (it moves only the footprints and touchdowns still ahead), its phase starts as
    floats, and the spans [s] where the applied ZMP was saturated."""

    def __init__(self, walk, dt: float):
        self.dt, self.walk, self.saturated = dt, None, []
        self.follow(walk)

    def follow(self, walk) -> None:
        if walk is not self.walk:
            self.walk, self.starts = walk, walk.phase_starts().tolist()

    def stretch(self, i0: int, i1: int, p: tuple):
        """The ZMP the soles apply from tick i0 to i1 under the command p: (applied, None)
        when one ZMP holds all along, else (the first, [(start, end [s], first tick, end tick,
        applied)] per stretch of one support: the support changes inside, off the solve grid,
        and the command saturates on one of them)."""
        dt, w, st = self.dt, self.walk, self.starts
        t0, t1 = i0 * dt, i1 * dt
        lo = bisect.bisect_right(st, t0 + EPS_T)  # the changes strictly inside: lo .. hi-1
        hi = bisect.bisect_left(st, t1 - EPS_T)
        pa, sat = w.apply_zmp(max(lo - 1, 0), p)
        if lo >= hi:
            if sat:
                self.saturated.append((t0, t1))
            return pa, None
        bounds = [t0, *st[lo:hi], t1]
        ticks = [i0, *(min(max(math.ceil(c / dt - 1e-9), i0), i1) for c in st[lo:hi]), i1]
        pieces, any_sat = [], False
        for j in range(len(bounds) - 1):
            pj, sj = (pa, sat) if j == 0 else w.apply_zmp(lo - 1 + j, p)
            if sj:
                self.saturated.append((bounds[j], bounds[j + 1]))
                any_sat = True
            pieces.append((bounds[j], bounds[j + 1], ticks[j], ticks[j + 1], pj))
        return pa, pieces if any_sat else None  # (unsaturated: the same ZMP, one flow)

    def saturated_time(self, t_end: float) -> float:
        """The time [s] the applied ZMP was saturated up to t_end."""
        return sum(max(0.0, min(b, t_end) - a) for a, b in self.saturated)


def simulate_nominal(design: Design, scenario: Scenario | None = None,
                     controller: Controller | None = None) -> RunResult:
    """Run the design's walk on the CP model.

    Between two events (a solve, a push, the end) the ZMP and the push force are constant, so
    the plant moves by its exact flow over the whole stretch at once (eqs. 7-8), under the
    commanded ZMP projected onto the soles on the ground (`_Support`; split where the support
    changes inside the stretch and the command saturates); the states are
    those of the 1 ms ticks, and the run stops at the first tick whose CP error exceeds
    ``sim.diverge_m`` (or is not finite).

    The steps: the pushes as CP jumps and ZMP shifts, and the stretches between events
    (`_stretches`); the closed loop over the stretches (`_walk_stretches`); their ticks
    (`_Flow.fill`, `_commanded`); the first tick off the reference (`_first_divergence`); the
    metrics and the trace (`_result`).

    Args:
        design: the design.
        scenario: pushes (default: none).
        controller: a `Controller` (default `make_controller`: the Python step, adapting
            or not as the design says; a controller on a compiled C step fits here too).
    """
    t_wall = time.perf_counter()
    scenario = scenario or Scenario()
    walk = design.make_walk()
    ctrl = controller if controller is not None else make_controller(design, walk)
    adaptive = getattr(ctrl, "adaptive", False)
    dt = float(design.sim.dt)
    n_ticks = int(round(design.duration / dt))
    ts = np.arange(n_ticks + 1) * dt
    xi_ref_all = ctrl.reference.xi(ts)
    lim = float(design.sim.diverge_m) ** 2
    st = _stretches(design, walk, scenario, n_ticks, None if adaptive else xi_ref_all)
    flow = _Flow(design.omega, dt)
    run = _walk_stretches(ctrl, walk, st, flow, lim)
    X, XI, Pz = flow.fill(run.segments, n_ticks)
    Pc = _commanded(run.commands, n_ticks)
    if adaptive:  # the walk as executed: its reference and its support polygons
        walk, xi_ref_all = ctrl.walk, ctrl.reference.xi(ts)
    last, diverged = _first_divergence(XI, xi_ref_all, run.last, run.broke, n_ticks, lim)
    if diverged:
        run.log.truncate(last * dt)
    n = last + 1
    ts, X, XI, Pz, Pc, xi_ref = ts[:n], X[:n], XI[:n], Pz[:n], Pc[:n], xi_ref_all[:n]
    return _result(design, ctrl, walk, run.log, (ts, X, XI, Pz, Pc, xi_ref), diverged,
                   run.support.saturated_time(float(ts[-1])), t_wall)


class _Stretches(NamedTuple):
    """A run's stretches between events (`_events`), as Python numbers: per stretch its
    first tick, its end tick, the ZMP shift [m] of its push force and the CP reference [m]
    at its start (None when the controller re-plans the walk)."""

    dt: float               #: the tick [s]
    n_ticks: int            #: the ticks of the run (the last tick's index)
    per_solve: int          #: ticks per solve
    starts: list            #: first tick of each stretch
    ends: list              #: end tick of each stretch (the next one's first)
    dv_of: dict             #: tick -> the CP's jump dv / omega [m] of a velocity push
    shifts: list            #: per stretch: -(the push force's equivalent ZMP) [m]
    refs: list | None       #: per stretch: the CP reference at its start [m]
    x0: tuple               #: the initial state: between the first two footprints [m]


def _stretches(design: Design, walk, scenario: Scenario, n_ticks: int,
               xi_ref) -> _Stretches:
    """The pushes into CP jumps (a velocity push: dv / omega) and ZMP shifts (a force: the
    extra COM acceleration F / m as a shift of -F / (m omega^2)), and the stretches between
    the events (solves, pushes, force changes, the end); xi_ref: the CP reference [m] of
    every tick, or None (the controller adapts the walk); the run starts between the walk's
    first two footprints."""
    omega, dt = design.omega, float(design.sim.dt)
    per_solve = int(round(design.mpc.solve_period / dt))
    pushes = push_ticks(scenario.pushes, dt, n_ticks)
    acc = pushes.force / float(design.model.mass)
    shift = -zmp_equivalent_of_force(0.0, acc, omega)  # p - shift: the ZMP with the push force
    events = _events(n_ticks, per_solve, pushes, acc)
    starts = events[:-1]
    x0 = walk.footprints[0].center * 0.5 + walk.footprints[1].center * 0.5
    return _Stretches(
        dt, n_ticks, per_solve, starts.tolist(), events[1:].tolist(),
        {int(k): tuple((v / omega).tolist()) for k, v in pushes.dv.items()},
        shift[starts].tolist(), None if xi_ref is None else xi_ref[starts].tolist(),
        tuple(x0.tolist()))


class _Walked(NamedTuple):
    """What the closed loop over the stretches leaves (`_walk_stretches`)."""

    segments: list          #: (first tick, ticks, offset [s], x0, xi0, pe, applied) (`_Flow`)
    commands: list          #: (first tick, ticks, commanded ZMP [m])
    log: SolveLog           #: the solves
    support: _Support       #: the support the plant stood on (its saturated spans)
    last: int               #: the last tick the run reached
    broke: bool             #: the run ended at a stretch's start off its reference


def _walk_stretches(ctrl: Controller, walk, st: _Stretches, flow: _Flow, lim: float) -> _Walked:
    """The closed loop, stretch by stretch: a push's CP jump at its start; a solve on the
    solve grid (from the CP and the previous command [m]); the command held over the stretch
    and projected onto the soles; the stop at a start whose CP error squared exceeds lim
    [m^2] (or is not finite); the exact flow to the stretch's end. One body without calls of
    its own per stretch: the C step's walks run thousands of stretches a second."""
    dt, per_solve, dv_of, shifts, refs = st.dt, st.per_solve, st.dv_of, st.shifts, st.refs
    adaptive = getattr(ctrl, "adaptive", False)
    # the state, the applied ZMP and the previous one as (x, y) pairs of floats
    x = xi = p_prev = p = pa = st.x0
    log, segments, commands = SolveLog(), [], []  # commands: (first tick, ticks, ZMP)
    support = _Support(walk, dt)
    last, broke = st.n_ticks, False
    for k, (i0, i1) in enumerate(zip(st.starts, st.ends)):
        dxi = dv_of.get(i0)                     # push: the CP jumps
        if dxi is not None:
            xi = (xi[0] + dxi[0], xi[1] + dxi[1])
        if i0 % per_solve == 0:                 # solve: its first ZMP is held
            plan = ctrl.step(i0 * dt, np.array(xi), np.array(p_prev))
            p = p_prev = tuple(np.asarray(plan.p, float).tolist())
            log.add(plan)
            if adaptive:
                support.follow(ctrl.walk)
        sx, sy = shifts[k]                      # the command applied by the soles
        commands.append((i0, i1 - i0, p))
        pa, pieces = support.stretch(i0, i1, p)
        pe = (pa[0] - sx, pa[1] - sy)
        rx, ry = ctrl.reference.xi(i0 * dt)[0].tolist() if adaptive else refs[k]
        ex, ey = xi[0] - rx, xi[1] - ry
        if not ex * ex + ey * ey <= lim:  # off its reference (or not finite): the run ends
            segments.append((i0, i1 - i0, 0.0, x, xi, pe, pa))
            last, broke = i0, True
            break
        if pieces is None:                      # the exact flow over the stretch
            segments.append((i0, i1 - i0, 0.0, x, xi, pe, pa))
            x, xi = flow.end(x, xi, pe, i1 - i0)
            continue
        x, xi, pa = _flow_pieces(flow, pieces, segments, x, xi, (sx, sy), dt)
    else:
        segments.append((st.n_ticks, 1, 0.0, x, xi, x, pa))  # the state at the end
        commands.append((st.n_ticks, 1, p))
    return _Walked(segments, commands, log, support, last, broke)


def _flow_pieces(flow: _Flow, pieces: list, segments: list, x, xi, shift, dt: float):
    """The exact flow of each stretch of one support inside a stretch whose support changes
    (`_Support.stretch`'s pieces), into segments; returns (x, xi) at its end and the last
    applied ZMP [m]."""
    sx, sy = shift
    for a, b, ka, kb, pa in pieces:
        pe = (pa[0] - sx, pa[1] - sy)
        segments.append((ka, kb - ka, max(ka * dt - a, 0.0), x, xi, pe, pa))
        x, xi = flow.end(x, xi, pe, 0, T=b - a)
    return x, xi, pa


def _commanded(commands: list, n_ticks: int) -> np.ndarray:
    """The commanded ZMP [m] of every tick ((n_ticks + 1, 2), NaN after the run: the
    stretches run from tick 0 on)."""
    Pc = np.full((n_ticks + 1, 2), np.nan)
    held_for = [c[1] for c in commands]
    Pc[:sum(held_for)] = np.repeat(np.array([c[2] for c in commands]), held_for, axis=0)
    return Pc


def _first_divergence(XI: np.ndarray, xi_ref: np.ndarray, last: int, broke: bool,
                      n_ticks: int, lim: float) -> tuple[int, bool]:
    """(the last tick of the run, whether it diverged): the first tick whose CP error squared
    exceeds lim [m^2] (or is not finite) ends the run there, also inside a stretch (later
    solves go); else the tick the loop ended at."""
    checked = last + 1 if broke else n_ticks
    e = XI[:checked] - xi_ref[:checked]
    held = e[:, 0] ** 2 + e[:, 1] ** 2 <= lim  # False where not finite, too
    diverged = not held.all()
    if diverged:
        last = int(np.argmin(held))
    return last, diverged


def _result(design: Design, ctrl, walk, log: SolveLog, arrays: tuple, diverged: bool,
            sat_s: float, t_wall: float) -> RunResult:
    """The metrics and the trace of a run on the CP model from its tick arrays (t, x, xi, the
    applied ZMP, the commanded one, the CP reference) and the walk as executed."""
    ts, X, XI, Pz, Pc, xi_ref = arrays
    adaptive = getattr(ctrl, "adaptive", False)
    viol = walk.violation(ts, Pc)
    lo, hi = walk.bounds_of_true_polygon(ts)
    sched = design.schedule
    metrics = {
        **cp_metrics(XI, xi_ref),
        # rounded to 1 nm: below that it is the floating-point noise of the distance itself
        "zmp_violation_max_mm": round(float(viol.max() * 1e3), 6),
        # rounded to 1 ns (the support changes of an adapted walk fall between ticks)
        "zmp_saturated_s": round(sat_s, 9),
        **log.metrics(design.mpc.solve_period),
        "diverged": bool(diverged),
        "n_vars": sched.n_vars,
        "n_vars_per_axis": sched.n_vars_per_axis,
        "n_constraints": sched.n_constraints(design.mpc.ds_polygon, design.mpc.terminal),
        "horizon_s": sched.horizon,
        "sim_time_s": float(ts[-1]),
        **(ctrl.metrics(float(ts[-1])) if adaptive else {}),
        "wall_s": time.perf_counter() - t_wall,
    }
    trace = {"t": ts, "xi": XI, "xi_ref": xi_ref, "x": X, "p": Pc, "p_applied": Pz,
             "p_ref": ctrl.reference.zmp(ts), "support_lo": lo, "support_hi": hi,
             **log.trace(), **(ctrl.trace() if adaptive else {})}
    return RunResult(metrics, trace)
