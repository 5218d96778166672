"""The compiled MPC step inside the simulation loops (the design key ``mpc.backend``).

``mpc.backend``: ``"python"`` is the CasADi path; ``"c"`` the compiled one; ``"auto"`` (the
default) takes C when a compiler is there, the plugin generates C, and the build is cached or
costs less than the Python MPC time it saves over the walks that share it (`choose`; the study
runner counts the walks that share a build: `build_group`). Without a compiler, ``"c"`` and
``"auto"`` run the Python step and say so in the ``mpc_backend_reason`` column.

`CompiledLoopController` is a `workbench.mpc.Controller` whose whole tick (the CP reference
over the horizon, the support rows of each control sample, the step with its fallback chain)
is one call into a shared build (`loop_build`: a sized build for daqp, a build of its QP
shape for the other plugins), with the design's numbers (with daqp its sizes too), the walk
and its phase table passed as data.

A design that adapts its steps (``mpc.adapt = "location"`` or ``"location_timing"`` with
``mpc.nlp_solver = "gauss_newton"``, daqp) runs compiled as an `AdaptiveController` whose step
is the C step of its package (`compiled_adaptive`: the build `loop_build.build_adapt`; the
location QP and its fallback chain, with timing the Gauss-Newton QPs too); its parameters stay
the Python `AdaptInputs` (and `TimingNLP.tick`). `compiled_controller` is either, by design.
"""

from __future__ import annotations

import ctypes
import itertools
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..config import Design
from ..errors import SpecError
from ..model.walk import Walk
from ..mpc import HorizonInputs, Plan, Status
from .cache import BuildCache
from .checks import (
    BuildError,
    check_adapt,
    check_adapt_solver,
    check_solver,
    check_solver_options,
    compiler,
)
from .loop_build import (
    ADAPT_LIBRARY,
    LIBRARY,
    adapt_cached,
    build_adapt,
    build_loop,
    library_cached,
    sized_maxima,
)

#: estimates of the auto choice [us per MPC tick, s per build] (this machine class; `choose`)
PY_TICK_US, PY_TICK_US_PER_VAR, C_TICK_US, BUILD_S = 150.0, 12.0, 25.0, 0.9
#: the same for the adapting designs: the Python solve time a tick saves on the C step [us]
#: (the inputs stay Python) and the build of the package's sources [s]
ADAPT_SAVED_US = {"location": 400.0, "location_timing": 1700.0}
ADAPT_BUILD_S = {"location": 6.0, "location_timing": 25.0}


@dataclass(frozen=True)
class Choice:
    """The backend a design's MPC runs on, and why (the ``mpc_backend_reason`` column)."""

    backend: str
    reason: str


def _c_blocker(design: Design) -> tuple[str, bool] | None:
    """Why this design's MPC cannot run compiled here (and whether it is only the missing
    compiler), or None: the package's own checks of plugin, options and compiler."""
    m = design.mpc
    try:
        check_solver(m.solver, design.source, "mpc.solver")
        check_solver_options(design, m.solver)
        if m.adapt != "none":
            check_adapt(m.adapt, design.source, m.nlp_solver)
            check_adapt_solver(m.adapt, m.solver, design.source, "mpc.solver")
    except SpecError as e:
        return str(e), False
    try:
        compiler()
    except BuildError as e:
        return str(e), True
    return None


def build_group(qp_shape: tuple) -> tuple:
    """What designs of this `Design.qp_shape` share one compiled loop build with: daqp designs
    every design of the same maxima and rows per sample (a sized build, `loop_build`), the
    other plugins the designs of their shape."""
    m, n_pred, rows, _hard, solver, options = qp_shape
    if solver == "daqp":
        return ("sized", *sized_maxima(m, n_pred), rows, options)
    return ("shape", *qp_shape)


def python_tick_us(design: Design) -> float:
    """Estimated Python MPC time per tick [us] (inputs, QP, checks), from its variables."""
    return PY_TICK_US + PY_TICK_US_PER_VAR * design.schedule.n_vars


