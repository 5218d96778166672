"""Outcome of an MPC solve and the tolerances that decide it: one source for Python and C.

The codes are part of the generated C API (``cpmpc_step`` returns them) and of the traces
(``solve_status``); `c_status_defines` writes them into ``cpmpc.h`` and `c_tolerance_defines`
the tolerances into ``cpmpc_config.h``.
"""

from __future__ import annotations

from enum import IntEnum

import numpy as np

#: Largest constraint violation [m] a QP solution may have to be applied (checked after every
#: solve, in Python and in C).
FEAS_TOL = 1e-6
#: Iterations of Dykstra's projection of the held ZMP onto the support (the last fallback).
PROJECTION_ITERS = 200


def holds(v, lo, hi) -> bool:
    """Whether every v lies within [lo - FEAS_TOL, hi + FEAS_TOL] (arrays of one shape, or
    scalars): the check of every solution before it is applied, of rows (A x against its
    bounds) and of variables (x against its box). A NaN anywhere holds nowhere: a NaN row of
    the data (a NaN in con_a, which a solver's ``slack < -tol`` test never adds) is not
    verified, so the plan is not applied. The generated C checks the same way
    (``cpmpc_within`` of ``cpmpc_common.h``)."""
    v = np.asarray(v)
    return bool(np.all((v >= np.asarray(lo) - FEAS_TOL) & (v <= np.asarray(hi) + FEAS_TOL)))


class Status(IntEnum):
    """How the ZMP of a tick was obtained, best first (the fallback chain of `mpc.fallback`)."""

    OK = 0                 #: the QP as designed
    FALLBACK_TERMINAL = 1  #: the QP without its terminal equality
    FALLBACK_SOFT = 2      #: the ZMP rows softened with penalised slack
    FAILED = 3             #: nothing solvable: the previous ZMP projected into the support

    @property
    def label(self) -> str:
        """The lower-case name used in reports and package metadata ("ok", "fallback_soft")."""
        return self.name.lower()

    @property
    def is_fallback(self) -> bool:
        return self in (Status.FALLBACK_TERMINAL, Status.FALLBACK_SOFT)


def c_status_defines() -> list[str]:
    """``#define CPMPC_OK 0`` ... : the status codes of the generated C API (``cpmpc.h``)."""
    return [f"#define CPMPC_{s.name} {int(s)}" for s in Status]


def c_tolerance_defines() -> list[str]:
    """``#define`` lines of the tolerances for the generated ``cpmpc_config.h``."""
    return [f"#define CPMPC_FEAS_TOL {FEAS_TOL!r}",
            f"#define CPMPC_PROJECTION_ITERS {PROJECTION_ITERS}"]
