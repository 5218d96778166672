"""The compiled step of a location design's package in Python (ctypes): `CompiledAdaptLibrary`,
`verify_adapt_package`, and `CompiledLocationSolver`, a drop-in for the `LocationSolver` of an
`AdaptiveController` (``ctrl.qp = CompiledLocationSolver(lib)``: the QP and its whole
fallback chain then run in C, the parameters stay the Python `AdaptInputs`)."""

from __future__ import annotations

import ctypes
import json
import time
from pathlib import Path

import numpy as np

from ..mpc import Status
from ..mpc.adapt import PARAM_NAMES, AdaptSolution
from .adapt_vectors import (
    TIMING_FALLBACK,
    TIMING_SOLVED,
    field_shapes,
    n_extra,
    read_adapt_vectors,
)
from .checks import MARKER
from .library import SHARED_LIBRARY, ContextCalls, _load, _ptr, max_diff
from .vectors import VECTORS

__all__ = ["CompiledAdaptLibrary", "CompiledLocationSolver", "CompiledTimingStep",
           "SHARED_LIBRARY", "verify_adapt_package"]


class CompiledAdaptLibrary(ContextCalls):
    """ctypes view of a location or location_timing package's compiled step (see
    `build.build_shared`); the sizes from the package's metadata (``sizes``) or its vectors."""

    def __init__(self, pkg: Path, lib: Path | None = None):
        self.pkg = Path(pkg)
        self.meta = json.loads((self.pkg / MARKER).read_text())
        self.adapt = self.meta.get("adapt")
        if self.adapt not in ("location", "location_timing"):
            raise ValueError(f"{pkg}: not a package of a location or location_timing design")
        self.timed = self.adapt == "location_timing"
        self.lib_path, self.lib = _load(self.pkg, lib)
        d = ctypes.POINTER(ctypes.c_double)
        self.lib.cpmpc_adapt_step.argtypes = [d] * 4
        self.lib.cpmpc_adapt_step.restype = ctypes.c_int
        v = ctypes.c_void_p
        self.lib.cpmpc_ctx_adapt_step.argtypes = [v] + [d] * 4
        self.lib.cpmpc_ctx_adapt_step.restype = ctypes.c_int
        self._declare_contexts()
        sz = self.meta.get("sizes")
        if sz is None:
            v = read_adapt_vectors(self.pkg / VECTORS)
            sz = {k: v[k] for k in ("M", "Np", "NR", "K", "NTX") if k in v}
        self.M, self.Np, self.NR, self.K = sz["M"], sz["Np"], sz["NR"], sz["K"]
        self.NTX = sz.get("NTX")
        self._shapes = field_shapes(self.M, self.Np, self.NR, self.K)
        if self.timed:
            self.lib.cpmpc_timing_step.argtypes = [d] * 6
            self.lib.cpmpc_timing_step.restype = ctypes.c_int
            self.lib.cpmpc_timing_last_result.restype = ctypes.c_int
            self.lib.cpmpc_timing_last_iterations.restype = ctypes.c_int
            self.lib.cpmpc_ctx_timing_step.argtypes = [v] + [d] * 6
            self.lib.cpmpc_ctx_timing_step.restype = ctypes.c_int
            self.lib.cpmpc_ctx_timing_last_result.argtypes = [v]
            self.lib.cpmpc_ctx_timing_last_iterations.argtypes = [v]
            self._tin = np.zeros(4 + int(self.NTX))
            self._r = np.zeros(1)
        self.lib.cpmpc_init()

    def pack(self, params, d_lb, d_ub) -> np.ndarray:
        """The ``cpmpc_adapt_input`` of a tick: each parameter column-major, then the box."""
        parts = []
        for name, x in zip((*PARAM_NAMES, "d_lb", "d_ub"), (*params, d_lb, d_ub), strict=True):
            a = np.asarray(x, dtype=np.float64)
            if a.shape != self._shapes[name]:
                raise ValueError(f"{name} must be {self._shapes[name]}, not {a.shape}")
            parts.append(a.ravel(order="F"))
        return np.ascontiguousarray(np.concatenate(parts))

    def step(self, params, d_lb, d_ub, ctx=None) -> tuple[int, np.ndarray, np.ndarray]:
        """(status code, P (M, 2), D (K, 2)) of a tick (the arguments of
        `LocationSolver.solve`) on the context ctx (None: the library's default context)."""
        buf = self.pack(params, d_lb, d_ub)
        p, P, D = np.zeros(2), np.zeros((self.M, 2)), np.zeros((self.K, 2))
        if ctx is None:
            st = self.lib.cpmpc_adapt_step(_ptr(buf), _ptr(p), _ptr(P), _ptr(D))
        else:
            st = self.lib.cpmpc_ctx_adapt_step(ctx, _ptr(buf), _ptr(p), _ptr(P), _ptr(D))
        return int(st), P, D

    def timing_step(self, params, d_lb, d_ub, timing, ctx=None) -> tuple:
        """(status code, P (M, 2), D (K, 2), touchdown from now r (NaN: not moved), timing
        result, Gauss-Newton QPs) of a location_timing tick; ``timing``: (r0, r_lo, r_hi,
        extra) of the tick (`TimingNLP.tick`, the window and the NLP's p after the location
        parameters), None when the touchdown cannot move now."""
        buf = self.pack(params, d_lb, d_ub)
        tin = self._tin
        if timing is None:
            tin[:] = 0.0
        else:
            r0, lo, hi, extra = timing
            tin[0], tin[1], tin[2], tin[3] = 1.0, r0, lo, hi
            tin[4:] = extra
        p, P, D = np.zeros(2), np.zeros((self.M, 2)), np.zeros((self.K, 2))
        if ctx is None:
            st = self.lib.cpmpc_timing_step(_ptr(buf), _ptr(tin), _ptr(p), _ptr(P), _ptr(D),
                                            _ptr(self._r))
            res, its = self.lib.cpmpc_timing_last_result(), self.lib.cpmpc_timing_last_iterations()
        else:
            st = self.lib.cpmpc_ctx_timing_step(ctx, _ptr(buf), _ptr(tin), _ptr(p), _ptr(P),
                                                _ptr(D), _ptr(self._r))
            res = self.lib.cpmpc_ctx_timing_last_result(ctx)
            its = self.lib.cpmpc_ctx_timing_last_iterations(ctx)
        return int(st), P, D, float(self._r[0]), int(res), int(its)

    @property
    def last_n_qp(self) -> int:
        return int(self.lib.cpmpc_last_n_qp())

    @property
    def static_bytes(self) -> int:
        return int(self.lib.cpmpc_static_bytes())