def choose(design: Design, n_walks: int = 1, cache: BuildCache | None = None,
           duration: float | None = None) -> Choice:
    """The backend of a design's MPC (see the module docstring).

    n_walks: walks in this run that share the design's build (the study runner counts them);
    duration: simulated time of each [s] (default the design's).
    """
    m = design.mpc
    if m.backend == "python":
        return Choice("python", "mpc.backend = python")
    blocker = _c_blocker(design)
    if blocker is not None:
        why, no_compiler = blocker
        if m.backend == "c" and not no_compiler:
            raise SpecError(design.source, "mpc.backend", "a design whose MPC can be compiled "
                            f"for mpc.backend = c ({why})", m.backend)
        return Choice("python", f"{why}: the Python MPC runs instead")
    if m.backend == "c":
        return Choice("c", "mpc.backend = c")
    adapt = m.adapt != "none"
    if adapt_cached(design, cache) if adapt else library_cached(design, cache=cache):
        return Choice("c", "auto: the build is cached")
    ticks = (duration or design.duration) / m.solve_period
    per_tick = ADAPT_SAVED_US[m.adapt] if adapt else python_tick_us(design) - C_TICK_US
    saved = n_walks * ticks * per_tick * 1e-6
    build_s = ADAPT_BUILD_S[m.adapt] if adapt else BUILD_S
    if saved > build_s:
        return Choice("c", f"auto: ~{saved:.1f} s of Python MPC saved for a ~{build_s:g} s build")
    return Choice("python", f"auto: a ~{build_s:g} s build would save only ~{saved:.1f} s")


# --- the library and the controller ---------------------------------------------------------
class _Walk(ctypes.Structure):
    _fields_ = [("n_steps", ctypes.c_int), ("feet", ctypes.c_void_p), ("t_init", ctypes.c_double),
                ("t_ds", ctypes.c_double), ("t_ss", ctypes.c_double), ("preview", ctypes.c_int)]


class _Supports(ctypes.Structure):
    _fields_ = [("n_phases", ctypes.c_int), ("t_start", ctypes.c_void_p), ("a", ctypes.c_void_p),
                ("lb", ctypes.c_void_p), ("ub", ctypes.c_void_p)]


class _Design(ctypes.Structure):
    """``cpmpc_rt_design`` (cpmpc_rt.h): pointers into the numbers' arrays."""

    _fields_ = [("generation", ctypes.c_long), ("h_dense", ctypes.c_void_p),
                ("h_nz", ctypes.c_void_p),
                ("hs_nz", ctypes.c_void_p), ("hinv", ctypes.c_void_p),
                ("control_starts", ctypes.c_void_p), ("pred_times", ctypes.c_void_p),
                ("omega", ctypes.c_double), ("slack_weight", ctypes.c_double),
                ("n_out", ctypes.c_int), ("n_flat", ctypes.c_int), ("j_rowptr", ctypes.c_void_p),
                ("j_col", ctypes.c_void_p), ("j_val", ctypes.c_void_p), ("j_c", ctypes.c_void_p),
                ("m", ctypes.c_int), ("np", ctypes.c_int), ("r", ctypes.c_int),
                ("nterm", ctypes.c_int), ("a_nnz", ctypes.c_int), ("as_nnz", ctypes.c_int),
                ("a_colind", ctypes.c_void_p), ("a_row", ctypes.c_void_p)]


#: the statuses by code (an enum call per tick costs more than the tuple lookup)
_STATUS = tuple(sorted(Status, key=int))
#: the negative codes of cpmpc_loop_tick / cpmpc_loop_inputs
_LOOP_ERRORS = {-1: "the C reference cannot hold this walk",
                -2: "the design's numbers do not fit the loop library (sizes past its maxima)"}
_LIBRARIES: dict[Path, LoopLibrary] = {}
#: a new number for every controller's numbers: the C side sets its solver up again when the
#: design in use changes, and a freed controller's address can be the next one's
_GENERATIONS = itertools.count()


