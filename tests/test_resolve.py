"""One resolved design (issue 18): a design that names a robot gets the robot's numbers once, at
study resolution, in every stage and in its C package; results keyed by the files they read.

The robot's numbers are computed here from the model file (tomllib) and the URDF (pinocchio),
not taken from the code under test."""

import json
import math
import re
import sqlite3
from pathlib import Path

import numpy as np
import pytest
import tomllib

from workbench.cli import main
from workbench.sim.robot import MODELS_DIR, load_robot_spec
from workbench.study import load_study, resolve_design
from workbench.study.spec import stable_hash

TALOS = MODELS_DIR / "talos.toml"


def talos_numbers(path=TALOS) -> dict:
    """COM height, ZMP rectangle, lateral distance (the model file) and mass (pinocchio)."""
    import pinocchio as pin

    raw = tomllib.loads(Path(path).read_text())
    urdf = load_robot_spec(path).urdf
    model = pin.buildModelFromUrdf(str(urdf), pin.JointModelFreeFlyer())
    f = raw["feet"]
    return {"z_com": raw["walk"]["com_height"], "lateral": raw["walk"]["lateral"],
            "foot_length": f["length"] - 2 * f["zmp_margin"],
            "foot_width": f["width"] - 2 * f["zmp_margin"],
            "mass": sum(i.mass for i in model.inertias)}


STUDY = """
[study]
name = "resolve"
stages = {stages}
[base]
mpc.schedule = "table2_3"
mpc.backend = "python"
walk.n_steps = 1
walk.t_final = 0.5
[[designs]]
name = "robot"
robot.model = "{model}"
[[designs]]
name = "plain"
[[scenarios]]
name = "nominal"
"""


def write_study(tmp_path, model="talos", stages='["nominal"]', name="study.toml"):
    p = tmp_path / name
    p.write_text(STUDY.format(model=model, stages=stages))
    return p


def copy_model(tmp_path, name="robot.toml", edit=None) -> Path:
    """A copy of talos.toml in tmp_path (its URDF and meshes still from example-robot-data)."""
    text = TALOS.read_text()
    if edit:
        for old, new in edit.items():
            assert old in text
            text = text.replace(old, new)
    p = tmp_path / name
    p.write_text(text)
    return p


# --- one resolved design ---------------------------------------------------------------------
def test_study_resolves_a_robot_design_once_and_keeps_a_plain_one(tmp_path):
    study = load_study(write_study(tmp_path))
    robot, plain = study.designs
    want = talos_numbers()
    p = robot.params
    assert p["model.z_com"] == want["z_com"] and p["walk.lateral"] == want["lateral"]
    assert math.isclose(p["model.foot_length"], want["foot_length"], abs_tol=1e-15)
    assert math.isclose(p["model.foot_width"], want["foot_width"], abs_tol=1e-15)
    assert math.isclose(p["model.mass"], want["mass"], rel_tol=1e-12)
    # a design without robot.model keeps today's defaults
    from workbench.config import KEYS

    for k in ("model.z_com", "model.foot_length", "model.foot_width", "walk.lateral",
              "model.mass"):
        assert plain.params[k] == KEYS[k][0]
    assert plain.inputs == {}
    assert set(robot.inputs) == {"robot.model", "robot.urdf"}
    # workbench codegen's design is the resolved one
    d = resolve_design(tmp_path / "study.toml", "robot")
    assert math.isclose(d.omega, math.sqrt(9.81 / want["z_com"]), rel_tol=1e-15)
    assert any("resolved against robot talos" in n for n in study.notes)


