"""Errors are said, not swallowed: a worker whose stages fail to import logs why, and each job
it is given fails with that reason instead of a bare "failed"."""

from __future__ import annotations

import logging
import multiprocessing as mp
import sys
import threading

from workbench.study import executors
from workbench.study.spec import parse_study

STUDY = """
[study]
name = "broken_install"
[[designs]]
name = "A"
"""


def test_worker_whose_stages_fail_to_import_logs_it_and_fails_its_jobs(tmp_path, monkeypatch,
                                                                        caplog):
    # the worker loop runs in a thread here: no parent-death signal, no signal handlers
    monkeypatch.setattr(executors, "_die_with_parent", lambda pid: None)
    monkeypatch.setattr(executors.signal, "signal", lambda *a: None)
    # a broken install: importing the stages raises in this process
    monkeypatch.setitem(sys.modules, "workbench.study.stages", None)
    job = parse_study(STUDY, "broken_install.toml").jobs(tmp_path / "out")[0]
    parent, child = mp.Pipe()
    with caplog.at_level(logging.WARNING, logger=executors.__name__):
        worker = threading.Thread(target=executors._worker_main, args=(child, 0), daemon=True)
        worker.start()
        assert parent.poll(30) and parent.recv() == "ready"
        parent.send(job)
        assert parent.poll(60), "the worker gave no result"
        result = parent.recv()
        parent.close()
        worker.join(10)
    assert not worker.is_alive()
    assert result["status"] == "failed" and "workbench.study.stages" in result["error"], result
    warned = [r.getMessage() for r in caplog.records if r.levelno == logging.WARNING]
    assert any("stages fail to import" in m and "workbench.study.stages" in m
               for m in warned), warned