class LoopLibrary:
    """ctypes view of a sized or shape build: one per process (`load`), whatever the designs
    using it."""

    def __init__(self, path: Path):
        self.path = Path(path)
        self.lib = lib = ctypes.CDLL(str(self.path / LIBRARY))
        vp, c_int, c_double = ctypes.c_void_p, ctypes.c_int, ctypes.c_double
        lib.cpmpc_loop_tick.argtypes = [vp, vp, vp, c_double, vp, vp, vp, vp]
        lib.cpmpc_loop_tick.restype = c_int
        lib.cpmpc_loop_inputs.argtypes = [vp, vp, vp, c_double, vp, vp, vp, vp]
        lib.cpmpc_loop_inputs.restype = c_int
        lib.cpmpc_last_n_qp.restype = c_int
        sizes = (ctypes.c_int * 5)()
        lib.cpmpc_loop_sizes(sizes)
        # M, Np, R: the one shape of a shape build, the maxima of a sized one
        self.M, self.Np, self.R, self.max_steps, sized = (int(v) for v in sizes)
        self.sized = bool(sized)

    def fits(self, m: int, n_pred: int, r: int) -> bool:
        """Whether a QP of these sizes runs on this library."""
        if self.sized:
            return m <= self.M and n_pred <= self.Np and r == self.R
        return (m, n_pred, r) == (self.M, self.Np, self.R)

    @classmethod
    def load(cls, path: Path) -> LoopLibrary:
        path = Path(path).resolve()
        if path not in _LIBRARIES:
            _LIBRARIES[path] = cls(path)
        return _LIBRARIES[path]


class CompiledLoopController:
    """A `workbench.mpc.Controller` whose whole tick (reference, rows, step) runs in C.

    Args:
        design: the design.
        walk: its walk (default ``design.make_walk()``).
        cache: the build cache (default `BuildCache()`); a missing build is made now, and
            ``build_s`` says how long that took [s].
    """

    def __init__(self, design: Design, walk: Walk | None = None,
                 cache: BuildCache | None = None):
        self.design = design
        self.walk = walk or design.make_walk()
        build = build_loop(design, self.walk, cache)
        self.build_s = build.build_s
        lib = LoopLibrary.load(build.library_dir)
        sched, m = design.schedule, design.mpc
        if not lib.fits(sched.n_vars_per_axis, sched.n_pred, m.rows_per_sample):
            raise ValueError("the loop library was built for another QP shape (or smaller "
                             "maxima)")
        self.lib = lib
        inputs = HorizonInputs(design, self.walk)  # the reference and times the Python path has
        self.reference, self.t_control = inputs.reference, inputs.t_control
        self._set_design(build.numbers)
        self._set_walk(m.ds_polygon, m.preview)
        self._xi, self._pp = np.zeros(2), np.zeros(2)
        self._sizes = (sched.n_vars_per_axis, sched.n_pred, m.rows_per_sample)
        self._p, self._P = np.zeros(2), np.zeros((sched.n_vars_per_axis, 2))
        self._addr = [a.ctypes.data for a in (self._xi, self._pp, self._p, self._P)]
        self._tick, self._n_qp = lib.lib.cpmpc_loop_tick, lib.lib.cpmpc_last_n_qp

    def _set_design(self, numbers: dict) -> None:
        kind = {"j_rowptr": np.int32, "j_col": np.int32, "a_colind": np.int64,
                "a_row": np.int64, "sizes": np.int64}
        arr = {k: np.ascontiguousarray(v, dtype=kind.get(k, float)) for k, v in numbers.items()}
        self._numbers = arr
        ptr = {k: v.ctypes.data for k, v in arr.items()}
        self._design = _Design(next(_GENERATIONS), ptr["h_dense"], ptr["h_nz"], ptr["hs_nz"],
                               ptr["hinv"], ptr["control_starts"], ptr["pred_times"],
                               float(numbers["omega"]), float(numbers["slack_weight"]),
                               len(arr["j_c"]),
                               int(numbers["n_flat"]), ptr["j_rowptr"], ptr["j_col"],
                               ptr["j_val"], ptr["j_c"], *(int(v) for v in arr["sizes"]),
                               ptr["a_colind"], ptr["a_row"])
        self._dp = ctypes.addressof(self._design)

    def _set_walk(self, mode: str, preview) -> None:
        w = self.walk
        if w.n_steps > self.lib.max_steps:
            raise ValueError(f"the loop library previews at most {self.lib.max_steps} steps")
        self._feet = np.ascontiguousarray([f.center for f in w.footprints], dtype=float).ravel()
        self._walk = _Walk(w.n_steps, self._feet.ctypes.data, w.t_init, w.t_ds, w.t_ss,
                           0 if preview == "all" else int(preview))
        starts, a, lb, ub = w.support_table(mode)
        self._table = [np.ascontiguousarray(x, dtype=float) for x in (starts, a, lb, ub)]
        self._sup = _Supports(len(starts), *(x.ctypes.data for x in self._table))
        self._wp, self._sp = ctypes.addressof(self._walk), ctypes.addressof(self._sup)

    def step(self, t: float, xi, p_prev) -> Plan:
        """Solve at time t [s] from the measured CP xi (2,) and the last applied ZMP p_prev."""
        self._xi[:] = xi
        self._pp[:] = p_prev
        t0 = time.perf_counter()
        st = self._tick(self._dp, self._wp, self._sp, t, *self._addr)
        dt = time.perf_counter() - t0
        if st < 0:
            raise RuntimeError(_LOOP_ERRORS.get(st, f"cpmpc_loop_tick returned {st}"))
        return Plan(float(t), self._p.copy(), self._P.copy(), t + self.t_control, _STATUS[st],
                    dt, self._n_qp())

    def qp_inputs(self, t: float, xi, p_prev) -> tuple:
        """The step's inputs as the C tick computes them (as `HorizonInputs` returns them)."""
        m, n_pred, r = self._sizes
        xi_ref, con_a = np.zeros((n_pred, 2)), np.zeros((m * r, 2))
        lb, ub = np.zeros(m * r), np.zeros(m * r)
        st = self.lib.lib.cpmpc_loop_inputs(self._dp, self._wp, self._sp, t, *(
            x.ctypes.data for x in (xi_ref, con_a, lb, ub)))
        if st != 0:
            raise RuntimeError(_LOOP_ERRORS.get(st, f"cpmpc_loop_inputs returned {st}"))
        return np.asarray(xi, float), np.asarray(p_prev, float), xi_ref, con_a, lb, ub


