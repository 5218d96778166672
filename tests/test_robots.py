"""The shipped robots beyond TALOS (models/g1.toml, romeo.toml, icub.toml): each loads, stands
and walks a short walk of design D in DART; bad model files are one-line errors naming the key."""

import pathlib

import pytest

from workbench.config import Design
from workbench.errors import SpecError
from workbench.sim.dart_world import DartWorld
from workbench.sim.fullbody import prepare, run_fullbody
from workbench.sim.ik import KinematicModel
from workbench.sim.robot import MODELS_DIR, load_robot_spec

#: robot -> stride [m] it walks (see models/README.md, "The shipped robots")
STRIDES = {"g1": 0.2, "romeo": 0.1, "icub": 0.1}


def design(model, stride, n_steps=2):
    return Design.from_dict({"name": "D", "mpc.schedule": "table2_3", "mpc.terminal": "none",
                             "mpc.solve_period": 0.002, "walk.n_steps": n_steps,
                             "walk.stride": stride, "robot.model": str(model)}, source="test")


@pytest.mark.parametrize("robot", sorted(STRIDES))
def test_shipped_robot_stands_and_walks_in_dart(robot):
    spec = load_robot_spec(robot)
    km = KinematicModel(spec)
    r = run_fullbody(design(robot, STRIDES[robot]))
    m = r.metrics
    assert not m["fell"], m["fall_reason"]
    assert m["sim_time_s"] == pytest.approx(design(robot, STRIDES[robot]).duration, abs=0.01)
    # DART's mass is pinocchio's: links without <inertial> are massless in both (G1: 4 links)
    assert m["mass_kg"] == pytest.approx(km.mass, abs=1e-3)
    # it stood on its soles at the model's COM height and moved forward by the walk's length
    x = r.trace["x"]
    assert x[-1, 0] - x[0, 0] == pytest.approx(2 * STRIDES[robot], abs=0.05)
    assert m["cp_err_rms_mm"] < 30.0


def _variant(tmp_path, robot, old, new):
    text = (MODELS_DIR / f"{robot}.toml").read_text()
    assert old in text
    p = tmp_path / f"{robot}_bad.toml"
    p.write_text(text.replace(old, new))
    return p


def _one_line(err, path, key):
    s = str(err.value)
    assert "\n" not in s and str(path) in s and key in s, s


def test_missing_frame(tmp_path):
    p = _variant(tmp_path, "g1", 'left_sole_frame = "left_ankle_roll_link"',
                 'left_sole_frame = "left_sole_nowhere"')
    with pytest.raises(SpecError) as e:
        KinematicModel(load_robot_spec(p))
    _one_line(e, p, "feet.left_sole_frame")


def test_posture_out_of_joint_limits(tmp_path):
    p = _variant(tmp_path, "g1", "left_knee_joint = 0.6", "left_knee_joint = 4.0")
    with pytest.raises(SpecError) as e:
        KinematicModel(load_robot_spec(p))
    _one_line(e, p, "posture.joints.left_knee_joint")


def test_sole_outside_its_links_geometry(tmp_path):
    # 0.2 m ahead of the G1's contact spheres (which span x -0.05..0.12 m in the link)
    p = _variant(tmp_path, "g1", "sole_offset = [0.035, 0.0, -0.035]",
                 "sole_offset = [0.235, 0.0, -0.035]")
    spec = load_robot_spec(p)
    with pytest.raises(SpecError) as e:
        DartWorld(spec, KinematicModel(spec))
    _one_line(e, p, "feet.sole_offset")


def test_sole_on_a_y_up_collada_mesh_is_accepted():
    # iCub's foot mesh is COLLADA Y_UP: read as is, its long axis would be y and the declared
    # 0.14 m sole (along x) would lie outside it
    spec = load_robot_spec("icub")
    w = DartWorld(spec, KinematicModel(spec))
    assert w.foot_bodies["left"].getName() == "l_foot"


