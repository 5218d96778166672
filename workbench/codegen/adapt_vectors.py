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
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..config import Design, Scenario
from ..mpc import Status
from ..mpc.adapt import PARAM_NAMES, LocationSolver
from ..mpc.adapt_controller import AdaptiveController
from ..sim.nominal import simulate_nominal
from .vectors import ACTIVE_TOL, default_scenarios, spread

MAGIC = b"CPMPCA1\0"
#: a footprint counts as moved beyond this deviation from the walk's plan [m]
MOVED_TOL = 1e-6


def field_shapes(M: int, Np: int, NR: int, K: int) -> dict[str, tuple]:
    """Field of a vector -> its shape, in file order: the parameters of `LocationQP.qp_data`
    (`PARAM_NAMES`), the deviation box, the Python plan P (M, 2), D (K, 2) and the status."""
    shapes = ((2,), (2,), (2, Np), (Np, K), (2, NR), (NR,), (NR,), (K, NR), (K, NR),
              (2, 2 * K), (2 * K,), (2 * K,), (2, K))
    return {**dict(zip(PARAM_NAMES, shapes, strict=True)), "d_lb": (2 * K,), "d_ub": (2 * K,),
            "P": (M, 2), "D": (K, 2), "status": ()}


#: fields stored column-major (CasADi matrices); P and D are stored row-major (x, y a point)
COLUMN_MAJOR = frozenset(PARAM_NAMES)


class _Recorder:
    """A `LocationSolver` in the loop that records what it is asked: (tag, t, params, d_lb,
    d_ub) of every tick."""

    def __init__(self, solver: LocationSolver, tag: str, out: list):
        self.solver, self.tag, self.out, self.t = solver, tag, out, 0.0

    def solve(self, params, d_lb, d_ub):
        self.out.append((self.tag, self.t, tuple(np.array(p, float) for p in params),
                         np.array(d_lb, float), np.array(d_ub, float)))
        return self.solver.solve(params, d_lb, d_ub)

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
    """(tag, t, params, d_lb, d_ub) of every tick of the closed-loop runs of the scenarios."""
    ticks: list = []
    for sc in scenarios:
        ctrl = AdaptiveController(design, plugin=solver)
        rec = _Recorder(ctrl.qp, sc.name, ticks)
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


def is_interesting(step: LocationSolver, tick, sol) -> bool:
    """Not ok, a footprint moved, or a ZMP row active."""
    return sol.status != Status.OK or is_moved(tick, sol) or has_active_row(step, tick, sol)


def select_real(ticks: list, step: LocationSolver, n_real: int, rng) -> list[int]:
    """Indices of the real ticks to keep, sorted; an index repeated means a jittered copy."""
    return spread(len(ticks), [i for i, tk in enumerate(ticks)
                               if is_interesting(step, tk, cold_solve(step, tk))], n_real, rng)


def real_ticks(ticks: list, keep: list[int], rng) -> tuple[list, list[str]]:
    """The kept ticks and their tags (repeats with the CP jittered by 1 mm)."""
    out, tags, seen = [], [], set()
    for i in keep:
        tag, t, params, lb, ub = ticks[i]
        if i in seen:
            params = (params[0] + rng.normal(0, 1e-3, 2),) + params[1:]
            tag = tag + "+jitter"
        seen.add(i)
        out.append((tag, t, params, lb, ub))
        tags.append(f"{tag}@{t:.3f}")
    return out, tags


def synthetic_ticks(ticks: list, n_soft: int, n_nan: int, n_rows: int,
                    rng) -> tuple[list, list[str]]:
    """Random real ticks with one ZMP row's bounds crossed by 2 cm, then ticks with a NaN CP."""
    out, tags = [], []
    for _ in range(n_soft):
        tag, t, params, lb, ub = ticks[int(rng.integers(len(ticks)))]
        params = [np.array(p, float, copy=True) for p in params]
        r = int(rng.integers(n_rows))
        clb, cub = params[5], params[6]
        clb[r], cub[r] = cub[r] + 0.02, clb[r] - 0.02
        out.append((tag, t, tuple(params), lb, ub))
        tags.append(f"crossed_row{r}:{tag}@{t:.3f}")
    for _ in range(n_nan):
        tag, t, params, lb, ub = ticks[int(rng.integers(len(ticks)))]
        xi = np.array([np.nan, params[0][1]])
        out.append((tag, t, (xi,) + tuple(params[1:]), lb, ub))
        tags.append(f"nan_cp:{tag}@{t:.3f}")
    return out, tags


