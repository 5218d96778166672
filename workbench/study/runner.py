"""Run a study: plan the missing jobs, execute them, store every result as it lands.

Resume is by key: a job whose (design hash, stage, scenario hash) already has a stored result is
skipped (failed ones too, unless `retry_failed`), unless that result is stale: a file the job
reads changed, or its resolved design did (`workbench.study.store.stale_reason`); a stale
result, failed or not, runs again, and the run says how many and why. The current job list is
written to the store so that the report shows exactly the designs of the study as it is now.

An output directory that stops taking writes (read-only, full, a file size limit) ends the run
with one line (`unwritable`), whether the store or a job's own files (its trace) hit it first: a
job that failed for want of space is not stored as a result of its design, so the run resumes it.
"""

from __future__ import annotations

import errno
import logging
import os
import re
import sqlite3
import sys
from collections import Counter
from dataclasses import dataclass, field, replace
from pathlib import Path

from workbench.errors import SpecError
from workbench.machine import machine_info, project_version
from workbench.study.progress import Best, Progress, expansion, main_metric
from workbench.study.result import OK, JobResult
from workbench.study.spec import Job, Study
from workbench.study.store import OutDirLock, Store, check_out_dir, stale_reason

log = logging.getLogger(__name__)


@dataclass
class RunSummary:
    """What a run did."""

    out_dir: str
    total: int
    skipped: int
    ran: int = 0
    ok: int = 0
    failed: int = 0
    interrupted: bool = False
    #: every job of the study whose stored result failed (this run's or an earlier one's):
    #: ("design / stage / scenario", the error)
    failures: list = field(default_factory=list)
    #: why stored results run again: reason -> how many (`stale_text`)
    stale: dict = field(default_factory=dict)


def stale_text(stale: dict) -> str:
    """``3 stored results are stale: models/talos.toml changed`` (several reasons: each with
    its count), or "" when none is."""
    n = sum(stale.values())
    if not n:
        return ""
    what = "; ".join(f"{why}" + (f" ({k})" if len(stale) > 1 else "") for why, k in
                     sorted(stale.items(), key=lambda kv: -kv[1]))
    return f"{n} stored result{'s are' if n != 1 else ' is'} stale: {what}"


#: stages whose walks run an MPC in the loop (they share compiled builds of their QPs)
MPC_STAGES = ("nominal", "dart")


def plan(study: Study, store: Store, out_dir: str, retry_failed: bool,
         stale: dict | None = None) -> tuple[list, list]:
    """All jobs of the study and those still to run (missing, stale, or failed with
    retry_failed), each to-do job knowing how many to-do walks share its MPC's compiled build
    (`workbench.codegen.loop.build_group`). ``stale`` (if given) gets reason -> count of the
    stored results that are stale."""
    jobs = study.jobs(out_dir)
    stored = {r.key: r for r in store.rows()}
    todo = []
    for j in jobs:
        row = stored.get(j.key)
        why = stale_reason(row, j) if row is not None else None
        if why is not None and stale is not None:
            stale[why] = stale.get(why, 0) + 1
        if row is None or why is not None or (retry_failed and row.status != OK):
            todo.append(j)
    from workbench.codegen.loop import build_group

    shape = {d.hash: build_group(d.qp_shape) for d in study.designs}
    shares = Counter(shape[j.design_hash] for j in todo if j.stage in MPC_STAGES)
    todo = [replace(j, shares=shares[shape[j.design_hash]]) if j.stage in MPC_STAGES else j
            for j in todo]
    return jobs, todo


def unwritable(out_dir: str, err: BaseException, committed: int) -> SpecError:
    """The one-line error of an output directory that stopped taking writes mid-run."""
    what = str(err).splitlines()[0] if str(err) else type(err).__name__
    return SpecError(out_dir, "--out", "a writable output directory with free space (writing "
                     f"failed: {what}); the {committed} results committed before are kept in "
                     "its store: make it writable or free space and run again, finished jobs "
                     "are not repeated")


#: errors of a file system that takes no more writes: no space, quota, file size limit, read-only
NO_WRITE_ERRNOS = frozenset({errno.ENOSPC, errno.EDQUOT, errno.EFBIG, errno.EROFS})
_ERRNO = re.compile(r"\[Errno (\d+)\]")


def no_write_error(result: JobResult) -> str | None:
    """The error of a failed job that failed because a file could not be written (an OSError
    of `NO_WRITE_ERRNOS` in its one-line error text), else None."""
    m = None if result.ok else _ERRNO.search(result.error or "")
    if m and int(m.group(1)) in NO_WRITE_ERRNOS:
        return " ".join(str(result.error).split())[:300]
    return None


