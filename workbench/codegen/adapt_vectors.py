"""Test vectors of a package of a location design: ticks of closed-loop runs of the
`AdaptiveController` with the Python solution.

`collect_adapt_vectors` runs the design's walk on the CP model (nominal and pushed: the feet
land where the plan moved them, and the fallbacks of large pushes appear), records the
parameters every tick hands to the location QP (`AdaptInputs` of the walk as executed, so
the footprints in the air are moved ones), solves each cold with `LocationSolver` and selects:
every non-ok tick, every tick with an active ZMP row or a moved footprint (up to 3/4), the
rest evenly thinned; then ~2 % real ticks with one ZMP row's bounds crossed (the soft
fallback) and a few with a NaN measured CP (the hold path). `write_adapt_vectors` /
`read_adapt_vectors` are the binary format of ``templates/adapt/vectors.h``: each parameter
flattened in column-major order (the CasADi layout the C step passes straight on).

A location_timing design (Gauss-Newton) records with each tick the timing parameters
`TimingNLP.tick` computes (the window, the executed touchdown and the rest of the NLP's p),
and its Python reference is the tick of the controller: the cold location QP, then
`TimingNLP.gauss_newton` from it (`reference`). The selection keeps every tick whose touchdown
moved or whose Gauss-Newton fell back; the synthetic ticks add timing windows that exclude the
executed touchdown (the touchdown must move) and crossed windows (the Gauss-Newton QP is
refused: the location plan stands).
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np

from ..config import Design, Scenario
from ..mpc import Status
from ..mpc.adapt import PARAM_NAMES, LocationSolver
from ..mpc.adapt_controller import AdaptiveController
from ..sim.nominal import simulate_nominal
from .records import RecordFormat
from .vectors import ACTIVE_TOL, default_scenarios, spread

MAGIC = b"CPMPCA1\0"
#: the magic of a location_timing package's vectors (its header has NTX too)
TIMING_MAGIC = b"CPMPCT1\0"
#: the timing results of the C step (cpmpc.h: CPMPC_TIMING_*)
TIMING_NONE, TIMING_SOLVED, TIMING_FALLBACK = 0, 1, 2
#: a footprint counts as moved beyond this deviation from the walk's plan [m]
MOVED_TOL = 1e-6
#: a touchdown counts as moved beyond this change from the executed one [s]
MOVED_T = 1e-6


def field_shapes(M: int, Np: int, NR: int, K: int, NTX: int | None = None
                 ) -> dict[str, tuple]:
    """Field of a vector -> its shape, in file order: the parameters of `LocationQP.qp_data`
    (`PARAM_NAMES`), the deviation box, the Python plan P (M, 2), D (K, 2) and the status.
    With NTX (location_timing): the timing parameters after the box (``t_active``, ``t_r0``,
    ``t_lo``, ``t_hi``, ``t_extra`` (NTX,)), and after the status the Python touchdown ``r``
    (from now, NaN when it did not move), the ``timing`` result and the Gauss-Newton QPs
    ``iterations``."""
    shapes = ((2,), (2,), (2, Np), (Np, K), (2, NR), (NR,), (NR,), (K, NR), (K, NR),
              (2, 2 * K), (2 * K,), (2 * K,), (2, K))
    timing_in = {} if NTX is None else {"t_active": (), "t_r0": (), "t_lo": (), "t_hi": (),
                                        "t_extra": (NTX,)}
    timing_out = {} if NTX is None else {"r": (), "timing": (), "iterations": ()}
    return {**dict(zip(PARAM_NAMES, shapes, strict=True)), "d_lb": (2 * K,), "d_ub": (2 * K,),
            **timing_in, "P": (M, 2), "D": (K, 2), "status": (), **timing_out}


#: fields stored column-major (CasADi matrices); P and D are stored row-major (x, y a point)
COLUMN_MAJOR = frozenset(PARAM_NAMES)


#: the file of a location package's vectors and of a location_timing one's
FORMAT = RecordFormat(MAGIC, ("n", "M", "Np", "NR", "K"), field_shapes, COLUMN_MAJOR,
                      what="test vectors file of an adapting design")
TIMING_FORMAT = RecordFormat(TIMING_MAGIC, ("n", "M", "Np", "NR", "K", "NTX"), field_shapes,
                             COLUMN_MAJOR, ("status", "timing", "iterations"), FORMAT.what)


class _Recorder:
    """A `LocationSolver` in the loop that records what it is asked: (tag, t, params, d_lb,
    d_ub, timing) of every tick; timing: (r0, r_lo, r_hi, extra) of `TimingNLP.tick` for a
    location_timing controller whose touchdown can move at the tick, else None."""

    def __init__(self, solver: LocationSolver, tag: str, out: list, ctrl=None):
        self.solver, self.tag, self.out, self.t, self.ctrl = solver, tag, out, 0.0, ctrl

    def solve(self, params, d_lb, d_ub):
        self.out.append((self.tag, self.t, tuple(np.array(p, float) for p in params),
                         np.array(d_lb, float), np.array(d_ub, float), self._timing(
                             params, d_lb, d_ub)))
        return self.solver.solve(params, d_lb, d_ub)

    def _timing(self, params, d_lb, d_ub):
        c = self.ctrl
        if c is None or c.timing is None:
            return None
        first = c.inputs.first_variable(c.walk, self.t)
        data = c.timing.tick(c.walk, self.t, params, d_lb, d_ub, first)
        if data is None:
            return None
        p, lbx, ubx, r0 = data
        nq = c.timing.n_p - n_extra(c.timing)
        return (float(r0), float(lbx[-1]), float(ubx[-1]), np.array(p[nq:], float))

    def reset(self) -> None:
        self.solver.reset()


def adapt_scenarios(design: Design) -> list[Scenario]:
    """The fixed designs' scenarios (`default_scenarios`) and lateral pushes of 0.4 m/s either
    way at mid single support of the 2nd step: large enough for the soft fallback in the loop
    (and for a fall, which ends the run)."""
    walk = design.make_walk()
    t = walk.step_start(min(2, walk.n_steps)) + float(design.walk.t_ds) \
        + 0.5 * float(design.walk.t_ss)
    return default_scenarios(design) + [
        Scenario.from_dict({"name": f"push_{name}", "pushes": [{"t": t, "dv": [0.0, v]}]})
        for name, v in (("left", 0.4), ("right", -0.4))]


def record_ticks(design: Design, scenarios: list[Scenario], solver: str) -> list:
    """(tag, t, params, d_lb, d_ub, timing) of every tick of the closed-loop runs of the
    scenarios (`_Recorder`)."""
    ticks: list = []
    for sc in scenarios:
        ctrl = AdaptiveController(design, plugin=solver)
        rec = _Recorder(ctrl.qp, sc.name, ticks, ctrl)
        ctrl.qp = rec
        step = ctrl.step

        def timed(t, xi, p_prev, step=step, rec=rec):
            rec.t = float(t)
            return step(t, xi, p_prev)
        ctrl.step = timed
        simulate_nominal(design, sc, controller=ctrl)
    return ticks


def cold_solve(step: LocationSolver, tick):
    """A solve of a tick's parameters with nothing kept from earlier solves."""
    step.reset()
    return step.solve(tick[2], tick[3], tick[4])


