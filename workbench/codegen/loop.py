"""The compiled MPC step inside the simulation loops (the design key ``mpc.backend``).

A **loop build** compiles only what a loop needs: the package's step sources (`emit`) and
``cpmpc_loop.c`` (a whole tick in C: CP reference, support rows, step) into one shared library;
no test vectors, no ``make test``. The package path (`generate_package`) stays the one that
verifies C against Python on its vectors; the loop path is held to the Python path by the tests
(whole walks within 1e-9 m).

Builds are cached (`cache.BuildCache`) under the hash of everything the C depends on: the QP
(the schedule with its weights, omega, rows per sample, terminal option, slack weight, plugin and
its options), the longest walk the C reference takes, the CasADi version, the compiler and the
source of the code generator itself. The walk, its timing and its support rows are data passed
at run time, so designs that differ only in their walk, pushes or simulation settings share one
build.

``mpc.backend``: ``"python"`` is the CasADi path; ``"c"`` the compiled one; ``"auto"`` (the
default) takes C when a compiler is there, the plugin generates C, and the build is cached or
costs less than the Python MPC time it saves over the walks that share it (`choose`). Without a
compiler, ``"c"`` and ``"auto"`` run the Python step and say so in the ``mpc_backend_reason``
column.
"""

from __future__ import annotations

import ctypes
import functools
import hashlib
import json
import shutil
import subprocess
import time
from dataclasses import dataclass
from pathlib import Path

import casadi as ca
import numpy as np

from ..config import Design
from ..errors import SpecError
from ..model.reference import CPReference
from ..model.walk import Walk
from ..mpc import CODEGEN_PLUGINS, MPCController, Plan, Status
from .build import build_shared
from .cache import BuildCache, Entry, stable_key
from .checks import GENERATOR, MARKER, BuildError, compiler
from .emit import TEMPLATES, write_sources

LOOP_SOURCE = "cpmpc_loop.c"
LIBRARY = "libcpmpc_loop.so"
#: longest walk the C reference of a loop build holds (steps): the package's
#: CPMPC_REF_MAX_SEGMENTS = max(256, n_steps + 2); longer walks get a build of their own
REF_STEPS = 254
#: estimates of the auto choice [us per MPC tick, s per build] (this machine class; `choose`)
PY_TICK_US, PY_TICK_US_PER_VAR, C_TICK_US, BUILD_S = 150.0, 5.0, 25.0, 3.0
_CODE = [Path(__file__).parent, Path(__file__).parents[1] / "mpc"]


@functools.lru_cache(maxsize=1)
def _code_fingerprint() -> str:
    """SHA-256 of the code generator's own source and templates (a change rebuilds)."""
    h = hashlib.sha256()
    for root in _CODE:
        for p in sorted(root.rglob("*")):
            if p.is_file() and p.suffix in (".py", ".c", ".h", ".in"):
                h.update(p.relative_to(root).as_posix().encode())
                h.update(p.read_bytes())
    return h.hexdigest()


def _compiler_id() -> str:
    return _compiler_version(compiler())


@functools.lru_cache(maxsize=8)
def _compiler_version(cc: str) -> str:
    try:
        out = subprocess.run(cc.split() + ["--version"], capture_output=True, text=True,
                             timeout=30, check=False).stdout
    except OSError as e:
        raise BuildError(f"C compiler {cc!r}: {e}") from None
    return f"{cc}: {(out.splitlines() or ['?'])[0]}"


def ref_steps(walk: Walk) -> int:
    """Steps the C reference of the loop build of this walk must hold."""
    return max(REF_STEPS, walk.n_steps)


def loop_key(design: Design, walk: Walk | None = None) -> dict:
    """Everything the loop build's C depends on (its hash is the cache key)."""
    m = design.mpc
    walk = walk or design.make_walk()
    return {"generator": GENERATOR, "format": 1,
            "rows": design.schedule.to_dict()["rows"], "omega": repr(design.omega),
            "rows_per_sample": m.rows_per_sample, "terminal": m.terminal,
            "slack_weight": repr(float(m.slack_weight)), "plugin": m.solver,
            "options": m.solver_options, "ref_steps": ref_steps(walk),
            "casadi": ca.__version__, "compiler": _compiler_id(), "code": _code_fingerprint()}


def _build(design: Design, walk: Walk, tmp: Path) -> dict:
    """Write the step sources and the loop tick into a scratch directory, compile them into
    ``tmp/LIBRARY`` and drop the sources."""
    src = tmp / "src"
    src.mkdir()
    info = write_sources(MPCController(design, walk), src)  # REF_MAX_SEGMENTS: ref_steps + 2
    (src / LOOP_SOURCE).write_text((TEMPLATES / LOOP_SOURCE).read_text())
    (src / MARKER).write_text(json.dumps({"generator": GENERATOR, "solver": design.mpc.solver}))
    build_shared(src, tmp / LIBRARY, extra_sources=(LOOP_SOURCE,))
    shutil.rmtree(src)
    return {"design": design.name, "sizes": info}


@dataclass(frozen=True)
class Choice:
    """The backend a design's MPC runs on, and why (the ``mpc_backend_reason`` column)."""

    backend: str
    reason: str