def test_each_job_names_the_files_it_reads(tmp_path):
    study = load_study(write_study(tmp_path, stages='["nominal", "codegen", "dart"]'))
    roles = {(j.design, j.stage): set(j.inputs) for j in study.jobs(tmp_path / "out")}
    body = {"robot.model", "robot.urdf", "robot.srdf", "robot.meshes"}
    assert roles[("robot", "nominal")] == {"robot.model", "robot.urdf"}
    assert roles[("robot", "codegen")] == body          # its vectors: a short DART walk
    assert roles[("robot", "dart")] == body
    assert roles[("plain", "nominal")] == roles[("plain", "codegen")] == set()
    assert roles[("plain", "dart")] == body             # the default robot, talos
    job = next(j for j in study.jobs(tmp_path / "out") if j.design == "plain"
               and j.stage == "dart")
    assert Path(job.inputs["robot.model"][0]).name == "talos.toml"
    import hashlib

    assert job.inputs["robot.model"][1] == hashlib.sha256(TALOS.read_bytes()).hexdigest()
    assert any("1 designs name no robot.model" in n for n in study.notes)


def test_paper_nominal_designs_and_keys_unchanged():
    """Designs without a robot: the params are Design.to_dict() and the hash the one stores
    were keyed by before (params without the name, plus the named table's rows)."""
    from workbench.config import Design

    root = Path(__file__).resolve().parents[1]
    study = load_study(root / "studies" / "paper_nominal.toml")
    for dp in study.designs:
        d = Design.from_dict(dp.params, "x")
        assert dp.params == d.to_dict() and dp.params["model.z_com"] == 0.8
        old = {k: v for k, v in d.to_dict().items() if k != "name"}
        old["schedule.resolved"] = d.schedule.to_dict()["rows"]
        assert dp.hash == stable_hash(old)
        assert dp.inputs == {}


def test_dart_preparation_of_a_resolved_design_changes_nothing():
    from workbench.config import Design
    from workbench.sim.fullbody.preparation import prepare
    from workbench.sim.robot_design import resolve_robot_design

    d = Design.from_dict({"robot.model": "talos", "walk.n_steps": 2, "mpc.adapt": "location"})
    r = resolve_robot_design(d)
    assert prepare(r).changed == {}
    assert prepare(r).design is r
    assert r.mpc.t_touchdown_min == tomllib.loads(TALOS.read_text())["walk"]["touchdown_freeze"]
    # the MPC's belief may still differ from the robot (dart option mismatch_z_com)
    S = prepare(r, {**__import__("workbench.sim.fullbody.options", fromlist=["x"])
                    .default_options(), "mismatch_z_com": 1.1})
    assert S.design_mpc.model.z_com == pytest.approx(1.1 * 0.87, abs=1e-15)
    assert S.design.model.z_com == 0.87
    # a design without a robot: the preparation puts in the default robot's numbers
    assert set(prepare(Design.from_dict({"walk.n_steps": 2})).changed) >= {"model.z_com"}