def n_extra(tn) -> int:
    """Doubles of the timing NLP's p after the location parameters (`TimingNLP.tick`)."""
    return tn.n_p - sum(int(s.numel()) for s in tn.problem.param_syms)


def timing_data(tn, tick):
    """(p, lbx, ubx, r0) of `TimingNLP.tick` rebuilt from a recorded tick's parameters and
    timing record (p: the location parameters flattened column-major, then the extra)."""
    params, d_lb, d_ub, (r0, lo, hi, extra) = tick[2], tick[3], tick[4], tick[5]
    M = tn.problem.M
    p = np.concatenate([np.ravel(np.asarray(v, float), order="F") for v in params] + [extra])
    free = np.full(2 * M, np.inf)
    return p, np.concatenate([-free, d_lb, [lo]]), np.concatenate([free, d_ub, [hi]]), r0


def reference(step: LocationSolver, tn, tick) -> tuple:
    """The Python tick of a vector: (AdaptSolution of the location QP, cold, or the
    Gauss-Newton plan when it was accepted; the touchdown from now (NaN: not moved); the
    timing result; the Gauss-Newton QPs). ``tn`` None: a location design (no timing)."""
    sol = cold_solve(step, tick)
    if tn is None or tick[5] is None or sol.status != Status.OK:
        return sol, np.nan, TIMING_NONE, 0
    p, lbx, ubx, r0 = timing_data(tn, tick)
    x, its = tn.gauss_newton(p, lbx, ubx, r0, sol)
    if x is None:
        return sol, np.nan, TIMING_FALLBACK, its
    M, K = tn.problem.M, tn.problem.K
    P = np.stack([x[:M], x[M:2 * M]], axis=1)
    D = np.stack([x[2 * M:2 * M + K], x[2 * M + K:2 * M + 2 * K]], axis=1)
    return replace(sol, P=P, D=D), float(x[-1]), TIMING_SOLVED, its