def verify_adapt_package(pkg: Path, lib: CompiledAdaptLibrary | None = None) -> dict:
    """Run every test vector through the loaded library (cold, as the vectors were solved):
    max ZMP and footprint differences, status mismatches (location_timing: the touchdown's
    difference too, and a timing result or QP count that differs is a mismatch)."""
    lib = lib or CompiledAdaptLibrary(pkg)
    v = read_adapt_vectors(Path(pkg) / VECTORS)
    worst_p = worst_d = worst_r = 0.0
    mism = 0
    for i in range(len(v["xi"])):
        lib.reset()
        params = [v[k][i] for k in PARAM_NAMES]
        if lib.timed:
            tim = None if v["t_active"][i] < 0.5 else (v["t_r0"][i], v["t_lo"][i],
                                                       v["t_hi"][i], v["t_extra"][i])
            st, P, D, r, res, its = lib.timing_step(params, v["d_lb"][i], v["d_ub"][i], tim)
            dr, same_r = max_diff(np.array([r]), np.array([v["r"][i]]))
            worst_r = max(worst_r, dr)
            mism += int(res != v["timing"][i] or its != v["iterations"][i] or not same_r)
        else:
            st, P, D = lib.step(params, v["d_lb"][i], v["d_ub"][i])
        dp, same_p = max_diff(P, v["P"][i])
        dd, same_d = max_diff(D, v["D"][i])
        worst_p, worst_d = max(worst_p, dp), max(worst_d, dd)
        mism += int(st != v["status"][i] or not (same_p and same_d))
    out = {"n": len(v["xi"]), "max_zmp_diff_m": worst_p, "max_footprint_diff_m": worst_d,
           "status_mismatches": mism}
    if lib.timed:
        out["max_touchdown_diff_s"] = worst_r
    return out


class CompiledLocationSolver:
    """The compiled C step of a location package with the interface of `LocationSolver`
    (``solve(params, d_lb, d_ub) -> AdaptSolution``, ``reset()``): put it in an
    `AdaptiveController` as ``ctrl.qp``; with ``own_context`` on a context of its own (several
    controllers on one loaded library), else on the library's default context."""

    def __init__(self, lib: CompiledAdaptLibrary, own_context: bool = False):
        self.lib = lib
        self.plugin = f"c/{lib.meta['solver']}"
        self.ctx = lib.new_context() if own_context else None

    def solve(self, params, d_lb, d_ub) -> AdaptSolution:
        t0 = time.perf_counter()
        st, P, D = self.lib.step(params, d_lb, d_ub, self.ctx)
        return AdaptSolution(P, D, Status(st), self.lib.n_qp(self.ctx), time.perf_counter() - t0,
                             plugin_status=self.plugin)

    def reset(self) -> None:
        self.lib.reset(self.ctx)


class CompiledTimingStep:
    """The compiled tick of a location_timing package for an `AdaptiveController`
    (``ctrl.compiled = CompiledTimingStep(lib)``): `solve` takes the tick's location
    parameters and the controller's `TimingNLP.tick`, runs ``cpmpc_timing_step`` and returns
    the `AdaptSolution` the Python tick returns (the Gauss-Newton plan with its touchdown and
    warped control samples, or the location plan at the executed timing; a Gauss-Newton
    fallback counted in the timing's ``fallbacks``); ``own_context`` as for
    `CompiledLocationSolver`."""

    def __init__(self, lib: CompiledAdaptLibrary, own_context: bool = False):
        if not lib.timed:
            raise ValueError(f"{lib.pkg}: not a package of a location_timing design")
        self.lib = lib
        self.plugin = f"c/{lib.meta['solver']}"
        self.ctx = lib.new_context() if own_context else None

    def solve(self, ctrl, t: float, params, d_lb, d_ub, first: int) -> AdaptSolution:
        t0 = time.perf_counter()
        tn = ctrl.timing
        data = tn.tick(ctrl.walk, t, params, d_lb, d_ub, first)
        tim = None
        if data is not None:
            p, lbx, ubx, r0 = data
            tim = (r0, lbx[-1], ubx[-1], p[tn.n_p - n_extra(tn):])
        st, P, D, r, res, its = self.lib.timing_step(params, d_lb, d_ub, tim, self.ctx)
        dt = time.perf_counter() - t0
        if res == TIMING_FALLBACK:
            tn.fallbacks += 1
        if res == TIMING_SOLVED:
            return AdaptSolution(P, D, Status.OK, 1, dt, t_touchdown=t + r, iterations=its,
                                 plugin_status=self.plugin + "/gauss_newton",
                                 t_control=tn.warp(tn.inputs.t_control, data[3], r))
        return AdaptSolution(P, D, Status(st), self.lib.n_qp(self.ctx), dt,
                             plugin_status=self.plugin)

    def reset(self) -> None:
        self.lib.reset(self.ctx)