@pytest.mark.slow
def test_talos_package_has_the_robots_numbers_and_passes_its_dart_vectors(tmp_path):
    from workbench.codegen import generate_package
    from workbench.codegen.library import CompiledLibrary, verify_package
    from workbench.codegen.vectors import read_vectors

    write_study(tmp_path)
    design = resolve_design(tmp_path / "study.toml", "robot")
    pkg = generate_package(design, tmp_path / "pkg", "daqp", n_vectors=100)
    assert pkg.test_failed == 0 and pkg.test_passed == pkg.n_vectors     # make test: 1e-9 m
    want = talos_numbers()
    cfg = (tmp_path / "pkg" / "cpmpc_config.h").read_text()
    omega = float(re.search(r"#define CPMPC_OMEGA ([0-9.eE+-]+)", cfg).group(1))
    assert omega == pytest.approx(math.sqrt(9.81 / 0.87), rel=1e-14)
    assert omega == pytest.approx(math.sqrt(9.81 / want["z_com"]), rel=1e-14)
    meta = json.loads((tmp_path / "pkg" / "cpmpc_package.json").read_text())
    rob = meta["robot"]
    import hashlib

    assert Path(rob["model"]).resolve() == TALOS.resolve()
    assert rob["model_sha256"] == hashlib.sha256(TALOS.read_bytes()).hexdigest()
    assert rob["urdf_sha256"] == hashlib.sha256(Path(rob["urdf"]).read_bytes()).hexdigest()
    assert meta["design"]["model.foot_length"] == pytest.approx(want["foot_length"], abs=1e-15)
    assert meta["design"]["model.foot_width"] == pytest.approx(want["foot_width"], abs=1e-15)
    # the ZMP rectangle the vectors constrain: single-support rows span the robot's rectangle
    v = read_vectors(tmp_path / "pkg" / "test_vectors.bin")
    spans = {}
    for a, lb, ub in zip(v["con_a"].reshape(-1, 2), v["con_lb"].ravel(), v["con_ub"].ravel()):
        if np.isfinite(lb) and np.isfinite(ub) and ub > lb and ub - lb < 1.0:
            axis = int(np.argmax(np.abs(a)))
            spans.setdefault(axis, []).append(round(float(ub - lb), 9))
    assert min(spans[0]) == pytest.approx(want["foot_length"], abs=1e-9)
    assert min(spans[1]) == pytest.approx(want["foot_width"], abs=1e-9)
    # the vectors recorded in DART: through the C step against the Python step at 1e-9 m
    tags = json.loads((tmp_path / "pkg" / "vector_tags.json").read_text())
    dart = [i for i, t in enumerate(tags) if t.startswith("dart@")]
    assert len(dart) == meta["n_dart_vectors"] >= 8
    assert max(float(tags[i].split("@")[1]) for i in dart) > 0.9 + 0.1   # into the first step
    from workbench.codegen.build import build_shared

    so = build_shared(tmp_path / "pkg", tmp_path / "b.so")
    ver = verify_package(tmp_path / "pkg", CompiledLibrary(tmp_path / "pkg", so), indices=dart)
    assert ver["n"] == len(dart) and ver["max_zmp_diff_m"] <= 1e-9
    assert ver["status_mismatches"] == 0
    # the codegen stage's columns of them
    from workbench.codegen.stage import _dart_check

    m = _dart_check(design, tmp_path / "pkg", so)
    assert m["n_dart_vectors"] == len(dart) and m["dart_max_zmp_diff_m"] <= 1e-9
    assert m["dart_status_mismatches"] == 0


# --- results keyed by what they read ---------------------------------------------------------
def run(study, out, *extra):
    return main(["run", str(study), "--out", str(out), "--workers", "1", "--quiet",
                 "--no-report", *extra])


def ran(err: str) -> tuple[int, int]:
    m = re.search(r"ran (\d+) .* (\d+) already stored", err)
    return int(m.group(1)), int(m.group(2))


@pytest.mark.slow
def test_editing_a_robot_model_reruns_exactly_the_jobs_that_read_it(tmp_path, capsys):
    model = copy_model(tmp_path)
    study = write_study(tmp_path, model="robot.toml")
    other = tmp_path / "notes.toml"
    other.write_text("x = 1\n")
    out = tmp_path / "out"
    assert run(study, out) == 0
    assert ran(capsys.readouterr().err) == (2, 0)
    # an unrelated file: nothing reruns, nothing is stale
    other.write_text("x = 2\n")
    assert run(study, out) == 0
    err = capsys.readouterr().err
    assert ran(err) == (0, 2) and "stale" not in err
    # the model file (a value that does not change the MPC's numbers): its job only
    model.write_text(model.read_text().replace("swing_clearance = 0.05",
                                               "swing_clearance = 0.06"))
    assert run(study, out) == 0
    err = capsys.readouterr().err
    assert ran(err) == (1, 1)
    assert "1 stored result is stale: robot.toml changed" in err.replace(str(tmp_path) + "/", "")
    # a stored failure whose inputs did not change is not retried; once they change, it is
    db = sqlite3.connect(out / "results.sqlite")
    with db:
        db.execute("UPDATE results SET status = 'failed', error = 'x' WHERE design = 'robot'")
    db.close()
    assert run(study, out) == 1
    assert ran(capsys.readouterr().err) == (0, 2)
    model.write_text(model.read_text().replace("com_height = 0.87", "com_height = 0.86"))
    assert run(study, out) == 0
    assert ran(capsys.readouterr().err) == (1, 1)
    rows = {r[0]: r for r in sqlite3.connect(out / "results.sqlite").execute(
        "SELECT design, status, params, inputs FROM results")}
    assert rows["robot"][1] == "ok" and json.loads(rows["robot"][2])["model.z_com"] == 0.86
    assert json.loads(rows["plain"][3]) == {}