def stored_best(study: Study, store: Store, jobs: list, todo: list) -> Best:
    """The best so far on the study's main metric among its results already stored (those
    that will not run again), for the progress bar of a resumed run."""
    search = study.search
    best = Best(main_metric(study), search["scenario"] if search else None)
    again = {j.key for j in todo}
    for r in store.rows([j.key for j in jobs if j.key not in again]):
        best.offer(r.ok, r.metrics, r.design, r.stage, r.scenario)
    return best


def run_study(
    study: Study,
    out_dir: str | os.PathLike,
    executor,
    retry_failed: bool = False,
    progress: bool = True,
) -> RunSummary:
    """Run what is missing of `study` into `out_dir` (its SQLite store) with `executor`.

    Refuses (SpecError) an output directory this tool did not create and one another run is
    using, before any job starts. The steps: claim the store and plan the jobs (`_claim`),
    say what runs (`_announce`), execute them, each result stored as it lands (`_storing`,
    `_execute`), then the failures of the study's jobs."""
    out_dir = str(out_dir)
    check_out_dir(out_dir)
    with OutDirLock(out_dir), Store(out_dir) as store:
        version = project_version()
        jobs, todo, stale = _claim(study, store, out_dir, executor, retry_failed, version)
        summary = RunSummary(out_dir, len(jobs), len(jobs) - len(todo), stale=stale)
        _announce(study, out_dir, executor, stale, progress)
        bar = Progress(len(todo), skipped=summary.skipped, enabled=progress,
                       best=stored_best(study, store, jobs, todo) if progress else None)
        bar.start()
        on_result = _storing(store, out_dir, summary, bar, version)
        _execute(executor, todo, study.timeout_s, on_result, summary, bar)
        summary.failures = [(f"{r.design} / {r.stage} / {r.scenario}", r.error or r.status)
                            for r in store.rows([j.key for j in jobs]) if not r.ok]
    return summary


def _claim(study: Study, store: Store, out_dir: str, executor, retry_failed: bool,
           version: str) -> tuple[list, list, dict]:
    """Claim the store for the study, plan its jobs and write the run's description into the
    store; returns (all jobs, the jobs to run, the stale results by reason). An output
    directory that takes no writes raises `unwritable` before any job."""
    try:
        store.claim(study.name)
        stale: dict = {}
        jobs, todo = plan(study, store, out_dir, retry_failed, stale)
        store.set_meta(
            study_path=study.path,
            study_text=study.text,
            jobs=[[*j.key, j.design, j.scenario] for j in jobs],
            machine=machine_info(),
            executor=executor.describe(),
            version=version,
            timeout_s=study.timeout_s,
            search=study.search,
        )
    except sqlite3.OperationalError as err:  # read-only or full before the first job
        raise unwritable(out_dir, err, len(store.status_of())) from None
    return jobs, todo, stale


def _announce(study: Study, out_dir: str, executor, stale: dict, progress: bool) -> None:
    """The run's first lines on stderr: what it expands to and where (with progress), the
    stale results that run again (always: results are replaced)."""
    if progress:
        print(f"study {study.name}: {expansion(study)} -> {out_dir} "
              f"({executor.describe()})", file=sys.stderr)
    if stale:       # said even without progress: results are replaced
        print(f"note: {stale_text(stale)}; they run again", file=sys.stderr)


def _storing(store: Store, out_dir: str, summary: RunSummary, bar: Progress, version: str):
    """The executor's callback: each job's result into the store as it lands (its artifacts
    relative to out_dir), counted into summary and shown on the bar. A result that failed for
    want of space raises `unwritable` (it is not the design's result: the run resumes it)."""
    def on_result(job: Job, result: JobResult) -> None:
        why = no_write_error(result)
        if why:  # not the design's result: the output directory took no more writes
            raise unwritable(out_dir, OSError(f"{job.design} / {job.stage} / "
                                              f"{job.scenario}: {why}"),
                             summary.skipped + summary.ran)
        result = replace(result, artifacts={
            name: os.path.relpath(Path(job.workdir) / rel, out_dir)
            for name, rel in result.artifacts.items()
        })
        store.put(job, result, version)
        summary.ran += 1
        summary.ok += result.ok
        summary.failed += not result.ok
        bar.update(result.ok, f"{job.design} / {job.stage} / {job.scenario}",
                   result.metrics, (job.design, job.stage, job.scenario))
    return on_result


def _execute(executor, todo: list, timeout_s, on_result, summary: RunSummary,
             bar: Progress) -> None:
    """Run the jobs to do with the executor (timeout_s [s] per job); an interrupt ends the
    run with what was stored (``summary.interrupted``), an output directory that stops
    taking writes raises `unwritable`; the bar is finished either way."""
    try:
        executor.run(todo, timeout_s, on_result)
    except KeyboardInterrupt:
        summary.interrupted = True
    except (OSError, sqlite3.OperationalError) as err:  # read-only or full mid-run
        raise unwritable(summary.out_dir, err, summary.skipped + summary.ran) from None
    finally:
        bar.finish()
