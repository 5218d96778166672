"""`workbench model new URDF` and `workbench model check FILE` on example-robot-data's humanoids:
the file written from each URDF, with no hand edit, passes the check; bad files exit 2 with one
line naming the file and the key."""

import pytest

from workbench.cli import main
from workbench.report.model_check import check_model
from workbench.sim.robot import MODELS_DIR, example_robot_data_share, load_robot_spec
from workbench.tomlio import tomllib

#: example-robot-data's humanoids with two feet (robots/...)
HUMANOIDS = {
    "talos": "talos_data/robots/talos_reduced_box.urdf",
    "g1": "g1_description/urdf/g1_29dof_rev_1_0.urdf",
    "romeo": "romeo_description/urdf/romeo.urdf",
    "icub": "icub_description/robots/icub_reduced.urdf",
}


def run_cli(capsys, *argv):
    rc = main(list(argv))
    out = capsys.readouterr()
    return rc, out.out, out.err


@pytest.mark.parametrize("robot", sorted(HUMANOIDS))
def test_model_new_gives_a_file_model_check_accepts(tmp_path, capsys, monkeypatch, robot):
    urdf = example_robot_data_share() / "robots" / HUMANOIDS[robot]
    if robot == "g1":  # a path relative to the working directory (dartpy reads it as a URI)
        monkeypatch.chdir(urdf.parents[2])
        urdf = urdf.relative_to(urdf.parents[2])
    out = tmp_path / f"{robot}.toml"
    rc, _, err = run_cli(capsys, "model", "new", str(urdf), "--out", str(out))
    assert rc == 0, err
    raw = tomllib.loads(out.read_text())
    # the guesses are the robot's own: the feet are the hand-written model's feet (TALOS: the
    # links carrying its sole boxes), the legs its IK joints
    ref = load_robot_spec(robot)
    assert (raw["feet"]["left_body"], raw["feet"]["right_body"]) == \
        (ref.left_foot_body, ref.right_foot_body)
    assert set(raw["ik"]["joints"]) == set(ref.ik_joints)
    assert "# guess" in out.read_text()
    facts, problems = check_model(str(out), dart=False)
    assert problems == []
    assert any(f.startswith("COM height reachable") for f in facts)
    # the COM height chosen lies in the range the check measures independently (its own grid)
    lo, hi = (float(x) for x in facts[1].split(": ")[1].split(" m")[0].split(" - "))
    assert lo - 0.01 <= raw["walk"]["com_height"] <= hi + 0.01
    # never overwritten without --force
    rc, _, err = run_cli(capsys, "model", "new", str(urdf), "--out", str(out))
    lines = [ln for ln in err.splitlines() if ln.startswith("error:")]
    assert rc == 2 and len(lines) == 1 and "--force" in lines[0] and str(out) in lines[0]


def test_model_check_stands_and_walks_in_dart(capsys):
    rc, out, err = run_cli(capsys, "model", "check", "g1")
    assert rc == 0, err
    assert "stands 2 s in DART" in out and "walks 4 steps of design D in DART" in out
    assert "fell" not in out and out.strip().endswith("g1: ok")


@pytest.mark.parametrize("old,new,key", [
    ('left_body = "left_ankle_roll_link"', 'left_body = "left_ankle_link"', "feet.left_body"),
    ("left_knee_joint = 0.6", "left_knee_joint = 4.0", "posture.joints.left_knee_joint"),
    ("sole_offset = [0.035, 0.0, -0.035]", "sole_offset = [0.035, 0.2, -0.035]",
     "feet.sole_offset"),
    ("com_height = 0.64", "com_height = 0.9", "walk.com_height"),
])
def test_model_check_bad_file_is_one_line_exit_2(tmp_path, capsys, old, new, key):
    text = (MODELS_DIR / "g1.toml").read_text()
    assert old in text
    p = tmp_path / "bad.toml"
    p.write_text(text.replace(old, new))
    rc, _, err = run_cli(capsys, "model", "check", str(p), "--no-dart")
    lines = [ln for ln in err.splitlines() if ln.startswith("error:")]
    assert rc == 2 and len(lines) == 1, err
    assert str(p) in lines[0] and key in lines[0], lines[0]


