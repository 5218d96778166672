"""Test vectors of a package: ticks of real closed-loop runs with the Python solution.

`collect_vectors` records the QP parameters of every tick of closed-loop runs of the design
(`workbench.mpc.RecordingController`), solves each cold in Python and selects: every non-ok
tick and every tick with an active ZMP row, the rest evenly thinned; ~2 % real ticks with one
constraint interval crossed (infeasible: the soft fallback) and a few with a NaN measured CP
(nothing solvable: the hold-previous-ZMP path). A design that names a robot (``robot.model``,
resolved against it by the study) also gets the MPC inputs of a short full-body walk of it in DART
(`dart_ticks`: the initial double support and `DART_STEPS` steps), tagged ``dart@<t>``: its
package is verified on the inputs the controller sees on the robot. `write_vectors` /
`read_vectors` are the binary format the C test and benchmark read (``vectors.h``).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..config import Design, Scenario
from ..model.polygons import INACTIVE
from ..mpc import MPCController, RecordingController, Status
from ..mpc.problem import PARAM_NAMES
from ..sim.nominal import simulate_nominal
from .records import RecordFormat

#: file name of the vectors in a package
VECTORS = "test_vectors.bin"
MAGIC = b"CPMPCV1\0"
#: a ZMP row counts as active within this distance of a bound [m]
ACTIVE_TOL = 1e-7
#: the plugin whose solution decides whether another plugin's is a reliable reference
CHECK_PLUGIN = "daqp"
#: steps of the DART walk whose MPC inputs test the package of a design with a robot
DART_STEPS = 2
#: the tag prefix of the vectors recorded in DART
DART_TAG = "dart"


def field_shapes(M: int, Np: int, NR: int) -> dict[str, tuple]:
    """Field of a vector -> its shape, in file order: the step's parameters (`PARAM_NAMES`,
    as `QPProblem.numeric` takes them), the Python plan P and its status code."""
    shapes = ((2,), (2,), (Np, 2), (NR, 2), (NR,), (NR,))
    return {**dict(zip(PARAM_NAMES, shapes, strict=True)), "P": (M, 2), "status": ()}

#: the file of a package's vectors (``templates/vectors.h``)
FORMAT = RecordFormat(MAGIC, ("n", "M", "Np", "NR"), field_shapes)


def default_scenarios(design: Design) -> list[Scenario]:
    """Nominal and pushed runs (mid single support of the 2nd, 4th and 6th steps)."""
    walk = design.make_walk()
    n = walk.n_steps

    def mid_ss(k):
        k = min(k, n)
        return walk.step_start(k) + float(design.walk.t_ds) + 0.5 * float(design.walk.t_ss)
    return [
        Scenario("nominal"),
        Scenario.from_dict({"name": "push_small", "pushes": [
            {"t": mid_ss(2), "dv": [0.15, 0.10]}, {"t": mid_ss(5), "dv": [-0.1, -0.15]}]}),
        Scenario.from_dict({"name": "push_large", "pushes": [
            {"t": mid_ss(3), "dv": [0.35, 0.3]}]}),
        Scenario.from_dict({"name": "push_lateral", "pushes": [
            {"t": mid_ss(4), "force": [0.0, 120.0], "duration": 0.1}]}),
    ]


# --- the steps of collect_vectors ------------------------------------------------------------
def record_ticks(design: Design, ctrl: MPCController, scenarios: list[Scenario]) -> list:
    """(tag, t, parameters) of every tick of the closed-loop runs of the scenarios."""
    ticks: list = []
    for sc in scenarios:
        simulate_nominal(design, sc, controller=RecordingController(ctrl, sc.name, ticks))
        ctrl.solver.reset()
    return ticks


def dart_ticks(design: Design, solver: str) -> list:
    """(tag, t, parameters) of every tick of a short full-body walk of the design in DART (its
    robot's; the initial double support and `DART_STEPS` steps, no push), the MPC on the Python
    step of `solver`: the inputs the controller meets on the robot."""
    from ..sim.fullbody import run_fullbody

    w = design.walk
    duration = min(design.duration, float(w.t_init) + DART_STEPS * float(w.t_ds + w.t_ss))
    ticks: list = []

    def make(d: Design, walk):
        return RecordingController(MPCController(d, walk, plugin=solver), DART_TAG, ticks)

    run_fullbody(design, Scenario.from_dict({"name": DART_TAG, "duration": duration}),
                 controller=make)
    return ticks


def cold_solve(step, inp):
    """A solve of the parameters with nothing kept from earlier solves."""
    step.reset()
    return step.solve(*inp)


def has_active_row(inp, P: np.ndarray, rows_per_sample: int) -> bool:
    """Whether the plan P (M, 2) has a ZMP row of the parameters within ACTIVE_TOL of a bound."""
    _, _, _, a, lb, ub = inp
    v = np.einsum("kj,kj->k", a, np.repeat(P, rows_per_sample, axis=0))
    return bool(np.any(np.minimum(np.abs(v - lb), np.abs(v - ub)) < ACTIVE_TOL))


def _evenly(idx: list, n: int) -> list:
    """n of the indices, evenly spread (the first and the last included)."""
    return list(np.array(idx)[np.linspace(0, len(idx) - 1, n).astype(int)])


def select_real(ticks: list, step, n_real: int, rng) -> list[int]:
    """Indices of the real ticks to keep, sorted; an index repeated means a jittered copy.

    Interesting ticks (non-ok, active row) fill up to 3/4 of n_real, plain ones the rest; runs
    too short for n_real get random repeats.
    """
    R = step.problem.R
    sols = [cold_solve(step, inp) for _, _, inp in ticks]
    return spread(len(ticks), [i for i, ((_, _, inp), s) in enumerate(zip(ticks, sols))
                               if s.status != Status.OK or has_active_row(inp, s.P, R)],
                  n_real, rng)


def spread(n_ticks: int, interesting: list[int], n_real: int, rng) -> list[int]:
    """n_real of n_ticks indices, sorted: the interesting ones up to 3/4 of n_real (evenly
    spread), plain ones the rest; runs too short for n_real get random repeats."""
    keep = list(interesting)
    kept = set(keep)
    rest = [i for i in range(n_ticks) if i not in kept]
    if len(keep) > n_real * 3 // 4:  # keep room for plain ticks
        keep = _evenly(keep, n_real * 3 // 4)
    need = max(n_real - len(keep), 0)
    if rest and need:
        keep += _evenly(rest, min(need, len(rest)))
    keep = sorted({int(i) for i in keep})
    while len(keep) < n_real:  # short runs: repeat ticks with tiny CP perturbations
        keep.append(int(rng.integers(n_ticks)))
    return keep


def real_inputs(ticks: list, keep: list[int], rng) -> tuple[list, list[str]]:
    """The parameters and tags of the kept ticks (repeats with the CP jittered by 1 mm)."""
    inputs, tags, seen = [], [], set()
    for i in keep:
        tag, t, inp = ticks[i]
        if i in seen:
            inp = (inp[0] + rng.normal(0, 1e-3, 2),) + tuple(inp[1:])
            tag = tag + "+jitter"
        seen.add(i)
        inputs.append(inp)
        tags.append(f"{tag}@{t:.3f}")
    return inputs, tags


def _cross(lb: float, ub: float) -> tuple[float, float]:
    """The bounds of a row crossed by 2 cm beyond each of its finite bounds: a two-sided row
    swapped (lb' = ub + 2 cm, ub' = lb - 2 cm), a one-sided row (the other bound at
    `INACTIVE`, the hull rows) about its finite bound b (b + 2 cm, b - 2 cm): swapping that
    one would cross it by 1e6 m, a QP whose slack cost (~1e16) leaves P undetermined at the
    micrometre."""
    if lb <= -INACTIVE:
        lb = ub
    elif ub >= INACTIVE:
        ub = lb
    return ub + 0.02, lb - 0.02


def synthetic_inputs(ticks: list, n_soft: int, n_nan: int, n_rows: int,
                     rng) -> tuple[list, list[str]]:
    """Random real ticks with one row's bounds crossed by 2 cm (`_cross`; a row of the
    polygon: not a padding row without coefficients or bounds), then ticks with a NaN CP."""
    inputs, tags = [], []
    for _ in range(n_soft):
        tag, t, inp = ticks[int(rng.integers(len(ticks)))]
        xi, pp, xr, a, lb, ub = (np.array(x, float, copy=True) for x in inp)
        rows = [r for r in range(n_rows) if np.any(a[r] != 0)
                and (lb[r] > -INACTIVE or ub[r] < INACTIVE)]
        r = rows[int(rng.integers(len(rows)))]
        lb[r], ub[r] = _cross(lb[r], ub[r])
        inputs.append((xi, pp, xr, a, lb, ub))
        tags.append(f"crossed_row{r}:{tag}@{t:.3f}")
    for _ in range(n_nan):
        tag, t, inp = ticks[int(rng.integers(len(ticks)))]
        xi = np.array([np.nan, inp[0][1]])
        inputs.append((xi,) + tuple(np.array(x, float) for x in inp[1:]))
        tags.append(f"nan_cp:{tag}@{t:.3f}")
    return inputs, tags


def _same(a, b, atol: float) -> bool:
    return a.status == b.status and np.allclose(a.P, b.P, rtol=0, atol=atol, equal_nan=True)


#: the inputs moved by +-ROUNDOFF_SHIFT in `is_reliable`: the CP (0) and the ZMP rows' lower (4)
#: and upper (5) bounds, where the C's and numpy's rounding differ
ROUNDOFF_FIELDS, ROUNDOFF_SHIFT = (0, 4, 5), 1e-12


def is_reliable(step, check, inp, sol) -> bool:
    """Whether a solution of a non-daqp plugin is a reference to test C against at 1e-9: the
    daqp step agrees, and so do solves of the CP and of the ZMP bounds moved by +-1e-12.

    qrqp can stop at a non-optimal point on degenerate (crossed) QPs and cycles on some soft
    ones: whether it converges can flip under round-off (1e-14 in g). Moving the CP alone
    missed soft vectors whose outcome flips with 1e-12 m on the bounds (casadi 3.8: a
    crossed-row vector 5.7 cm off in C).
    """
    if not _same(cold_solve(check, inp), sol, 1e-6):
        return False
    for j in ROUNDOFF_FIELDS:
        for eps in (ROUNDOFF_SHIFT, -ROUNDOFF_SHIFT):
            moved = list(inp)
            moved[j] = np.asarray(inp[j], float) + eps
            if not _same(cold_solve(step, tuple(moved)), sol, 1e-9):
                return False
    return True


def reference_solutions(design: Design, step, plugin: str, inputs: list) -> tuple[list, list]:
    """The cold Python solution of every input, and the indices dropped as unreliable."""
    check = None
    if plugin != CHECK_PLUGIN:
        check = MPCController(design, plugin=CHECK_PLUGIN).solver
    sols, dropped = [], []
    for k, inp in enumerate(inputs):
        s = cold_solve(step, inp)
        if check is not None and not is_reliable(step, check, inp, s):
            dropped.append(k)
            continue
        sols.append(s)
    return sols, dropped


def collect_vectors(design: Design, n_vectors: int = 1000, solver: str | None = None,
                    scenarios: list[Scenario] | None = None, seed: int = 0) -> dict:
    """At least n_vectors QP inputs from closed-loop runs with the cold Python solution.

    Returns the stacked fields of `field_shapes` plus ``tags``, ``n_active``, ``dropped_unreliable``
    (inputs left out for want of a reliable reference, see `is_reliable`; their tags in
    ``dropped_tags``) and the sizes ``M``, ``Np``, ``NR``.
    """
    solver = solver or design.mpc.solver
    ctrl = MPCController(design, plugin=solver)
    ticks = record_ticks(design, ctrl, scenarios or default_scenarios(design))
    step, pb = ctrl.solver, ctrl.solver.problem
    rng = np.random.default_rng(seed)
    n_syn_soft = max(2, n_vectors // 50)
    n_syn_nan = max(2, n_vectors // 200)
    n_real = max(n_vectors - n_syn_soft - n_syn_nan, 1)
    dart: list = []
    if design.robot.get("model"):
        dart = dart_ticks(design, solver)
        n_dart = min(len(dart), max(8, n_vectors // 5))
        n_real = max(n_real - n_dart, 1)
        keep = spread(len(dart), [], n_dart, rng) if dart else []
    if solver != CHECK_PLUGIN:
        n_real += max(5, n_vectors // 50)  # room for the references dropped below
    inputs, tags = real_inputs(ticks, select_real(ticks, step, n_real, rng), rng)
    if dart:
        d_inputs, d_tags = real_inputs(dart, keep, rng)
        inputs, tags = inputs + d_inputs, tags + d_tags
    syn, syn_tags = synthetic_inputs(ticks, n_syn_soft, n_syn_nan, pb.n_rows, rng)
    inputs, tags = inputs + syn, tags + syn_tags
    sols, dropped = reference_solutions(design, step, solver, inputs)
    gone, all_tags = set(dropped), tags
    inputs = [x for k, x in enumerate(inputs) if k not in gone]
    tags = [x for k, x in enumerate(tags) if k not in gone]
    out = {name: np.array([x[j] for x in inputs]) for j, name in enumerate(PARAM_NAMES)}
    return {**out, "P": np.array([s.P for s in sols]),
            "status": np.array([int(s.status) for s in sols], int), "tags": tags,
            "n_active": sum(has_active_row(inp, s.P, pb.R) for inp, s in zip(inputs, sols)),
            "dropped_unreliable": len(dropped), "dropped_tags": [all_tags[k] for k in dropped],
            "n_dart": sum(t.startswith(DART_TAG + "@") for t in tags),
            "M": pb.M, "Np": pb.Np, "NR": pb.n_rows}


# --- file format -----------------------------------------------------------------------------
def write_vectors(path: Path, v: dict) -> None:
    """The vectors as ``vectors.h`` reads them (`FORMAT`): magic, (n, M, Np, NR) int32, one
    float64 record per vector (the fields of `field_shapes` flattened, status as a double)."""
    FORMAT.write(path, v)


def read_vectors(path: Path) -> dict:
    """The vectors of a file written by `write_vectors` (status as int)."""
    return FORMAT.read(path)