def collect_adapt_vectors(design: Design, n_vectors: int = 1000, solver: str = "daqp",
                          scenarios: list[Scenario] | None = None, seed: int = 0) -> dict:
    """At least n_vectors ticks of closed-loop runs of a location design with the cold Python
    solution (`LocationSolver`, the plugin `solver`).

    Returns the stacked fields of `field_shapes` plus ``tags``, ``n_active`` (ticks with an
    active ZMP row), ``n_moved`` (a footprint off the plan),
    ``dropped_unreliable`` (0) and the sizes ``M``, ``Np``, ``NR``, ``K``.
    """
    from .adapt_emit import location_solver

    step = location_solver(design, solver)
    pb = step.problem
    ticks = record_ticks(design, scenarios or adapt_scenarios(design), solver)
    rng = np.random.default_rng(seed)
    n_syn_soft = max(2, n_vectors // 50)
    n_syn_nan = max(2, n_vectors // 200)
    n_real = max(n_vectors - n_syn_soft - n_syn_nan, 1)
    real, tags = real_ticks(ticks, select_real(ticks, step, n_real, rng), rng)
    syn, syn_tags = synthetic_ticks(ticks, n_syn_soft, n_syn_nan, pb.n_rows, rng)
    chosen, tags = real + syn, tags + syn_tags
    sols = [cold_solve(step, tk) for tk in chosen]
    out = {name: np.array([tk[2][j] for tk in chosen]) for j, name in enumerate(PARAM_NAMES)}
    moved = [is_moved(tk, s) for tk, s in zip(chosen, sols)]
    return {**out, "d_lb": np.array([tk[3] for tk in chosen]),
            "d_ub": np.array([tk[4] for tk in chosen]),
            "P": np.array([s.P for s in sols]), "D": np.array([s.D for s in sols]),
            "status": np.array([int(s.status) for s in sols], int), "tags": tags,
            "n_active": sum(has_active_row(step, tk, s) for tk, s in zip(chosen, sols)),
            "n_moved": int(sum(moved)), "dropped_unreliable": 0,
            "M": pb.M, "Np": pb.Np, "NR": pb.n_rows, "K": pb.K}


# --- file format -----------------------------------------------------------------------------
def write_adapt_vectors(path: Path, v: dict) -> None:
    """The vectors as ``templates/adapt/vectors.h`` reads them: magic, (n, M, Np, NR, K) int32,
    one float64 record per vector (the fields of `field_shapes`, parameters column-major)."""
    n = len(v["xi"])
    cols = []
    for name in field_shapes(v["M"], v["Np"], v["NR"], v["K"]):
        a = np.asarray(v[name], float)
        if name in COLUMN_MAJOR and a.ndim == 3:
            a = np.transpose(a, (0, 2, 1))  # each vector's matrix column-major
        cols.append(a.reshape(n, -1))
    rec = np.concatenate(cols, axis=1)
    with open(path, "wb") as f:
        f.write(MAGIC)
        f.write(np.array([n, v["M"], v["Np"], v["NR"], v["K"]], "<i4").tobytes())
        f.write(np.ascontiguousarray(rec, "<f8").tobytes())


def read_adapt_vectors(path: Path) -> dict:
    """The vectors of a file written by `write_adapt_vectors` (status as int)."""
    raw = Path(path).read_bytes()
    if raw[:8] != MAGIC:
        raise ValueError(f"{path}: not a test vectors file of an adapting design")
    n, M, Np, NR, K = (int(x) for x in np.frombuffer(raw[8:28], "<i4"))
    rec = np.frombuffer(raw[28:], "<f8").reshape(n, -1)
    out, o = {"M": M, "Np": Np, "NR": NR, "K": K}, 0
    for name, shape in field_shapes(M, Np, NR, K).items():
        size = int(np.prod(shape))
        a = rec[:, o:o + size]
        if name in COLUMN_MAJOR and len(shape) == 2:
            a = np.transpose(a.reshape((n, shape[1], shape[0])), (0, 2, 1))
        out[name] = a.reshape((n,) + shape)
        o += size
    out["status"] = out["status"].astype(int)
    return out


def is_adapt_vectors(path: Path) -> bool:
    """Whether a vectors file is one of an adapting design's package."""
    with open(path, "rb") as f:
        return f.read(8) == MAGIC
