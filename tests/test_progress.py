"""The progress of `workbench run` (issue 12): a live `rich` bar when stderr is a terminal (run
under a pseudo-terminal), plain lines without escape codes otherwise (a pipe), at a bounded
rate, and the current best design on the study's main metric, checked against the store."""

from __future__ import annotations

import io
import math
import os
import pty
import re
import select
import subprocess
import time

import pytest
from conftest import WORKBENCH

from workbench.report.analysis import RANK_METRIC
from workbench.study import Store, parse_study
from workbench.study import progress as prog
from workbench.study.progress import Best, Progress, main_metric

TINY = """
[study]
name = "tiny"
[base]
walk.n_steps = 1
walk.t_final = 0.5
mpc.schedule = "uniform_80ms_x20"
mpc.backend = "python"
[[designs]]
name = "A"
[[designs]]
name = "B"
mpc.schedule = "table2_3"
"""
THIRD = '[[designs]]\nname = "C"\nmpc.schedule = "table1"\n'
ESC = "\x1b"


def study_file(tmp_path, text=TINY, name="tiny.toml"):
    path = tmp_path / name
    path.write_text(text)
    return path


def cli(path, out) -> list[str]:
    return [*WORKBENCH, "run", str(path), "--out", str(out), "--workers", "1", "--no-report"]


def store_best(out) -> tuple[str, float]:
    """The best (design, value) on the main metric, straight from the store."""
    with Store(out) as store:
        rows = [r for r in store.rows() if r.ok and math.isfinite(r.metrics[RANK_METRIC])]
    best = min(rows, key=lambda r: (r.metrics[RANK_METRIC], r.design))
    return best.design, best.metrics[RANK_METRIC]


def run_in_pty(argv, env, timeout=120) -> tuple[int, str, str]:
    """Run argv with its stderr on the slave end of a pseudo-terminal (stdout a pipe); return
    (status, what the terminal received, stdout)."""
    master, slave = pty.openpty()
    proc = subprocess.Popen(argv, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
                            stderr=slave, env=env)
    os.close(slave)
    got, deadline = b"", time.monotonic() + timeout
    try:
        while time.monotonic() < deadline:
            ready, _, _ = select.select([master], [], [], 0.2)
            if ready:
                try:
                    chunk = os.read(master, 65536)
                except OSError:  # EIO: the child closed its end
                    break
                if not chunk:
                    break
                got += chunk
            elif proc.poll() is not None:
                break
        out = proc.communicate(timeout=max(1.0, deadline - time.monotonic()))[0]
    finally:
        os.close(master)
        if proc.poll() is None:
            proc.kill()
    return proc.returncode, got.decode("utf-8", "replace"), out.decode()


def test_live_bar_under_a_terminal(tmp_path):
    out = tmp_path / "out"
    env = dict(os.environ, TERM="xterm", COLUMNS="200")
    env.pop("TTY_INTERACTIVE", None)
    rc, screen, stdout = run_in_pty(cli(study_file(tmp_path), out), env)
    assert rc == 0, screen
    # rich's live display: cursor hidden while it runs and shown again, lines erased in place
    assert "\x1b[?25l" in screen and "\x1b[?25h" in screen, screen
    assert screen.count("\x1b[2K") >= 2, screen
    plain = re.sub(r"\x1b\[[0-9;?]*[A-Za-z]", "", screen)
    assert "2/2" in plain and "ETA" in plain and "elapsed" in plain, plain
    assert re.search(r" 2/2 ok 2 failed 0 elapsed \d+:\d\d:\d\d ETA ", plain), plain
    design, value = store_best(out)
    assert f"best {RANK_METRIC}: {design} {value:.3g} (nominal / nominal)" in plain, plain
    # the plain fallback's bar is not drawn on a terminal
    assert "[####" not in plain
    assert "ran 2 (2 ok, 0 failed), 0 already stored" in plain
    assert stdout == ""  # stdout is not redirected into the terminal's stream


def test_plain_lines_on_a_pipe(tmp_path):
    out = tmp_path / "out"
    # FORCE_COLOR makes rich treat a pipe as a terminal: the fallback is chosen by isatty
    env = dict(os.environ, TERM="xterm", FORCE_COLOR="1")
    res = subprocess.run(cli(study_file(tmp_path), out), capture_output=True, text=True,
                         env=env, timeout=120)
    assert res.returncode == 0, res.stderr
    assert ESC not in res.stderr and "\r" not in res.stderr, repr(res.stderr)
    lines = res.stderr.splitlines()
    bars = [ln for ln in lines if ln.startswith("[")]
    assert len(bars) == 2, lines  # 2 jobs: each is a twentieth or more of the study
    last = bars[-1]
    assert last.startswith("[" + "#" * 28 + "] 2/2  ok 2  failed 0  elapsed "), last
    assert "ETA 0:00" in last
    design, value = store_best(out)
    assert f"best {RANK_METRIC}: {design} {value:.3g} (nominal / nominal)" in last
    assert lines[-1] == "ran 2 (2 ok, 0 failed), 0 already stored"