@pytest.mark.parametrize("old,new,key", [
    # issue 21's four: a missing frame, a posture out of joint limits, a sole outside its
    # link's geometry, an unreachable COM height (in the key's range: only the IK can tell)
    ('left_sole_frame = "left_ankle_roll_link"', 'left_sole_frame = "left_sole_nowhere"',
     "feet.left_sole_frame"),
    ("left_knee_joint = 0.6", "left_knee_joint = 4.0", "posture.joints.left_knee_joint"),
    ("sole_offset = [0.035, 0.0, -0.035]", "sole_offset = [0.035, 0.2, -0.035]",
     "feet.sole_offset"),
    ("com_height = 0.64", "com_height = 0.9", "walk.com_height"),
    # and one the key table refuses when the file is read (a COM height in centimetres)
    ("com_height = 0.64", "com_height = 64", "walk.com_height"),
])
def test_a_studys_bad_robot_model_stops_it_before_any_job(tmp_path, capsys, old, new, key):
    model = tmp_path / "bad_g1.toml"
    model.write_text((MODELS_DIR / "g1.toml").read_text().replace(old, new))
    study = tmp_path / "s.toml"
    study.write_text(f'[study]\nname = "s"\nstages = ["dart"]\n\n[base]\n'
                     f'robot.model = "{model.name}"\nwalk.n_steps = 2\n\n'
                     f'[[designs]]\nname = "D"\nmpc.schedule = "table2_3"\n')
    out = tmp_path / "out"
    rc, _, err = run_cli(capsys, "run", str(study), "--out", str(out), "--workers", "1")
    lines = [ln for ln in err.splitlines() if ln.startswith("error:")]
    assert rc == 2 and len(lines) == 1, err
    assert lines[0].startswith(f"error: {model}: {key}: expected "), lines[0]
    assert not out.exists()                             # no job started, nothing written


def test_model_new_names_the_foot_links_that_lack_geometry(tmp_path, capsys):
    # example-robot-data's simple humanoid has no geometry on its legs: no sole to guess
    urdf = example_robot_data_share() / "robots" / "simple_humanoid_description" / "urdf" / \
        "simple_humanoid.urdf"
    rc, _, err = run_cli(capsys, "model", "new", str(urdf), "--out", str(tmp_path / "s.toml"))
    lines = [ln for ln in err.splitlines() if ln.startswith("error:")]
    assert rc == 2 and len(lines) == 1
    assert "feet:" in lines[0] and "LLEG_LINK1" in lines[0] and "sole rectangle" in lines[0]
    assert not (tmp_path / "s.toml").exists()


def test_a_guessed_joint_at_its_limit_is_written_inside_it():
    from workbench.report.model_new import _inside

    lim = 0.7853981633974483  # pi / 4: rounded to 5 decimals it is 0.7854, outside
    assert round(lim, 4) > lim
    for v in (lim, lim + 1e-3, 2.0):
        w = _inside(v, -lim, lim)
        assert -lim <= w <= lim and abs(w - lim) < 1e-5
    assert -lim <= _inside(-lim, -lim, lim) <= -lim + 1e-5
    assert _inside(0.123456789, -lim, lim) == 0.12346


def test_model_new_turns_isb_foot_frames_and_model_check_accepts(tmp_path, capsys):
    # example-robot-data's human: ISB frames (y up, z to the right) in every link, so neither
    # the foot frames nor the base are z up; the guess reads up and left from where the feet
    # and the base are
    import numpy as np
    import pinocchio as pin

    urdf = example_robot_data_share() / "robots" / "human_description" / "robots" / "human.urdf"
    out = tmp_path / "human.toml"
    rc, _, err = run_cli(capsys, "model", "new", str(urdf), "--out", str(out))
    assert rc == 0, err
    raw = tomllib.loads(out.read_text())
    # independently of the code under test: pinocchio at the written posture and base turn
    m = pin.buildModelFromUrdf(str(urdf), pin.JointModelFreeFlyer())
    d, q = m.createData(), pin.neutral(m)
    for j, v in raw["posture"]["joints"].items():
        q[m.joints[m.getJointId(j)].idx_q] = v
    q[3:7] = pin.Quaternion(pin.rpy.rpyToMatrix(*raw["posture"]["base_rpy"])).coeffs()
    pin.framesForwardKinematics(m, d, q)
    turn = pin.rpy.rpyToMatrix(*raw["feet"]["sole_rpy"])
    for side in ("left", "right"):
        R = d.oMf[m.getFrameId(raw["feet"][f"{side}_sole_frame"])].rotation @ turn
        assert R[:, 2] @ [0, 0, 1] > np.cos(np.radians(1.0)), side    # the sole is flat
        assert R[:, 0] @ [1, 0, 0] > np.cos(np.radians(1.0)), side    # and faces +x
    pl, pr = (d.oMf[m.getFrameId(f"{s}_foot")].translation for s in ("left", "right"))
    assert pl[1] - pr[1] > 0.1                                # the left foot is on the left
    assert 0.1 < raw["walk"]["lateral"] < 0.3                 # the stance, not 0
    assert d.oMi[1].translation[2] - max(pl[2], pr[2]) > 0.5  # the base above the feet
    facts, problems = check_model(str(out), dart=False)
    assert problems == [], problems
    assert any(f.startswith("COM height reachable") for f in facts)
