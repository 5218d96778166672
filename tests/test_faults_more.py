"""Faults (issue 11), beyond tests/test_faults.py: a Dask worker killed mid-job."""

from __future__ import annotations

import os
import signal
import threading
import time

import pytest

from workbench.study import DaskExecutor, Store, parse_study, run_study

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


def kill_a_busy_worker(address: str, times: int, killed: list, suspicious: list,
                       stop: threading.Event) -> None:
    """SIGKILL the worker process running the first study task seen, and again the worker
    running that same task next, `times` kills in all; record the task's suspicious count."""
    from distributed import Client

    with Client(address, set_as_default=False, timeout="10s") as client:
        while not stop.is_set() and len(killed) < times:
            pids = client.run(os.getpid)
            for worker, keys in client.processing().items():
                keys = [k for k in keys if str(k).startswith("wb-")
                        and (not killed or k == killed[0])]
                if keys and worker in pids:
                    time.sleep(0.05 if killed else 0.2)  # inside the job, not at its start
                    os.kill(pids[worker], signal.SIGKILL)
                    killed.append(keys[0])
                    break
            time.sleep(0.02)
        # the scheduler saw the task's worker die under it (a "suspicious" task), while the
        # study's client holds it
        while killed and not stop.is_set():
            n = client.run_on_scheduler(_suspicious, killed[0])
            if n is None:
                break
            suspicious.append(n)
            time.sleep(0.05)


def _suspicious(key, dask_scheduler=None):
    ts = dask_scheduler.tasks.get(key)
    return None if ts is None else ts.suspicious


def run_with_kills(tmp_path, times: int):
    distributed = pytest.importorskip("distributed")
    import dask

    study = parse_study(STUDY, "dask_kill.toml")
    # one failure of a task is retried on another worker; a second one makes it failed
    with dask.config.set({"distributed.scheduler.allowed-failures": 1}), \
            distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                     host="127.0.0.1", dashboard_address=None) as cluster:
        killed: list = []
        suspicious: list = []
        stop = threading.Event()
        killer = threading.Thread(target=kill_a_busy_worker,
                                  args=(cluster.scheduler_address, times, killed, suspicious,
                                        stop), daemon=True)
        killer.start()
        try:
            run_study(study, tmp_path / "out", DaskExecutor(cluster.scheduler_address),
                      progress=False)
        finally:
            stop.set()
            killer.join(30)
    with Store(tmp_path / "out") as store:
        rows = {r.design: r for r in store.rows()}
    assert len(killed) == times, "the killer found no running study task"
    assert sorted(rows) == ["A", "B", "C"]  # every job recorded exactly once
    return killed[0], max(suspicious, default=0), rows


@pytest.mark.slow
def test_dask_worker_killed_mid_job_is_retried_once_and_the_study_completes(tmp_path):
    _, suspicious, rows = run_with_kills(tmp_path, 1)
    assert suspicious == 1, "the kill did not hit the task while it ran"
    # the killed job was retried on the other worker
    assert all(r.status == "ok" for r in rows.values()), [r.error for r in rows.values()]


@pytest.mark.slow
def test_dask_job_killing_its_worker_twice_is_recorded_failed_and_the_study_completes(tmp_path):
    key, _, rows = run_with_kills(tmp_path, 2)
    # the task under both kills, and any other task held by both killed workers, is failed
    # with the reason; the others ran
    failed = {r.design_hash: r for r in rows.values() if r.status != "ok"}
    assert key.split("-")[-1] in failed, (key, failed)
    for r in failed.values():
        assert r.status == "failed" and "KilledWorker" in r.error, r.error
    assert all(r.status == "ok" for r in rows.values() if r.design_hash not in failed)
