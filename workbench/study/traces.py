"""Trace files of study jobs: the time series a stage saves beside its metrics (``trace.npz``)."""

from __future__ import annotations

import zipfile
from pathlib import Path

import numpy as np

#: the artifact name and file of a job's trace
TRACE_ARTIFACT = "trace"
TRACE_FILE = "trace.npz"


#: deflate level of trace files: 1 writes a walk's trace in two thirds of the time of numpy's
#: default (6) and only 2.5 % larger (float series compress little further)
TRACE_COMPRESSLEVEL = 1


def save_trace(trace: dict, path: str | Path) -> None:
    """Write the arrays of a trace (name -> array-like) compressed to ``path``: an ``.npz``
    (`numpy.load` reads it) of one ``NAME.npy`` per array, deflated at
    `TRACE_COMPRESSLEVEL`."""
    with zipfile.ZipFile(path, "w", compression=zipfile.ZIP_DEFLATED,
                         compresslevel=TRACE_COMPRESSLEVEL) as z:
        for k, v in trace.items():
            with z.open(f"{k}.npy", "w", force_zip64=True) as f:
                np.lib.format.write_array(f, np.asanyarray(v), allow_pickle=False)


def load_trace(path: str | Path) -> dict:
    """The arrays of a trace file (name -> ndarray); no pickled objects are read."""
    with np.load(path, allow_pickle=False) as z:
        return {k: z[k] for k in z.files}
