"""Trace files of study jobs: the time series a stage saves beside its metrics (``trace.npz``)."""

from __future__ import annotations

import io
import zipfile
import zlib
from pathlib import Path

import numpy as np

#: the artifact name and file of a job's trace
TRACE_ARTIFACT = "trace"
TRACE_FILE = "trace.npz"


#: deflate level of trace files (numpy's savez_compressed: 6, at 1.5x the time, 2.5 % smaller)
TRACE_COMPRESSLEVEL = 1
#: an array whose first `_SAMPLE` bytes deflate to more than this fraction is stored as it is:
#: smooth float series (the CP, the COM, the plans) deflate by 10-25 % at 4 ms per 176 kB,
#: the piecewise constant ones (ZMP, supports) by 90-99 % at a tenth of that. The 11 s walk's
#: trace: 7 ms and 822 kB, against 39 ms and 668 kB with numpy's savez_compressed
STORE_ABOVE = 0.8
_SAMPLE = 1 << 13
#: the entries' time stamp (numpy's own savez writes this one too)
_DATE = (1980, 1, 1, 0, 0, 0)


def _npy(a: np.ndarray) -> bytes:
    buf = io.BytesIO()
    np.lib.format.write_array(buf, a, allow_pickle=False)
    return buf.getvalue()


def save_trace(trace: dict, path: str | Path) -> None:
    """Write the arrays of a trace (name -> array-like) to ``path``: an ``.npz`` (`numpy.load`
    reads it) of one ``NAME.npy`` per array, deflated at `TRACE_COMPRESSLEVEL` unless it does
    not compress (`STORE_ABOVE`)."""
    with zipfile.ZipFile(path, "w", allowZip64=True) as z:
        for k, v in trace.items():
            data = _npy(np.asanyarray(v))
            head = data[:_SAMPLE]
            store = len(zlib.compress(head, TRACE_COMPRESSLEVEL)) > STORE_ABOVE * len(head)
            z.writestr(zipfile.ZipInfo(f"{k}.npy", date_time=_DATE), data,
                       compress_type=zipfile.ZIP_STORED if store else zipfile.ZIP_DEFLATED,
                       compresslevel=None if store else TRACE_COMPRESSLEVEL)


def load_trace(path: str | Path) -> dict:
    """The arrays of a trace file (name -> ndarray); no pickled objects are read."""
    with np.load(path, allow_pickle=False) as z:
        return {k: z[k] for k in z.files}