def test_resumed_run_counts_the_stored_results_in_best(tmp_path):
    out = tmp_path / "out"
    first = subprocess.run(cli(study_file(tmp_path), out), capture_output=True, text=True,
                           timeout=120)
    assert first.returncode == 0, first.stderr
    more = study_file(tmp_path, TINY + THIRD, "more.toml")
    res = subprocess.run(cli(more, out), capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr
    lines = res.stderr.splitlines()
    assert "2 results already stored, 1 to run" in lines
    bars = [ln for ln in lines if ln.startswith("[")]
    assert len(bars) == 1 and " 1/1  ok 1  failed 0 " in bars[0], lines
    design, value = store_best(out)  # over all three designs, two of them from the first run
    assert f"best {RANK_METRIC}: {design} {value:.3g} (nominal / nominal)" in bars[0]


def test_no_progress_and_quiet_print_no_bar(tmp_path):
    for i, flag in enumerate(("--no-progress", "--quiet")):
        res = subprocess.run([*cli(study_file(tmp_path), tmp_path / f"o{i}"), flag],
                             capture_output=True, text=True, timeout=120)
        assert res.returncode == 0, res.stderr
        assert res.stderr.splitlines() == ["ran 2 (2 ok, 0 failed), 0 already stored"]


# --- the parts, without a run -----------------------------------------------------------------
def test_plain_rate_is_bounded_and_ends_with_the_last_job():
    stream = io.StringIO()
    bar = Progress(5000, stream=stream)
    bar.start()
    for i in range(5000):
        bar.update(i % 7 != 0, f"d{i} / nominal / s")
    bar.finish()
    lines = stream.getvalue().splitlines()
    assert len(lines) == 20, len(lines)  # every 250 jobs (a twentieth), the last one included
    assert [int(re.search(r"\] (\d+)/5000", ln)[1]) for ln in lines] == \
        list(range(250, 5001, 250))
    failed = sum(1 for i in range(5000) if i % 7 == 0)
    assert f"5000/5000  ok {5000 - failed}  failed {failed}  " in lines[-1]
    assert lines[-1].endswith("d4999 / nominal / s")


def test_plain_line_also_after_some_seconds(monkeypatch):
    now = [100.0]
    monkeypatch.setattr(prog.time, "monotonic", lambda: now[0])
    stream = io.StringIO()
    bar = Progress(1000, stream=stream)
    bar.start()
    bar.update(True)  # 1 of 1000: not yet due
    assert stream.getvalue() == ""
    now[0] += prog.PLAIN_SECONDS
    bar.update(True)  # 2 of 1000, but 10 s since the start
    assert stream.getvalue().count("\n") == 1 and " 2/1000 " in stream.getvalue()
    bar.update(True)
    assert stream.getvalue().count("\n") == 1


class FakeTerminal(io.StringIO):
    def isatty(self):
        return True


def test_live_only_on_an_interactive_terminal(monkeypatch):
    monkeypatch.delenv("TTY_INTERACTIVE", raising=False)
    monkeypatch.setenv("TERM", "xterm")
    assert prog._interactive(FakeTerminal())
    assert not prog._interactive(io.StringIO())
    monkeypatch.setenv("TERM", "dumb")  # a terminal that cannot redraw: plain lines
    stream = FakeTerminal()
    bar = Progress(2, stream=stream)
    assert not bar.tty
    bar.start()
    bar.update(True)
    bar.update(True)
    bar.finish()
    assert ESC not in stream.getvalue() and stream.getvalue().count("\n") == 2
    assert not Progress(2, stream=FakeTerminal(), enabled=False).tty


def test_best_skips_lost_failed_and_non_finite_results_and_keeps_stages_apart():
    best = Best()
    m = RANK_METRIC
    assert best.text() == ""
    assert best.offer(True, {m: 4.0}, "A", "nominal", "s1")
    assert not best.offer(True, {m: 1.0, "fell": True}, "B", "nominal", "s1")
    assert not best.offer(True, {m: 1.0, "diverged": True}, "B", "nominal", "s1")
    assert not best.offer(False, {m: 1.0}, "B", "nominal", "s1")
    assert not best.offer(True, {m: float("nan")}, "B", "nominal", "s1")
    assert not best.offer(True, {m: None}, "B", "nominal", "s1")
    assert not best.offer(True, {m: True}, "B", "nominal", "s1")
    assert not best.offer(True, {"other": 0.1}, "B", "nominal", "s1")
    assert not best.offer(True, {m: 5.0}, "C", "nominal", "s2")
    assert best.offer(True, {m: 4.0}, "0", "nominal", "s2")  # a tie goes to the first name
    assert best.offer(True, {m: 30.0}, "D", "dart", "s1")  # another stage: its own best
    assert best.text() == f"best {m}: 0 4 (nominal / s2); D 30 (dart / s1)"


def test_search_study_best_is_its_metric_on_its_scenario():
    assert prog.MAIN_METRIC == RANK_METRIC  # the report's ranking metric
    plain = parse_study(TINY, "tiny.toml")
    assert main_metric(plain) == RANK_METRIC
    search = parse_study(TINY + '[[scenarios]]\nname = "s1"\n[[scenarios]]\nname = "s2"\n'
                         '[search]\nminimise = "zmp_rate_rms"\nscenario = "s2"\n', "s.toml")
    assert main_metric(search) == "zmp_rate_rms"
    best = Best(main_metric(search), search.search["scenario"])
    assert not best.offer(True, {"zmp_rate_rms": 0.1}, "A", "nominal", "s1")
    assert best.offer(True, {"zmp_rate_rms": 0.5, RANK_METRIC: 1.0}, "B", "nominal", "s2")
    assert best.text() == "best zmp_rate_rms: B 0.5 (nominal / s2)"


@pytest.mark.parametrize("total", [0, 3])
def test_disabled_progress_prints_nothing(total):
    stream = io.StringIO()
    bar = Progress(total, skipped=2, stream=stream, enabled=False)
    bar.start()
    for _ in range(total):
        bar.update(True, "x", {RANK_METRIC: 1.0}, ("A", "nominal", "s"))
    bar.finish()
    assert stream.getvalue() == "" and bar.done == total
