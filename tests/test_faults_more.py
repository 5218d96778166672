"""Faults (issue 11), beyond tests/test_faults.py: a Dask worker killed mid-job, an output
directory that stops taking writes (read-only or full) mid-run."""

from __future__ import annotations

import os
import signal
import sqlite3
import sys
from pathlib import Path

import pytest
from distributed.diagnostics.plugin import SchedulerPlugin, WorkerPlugin

from workbench.cli import main
from workbench.errors import SpecError
from workbench.study import DaskExecutor, LocalExecutor, Store, parse_study, run_study

STUDY = """
[study]
name = "dask_kill"
[base]
walk.n_steps = 12
mpc.backend = "python"
[[designs]]
name = "A"
mpc.schedule = "uniform_40ms_x40"
[[designs]]
name = "B"
mpc.schedule = "uniform_80ms_x20"
[[designs]]
name = "C"
mpc.schedule = "table1"
"""


class KillerPlugin(WorkerPlugin):
    """A Dask worker plugin that makes a worker SIGKILL itself from inside a study task.

    In each worker process (a restarted one too) it wraps `executors.execute_job`, which the
    study's Dask task calls: on entering a job it claims the next of `times` kills by linking a
    file named ``kill-K`` into `claims` (atomic: one worker wins each claim), the first kill for
    any job, the later ones only for the job of the first (its design hash is the claim file's
    content), and then kills its own process. Nothing polls another process, nothing waits on a
    delay: the kill happens when the task is running, whatever the machine's load."""

    name = "wb-killer"

    def __init__(self, claims: str, times: int):
        self.claims, self.times = claims, times

    def setup(self, worker):
        from workbench.study import executors

        real = getattr(executors.execute_job, "__wrapped__", executors.execute_job)
        claims, times = Path(self.claims), self.times

        def execute_job(job):
            for k in range(times):
                claim = claims / f"kill-{k}"
                if k > 0 and (claims / "kill-0").read_text() != job.design_hash:
                    break
                tmp = claims / f"tmp-{os.getpid()}-{k}"
                tmp.write_text(job.design_hash)
                try:
                    os.link(tmp, claim)
                except FileExistsError:
                    continue
                finally:
                    tmp.unlink()
                os.kill(os.getpid(), signal.SIGKILL)
            return real(job)

        execute_job.__wrapped__ = real
        executors.execute_job = execute_job


class SuspiciousPlugin(SchedulerPlugin):
    """A Dask scheduler plugin that records, on every task transition, the largest count of
    workers that died under each study task (``TaskState.suspicious``)."""

    name = "wb-suspicious"

    def __init__(self):
        self.seen: dict = {}

    async def start(self, scheduler):
        self.scheduler = scheduler

    def transition(self, key, start, finish, *args, **kwargs):
        ts = self.scheduler.tasks.get(key)
        if ts is not None and str(key).startswith("wb-"):
            self.seen[str(key)] = max(self.seen.get(str(key), 0), ts.suspicious)


def _seen_suspicious(dask_scheduler=None):
    return dict(dask_scheduler.plugins[SuspiciousPlugin.name].seen)


def run_with_kills(tmp_path, times: int):
    distributed = pytest.importorskip("distributed")
    import cloudpickle
    import dask

    # the plugins are defined here, in a module the workers cannot import: send them by value
    cloudpickle.register_pickle_by_value(sys.modules[__name__])
    study = parse_study(STUDY, "dask_kill.toml")
    claims = tmp_path / "claims"
    claims.mkdir()
    # one failure of a task is retried on another worker; a second one makes it failed
    with dask.config.set({"distributed.scheduler.allowed-failures": 1}), \
            distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                     host="127.0.0.1", dashboard_address=None) as cluster, \
            distributed.Client(cluster.scheduler_address, set_as_default=False) as client:
        client.register_plugin(SuspiciousPlugin())
        client.register_plugin(KillerPlugin(str(claims), times))
        run_study(study, tmp_path / "out", DaskExecutor(cluster.scheduler_address),
                  progress=False)
        seen = client.run_on_scheduler(_seen_suspicious)
    killed = [(claims / f"kill-{k}").read_text() for k in range(times)
              if (claims / f"kill-{k}").exists()]
    with Store(tmp_path / "out") as store:
        rows = {r.design: r for r in store.rows()}
    assert len(killed) == times, f"{len(killed)} of {times} kills happened"
    assert sorted(rows) == ["A", "B", "C"]  # every job recorded exactly once
    key = next(k for k in seen if k.endswith(killed[0]))
    return killed[0], seen[key], rows


@pytest.mark.slow
def test_dask_worker_killed_mid_job_is_retried_once_and_the_study_completes(tmp_path):
    _, suspicious, rows = run_with_kills(tmp_path, 1)
    assert suspicious == 1, "the kill did not hit the task while it ran"
    # the killed job was retried on the other worker
    assert all(r.status == "ok" for r in rows.values()), [r.error for r in rows.values()]


