"""A package's compiled step in Python: ctypes library, verification, step solver, controller.

`CompiledLibrary` loads the shared library `build.build_shared` compiles from the package's
sources; `CompiledStep` is that step as a `workbench.mpc.solvers.StepSolver` (the QP and its
whole fallback chain run in C), and `CompiledController` an `MPCController` around it. It is
passed as ``solver=`` rather than registered as a backend: it needs a built package.
"""

from __future__ import annotations

import ctypes
import json
import re
import shutil
import tempfile
import time
from pathlib import Path

import numpy as np

from ..config import Design
from ..mpc import MPCController, Solution, Status
from ..mpc.problem import PARAM_NAMES
from .build import build_shared
from .checks import MARKER
from .vectors import VECTORS, read_vectors

SHARED_LIBRARY = "libcpmpc.so"


def _ptr(a: np.ndarray):
    return a.ctypes.data_as(ctypes.POINTER(ctypes.c_double))


def ctx_bytes(pkg: Path) -> int:
    """``CPMPC_CTX_BYTES`` of a package's cpmpc.h: the size of one context (``cpmpc_ctx``)."""
    m = re.search(r"^#define CPMPC_CTX_BYTES (\d+)", (Path(pkg) / "cpmpc.h").read_text(),
                  re.MULTILINE)
    if not m:
        raise ValueError(f"{pkg}: cpmpc.h defines no CPMPC_CTX_BYTES (a package of an older "
                         "generator)")
    return int(m.group(1))


