"""Studies: TOML spec, sweep expansion, executors (local pool, Dask), SQLite results store."""

from workbench.study.executors import DaskExecutor, LocalExecutor, make_executor
from workbench.study.runner import RunSummary, run_study
from workbench.study.spec import Job, Study, load_study, parse_study
from workbench.study.store import Store

__all__ = [
    "DaskExecutor",
    "Job",
    "LocalExecutor",
    "RunSummary",
    "Store",
    "Study",
    "load_study",
    "make_executor",
    "parse_study",
    "run_study",
]