def test_unreachable_com_height(tmp_path):
    p = _variant(tmp_path, "g1", "com_height = 0.64", "com_height = 0.95")
    with pytest.raises(SpecError) as e:
        prepare(design(p, 0.2))
    _one_line(e, p, "walk.com_height")


def test_skip_absent_drops_only_joints_the_urdf_lacks(tmp_path):
    p = _variant(tmp_path, "romeo", "skip_absent = true", "skip_absent = false")
    with pytest.raises(SpecError) as e:
        KinematicModel(load_robot_spec(p))
    _one_line(e, p, "posture.group_state")
    spec = load_robot_spec("romeo")
    assert "LToePitch" not in spec.posture and "LKneePitch" in spec.posture
    assert pathlib.Path(spec.urdf).name == "romeo.urdf"


def test_controller_table_gives_the_robots_option_defaults(tmp_path):
    from workbench.config import Scenario
    from workbench.sim.fullbody import resolve_options
    p = tmp_path / "g1c.toml"
    p.write_text((MODELS_DIR / "g1.toml").read_text() + "\n[controller]\nzmp_gain = 0.0135\n")
    spec = load_robot_spec(p)
    assert resolve_options(design(p, 0.2), Scenario(), spec)["zmp_gain"] == 0.0135
    d = design(p, 0.2).with_updates(**{"dart.zmp_gain": 0.001})
    assert resolve_options(d, Scenario(), spec)["zmp_gain"] == 0.001        # the design wins
    p.write_text((MODELS_DIR / "g1.toml").read_text() + "\n[controller]\nzmp_gian = 0.01\n")
    with pytest.raises(SpecError) as e:
        resolve_options(design(p, 0.2), Scenario(), load_robot_spec(p))
    _one_line(e, p, "controller.zmp_gian")


@pytest.mark.parametrize("robot", sorted(STRIDES))
def test_declared_sole_carries_the_robot_where_the_model_says(robot):
    """Standing still with the COM shifted: the ZMP of DART's contact forces on the declared
    sole boxes equals the COM-based ZMP x - z x'' / (g + z'') within 1 mm and the COM's ground
    point; each sole box's footprint is the declared rectangle around its sole frame."""
    import numpy as np

    from workbench.sim.ik import WholeBodyIK, foot_pose

    spec = load_robot_spec(robot)
    km = KinematicModel(spec)
    S = prepare(design(robot, STRIDES[robot]))
    target = np.array([0.01, 0.005])
    q, err = WholeBodyIK(km).solve(S.q0, np.r_[target, spec.com_height],
                                   foot_pose(0, spec.lateral / 2, 0, S.sole_z),
                                   foot_pose(0, -spec.lateral / 2, 0, S.sole_z), np.eye(3),
                                   iters=30)
    assert err < 1e-8
    w = DartWorld(spec, km)
    w.set_configuration(q)
    w.place_on_ground()
    for side, y in (("left", spec.lateral / 2), ("right", -spec.lateral / 2)):
        fp = w.sole_footprints()[side]
        assert np.allclose(np.sort(fp[:, 0]), [-spec.foot_length / 2] * 2
                           + [spec.foot_length / 2] * 2, atol=1e-6)
        assert np.allclose(np.sort(fp[:, 1]), [y - spec.foot_width / 2] * 2
                           + [y + spec.foot_width / 2] * 2, atol=1e-6)
    zero = np.zeros(len(w.dart_idx))
    errs = []
    for k in range(1500):           # the springs of the joints outside the IK settle first
        w.command(q, zero)
        w.step()
        if k > 1300:
            zmp, fz, _ = w.contact_state()
            c = w.skel.getCOM()
            a = w.skel.getCOMLinearAcceleration()
            errs.append(np.linalg.norm(zmp - (c[:2] - c[2] * a[:2] / (9.81 + a[2]))))
            assert fz == pytest.approx(w.skel.getMass() * 9.81, rel=1e-3)
    assert max(errs) < 1e-3
    assert np.allclose(zmp, target, atol=2e-3)
