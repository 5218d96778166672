"""Executors: run study jobs on a local process pool or on a Dask cluster.

Both call `execute_job` (which calls `workbench.study.stages.run_stage`) in another process and hand
each result to a callback as soon as it lands. A job that raises, kills its process or exceeds
the per-design timeout becomes a failed result with its reason; the other jobs go on.

- `LocalExecutor(workers)`: long-lived spawned worker processes, one job at a time each; a job
  past its timeout has its process killed and replaced. Workers die with the parent (Linux).
- `DaskExecutor(address)`: `distributed.Client`; each job runs in a temporary directory on the
  worker (in a child process when a timeout is set) and its artifact files travel back with the
  result, so no shared file system is needed.
"""

from __future__ import annotations

import collections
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
import traceback
from collections.abc import Callable
from dataclasses import replace
from multiprocessing.connection import wait
from pathlib import Path

from workbench.errors import SpecError
from workbench.study.spec import Job

OnResult = Callable[[Job, dict], None]


def failed(reason: str, wall_s: float | None = None) -> dict:
    """A failed result with its reason."""
    now = time.time()
    return {
        "status": "failed",
        "metrics": {},
        "artifacts": {},
        "error": reason,
        "wall_s": wall_s,
        "started_at": now - (wall_s or 0.0),
        "finished_at": now,
        "host": socket.gethostname(),
    }


def execute_job(job: Job) -> dict:
    """Run one job in this process: `run_stage(params, stage, scenario, workdir)` + timings."""
    os.makedirs(job.workdir, exist_ok=True)
    started = time.time()
    t0 = time.perf_counter()
    try:
        from workbench.study.stages import run_stage

        result = dict(run_stage(job.params, job.stage, job.scenario_params, job.workdir))
    except Exception as err:
        last = traceback.extract_tb(err.__traceback__)[-1]
        where = f" ({Path(last.filename).name}:{last.lineno})"
        result = {"status": "failed", "metrics": {}, "artifacts": {},
                  "error": f"{type(err).__name__}: {err}{where}"}
    result["wall_s"] = result.get("wall_s") or time.perf_counter() - t0
    result["started_at"] = started
    result["finished_at"] = time.time()
    result["host"] = socket.gethostname()
    result.setdefault("metrics", {})
    result.setdefault("artifacts", {})
    result.setdefault("error", None)
    if result.get("status") not in ("ok", "failed"):
        result["error"] = f"stage returned status {result.get('status')!r}"
        result["status"] = "failed"
    return result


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
    except Exception:
        pass
    conn.send("ready")
    while True:
        try:
            job = conn.recv()
        except (EOFError, OSError):
            return
        conn.send(execute_job(job))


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
        startup_failures = 0
        try:
            while pending or any(s.job for s in slots):
                for s in slots:
                    if s.ready and s.job is None and pending:
                        s.job = pending.popleft()
                        s.conn.send(s.job)
                        s.sent_at = time.perf_counter()
                        s.deadline = s.sent_at + timeout if timeout else float("inf")
                deadlines = [s.deadline for s in slots if s.job]
                wait_s = min(deadlines, default=float("inf")) - time.perf_counter()
                watched = [s.conn for s in slots if s.job or not s.ready]
                ready = wait(watched, timeout=max(0.0, min(wait_s, 3600.0)))
                now = time.perf_counter()
                for i, s in enumerate(slots):
                    if s.conn in ready:
                        try:
                            msg = s.conn.recv()
                        except (EOFError, OSError):
                            msg = None
                        if msg is None:
                            s.proc.join(1)
                            code = s.proc.exitcode
                            s.stop()
                            slots[i] = _Slot(ctx)
                            if s.job is None:
                                startup_failures += 1
                                if startup_failures > self.max_startup_failures:
                                    raise RuntimeError(f"worker processes die at start-up "
                                                       f"(exit code {code})")
                                continue
                            msg = failed(f"worker process died (exit code {code})",
                                         now - s.sent_at)
                        if msg == "ready":
                            s.ready = True
                            continue
                        job, s.job = s.job, None
                        on_result(job, msg)
                    elif s.job is not None and now >= s.deadline:
                        job = s.job
                        s.stop()
                        slots[i] = _Slot(ctx)
                        on_result(job, failed(f"timed out after {timeout:g} s", now - s.sent_at))
        finally:
            for s in slots:
                s.stop()


def _collect_blobs(result: dict, workdir: str) -> dict:
    blobs = {}
    for rel in (result.get("artifacts") or {}).values():
        path = Path(workdir) / rel
        if path.is_file():
            blobs[rel] = path.read_bytes()
    return blobs


def run_remote(job: Job, timeout: float | None) -> dict:
    """Dask task: run the job in a temporary directory here; return the result and its files."""
    with tempfile.TemporaryDirectory(prefix="workbench-") as tmp:
        local = replace(job, workdir=str(Path(tmp) / "work"))
        if timeout is None:
            result = execute_job(local)
        else:
            t0 = time.perf_counter()
            try:
                proc = subprocess.run(
                    [sys.executable, "-m", "workbench.study.isolate"],
                    input=pickle.dumps(local),
                    capture_output=True,
                    timeout=timeout,
                    check=False,
                )
                if proc.returncode == 0:
                    result = pickle.loads(proc.stdout)
                else:
                    tail = proc.stderr.decode(errors="replace").strip().splitlines()[-1:]
                    result = failed(
                        f"job process died (exit code {proc.returncode}) {' '.join(tail)}".strip(),
                        time.perf_counter() - t0,
                    )
            except subprocess.TimeoutExpired:
                result = failed(f"timed out after {timeout:g} s", time.perf_counter() - t0)
        result["blobs"] = _collect_blobs(result, local.workdir)
        return result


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
            self.client.submit(run_remote, job, timeout, pure=False, key=f"wb-{i}-{job.design_hash}"): job
            for i, job in enumerate(jobs)
        }
        try:
            for fut in as_completed(list(futures), loop=self.client.loop):
                job = futures.pop(fut)
                try:
                    result = fut.result()
                except Exception as err:
                    result = failed(f"dask task failed: {type(err).__name__}: {err}")
                for rel, data in result.pop("blobs", {}).items():
                    dest = Path(job.workdir) / rel
                    dest.parent.mkdir(parents=True, exist_ok=True)
                    dest.write_bytes(data)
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