def _c_blocker(design: Design) -> tuple[str, bool] | None:
    """Why this design's MPC cannot run compiled here (and whether it is only the missing
    compiler), or None."""
    m = design.mpc
    if m.solver not in CODEGEN_PLUGINS:
        return f"plugin {m.solver} generates no C (only {', '.join(CODEGEN_PLUGINS)})", False
    if m.solver == "daqp" and m.solver_options:
        return "daqp's C step takes no solver options", False
    try:
        compiler()
    except BuildError as e:
        return str(e), True
    return None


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
    cache = cache or BuildCache()
    if cache.lookup(cache_key(design)) is not None:
        return Choice("c", "auto: the build is cached")
    ticks = (duration or design.duration) / m.solve_period
    saved = n_walks * ticks * (python_tick_us(design) - C_TICK_US) * 1e-6
    if saved > BUILD_S:
        return Choice("c", f"auto: ~{saved:.1f} s of Python MPC saved for a ~{BUILD_S:g} s build")
    return Choice("python", f"auto: a ~{BUILD_S:g} s build would save only ~{saved:.1f} s")


def cache_key(design: Design, walk: Walk | None = None) -> str:
    return stable_key(loop_key(design, walk))


def build_loop(design: Design, walk: Walk | None = None, cache: BuildCache | None = None
               ) -> Entry:
    """The cached loop build of a design's QP (built now if missing or broken)."""
    walk = walk or design.make_walk()
    cache = cache or BuildCache()
    key = loop_key(design, walk)
    return cache.get(stable_key(key), lambda tmp: _build(design, walk, tmp),
                     meta={"what": "loop build", "key_data": key})


# --- the library and the controller ---------------------------------------------------------
class _Walk(ctypes.Structure):
    _fields_ = [("n_steps", ctypes.c_int), ("feet", ctypes.c_void_p), ("t_init", ctypes.c_double),
                ("t_ds", ctypes.c_double), ("t_ss", ctypes.c_double), ("preview", ctypes.c_int)]


class _Supports(ctypes.Structure):
    _fields_ = [("n_phases", ctypes.c_int), ("t_start", ctypes.c_void_p), ("a", ctypes.c_void_p),
                ("lb", ctypes.c_void_p), ("ub", ctypes.c_void_p)]


class LoopLibrary:
    """ctypes view of a loop build (one per process and build: the C step has static state)."""

    def __init__(self, path: Path):
        self.path = Path(path)
        self.lib = lib = ctypes.CDLL(str(self.path / LIBRARY))
        vp, c_int, c_double = ctypes.c_void_p, ctypes.c_int, ctypes.c_double
        lib.cpmpc_loop_tick.argtypes = [vp, vp, c_double, vp, vp, vp, vp]
        lib.cpmpc_loop_tick.restype = c_int
        lib.cpmpc_loop_inputs.argtypes = [vp, vp, c_double, vp, vp, vp, vp]
        lib.cpmpc_loop_inputs.restype = c_int
        lib.cpmpc_last_n_qp.restype = c_int
        sizes = (ctypes.c_int * 4)()
        lib.cpmpc_loop_sizes(sizes)
        self.M, self.Np, self.R, self.max_steps = (int(v) for v in sizes)
        lib.cpmpc_init()


class CompiledLoopController:
    """A `workbench.mpc.Controller` whose whole tick (reference, rows, step) runs in C.

    Args:
        design: the design (its QP must be the one the library was built for).
        walk: its walk (default ``design.make_walk()``).
        lib: a `LoopLibrary` (default: the cached loop build, built now if missing).
    """

    def __init__(self, design: Design, walk: Walk | None = None, lib: LoopLibrary | None = None,
                 cache: BuildCache | None = None):
        self.design = design
        self.walk = walk or design.make_walk()
        self.build = None
        if lib is None:
            self.build = build_loop(design, self.walk, cache)
            lib = LoopLibrary(self.build.path)
        sched, m = design.schedule, design.mpc
        if (lib.M, lib.Np, lib.R) != (sched.n_vars_per_axis, sched.n_pred, m.rows_per_sample):
            raise ValueError("the loop library was built for another QP")
        if self.walk.n_steps > lib.max_steps:
            raise ValueError(f"the loop library previews at most {lib.max_steps} steps")
        self.lib = lib
        self.reference = CPReference(self.walk, design.omega, m.preview)
        self.t_control = sched.control_starts()
        self._set_walk(m.ds_polygon, m.preview)
        self._xi, self._pp = np.zeros(2), np.zeros(2)
        self._p, self._P = np.zeros(2), np.zeros((lib.M, 2))
        self._addr = [a.ctypes.data for a in (self._xi, self._pp, self._p, self._P)]

    def _set_walk(self, mode: str, preview) -> None:
        w = self.walk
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
        st = self.lib.lib.cpmpc_loop_tick(self._wp, self._sp, t, *self._addr)
        dt = time.perf_counter() - t0
        if st < 0:
            raise RuntimeError("the C reference cannot hold this walk")
        return Plan(float(t), self._p.copy(), self._P.copy(), t + self.t_control, Status(st), dt,
                    int(self.lib.lib.cpmpc_last_n_qp()))

    def qp_inputs(self, t: float, xi, p_prev) -> tuple:
        """The step's inputs as the C tick computes them (as `HorizonInputs` returns them)."""
        lib = self.lib
        xi_ref, con_a = np.zeros((lib.Np, 2)), np.zeros((lib.M * lib.R, 2))
        lb, ub = np.zeros(lib.M * lib.R), np.zeros(lib.M * lib.R)
        if lib.lib.cpmpc_loop_inputs(self._wp, self._sp, t, *(x.ctypes.data for x in (
                xi_ref, con_a, lb, ub))) != 0:
            raise RuntimeError("the C reference cannot hold this walk")
        return np.asarray(xi, float), np.asarray(p_prev, float), xi_ref, con_a, lb, ub


def controller_factory(cache: BuildCache | None = None):
    """``(design, walk) -> CompiledLoopController``: the form the full-body run takes."""
    def make(design: Design, walk: Walk) -> CompiledLoopController:
        return CompiledLoopController(design, walk, cache=cache)
    return make