def new_context(lib: ctypes.CDLL, nbytes: int) -> ctypes.Array:
    """A context of its own for a loaded package library (``cpmpc_ctx``: nbytes, 8-byte
    aligned, set up by ``cpmpc_ctx_init``). Keep the object alive while it is used; the C
    step's pointers point into it, so it is never copied (ctypes does not move it)."""
    ctx = (ctypes.c_double * (-(-nbytes // 8)))()
    lib.cpmpc_ctx_init(ctx)
    return ctx


def _load(pkg: Path, lib: Path | None) -> tuple[Path, ctypes.CDLL]:
    """The package's shared library: `lib`, or a private build removed once loaded (the
    mapping stays valid)."""
    if lib:
        return Path(lib), ctypes.CDLL(str(lib))
    tmp = Path(tempfile.mkdtemp(prefix="cpmpc_so_"))
    try:
        path = build_shared(pkg, tmp / SHARED_LIBRARY)
        return path, ctypes.CDLL(str(path))
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


class ContextCalls:
    """The calls every compiled step library has, on its default context or on a context of
    its own (`new_context`): the ctypes signatures (`_declare_contexts`), `new_context`,
    `reset`, `n_qp`, `warm_solves`. Subclasses set ``self.pkg`` and ``self.lib``."""

    pkg: Path
    lib: ctypes.CDLL

    def _declare_contexts(self) -> None:
        """The ctypes signatures of the functions below and of the library's bookkeeping."""
        v = ctypes.c_void_p
        self.lib.cpmpc_last_n_qp.restype = ctypes.c_int
        self.lib.cpmpc_static_bytes.restype = ctypes.c_ulong
        self.lib.cpmpc_reset.restype = None
        for name in ("cpmpc_ctx_init", "cpmpc_ctx_reset", "cpmpc_ctx_last_n_qp",
                     "cpmpc_ctx_warm_solves"):
            getattr(self.lib, name).argtypes = [v]
        self.lib.cpmpc_ctx_reset.restype = None
        self.lib.cpmpc_ctx_warm_solves.restype = ctypes.c_ulong
        self.lib.cpmpc_warm_solves.restype = ctypes.c_ulong

    def new_context(self) -> ctypes.Array:
        """A context of its own (`new_context`; the package's ``CPMPC_CTX_BYTES``) for the
        step, `reset` and `n_qp`: a second controller on the same loaded library."""
        return new_context(self.lib, ctx_bytes(self.pkg))

    def reset(self, ctx=None) -> None:
        """Forget the previous tick of ctx (None: the default context)."""
        if ctx is None:
            self.lib.cpmpc_reset()
        else:
            self.lib.cpmpc_ctx_reset(ctx)

    def n_qp(self, ctx=None) -> int:
        """QPs the last step on ctx solved (None: the default context)."""
        return int(self.lib.cpmpc_last_n_qp() if ctx is None else
                   self.lib.cpmpc_ctx_last_n_qp(ctx))

    def warm_solves(self, ctx=None) -> int:
        """Main QPs started warm so far on ctx (None: the default context; daqp, 0 with
        qrqp)."""
        return int(self.lib.cpmpc_warm_solves() if ctx is None else
                   self.lib.cpmpc_ctx_warm_solves(ctx))


class CompiledLibrary(ContextCalls):
    """ctypes view of a package's compiled step (see `build_shared`)."""

    def __init__(self, pkg: Path, lib: Path | None = None):
        self.pkg = Path(pkg)
        self.meta = json.loads((self.pkg / MARKER).read_text())
        self.lib_path, self.lib = _load(self.pkg, lib)
        d = ctypes.POINTER(ctypes.c_double)
        self.lib.cpmpc_step.argtypes = [d] * 8
        self.lib.cpmpc_step.restype = ctypes.c_int
        self.lib.cpmpc_unconstrained.argtypes = [d] * 4
        self.lib.cpmpc_reference.argtypes = [ctypes.c_void_p, ctypes.c_double, d]
        self.lib.cpmpc_ctx_step.argtypes = [ctypes.c_void_p] + [d] * 8
        self.lib.cpmpc_ctx_step.restype = ctypes.c_int
        self._declare_contexts()
        self._walk = ctypes.c_void_p.in_dll(self.lib, "cpmpc_design_walk")
        v = read_vectors(self.pkg / VECTORS)
        self.M, self.Np, self.NR = v["M"], v["Np"], v["NR"]
        self.lib.cpmpc_init()

    def step(self, xi, p_prev, xi_ref, con_a, con_lb, con_ub, ctx=None
             ) -> tuple[int, np.ndarray]:
        """Same arguments as `StepSolver.solve` (numpy, row per point), on the context ctx
        (`new_context`; None: the library's default context); returns (status code, P (M, 2))."""
        args = [np.ascontiguousarray(x, dtype=np.float64) for x in
                (xi, p_prev, xi_ref, con_a, con_lb, con_ub)]
        if args[2].shape != (self.Np, 2) or args[3].shape != (self.NR, 2):
            raise ValueError(f"xi_ref must be ({self.Np}, 2) and con_a ({self.NR}, 2)")
        P = np.zeros((self.M, 2))
        p = np.zeros(2)
        if ctx is None:
            st = self.lib.cpmpc_step(*[_ptr(a) for a in args], _ptr(p), _ptr(P))
        else:
            st = self.lib.cpmpc_ctx_step(ctx, *[_ptr(a) for a in args], _ptr(p), _ptr(P))
        return int(st), P

    def reference(self, t: float) -> np.ndarray:
        """The C CP reference of the design's walk at t + pred_times, (Np, 2) [m]."""
        out = np.zeros((self.Np, 2))
        addr = ctypes.addressof(self._walk)
        if self.lib.cpmpc_reference(addr, float(t), _ptr(out)) != 0:
            raise ValueError("walk too long for the C reference")
        return out

    @property
    def last_n_qp(self) -> int:
        return int(self.lib.cpmpc_last_n_qp())

    @property
    def static_bytes(self) -> int:
        return int(self.lib.cpmpc_static_bytes())


def max_diff(a: np.ndarray, e: np.ndarray) -> tuple[float, bool]:
    """Largest |a - e| of two arrays of one shape (a NaN equal to a NaN only; 0 for empty
    arrays) and whether their NaNs are in the same places: how a compiled result is compared
    with its test vector."""
    both = np.isnan(a) & np.isnan(e)
    d = np.where(both, 0.0, np.abs(a - e))
    return float(np.nanmax(d)) if d.size else 0.0, bool(np.all(np.isnan(a) == np.isnan(e)))


def verify_package(pkg: Path, lib: CompiledLibrary | None = None,
                   indices: list[int] | None = None) -> dict:
    """Run every test vector (or those of ``indices``) through the loaded library: max ZMP
    difference, status mismatches."""
    lib = lib or CompiledLibrary(pkg)
    v = read_vectors(Path(pkg) / VECTORS)
    worst, mism = 0.0, 0
    idx = range(len(v["xi"])) if indices is None else indices
    for i in idx:
        st, P = lib.step(*(v[name][i] for name in PARAM_NAMES))
        d, same_nan = max_diff(P, v["P"][i])
        worst = max(worst, d)
        mism += int(not same_nan) + int(st != v["status"][i])
    return {"n": len(idx), "max_zmp_diff_m": worst, "status_mismatches": mism}


class CompiledStep:
    """The compiled C step of a package as a step solver (`workbench.mpc.solvers.StepSolver`):
    the QP and its whole fallback chain run in C; with ``own_context``, on a context of its own
    (several controllers on one loaded library), else on the library's default context."""

    def __init__(self, lib: CompiledLibrary, own_context: bool = False):
        self.lib = lib
        self.ctx = lib.new_context() if own_context else None

    @property
    def name(self) -> str:
        return f"c/{self.lib.meta['solver']}"

    def solve(self, xi, p_prev, xi_ref, con_a, con_lb, con_ub) -> Solution:
        t0 = time.perf_counter()
        st, P = self.lib.step(xi, p_prev, xi_ref, con_a, con_lb, con_ub, self.ctx)
        return Solution(P, Status(st), self.lib.n_qp(self.ctx), time.perf_counter() - t0)

    def reset(self) -> None:
        """Forget the previous tick: the next main QP starts cold (``cpmpc_reset``; daqp
        warm-starts from the last working set otherwise, with the same plan to rounding)."""
        self.lib.reset(self.ctx)


def CompiledController(design: Design, pkg, lib: CompiledLibrary | None = None,
                       own_context: bool = False) -> MPCController:
    """An `MPCController` whose step is the compiled C step of a package (with its fallback
    chain; ``own_context``: on a context of its own, so that several controllers share one
    loaded library). The CP reference and the support constraints stay the Python ones (the C
    package takes them as inputs)."""
    lib = lib or CompiledLibrary(pkg)
    sched = design.schedule
    if (lib.M, lib.Np, lib.NR) != (sched.n_vars_per_axis, sched.n_pred,
                                   sched.n_vars_per_axis * design.mpc.rows_per_sample):
        raise ValueError("the package was generated for another design")
    return MPCController(design, solver=CompiledStep(lib, own_context))
