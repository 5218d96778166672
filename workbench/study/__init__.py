"""Studies: TOML spec, sweeps, stage registry, executors (local pool, Dask), SQLite store."""

from workbench.study.executors import DaskExecutor, LocalExecutor, make_executor
from workbench.study.result import JobResult
from workbench.study.runner import RunSummary, run_study
from workbench.study.spec import Job, Study, load_study, parse_study, resolve_design
from workbench.study.stages import STAGES, run_stage
from workbench.study.store import Row, Store

__all__ = [
    "STAGES",
    "DaskExecutor",
    "Job",
    "JobResult",
    "LocalExecutor",
    "Row",
    "RunSummary",
    "Store",
    "Study",
    "load_study",
    "make_executor",
    "parse_study",
    "resolve_design",
    "run_stage",
    "run_study",
]
