"""The stage registry: what a study runs on each design (``nominal``, ``codegen``, ``dart``).

`STAGES` maps a stage name to its runner ``(design, scenario, workdir, shares) -> (metrics,
artifacts)``; the study file is checked against it and `run_stage` (what the executors call)
dispatches on it. The nominal and dart stages run the design's MPC on the backend
`workbench.codegen.loop.choose` picks (``mpc.backend``; ``shares`` is how many walks of the run
share its build) and say which in the metrics ``mpc_backend``, ``mpc_backend_reason`` and
``mpc_build_s``.
`run_stage` never raises for a failing design: it returns a failed `JobResult` with the reason,
so one bad design never loses the results of the others.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path

from workbench.config import Design, Scenario
from workbench.study.result import FAILED, JobResult, error_text
from workbench.study.traces import TRACE_ARTIFACT, TRACE_FILE, save_trace

#: (design, scenario, workdir, shares) -> (metrics, artifacts: name -> path relative to workdir)
Runner = Callable[[Design, Scenario, Path, int], tuple[dict, dict]]


class _Backend:
    """The MPC backend of one job: the choice, and a controller factory recording its build.

    lazy: choose when the factory is called, on the design it is given (the dart stage: the
    design the MPC runs: the study's design when it names its robot (resolved at study time),
    the default robot's numbers for one that names none, another COM height with the
    ``mismatch_z_com`` option; choosing on the study's design would look up, and make, the
    cached numbers of a design no controller runs)."""

    def __init__(self, design: Design, shares: int, lazy: bool = False):
        from workbench.codegen import loop

        self.loop, self.shares, self.build_s = loop, shares, 0.0
        self.choice = None if lazy else loop.choose(design, n_walks=shares)

    def factory(self):
        """``(design, walk) -> Controller`` of the C backend, or None for the Python one (lazy:
        a factory that chooses, and makes the Python controller when the choice is Python)."""
        if self.choice is not None and self.choice.backend != "c":
            return None

        def make(design: Design, walk):
            if self.choice is None:
                self.choice = self.loop.choose(design, n_walks=self.shares)
                if self.choice.backend != "c":
                    from workbench.mpc.controller import make_controller
                    return make_controller(design, walk)
            ctrl = self.loop.compiled_controller(design, walk)
            self.build_s += ctrl.build_s
            return ctrl
        return make

    def metrics(self) -> dict:
        return {"mpc_backend": self.choice.backend, "mpc_backend_reason": self.choice.reason,
                "mpc_build_s": self.build_s}


def _nominal(design: Design, scenario: Scenario, workdir: Path, shares: int = 1
             ) -> tuple[dict, dict]:
    from workbench.sim.nominal import simulate_nominal

    backend = _Backend(design, shares)
    make = backend.factory()
    ctrl = make(design, design.make_walk()) if make else None
    res = simulate_nominal(design, scenario, controller=ctrl)
    save_trace(res.trace, workdir / TRACE_FILE)
    return {**res.metrics, **backend.metrics()}, {TRACE_ARTIFACT: TRACE_FILE}


def _codegen(design: Design, scenario: Scenario, workdir: Path, shares: int = 1
             ) -> tuple[dict, dict]:
    from workbench import codegen

    return codegen.run_stage(design, scenario, workdir)


def _dart(design: Design, scenario: Scenario, workdir: Path, shares: int = 1
          ) -> tuple[dict, dict]:
    from workbench.sim.fullbody import SETTINGS_FILE, run_fullbody

    backend = _Backend(design, shares, lazy=True)     # chosen on the robot's MPC design
    res = run_fullbody(design, scenario, workdir, controller=backend.factory())
    save_trace(res.trace, workdir / TRACE_FILE)
    artifacts = {TRACE_ARTIFACT: TRACE_FILE}
    if (workdir / SETTINGS_FILE).exists():
        artifacts["settings"] = SETTINGS_FILE
    return {**res.metrics, **backend.metrics()}, artifacts


#: stage name -> runner, in the order the study file documents them
STAGES: dict[str, Runner] = {"nominal": _nominal, "codegen": _codegen, "dart": _dart}


def run_stage(design: dict, stage: str, scenario: dict | None, workdir: str | Path,
              source: str = "<study>", base_dir: str | Path | None = None,
              shares: int = 1) -> JobResult:
    """Run one stage of one design (``Design.to_dict()`` form) in one scenario.

    ``source`` names the study file in errors; relative paths in the design (schedule files,
    robot models) resolve against ``base_dir`` (default: the directory of ``source``). The
    result's ``wall_s`` is the stage's own wall time; its artifacts are relative to ``workdir``.
    """
    t0 = time.perf_counter()
    workdir = Path(workdir).resolve()
    try:
        if stage not in STAGES:
            raise ValueError(f"unknown stage {stage!r}, expected one of {', '.join(STAGES)}")
        workdir.mkdir(parents=True, exist_ok=True)
        d = Design.from_dict(design, source, base_dir)
        sc = Scenario.from_dict(scenario, source)
        metrics, artifacts = STAGES[stage](d, sc, workdir, shares)
        return JobResult.success(metrics, artifacts, time.perf_counter() - t0)
    except Exception as err:  # noqa: BLE001 - a failing design is a result, not a crash
        return JobResult(FAILED, error=error_text(err), wall_s=time.perf_counter() - t0)
