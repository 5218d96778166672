"""`workbench run STUDY --dry-run`: how a study expands (designs x stages x scenarios) as text,
without running anything or writing a file."""

from __future__ import annotations

import json
import logging

from workbench.config.keys import FREE_SECTIONS
from workbench.study.progress import expansion

log = logging.getLogger(__name__)


def _value(v) -> str:
    """A design value in one short cell (an inline schedule table by its name)."""
    if isinstance(v, dict):
        return str(v.get("name", "inline table"))
    if v is None:
        return "-"
    if isinstance(v, float):
        return f"{v:g}"
    return v if isinstance(v, str) else json.dumps(v)


def flat_params(params: dict) -> dict:
    """A design's keys with the free tables (``dart``, ``codegen``) as dotted keys."""
    out = {}
    for k, v in params.items():
        if k in FREE_SECTIONS and isinstance(v, dict):
            out.update({f"{k}.{kk}": vv for kk, vv in v.items()})
        else:
            out[k] = v
    return out


def varying_keys(designs) -> list[str]:
    """The design keys whose values differ between the designs (sorted; none for one design)."""
    flat = [flat_params(d.params) for d in designs]
    keys = sorted({k for f in flat for k in f} - {"name"})
    return [k for k in keys if len({json.dumps(f.get(k), sort_keys=True) for f in flat}) > 1]


def _table(rows: list[list[str]], indent: str = "  ") -> list[str]:
    widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]))]
    return [indent + "  ".join(c.ljust(w) for c, w in zip(r, widths)).rstrip() for r in rows]


def dry_run_text(study, out_dir: str) -> str:
    """The designs (with the keys that vary between them), the stages and the scenarios each
    runs, the scenarios' settings and the job count of `study`, which would run into `out_dir`."""
    lines = [f"study {study.name}: {expansion(study)} -> {out_dir} (dry run: nothing runs)"]
    lines.extend(f"note: {n}" for n in study.notes)
    keys = varying_keys(study.designs)
    lines += ["", f"designs ({len(study.designs)})" + (", varying " + ", ".join(keys)
                                                      if keys else "")]
    flat = [flat_params(d.params) for d in study.designs]
    lines += _table([["name", *keys]] + [[d.name, *(_value(f.get(k)) for k in keys)]
                                         for d, f in zip(study.designs, flat)])
    lines += ["", f"stages ({len(study.stages)})"]
    lines += _table([[st.name, "on " + ", ".join(st.scenarios)
                      + (" (designs " + ", ".join(st.designs) + ")" if st.designs else "")]
                     for st in study.stages])
    lines += ["", f"scenarios ({len(study.scenarios)})"]
    for s in study.scenarios:
        settings = {k: v for k, v in s.params.items() if k != "name" and v not in (None, [], {})}
        lines.append(f"  {s.name}: " + (json.dumps(settings, sort_keys=True) if settings
                                         else "defaults"))
    return "\n".join(lines)


#: the rough wall time [s] of one job of a stage on this project's 2-core machine, used when the
#: output directory holds no stored job time of that stage (from the shipped reports' job
#: times: paper_experiment 8 DART walks in 207 s, codegen 4 packages and 8 walks in 45 s,
#: push_recovery 60 DART and 60 nominal walks in 736 s; a loaded machine takes longer)
ROUGH_JOB_S = {"nominal": 2.0, "codegen": 10.0, "dart": 25.0}


def stored_jobs(out_dir) -> tuple[dict, dict]:
    """The stored (design_hash, stage, scenario_hash) -> status and stage -> job wall times [s]
    of the results store in `out_dir`, read only (nothing written); empty without a store."""
    import sqlite3
    from pathlib import Path

    from workbench.study.store import DB_NAME

    path = Path(out_dir) / DB_NAME
    if not path.is_file():
        return {}, {}
    try:
        db = sqlite3.connect(f"file:{path}?mode=ro", uri=True, timeout=5.0)
        try:
            rows = db.execute("SELECT design_hash, stage, scenario_hash, status, wall_s "
                              "FROM results").fetchall()
        finally:
            db.close()
    except sqlite3.Error as err:
        log.warning("the results store %s is unreadable (%s): the dry run counts every job as "
                    "to run and estimates their times", path, err)
        return {}, {}
    status, times = {}, {}
    for dh, stage, sh, st, wall in rows:
        status[(dh, stage, sh)] = st
        if wall is not None and wall > 0:
            times.setdefault(stage, []).append(float(wall))
    return status, times


def _duration(s: float) -> str:
    if s < 120:
        return f"{s:.0f} s"
    if s < 7200:
        return f"{s / 60:.0f} min"
    return f"{s / 3600:.1f} h"


def estimate_text(study, out_dir, workers: int, retry_failed: bool = False) -> str:
    """The wall time the jobs still to run would take on `workers` workers: per stage, the
    mean of the job times stored in `out_dir` when there are some, else `ROUGH_JOB_S` (said
    so); the sum over the jobs divided by the workers (jobs of unequal length make it more)."""
    status, times = stored_jobs(out_dir)
    jobs = study.jobs(out_dir)
    todo = [j for j in jobs if j.key not in status or (retry_failed and status[j.key] != "ok")]
    if not todo:
        return f"estimate: nothing to run ({len(jobs)} results already stored in {out_dir})"
    parts, total = [], 0.0
    for stage in dict.fromkeys(j.stage for j in todo):
        n = sum(j.stage == stage for j in todo)
        if times.get(stage):
            each = sum(times[stage]) / len(times[stage])
            how = f"mean of {len(times[stage])} stored job times"
        else:
            each = ROUGH_JOB_S.get(stage, 30.0)
            how = "rough, no stored job time"
        total += n * each
        parts.append(f"{stage} {n} x {each:.3g} s ({how})")
    workers = max(1, min(workers, len(todo)))
    stored = len(jobs) - len(todo)
    return (f"estimate: {len(todo)} jobs to run" + (f" ({stored} stored)" if stored else "")
            + f", about {_duration(total / workers)} of wall time on {workers} worker"
            + ("s" if workers > 1 else "") + ": " + "; ".join(parts))
