"""The tiny full-body study of the replay and browser tests: design D on TALOS, one step and a
closing step (a 3 s walk), a 90 N x 0.1 s lateral push at 1.2 s; run once per test module."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

STUDY = """
[study]
name = "tiny_replay"
stages = ["dart"]

[base]
robot.model = "talos"
mpc.schedule = "table2_3"
mpc.solve_period = 0.002
walk.n_steps = 1
walk.t_final = 0.3

[[designs]]
name = "D"

[[scenarios]]
name = "push"
pushes = [{ t = 1.2, force = [0.0, 90.0], duration = 0.1 }]
"""
#: the push of the study's scenario
PUSH_T, PUSH_F, PUSH_DURATION = 1.2, (0.0, 90.0), 0.1


def run_tiny_study(tmp: Path) -> Path:
    """Run the study with the workbench command (one worker); returns its output directory."""
    spec = tmp / "tiny.toml"
    spec.write_text(STUDY)
    out = tmp / "out"
    r = subprocess.run([sys.executable, "-m", "workbench.cli", "run", str(spec), "--out",
                        str(out), "--workers", "1"], capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stdout + r.stderr
    return out
