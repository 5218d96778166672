"""The typed job result, its transport form, the stage registry and the study's design resolver."""

import math
import socket
from pathlib import Path

import numpy as np
import pytest

from workbench.errors import SpecError
from workbench.study import STAGES, JobResult, resolve_design, run_stage
from workbench.study.executors import execute_job
from workbench.study.result import json_safe
from workbench.study.spec import parse_study

ROOT = Path(__file__).resolve().parents[1]


def test_json_safe_gives_plain_json_values():
    out = json_safe({"a": np.float64(1.5), "b": np.int64(3), "c": np.bool_(True),
                     "d": float("nan"), "e": (1, np.array([2.0, np.inf])), 4: -math.inf})
    assert out == {"a": 1.5, "b": 3, "c": True, "d": None, "e": [1, [2.0, None]], "4": None}
    assert type(out["a"]) is float and type(out["b"]) is int and type(out["c"]) is bool


def test_job_result_round_trips_and_refuses_an_unknown_status():
    r = JobResult.success({"x": np.float32(0.25), "n": np.int32(2)}, {"trace": "t.npz"}, 1.5)
    assert r.ok and r.metrics == {"x": 0.25, "n": 2} and r.error is None
    assert JobResult.from_dict(r.to_dict()) == r
    with pytest.raises(ValueError, match="ok, failed"):
        JobResult("done")
    f = JobResult.failure("timed out after 2 s", 2.0)
    assert not f.ok and f.host == socket.gethostname()
    assert f.finished_at - f.started_at == pytest.approx(2.0, abs=0.05)


def test_stage_registry_names_the_stages_the_study_accepts():
    assert tuple(STAGES) == ("nominal", "codegen", "dart")
    with pytest.raises(SpecError, match="one of nominal, codegen, dart"):
        parse_study('[study]\nname = "s"\nstages = ["fly"]\n', "s.toml")


def test_run_stage_never_raises_for_a_bad_job(tmp_path):
    r = run_stage({}, "fly", None, tmp_path)
    assert r.status == "failed" and "unknown stage 'fly'" in r.error
    assert "nominal, codegen, dart" in r.error and "(at stages.py:" in r.error
    bad = run_stage({"mpc.terminal": "soft"}, "nominal", None, tmp_path, source="x.toml")
    assert bad.status == "failed" and "x.toml: mpc.terminal" in bad.error


def test_execute_job_stamps_a_nominal_result(tmp_path):
    study = parse_study('[study]\nname = "s"\n[base]\nwalk.n_steps = 1\nwalk.t_final = 0.3\n'
                        'mpc.schedule = "uniform_80ms_x20"\n', "s.toml")
    (job,) = study.jobs(tmp_path)
    r = execute_job(job)
    assert r.ok, r.error
    assert r.artifacts == {"trace": "trace.npz"} and (Path(job.workdir) / "trace.npz").is_file()
    assert r.metrics["n_vars"] == 40 and r.metrics["cp_err_rms_mm"] > 0
    assert r.host == socket.gethostname() and r.started_at <= r.finished_at
    assert 0 < r.wall_s <= r.finished_at - r.started_at + 1e-3


def test_resolve_design_of_a_real_study_file():
    d = resolve_design(ROOT / "studies" / "paper_nominal.toml", "D")
    assert d.name == "D" and d.schedule.name == "table2_3"
    with pytest.raises(SpecError, match="paper_nominal.toml: design: .*A, B, C, D.*'E'"):
        resolve_design(ROOT / "studies" / "paper_nominal.toml", "E")


def test_resolve_design_of_a_missing_file(tmp_path):
    with pytest.raises(SpecError, match="nope.toml: file: expected an existing study file"):
        resolve_design(tmp_path / "nope.toml", "D")


def test_trace_files_round_trip_and_deflate_what_compresses(tmp_path):
    import zipfile

    from workbench.study.traces import load_trace, save_trace

    rng = np.random.default_rng(3)
    trace = {"t": np.arange(5001) * 1e-3, "noise": rng.normal(size=(5001, 2)),
             "held": np.repeat(rng.normal(size=(50, 2)), 100, axis=0),
             "status": np.zeros(50, dtype=np.int64), "nan": np.array([np.nan, np.inf, -0.0])}
    path = tmp_path / "trace.npz"
    save_trace(trace, path)
    back = load_trace(path)
    with np.load(path) as z:  # numpy's own reader: a plain .npz
        assert sorted(z.files) == sorted(trace)
    for k, v in trace.items():
        assert back[k].dtype == v.dtype and back[k].shape == v.shape
        assert back[k].tobytes() == v.tobytes(), k  # bit for bit (-0.0, NaN)
    kind = {i.filename: i.compress_type for i in zipfile.ZipFile(path).infolist()}
    assert kind["noise.npy"] == zipfile.ZIP_STORED      # random floats: deflate gains nothing
    assert kind["held.npy"] == zipfile.ZIP_DEFLATED     # piecewise constant: it does
    assert kind["t.npy"] == zipfile.ZIP_DEFLATED