@pytest.mark.slow
def test_dask_job_killing_its_worker_twice_is_recorded_failed_and_the_study_completes(tmp_path):
    design_hash, suspicious, rows = run_with_kills(tmp_path, 2)
    assert suspicious == 2, "the second kill did not hit the same task while it ran"
    # the task under both kills, and any other task held by both killed workers, is failed
    # with the reason; the others ran
    failed = {r.design_hash: r for r in rows.values() if r.status != "ok"}
    assert design_hash in failed, (design_hash, failed)
    for r in failed.values():
        assert r.status == "failed" and "KilledWorker" in r.error, r.error
    assert all(r.status == "ok" for r in rows.values() if r.design_hash not in failed)


# --- an output directory that stops taking writes --------------------------------------------
SHORT = STUDY.replace("walk.n_steps = 12", "walk.n_steps = 1\nwalk.t_final = 0.5")


def fail_writes_after(monkeypatch, n: int, message: str) -> list:
    """Store.put commits n results, then raises what SQLite raises on a read-only or full
    disk."""
    real_put, committed = Store.put, []

    def put(self, job, result, version):
        if len(committed) == n:
            raise sqlite3.OperationalError(message)
        real_put(self, job, result, version)
        committed.append(job.design)
    monkeypatch.setattr(Store, "put", put)
    return committed


@pytest.mark.parametrize("message", ["attempt to write a readonly database",
                                     "database or disk is full"])
def test_output_dir_unwritable_mid_run_one_line_and_committed_results_survive(
        tmp_path, monkeypatch, message):
    study = parse_study(SHORT, "ro.toml")
    out = tmp_path / "out"
    committed = fail_writes_after(monkeypatch, 2, message)
    with pytest.raises(SpecError) as e:
        run_study(study, out, LocalExecutor(1), progress=False)
    msg = str(e.value)
    assert "\n" not in msg and msg.startswith(f"{out}: --out: ") and message in msg, msg
    assert "the 2 results committed before are kept" in msg, msg
    monkeypatch.undo()
    with Store(out) as store:
        rows = store.rows()
    assert sorted(r.design for r in rows) == sorted(committed) and len(rows) == 2
    assert all(r.status == "ok" for r in rows)
    # writable again: the run finishes what is missing, nothing lost, nothing repeated
    summary = run_study(study, out, LocalExecutor(1), progress=False)
    assert (summary.skipped, summary.ran, summary.failed) == (2, 1, 0)
    with Store(out) as store:
        assert sorted(r.design for r in store.rows()) == ["A", "B", "C"]


def test_cli_output_dir_read_only_mid_run_exits_2_with_one_line(tmp_path, monkeypatch, capsys):
    path = tmp_path / "ro.toml"
    path.write_text(SHORT)
    fail_writes_after(monkeypatch, 1, "attempt to write a readonly database")
    code = main(["run", str(path), "--out", str(tmp_path / "out"), "--workers", "1",
                 "--quiet"])
    err = [ln for ln in capsys.readouterr().err.splitlines() if ln.strip()]
    assert code == 2 and len(err) == 1 and "Traceback" not in err[0], err
    assert "readonly database" in err[0] and "1 results committed" in err[0], err


def test_real_read_only_file_system_one_line_results_kept(private_tmpfs):
    """On a tmpfs of a private mount namespace (root): a run, the file system remounted
    read-only, a second run refused in one line (exit 2), remounted writable, the rest runs."""
    import subprocess
    import sys

    tmp_path = private_tmpfs
    one = tmp_path / "one.toml"
    one.write_text(SHORT.split("[[designs]]\nname = \"B\"")[0])
    three = tmp_path / "three.toml"
    three.write_text(SHORT)
    mnt = tmp_path / "mnt"
    mnt.mkdir()
    wb = f"{sys.executable} -m workbench.cli run"
    out = mnt / "out"
    script = f"""set -u
mount -t tmpfs -o size=16m tmpfs {mnt}
{wb} {one} --out {out} --workers 1 --quiet; echo "rc=$?"
mount -o remount,ro {mnt}
{wb} {three} --out {out} --workers 1 --quiet; echo "rc=$?"
mount -o remount,rw {mnt}
{wb} {three} --out {out} --workers 1 --quiet; echo "rc=$?"
{sys.executable} -c "
from workbench.study import Store
with Store('{out}') as s: print('rows', sorted((r.design, r.status) for r in s.rows()))"
"""
    r = subprocess.run(["unshare", "-m", "sh", "-c", script], capture_output=True, text=True,
                       timeout=300, check=False)
    assert [ln for ln in r.stdout.splitlines() if ln.startswith("rc=")] == \
        ["rc=0", "rc=2", "rc=0"], r.stdout + r.stderr
    err = [ln for ln in r.stderr.splitlines() if ln.startswith("error")]
    assert len(err) == 1 and "Traceback" not in r.stderr, r.stderr
    assert err[0].startswith(f"error: {out}: --out: ") and "Read-only file system" in err[0]
    assert "ran 2 (2 ok, 0 failed), 1 already stored" in r.stderr  # nothing lost or repeated
    assert "rows [('A', 'ok'), ('B', 'ok'), ('C', 'ok')]" in r.stdout, r.stdout