def has_active_row(step: LocationSolver, tick, sol) -> bool:
    """Whether the solution has a ZMP row of the tick within ACTIVE_TOL of its bound."""
    pb = step.problem
    data = pb.qp_data(*tick[2])
    x = np.concatenate([sol.P[:, 0], sol.P[:, 1], sol.D[:, 0], sol.D[:, 1]])
    ax = (np.array(data[2]) @ x)[:pb.n_zmp]
    lo, hi = np.array(data[3]).ravel()[:pb.n_zmp], np.array(data[4]).ravel()[:pb.n_zmp]
    return bool(np.any(np.minimum(np.abs(ax - lo), np.abs(ax - hi)) < ACTIVE_TOL))


def is_moved(tick, sol) -> bool:
    """Whether a footprint is off the walk's plan: in this solution or the previous plan."""
    return bool(np.max(np.abs(sol.D)) > MOVED_TOL or np.max(np.abs(tick[2][-1])) > MOVED_TOL)


def is_interesting(step: LocationSolver, tick, sol, timing: tuple = (np.nan, TIMING_NONE)
                   ) -> bool:
    """Not ok, a footprint moved, or a ZMP row active; location_timing (``timing``: the
    reference's touchdown and result): the touchdown moved or the Gauss-Newton fell back."""
    r, res = timing
    if res == TIMING_FALLBACK or (res == TIMING_SOLVED and abs(r - tick[5][0]) > MOVED_T):
        return True
    return sol.status != Status.OK or is_moved(tick, sol) or has_active_row(step, tick, sol)


def select_real(ticks: list, step: LocationSolver, n_real: int, rng, tn=None) -> list[int]:
    """Indices of the real ticks to keep, sorted; an index repeated means a jittered copy."""
    keep = []
    for i, tk in enumerate(ticks):
        sol, r, res, _ = reference(step, tn, tk)
        if is_interesting(step, tk, sol, (r, res)):
            keep.append(i)
    return spread(len(ticks), keep, n_real, rng)


def real_ticks(ticks: list, keep: list[int], rng) -> tuple[list, list[str]]:
    """The kept ticks and their tags (repeats with the CP jittered by 1 mm)."""
    out, tags, seen = [], [], set()
    for i in keep:
        tag, t, params, lb, ub, tim = ticks[i]
        if i in seen:
            params = (params[0] + rng.normal(0, 1e-3, 2),) + params[1:]
            tag = tag + "+jitter"
        seen.add(i)
        out.append((tag, t, params, lb, ub, tim))
        tags.append(f"{tag}@{t:.3f}")
    return out, tags


def synthetic_ticks(ticks: list, n_soft: int, n_nan: int, n_rows: int,
                    rng, n_window: int = 0) -> tuple[list, list[str]]:
    """Random real ticks with one ZMP row's bounds crossed by 2 cm, then ticks with a NaN CP;
    then (location_timing) n_window ticks whose touchdown can move with the timing window
    shifted past the executed touchdown by 50 ms (it must move) and n_window with the window
    crossed (lower bound 10 ms above the upper: the Gauss-Newton QP is refused, the location
    plan stands)."""
    out, tags = [], []
    for _ in range(n_soft):
        tag, t, params, lb, ub, tim = ticks[int(rng.integers(len(ticks)))]
        params = [np.array(p, float, copy=True) for p in params]
        r = int(rng.integers(n_rows))
        clb, cub = params[5], params[6]
        clb[r], cub[r] = cub[r] + 0.02, clb[r] - 0.02
        out.append((tag, t, tuple(params), lb, ub, tim))
        tags.append(f"crossed_row{r}:{tag}@{t:.3f}")
    for _ in range(n_nan):
        tag, t, params, lb, ub, tim = ticks[int(rng.integers(len(ticks)))]
        xi = np.array([np.nan, params[0][1]])
        out.append((tag, t, (xi,) + tuple(params[1:]), lb, ub, tim))
        tags.append(f"nan_cp:{tag}@{t:.3f}")
    timed = [tk for tk in ticks if tk[5] is not None]
    for kind in ("window_shifted", "window_crossed"):
        for _ in range(n_window if timed else 0):
            tag, t, params, lb, ub, (r0, lo, hi, extra) = timed[int(rng.integers(len(timed)))]
            if kind == "window_shifted":
                lo, hi = r0 + 0.05, max(hi, r0 + 0.2)
            else:
                lo = hi + 0.01
            out.append((tag, t, params, lb, ub, (r0, lo, hi, extra)))
            tags.append(f"{kind}:{tag}@{t:.3f}")
    return out, tags