_ADAPT_LIBRARIES: dict = {}


def compiled_adaptive(design: Design, walk: Walk | None = None,
                      cache: BuildCache | None = None):
    """An `AdaptiveController` of an adapting design whose step is compiled (module docstring):
    ``ctrl.compiled`` (location_timing: `CompiledTimingStep`, the whole tick) or ``ctrl.qp``
    (location: `CompiledLocationSolver`); ``build_s`` the time this call spent building [s]."""
    from ..mpc.adapt_controller import AdaptiveController
    from .adapt_library import CompiledAdaptLibrary, CompiledLocationSolver, CompiledTimingStep

    path, build_s = build_adapt(design, cache)
    if path not in _ADAPT_LIBRARIES:  # (one ctypes view a build: its C state is one anyway)
        _ADAPT_LIBRARIES[path] = CompiledAdaptLibrary(path, path / ADAPT_LIBRARY)
    lib = _ADAPT_LIBRARIES[path]
    ctrl = AdaptiveController(design, walk)
    if lib.timed:
        ctrl.compiled = CompiledTimingStep(lib)
    else:
        ctrl.qp = CompiledLocationSolver(lib)
    lib.reset()
    ctrl.build_s = build_s
    return ctrl


def compiled_controller(design: Design, walk: Walk | None = None,
                        cache: BuildCache | None = None):
    """The compiled controller of a design: `compiled_adaptive` for an adapting one, else
    `CompiledLoopController` (both have ``build_s``)."""
    if design.mpc.adapt != "none":
        return compiled_adaptive(design, walk, cache)
    return CompiledLoopController(design, walk, cache=cache)


def controller_factory(cache: BuildCache | None = None):
    """``(design, walk) -> compiled controller`` (`compiled_controller`): the form the
    full-body run takes."""
    def make(design: Design, walk: Walk):
        return compiled_controller(design, walk, cache=cache)
    return make
