"""Executors: run study jobs on a local process pool or on a Dask cluster.

Both call `execute_job` (which calls `workbench.study.stages.run_stage`) in another process and
hand each `JobResult` to a callback as soon as it lands (between processes it travels as
`JobResult.to_dict()`). A job that raises, kills its process or exceeds the per-design timeout
becomes a failed result with its reason; the other jobs go on.

- `LocalExecutor(workers)`: long-lived spawned worker processes, one job at a time each; a job
  past its timeout has its process killed and replaced. Workers die with the parent (Linux).
- `DaskExecutor(address)`: `distributed.Client`; each job runs in a temporary directory on the
  worker (in a child process when a timeout is set) and its artifact files travel back with the
  result, so no shared file system is needed.
"""

from __future__ import annotations

import collections
import logging
import multiprocessing as mp
import os
import pickle
import re
import signal
import socket
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from dataclasses import replace
from multiprocessing.connection import wait
from pathlib import Path

from workbench.errors import SpecError
from workbench.study.result import FAILED, JobResult, error_text
from workbench.study.spec import Job

OnResult = Callable[[Job, JobResult], None]
log = logging.getLogger(__name__)


def execute_job(job: Job) -> JobResult:
    """Run one job in this process: `run_stage(params, stage, scenario, workdir)`, stamped with
    its start and finish times and this host."""
    os.makedirs(job.workdir, exist_ok=True)
    started = time.time()
    t0 = time.perf_counter()
    try:
        from workbench.study.stages import run_stage

        result = run_stage(job.params, job.stage, job.scenario_params, job.workdir,
                           shares=job.shares)
    except Exception as err:  # noqa: BLE001 - e.g. the stages fail to import in this process
        result = JobResult(FAILED, error=error_text(err))
    if not result.wall_s:
        result = replace(result, wall_s=time.perf_counter() - t0)
    return result.stamped(started)


def _die_with_parent(parent_pid: int) -> None:
    if sys.platform.startswith("linux"):
        import ctypes

        libc = ctypes.CDLL("libc.so.6", use_errno=True)
        libc.prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG
    if os.getppid() != parent_pid:
        os._exit(1)


def _worker_main(conn, parent_pid: int) -> None:
    """Worker process loop: receive a job, send back its result; exit when the parent is gone."""
    _die_with_parent(parent_pid)
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        import workbench.study.stages  # noqa: F401  (import cost paid once, before the first job)
    except Exception as err:  # noqa: BLE001 - each job then fails with the reason (execute_job)
        log.warning("worker %d: the stages fail to import (%s); its jobs will fail with the "
                    "reason", os.getpid(), error_text(err))
    conn.send("ready")
    while True:
        try:
            job = conn.recv()
        except (EOFError, OSError):
            return
        conn.send(execute_job(job).to_dict())


class _Slot:
    """A worker process, its pipe, and the job it runs (None when idle)."""

    def __init__(self, ctx):
        self.conn, child = ctx.Pipe()
        self.proc = ctx.Process(target=_worker_main, args=(child, os.getpid()), daemon=True)
        self.proc.start()
        child.close()
        self.ready = False
        self.job: Job | None = None
        self.deadline = float("inf")
        self.sent_at = 0.0

    def send(self, job: Job, timeout: float | None) -> None:
        self.job = job
        self.conn.send(job)
        self.sent_at = time.perf_counter()
        self.deadline = self.sent_at + timeout if timeout else float("inf")

    def receive(self):
        """The worker's message ("ready" or a result dict), or None if it died."""
        try:
            return self.conn.recv()
        except (EOFError, OSError):
            return None

    def stop(self) -> None:
        self.conn.close()
        if self.proc.is_alive():
            self.proc.kill()
        self.proc.join(5)


class LocalExecutor:
    """A pool of spawned worker processes on this machine (default: all cores).

    A job's timeout counts from the moment it is handed to a worker that has finished its
    imports; a job past it has its worker killed and replaced.
    """

    name = "local"
    max_startup_failures = 3

    def __init__(self, workers: int | None = None):
        self.workers = workers or os.cpu_count() or 1

    def describe(self) -> str:
        return f"local process pool, {self.workers} workers"

    def run(self, jobs: list[Job], timeout: float | None, on_result: OnResult) -> None:
        if not jobs:
            return
        ctx = mp.get_context("spawn")
        pending = collections.deque(jobs)
        slots = [_Slot(ctx) for _ in range(min(self.workers, len(jobs)))]
        self._startup_failures = 0
        try:
            while pending or any(s.job for s in slots):
                for s in slots:
                    if s.ready and s.job is None and pending:
                        s.send(pending.popleft(), timeout)
                deadlines = [s.deadline for s in slots if s.job]
                wait_s = min(deadlines, default=float("inf")) - time.perf_counter()
                watched = [s.conn for s in slots if s.job or not s.ready]
                ready = wait(watched, timeout=max(0.0, min(wait_s, 3600.0)))
                now = time.perf_counter()
                for i in range(len(slots)):
                    done = self._settle(slots, i, ctx, slots[i].conn in ready, now, timeout)
                    if done is not None:
                        on_result(*done)
        finally:
            for s in slots:
                s.stop()

    def _settle(self, slots: list[_Slot], i: int, ctx, readable: bool, now: float,
                timeout: float | None) -> tuple[Job, JobResult] | None:
        """What worker i has to tell after a wait: its job and the job's result (finished,
        failed with the worker, or timed out), or None. A dead or timed-out worker is replaced."""
        s = slots[i]
        if not readable:
            if s.job is None or now < s.deadline:
                return None
            s.stop()
            slots[i] = _Slot(ctx)
            return s.job, JobResult.failure(f"timed out after {timeout:g} s", now - s.sent_at)
        msg = s.receive()
        if msg == "ready":
            s.ready = True
            return None
        if msg is None:
            s.proc.join(1)
            code = s.proc.exitcode
            s.stop()
            slots[i] = _Slot(ctx)
            if s.job is None:
                self._startup_failures += 1
                if self._startup_failures > self.max_startup_failures:
                    raise RuntimeError(f"worker processes die at start-up (exit code {code})")
                return None
            return s.job, JobResult.failure(f"worker process died (exit code {code})",
                                            now - s.sent_at)
        job, s.job = s.job, None
        return job, JobResult.from_dict(msg)


