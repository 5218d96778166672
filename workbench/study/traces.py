"""Trace files of study jobs: the time series a stage saves beside its metrics (``trace.npz``)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

#: the artifact name and file of a job's trace
TRACE_ARTIFACT = "trace"
TRACE_FILE = "trace.npz"


def save_trace(trace: dict, path: str | Path) -> None:
    """Write the arrays of a trace (name -> array-like) compressed to ``path``."""
    np.savez_compressed(path, **{k: np.asarray(v) for k, v in trace.items()})


def load_trace(path: str | Path) -> dict:
    """The arrays of a trace file (name -> ndarray); no pickled objects are read."""
    with np.load(path, allow_pickle=False) as z:
        return {k: z[k] for k in z.files}
