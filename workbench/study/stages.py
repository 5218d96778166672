"""Stages a study runs on each design: ``nominal``, ``codegen`` and ``dart``.

`run_stage` is what the executors (local process pool, Dask workers) call. It never raises for
a failing design: it returns ``status = "failed"`` with the reason, so one bad design never
loses the results of the others.
"""

from __future__ import annotations

import time
import traceback
from pathlib import Path

import numpy as np

from ..config import Design, Scenario

STAGES = ("nominal", "codegen", "dart")


def save_trace(trace: dict, path: Path) -> None:
    np.savez_compressed(path, **{k: np.asarray(v) for k, v in trace.items()})


def load_trace(path) -> dict:
    with np.load(path, allow_pickle=False) as z:
        return {k: z[k] for k in z.files}


def _nominal(design: Design, scenario: Scenario, workdir: Path) -> tuple[dict, dict]:
    from ..sim.nominal import simulate_nominal

    res = simulate_nominal(design, scenario)
    save_trace(res.trace, workdir / "trace.npz")
    return res.metrics, {"trace": "trace.npz"}


def _codegen(design: Design, scenario: Scenario, workdir: Path) -> tuple[dict, dict]:
    from .. import codegen

    return codegen.run_stage(design, scenario, workdir)


def _dart(design: Design, scenario: Scenario, workdir: Path) -> tuple[dict, dict]:
    from ..sim.fullbody import run_fullbody

    res = run_fullbody(design, scenario, workdir)
    save_trace(res.trace, workdir / "trace.npz")
    artifacts = {"trace": "trace.npz"}
    if (workdir / "fullbody_settings.json").exists():
        artifacts["settings"] = "fullbody_settings.json"
    return res.metrics, artifacts


RUNNERS = {"nominal": _nominal, "codegen": _codegen, "dart": _dart}


def run_stage(design: dict, stage: str, scenario: dict | None, workdir: str | Path,
              source: str = "<study>", base_dir: str | Path | None = None) -> dict:
    """Run one stage of one design in one scenario.

    ``source`` names the study file in errors; relative paths in the design (schedule files,
    robot models) resolve against ``base_dir`` (default: the directory of ``source``).

    Returns ``{"status": "ok"|"failed", "metrics": dict, "artifacts": {name: path relative to
    workdir}, "error": str|None, "wall_s": float}``.
    """
    t0 = time.perf_counter()
    workdir = Path(workdir).resolve()
    try:
        if stage not in RUNNERS:
            raise ValueError(f"unknown stage {stage!r}, expected one of {', '.join(STAGES)}")
        workdir.mkdir(parents=True, exist_ok=True)
        d = Design.from_dict(design, source, base_dir)
        sc = Scenario.from_dict(scenario, source)
        metrics, artifacts = RUNNERS[stage](d, sc, workdir)
        return {"status": "ok", "metrics": _plain(metrics), "artifacts": artifacts,
                "error": None, "wall_s": time.perf_counter() - t0}
    except Exception as e:  # noqa: BLE001 - a failing design is a result, not a crash
        tb = traceback.extract_tb(e.__traceback__)
        where = f" (at {Path(tb[-1].filename).name}:{tb[-1].lineno})" if tb else ""
        return {"status": "failed", "metrics": {}, "artifacts": {},
                "error": f"{type(e).__name__}: {e}{where}", "wall_s": time.perf_counter() - t0}


def _plain(metrics: dict) -> dict:
    out = {}
    for k, v in metrics.items():
        if isinstance(v, (bool, np.bool_)):
            out[k] = bool(v)
        elif isinstance(v, (int, np.integer)):
            out[k] = int(v)
        elif isinstance(v, (float, np.floating)):
            out[k] = float(v)
        else:
            out[k] = v
    return out