def test_a_store_of_an_older_version_is_migrated(tmp_path):
    """A results table without the inputs column gets it; its rows: a job that reads files is
    stale, one that reads none stays valid while its params match."""
    from workbench.study.runner import plan
    from workbench.study.store import Store

    study = load_study(write_study(tmp_path))
    out = tmp_path / "out"
    jobs = study.jobs(out)
    from workbench.study.result import JobResult

    with Store(out) as st:
        for j in jobs:
            st.put(j, JobResult.success({"x": 1.0}, {}, 0.1), "old")
        st.db.execute("ALTER TABLE results DROP COLUMN inputs")
        st.db.commit()
    with Store(out) as st:
        cols = [r[1] for r in st.db.execute("PRAGMA table_info(results)")]
        assert cols[-1] == "inputs"
        stale: dict = {}
        _, todo = plan(study, st, str(out), False, stale)
    assert [j.design for j in todo] == ["robot"]
    assert list(stale) == ["stored without a record of the files it read (an older store)"]


# --- bad input: one line, exit 2, before any job ------------------------------------------------
@pytest.mark.parametrize("edit,stages,key", [
    ({'left_sole_frame = "left_sole_link"': 'left_sole_frame = "left_sole_lnk"'}, '["nominal"]',
     "feet.left_sole_frame"),
    ({'left_body = "leg_left_6_link"': 'left_body = "leg_left_7_link"'}, '["nominal"]',
     "feet.left_body"),
    ({'"leg_left_4_joint",': '"leg_left_44_joint",'}, '["nominal"]', "ik.joints"),
    ({"com_height = 0.87": "com_height = 1.3"}, '["dart"]', "walk.com_height"),
    ({"lateral = 0.17": "lateral = 0.05"}, '["nominal"]', "walk.lateral"),
    ({'group_state = "half_sitting"': 'group_state = "half_sitting"\n'
      'joints = { leg_left_5_joint = 0.4 }'}, '["dart"]', "posture"),
])
def test_bad_robot_model_is_one_line_exit_2_before_any_job(tmp_path, capsys, edit, stages, key):
    model = copy_model(tmp_path, edit=edit)
    study = write_study(tmp_path, model="robot.toml", stages=stages)
    out = tmp_path / "out"
    assert run(study, out) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and err.startswith("error: ")
    assert key in err and (str(model) in err or "study.toml" in err)
    assert not out.exists()                                  # no job started, no store


def test_unreachable_walk_of_the_default_robot_dart_stage_exit_2(tmp_path, capsys):
    """A design without robot.model runs the dart stage on the default robot: a stride beyond
    its model's walk.max_stride is refused before any job, naming the model file."""
    p = tmp_path / "s.toml"
    p.write_text(STUDY.format(model="talos", stages='["dart"]').replace(
        "walk.n_steps = 1", "walk.n_steps = 1\nwalk.stride = 0.6"))
    assert run(p, tmp_path / "out") == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "walk.max_stride" in err and "talos.toml" in err
    assert not (tmp_path / "out").exists()


def test_study_values_the_robot_replaces_are_said_and_equal_designs_run_once(tmp_path):
    p = tmp_path / "s.toml"
    p.write_text(STUDY.format(model="talos", stages='["nominal"]') + """
[[designs]]
name = "robot_tall"
robot.model = "talos"
model.z_com = 0.95
""")
    study = load_study(p)
    assert [d.name for d in study.designs] == ["robot", "plain"]
    assert any("robot_tall is identical to robot once resolved" in n for n in study.notes)
    assert any("replaces the study's model.z_com" in n for n in study.notes)