def _collect_blobs(result: JobResult, workdir: str) -> dict[str, bytes]:
    blobs = {}
    for rel in result.artifacts.values():
        path = Path(workdir) / rel
        if path.is_file():
            blobs[rel] = path.read_bytes()
    return blobs


def _run_isolated(job: Job, timeout: float) -> JobResult:
    """Run the job in a child process (`workbench.study.isolate`) killed past `timeout` [s]."""
    t0 = time.perf_counter()
    try:
        proc = subprocess.run([sys.executable, "-m", "workbench.study.isolate"],
                              input=pickle.dumps(job), capture_output=True, timeout=timeout,
                              check=False)
    except subprocess.TimeoutExpired:
        return JobResult.failure(f"timed out after {timeout:g} s", time.perf_counter() - t0)
    if proc.returncode == 0:
        return JobResult.from_dict(pickle.loads(proc.stdout))
    tail = proc.stderr.decode(errors="replace").strip().splitlines()[-1:]
    return JobResult.failure(
        f"job process died (exit code {proc.returncode}) {' '.join(tail)}".strip(),
        time.perf_counter() - t0)


def run_remote(job: Job, timeout: float | None) -> tuple[dict, dict[str, bytes]]:
    """Dask task: run the job in a temporary directory here; return the result (as a dict) and
    its artifact files (relative path -> bytes)."""
    with tempfile.TemporaryDirectory(prefix="workbench-") as tmp:
        local = replace(job, workdir=str(Path(tmp) / "work"))
        result = execute_job(local) if timeout is None else _run_isolated(local, timeout)
        return result.to_dict(), _collect_blobs(result, local.workdir)


def _probe(address: str, timeout: float) -> None:
    """Fail fast, with one line, on a malformed or unreachable tcp://HOST:PORT address."""
    expected = "a reachable Dask scheduler address tcp://HOST:PORT"
    m = re.fullmatch(r"(?:tcp://)?\[?([^\]/]+?)\]?:(\d+)/?", address)
    if not m:
        raise SpecError("--scheduler", address, expected, "not of the form tcp://HOST:PORT")
    try:
        with socket.create_connection((m.group(1), int(m.group(2))), timeout=timeout):
            pass
    except OSError as err:
        raise SpecError("--scheduler", address, expected, str(err) or type(err).__name__) from None


class DaskExecutor:
    """Jobs submitted to a Dask scheduler (`tcp://HOST:PORT`) through `distributed.Client`."""

    name = "dask"

    def __init__(self, address: str, connect_timeout: float = 5.0):
        from distributed import Client

        self.address = address
        _probe(address, connect_timeout)
        try:
            self.client = Client(address, timeout=f"{connect_timeout}s", set_as_default=False)
        except (OSError, TimeoutError, ValueError) as err:
            msg = str(err).splitlines()[0] if str(err) else type(err).__name__
            raise SpecError(
                "--scheduler", address, "a reachable Dask scheduler address tcp://HOST:PORT", msg
            ) from None

    def describe(self) -> str:
        n = len(self.client.scheduler_info().get("workers", {}))
        return f"Dask cluster {self.address}, {n} workers"

    def run(self, jobs: list[Job], timeout: float | None, on_result: OnResult) -> None:
        from distributed import as_completed

        futures = {
            self.client.submit(run_remote, job, timeout, pure=False,
                               key=f"wb-{i}-{job.design_hash}"): job
            for i, job in enumerate(jobs)
        }
        try:
            for fut in as_completed(list(futures), loop=self.client.loop):
                job = futures.pop(fut)
                try:
                    data, blobs = fut.result()
                    result = JobResult.from_dict(data)
                except Exception as err:  # noqa: BLE001 - a lost task is a failed job
                    result, blobs = JobResult.failure(
                        f"dask task failed: {type(err).__name__}: {err}"), {}
                for rel, content in blobs.items():
                    dest = Path(job.workdir) / rel
                    dest.parent.mkdir(parents=True, exist_ok=True)
                    dest.write_bytes(content)
                on_result(job, result)
        finally:
            if futures:
                self.client.cancel(list(futures))
            self.client.close()


def make_executor(scheduler: str | None, workers: int | None):
    """The executor for the command-line options: Dask if a scheduler is given, else local."""
    if scheduler:
        return DaskExecutor(scheduler)
    return LocalExecutor(workers)
