"""`workbench compare --run`: the nominal walk of each schedule table, on the default design."""

from __future__ import annotations

import json
import tempfile

from workbench.study.executors import LocalExecutor
from workbench.study.runner import run_study
from workbench.study.spec import parse_study
from workbench.study.store import Store


def run_schedules(tables: list[str], workers: int | None = None) -> dict[str, dict]:
    """Metrics of the nominal walk (the docs/scenarios.md defaults) with each schedule, by table
    name."""
    values = ", ".join(json.dumps(t) for t in dict.fromkeys(tables))
    text = f'[study]\nname = "compare"\n[sweep]\naxes."mpc.schedule" = [{values}]\n'
    study = parse_study(text, "workbench compare")
    with tempfile.TemporaryDirectory(prefix="workbench-compare-") as out:
        run_study(study, out, LocalExecutor(workers), progress=True)
        with Store(out) as store:
            rows = store.rows()
    out_metrics = {}
    for row in rows:
        m = dict(row.metrics)
        m["status"] = row.status
        if row.error:
            m["error"] = row.error
        out_metrics[row.design] = m
    return out_metrics
