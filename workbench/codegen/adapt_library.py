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
from .adapt_vectors import field_shapes, read_adapt_vectors
from .checks import MARKER
from .library import SHARED_LIBRARY, _load, _ptr
from .vectors import VECTORS

__all__ = ["CompiledAdaptLibrary", "CompiledLocationSolver", "SHARED_LIBRARY",
           "verify_adapt_package"]


class CompiledAdaptLibrary:
    """ctypes view of a location package's compiled step (see `build.build_shared`)."""

    def __init__(self, pkg: Path, lib: Path | None = None):
        self.pkg = Path(pkg)
        self.meta = json.loads((self.pkg / MARKER).read_text())
        if self.meta.get("adapt") != "location":
            raise ValueError(f"{pkg}: not a package of a location design")
        self.lib_path, self.lib = _load(self.pkg, lib)
        d = ctypes.POINTER(ctypes.c_double)
        self.lib.cpmpc_adapt_step.argtypes = [d] * 4
        self.lib.cpmpc_adapt_step.restype = ctypes.c_int
        self.lib.cpmpc_last_n_qp.restype = ctypes.c_int
        self.lib.cpmpc_static_bytes.restype = ctypes.c_ulong
        self.lib.cpmpc_reset.restype = None
        v = read_adapt_vectors(self.pkg / VECTORS)
        self.M, self.Np, self.NR, self.K = v["M"], v["Np"], v["NR"], v["K"]
        self._shapes = field_shapes(self.M, self.Np, self.NR, self.K)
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

    def step(self, params, d_lb, d_ub) -> tuple[int, np.ndarray, np.ndarray]:
        """(status code, P (M, 2), D (K, 2)) of a tick (the arguments of
        `LocationSolver.solve`)."""
        buf = self.pack(params, d_lb, d_ub)
        p, P, D = np.zeros(2), np.zeros((self.M, 2)), np.zeros((self.K, 2))
        st = self.lib.cpmpc_adapt_step(_ptr(buf), _ptr(p), _ptr(P), _ptr(D))
        return int(st), P, D

    def reset(self) -> None:
        self.lib.cpmpc_reset()

    @property
    def last_n_qp(self) -> int:
        return int(self.lib.cpmpc_last_n_qp())

    @property
    def static_bytes(self) -> int:
        return int(self.lib.cpmpc_static_bytes())


def _diff(a: np.ndarray, e: np.ndarray) -> tuple[float, bool]:
    """Largest |a - e| (NaN equal to NaN only) and whether the NaNs are in the same places."""
    both = np.isnan(a) & np.isnan(e)
    d = np.where(both, 0.0, np.abs(a - e))
    return float(np.nanmax(d)) if d.size else 0.0, bool(np.all(np.isnan(a) == np.isnan(e)))


def verify_adapt_package(pkg: Path, lib: CompiledAdaptLibrary | None = None) -> dict:
    """Run every test vector through the loaded library (cold, as the vectors were solved):
    max ZMP and footprint differences, status mismatches."""
    lib = lib or CompiledAdaptLibrary(pkg)
    v = read_adapt_vectors(Path(pkg) / VECTORS)
    worst_p = worst_d = 0.0
    mism = 0
    for i in range(len(v["xi"])):
        lib.reset()
        st, P, D = lib.step([v[k][i] for k in PARAM_NAMES], v["d_lb"][i], v["d_ub"][i])
        dp, same_p = _diff(P, v["P"][i])
        dd, same_d = _diff(D, v["D"][i])
        worst_p, worst_d = max(worst_p, dp), max(worst_d, dd)
        mism += int(st != v["status"][i] or not (same_p and same_d))
    return {"n": len(v["xi"]), "max_zmp_diff_m": worst_p, "max_footprint_diff_m": worst_d,
            "status_mismatches": mism}


class CompiledLocationSolver:
    """The compiled C step of a location package with the interface of `LocationSolver`
    (``solve(params, d_lb, d_ub) -> AdaptSolution``, ``reset()``): put it in an
    `AdaptiveController` as ``ctrl.qp``."""

    def __init__(self, lib: CompiledAdaptLibrary):
        self.lib = lib
        self.plugin = f"c/{lib.meta['solver']}"

    def solve(self, params, d_lb, d_ub) -> AdaptSolution:
        t0 = time.perf_counter()
        st, P, D = self.lib.step(params, d_lb, d_ub)
        return AdaptSolution(P, D, Status(st), self.lib.last_n_qp, time.perf_counter() - t0,
                             plugin_status=self.plugin)

    def reset(self) -> None:
        self.lib.reset()
