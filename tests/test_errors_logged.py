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


# --- machine info: a broken install is "broken", with its reason, not "not installed" ----------

def _lib(tmp_path, monkeypatch, name: str, body: str) -> str:
    (tmp_path / f"{name}.py").write_text(body)
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.delitem(sys.modules, name, raising=False)
    return name


def test_a_library_that_fails_to_import_is_broken_with_its_reason_and_a_warning(
        tmp_path, monkeypatch, caplog):
    from workbench import machine

    bad = _lib(tmp_path, monkeypatch, "wb_test_broken_lib",
               "raise ImportError('libfoo.so: undefined symbol: bar')\n")
    dep = _lib(tmp_path, monkeypatch, "wb_test_lib_missing_dep", "import wb_test_no_such_dep\n")
    ok = _lib(tmp_path, monkeypatch, "wb_test_fine_lib", "__version__ = '1.2.3'\n")
    monkeypatch.setattr(machine, "VERSIONED", (bad, dep, ok, "wb_test_not_there"))
    with caplog.at_level(logging.WARNING, logger=machine.__name__):
        info = machine.machine_info()
    assert info[bad] == "broken (ImportError: libfoo.so: undefined symbol: bar)", info
    assert info[dep].startswith("broken (ModuleNotFoundError") and \
        "wb_test_no_such_dep" in info[dep], info
    assert info[ok] == "1.2.3" and info["wb_test_not_there"] == "not installed", info
    warned = " | ".join(r.getMessage() for r in caplog.records)
    assert bad in warned and "undefined symbol" in warned and dep in warned, warned
    assert "wb_test_not_there" not in warned, warned


# --- the report: what it cannot draw is logged with the reason ----------------------------------

def _row(**kw):
    from workbench.study.store import Row

    base = dict(design_hash="h", stage="dart", scenario_hash="s", design="A", scenario="walk",
                params={"name": "A"}, scenario_params={}, status="ok", metrics={}, error=None,
                artifacts={}, wall_s=1.0, started_at=None, finished_at=None, host=None,
                version=None)
    base.update(kw)
    return Row(**base)


def test_a_replay_whose_trace_cannot_be_read_is_logged_with_the_reason(tmp_path, caplog):
    from workbench.report import build
    from workbench.report.document import Document
    from workbench.study.traces import TRACE_ARTIFACT

    (tmp_path / "A_dart.npz").write_bytes(b"not a trace")
    rows = [_row(artifacts={TRACE_ARTIFACT: "A_dart.npz"}),
            _row(design="B", artifacts={TRACE_ARTIFACT: "missing.npz"})]
    doc = Document("t")
    with caplog.at_level(logging.WARNING, logger=build.__name__):
        build._replays(rows, tmp_path, doc)
    assert doc.blocks == []  # nothing to link
    warned = [r.getMessage() for r in caplog.records if r.levelno == logging.WARNING]
    assert len(warned) == 2, warned
    assert all("no 3D replay" in m and "unreadable" in m for m in warned), warned
    assert warned[0].startswith("A / dart / walk") and "missing.npz" in warned[1], warned


def test_the_report_does_not_silently_take_talos_for_a_robot_it_cannot_read(tmp_path, caplog):
    from workbench.report import build

    (tmp_path / "settings.json").write_text("{not json")
    unreadable = _row(params={"name": "A", "robot.model": "mybot"},
                      artifacts={"settings": "settings.json"})
    with caplog.at_level(logging.WARNING, logger=build.__name__):
        assert build._robot_model(unreadable, tmp_path) == "mybot"
    warned = [r.getMessage() for r in caplog.records if r.levelno == logging.WARNING]
    assert len(warned) == 1 and "settings.json" in warned[0] and "mybot" in warned[0], warned
    # the run's own record wins; without one, the design's robot, else the workbench's default
    (tmp_path / "good.json").write_text('{"robot": {"source": "models/other.toml"}}')
    assert build._robot_model(_row(params={"robot.model": "mybot"},
                                   artifacts={"settings": "good.json"}), tmp_path) == \
        "models/other.toml"
    from workbench.sim.robot_design import DEFAULT_ROBOT

    assert build._robot_model(_row(), tmp_path) == DEFAULT_ROBOT


# --- the CLI: warnings on stderr, one line each; -v adds the debug ones -------------------------

def test_the_cli_prints_warnings_as_one_line_and_debug_only_with_verbose(tmp_path, capsys):
    from workbench import cli

    log = logging.getLogger("workbench.test_cli_logging")

    def _cmd(args):
        log.warning("first line\nsecond line")
        log.debug("a detail")
        return 0

    parser = cli.build_parser
    try:
        cli.build_parser = lambda: _with(parser(), _cmd)
        assert cli.main(["list", "plugins"]) == 0
        err = capsys.readouterr().err
        assert err == "warning: first line second line\n", err
        assert cli.main(["list", "plugins", "-v"]) == 0
        err = capsys.readouterr().err.splitlines()
        assert err == ["warning: first line second line",
                       "debug: workbench.test_cli_logging: a detail"], err
        assert cli.main(["--verbose", "list", "plugins"]) == 0
        assert len(capsys.readouterr().err.splitlines()) == 2
    finally:
        cli.build_parser = parser
        cli.configure_logging(False)
    handlers = [h for h in logging.getLogger("workbench").handlers if isinstance(h, cli._OneLine)]
    assert len(handlers) == 1  # once, however often main runs


def _with(parser, func):
    parser._subparsers._group_actions[0].choices["list"].set_defaults(func=func)
    return parser