def collect_adapt_vectors(design: Design, n_vectors: int = 1000, solver: str = "daqp",
                          scenarios: list[Scenario] | None = None, seed: int = 0) -> dict:
    """At least n_vectors ticks of closed-loop runs of a location (or location_timing) design
    with the cold Python solution (`reference`: `LocationSolver`, the plugin `solver`, then
    the timing's Gauss-Newton).

    Returns the stacked fields of `field_shapes` plus ``tags``, ``n_active`` (ticks with an
    active ZMP row), ``n_moved`` (a footprint off the plan), ``n_moved_touchdown`` and
    ``n_timing_fallbacks`` (location_timing), ``dropped_unreliable`` (0) and the sizes ``M``,
    ``Np``, ``NR``, ``K`` (and ``NTX``).
    """
    from .adapt_emit import location_solver, timing_nlp

    step = location_solver(design, solver)
    pb = step.problem
    tn = timing_nlp(design, pb, solver) if design.mpc.adapt == "location_timing" else None
    ticks = record_ticks(design, scenarios or adapt_scenarios(design), solver)
    rng = np.random.default_rng(seed)
    n_syn_soft = max(2, n_vectors // 50)
    n_syn_nan = max(2, n_vectors // 200)
    n_syn_window = max(2, n_vectors // 100) if tn is not None else 0
    n_real = max(n_vectors - n_syn_soft - n_syn_nan - 2 * n_syn_window, 1)
    real, tags = real_ticks(ticks, select_real(ticks, step, n_real, rng, tn), rng)
    syn, syn_tags = synthetic_ticks(ticks, n_syn_soft, n_syn_nan, pb.n_rows, rng, n_syn_window)
    chosen, tags = real + syn, tags + syn_tags
    refs = [reference(step, tn, tk) for tk in chosen]
    sols = [r[0] for r in refs]
    out = {name: np.array([tk[2][j] for tk in chosen]) for j, name in enumerate(PARAM_NAMES)}
    moved = [is_moved(tk, s) for tk, s in zip(chosen, sols)]
    sizes = {"M": pb.M, "Np": pb.Np, "NR": pb.n_rows, "K": pb.K}
    timing = {}
    if tn is not None:
        ntx = n_extra(tn)
        tim = [tk[5] or (0.0, 0.0, 0.0, np.zeros(ntx)) for tk in chosen]
        timing = {"t_active": np.array([float(tk[5] is not None) for tk in chosen]),
                  "t_r0": np.array([x[0] for x in tim]), "t_lo": np.array([x[1] for x in tim]),
                  "t_hi": np.array([x[2] for x in tim]),
                  "t_extra": np.array([x[3] for x in tim]).reshape(len(chosen), ntx),
                  "r": np.array([r[1] for r in refs], float),
                  "timing": np.array([r[2] for r in refs], int),
                  "iterations": np.array([r[3] for r in refs], int),
                  "n_moved_touchdown": int(sum(
                      r[2] == TIMING_SOLVED and abs(r[1] - tk[5][0]) > MOVED_T
                      for r, tk in zip(refs, chosen))),
                  "n_timing_fallbacks": int(sum(r[2] == TIMING_FALLBACK for r in refs)),
                  "NTX": ntx}
    return {**out, "d_lb": np.array([tk[3] for tk in chosen]),
            "d_ub": np.array([tk[4] for tk in chosen]),
            "P": np.array([s.P for s in sols]), "D": np.array([s.D for s in sols]),
            "status": np.array([int(s.status) for s in sols], int), "tags": tags,
            "n_active": sum(has_active_row(step, tk, s) for tk, s in zip(chosen, sols)),
            "n_moved": int(sum(moved)), "dropped_unreliable": 0, **sizes, **timing}


# --- file format -----------------------------------------------------------------------------
def write_adapt_vectors(path: Path, v: dict) -> None:
    """The vectors as ``templates/adapt/vectors.h`` reads them (`FORMAT`): magic, (n, M, Np,
    NR, K) int32 (location_timing, `TIMING_FORMAT`: `TIMING_MAGIC` and NTX too), one float64
    record per vector (the fields of `field_shapes`, parameters column-major)."""
    (FORMAT if v.get("NTX") is None else TIMING_FORMAT).write(path, v)


def read_adapt_vectors(path: Path) -> dict:
    """The vectors of a file written by `write_adapt_vectors` (status, timing and iterations
    as int)."""
    raw = Path(path).read_bytes()
    return (TIMING_FORMAT if TIMING_FORMAT.is_file(raw) else FORMAT).read(path, raw)


def is_adapt_vectors(path: Path) -> bool:
    """Whether a vectors file is one of an adapting design's package."""
    with open(path, "rb") as f:
        return f.read(8) in (MAGIC, TIMING_MAGIC)
