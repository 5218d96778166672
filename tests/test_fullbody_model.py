"""Robot model files, bad model input, and the pinocchio <-> DART mapping (fast tests)."""

import pathlib
import re

import numpy as np
import pinocchio as pin
import pytest

from workbench.config import Design
from workbench.errors import SpecError
from workbench.sim.dart_world import DartWorld
from workbench.sim.fullbody import prepare
from workbench.sim.ik import KinematicModel
from workbench.sim.robot import MODELS_DIR, load_robot_spec

README = MODELS_DIR / "README.md"
TALOS = MODELS_DIR / "talos.toml"


def annotated_example() -> str:
    m = re.search(r"```toml\n(.*?)```", README.read_text(), re.DOTALL)
    assert m, "models/README.md must contain the annotated ```toml example"
    return m.group(1)


def write_model(tmp_path, text, name="robot.toml") -> pathlib.Path:
    p = tmp_path / name
    p.write_text(text)
    return p


@pytest.fixture(scope="module")
def talos():
    spec = load_robot_spec("talos")
    return spec, KinematicModel(spec)


def test_annotated_example_loads_and_is_talos(tmp_path):
    spec = load_robot_spec(write_model(tmp_path, annotated_example()))
    ref = load_robot_spec(TALOS)
    for f in ("name", "urdf", "srdf", "posture", "left_sole", "right_sole", "foot_length",
              "foot_width", "zmp_margin", "com_height", "lateral", "ik_joints", "servo_gain",
              "hold_stiffness", "ankle_joints"):
        assert getattr(spec, f) == getattr(ref, f), f
    assert spec.urdf.exists() and spec.urdf.name == "talos_reduced_box.urdf"
    # the half-sitting posture comes from the SRDF, not from the file
    assert spec.posture["leg_left_4_joint"] == pytest.approx(0.859395)


def _variant(tmp_path, old, new):
    text = TALOS.read_text()
    assert old in text
    return write_model(tmp_path, text.replace(old, new))


@pytest.mark.parametrize("old,new,key", [
    ('talos_reduced_box.urdf"', 'no_such_robot.urdf"', "robot.urdf"),
    ('example-robot-data = "dist:example-robot-data"', 'example-robot-data = "empty_pkg"',
     "robot.urdf"),
    ('example-robot-data = "dist:example-robot-data"', 'example-robot-data = "no_dir"',
     "packages.example-robot-data"),
    ('example-robot-data = "dist:example-robot-data"', 'example-robot-data = "dist:nope-data"',
     "packages.example-robot-data"),
    ('group_state = "half_sitting"', 'group_state = "crouch"', "posture.group_state"),
    ('width = 0.13\n', 'width = "wide"\n', "feet.width"),
    ('actuation]\ntype = "servo"', 'actuation]\ntype = "torque"', "actuation.type"),
])
def test_bad_model_file(tmp_path, old, new, key):
    (tmp_path / "empty_pkg").mkdir()
    with pytest.raises(SpecError) as e:
        load_robot_spec(_variant(tmp_path, old, new))
    assert e.value.key == key
    assert e.value.source.endswith("robot.toml")
    assert "\n" not in str(e.value)


def test_missing_mesh_package(tmp_path):
    # a package directory that has the URDF but not the meshes
    import shutil
    spec = load_robot_spec("talos")
    share = spec.packages["example-robot-data"]
    pkg = tmp_path / "pkg"
    (pkg / "robots/talos_data/robots").mkdir(parents=True)
    (pkg / "robots/talos_data/srdf").mkdir(parents=True)
    shutil.copy(spec.urdf, pkg / "robots/talos_data/robots/")
    shutil.copy(share / "robots/talos_data/srdf/talos.srdf", pkg / "robots/talos_data/srdf/")
    p = _variant(tmp_path, 'example-robot-data = "dist:example-robot-data"',
                 f'example-robot-data = "{pkg}"')
    with pytest.raises(SpecError) as e:
        load_robot_spec(p)
    assert e.value.key == "packages" and "missing" in str(e.value.got)


@pytest.mark.parametrize("old,new,key", [
    ('left_sole_frame = "left_sole_link"', 'left_sole_frame = "left_shoe"', "feet.left_sole_frame"),
    ('torso_frame = "torso_2_link"', 'torso_frame = "chest"', "ik.torso_frame"),
    ('"leg_right_6_joint",\n]', '"leg_right_7_joint",\n]', "ik.joints"),
])
def test_unknown_names(tmp_path, old, new, key):
    with pytest.raises(SpecError) as e:
        KinematicModel(load_robot_spec(_variant(tmp_path, old, new)))
    assert e.value.key == key


D_KEYS = {"mpc.schedule": "table2_3", "mpc.solve_period": 0.002, "walk.n_steps": 2}


def test_posture_with_a_foot_off_the_ground(tmp_path):
    p = _variant(tmp_path, 'group_state = "half_sitting"',
                 'group_state = "half_sitting"\njoints = { leg_left_4_joint = 1.3 }')
    d = Design.from_dict({**D_KEYS, "robot.model": str(p)}, source="study.toml")
    with pytest.raises(SpecError) as e:
        prepare(d)
    assert e.value.key == "posture" and e.value.source == str(p)


def test_unreachable_walk(tmp_path):
    p = _variant(tmp_path, "max_stride = 0.3\n", "")
    d = Design.from_dict({**D_KEYS, "walk.stride": 0.7, "robot.model": str(p)}, source="s.toml")
    with pytest.raises(SpecError) as e:
        prepare(d)
    assert e.value.key == "walk.com_height" and "step 2" in e.value.expected
    assert "stride 0.7" in e.value.expected
    d = Design.from_dict({**D_KEYS, "walk.stride": 0.35, "robot.model": "talos"}, source="s.toml")
    with pytest.raises(SpecError) as e:
        prepare(d)
    assert e.value.key == "walk.max_stride"


def test_initial_pose_on_the_ground(talos):
    d = Design.from_dict({**D_KEYS, "robot.model": "talos"}, source="s")
    S = prepare(d)
    spec, km = talos
    w = DartWorld(spec, km)
    w.set_configuration(S.q0)
    corners = w.sole_corner_z()
    for side in ("left", "right"):                      # flat and exactly on z = 0
        assert np.abs(corners[side]).max() < 1e-6
    L, R, _, com = km.fk(S.q0)
    assert com[2] == pytest.approx(spec.com_height, abs=1e-6)
    f0, f1 = S.walk.footprints[:2]
    feet = {f0.side: f0, f1.side: f1}
    assert np.allclose(L.translation[:2], feet["left"].center, atol=1e-6)
    assert np.allclose(R.translation[:2], feet["right"].center, atol=1e-6)
    # the design got the robot's parameters
    assert S.design.values["model.z_com"] == spec.com_height
    assert S.design.values["walk.lateral"] == spec.lateral
    assert S.design.values["model.foot_width"] == pytest.approx(
        spec.foot_width - 2 * spec.zmp_margin)


def test_joint_mapping_pinocchio_dart(talos):
    """A random configuration set through the name mapping puts every link where pinocchio
    says, and both give the same COM."""
    spec, km = talos
    w = DartWorld(spec, km)
    m, data = km.model, km.data
    rng = np.random.default_rng(3)
    bounded = (np.abs(m.lowerPositionLimit) < 1e3) & (np.abs(m.upperPositionLimit) < 1e3)
    lo = np.where(bounded, m.lowerPositionLimit, -1.0)
    hi = np.where(bounded, m.upperPositionLimit, 1.0)
    q = lo + (hi - lo) * rng.random(m.nq)
    q[0:3] = [0.3, -0.2, 1.1]
    quat = pin.Quaternion(pin.rpy.rpyToMatrix(0.2, -0.1, 0.7))
    q[3:7] = [quat.x, quat.y, quat.z, quat.w]
    w.set_configuration(q)
    pin.forwardKinematics(m, data, q)
    pin.updateFramePlacements(m, data)
    n = 0
    for i in range(w.skel.getNumBodyNodes()):
        bn = w.skel.getBodyNode(i)
        if not m.existFrame(bn.getName()):
            continue
        M = data.oMf[m.getFrameId(bn.getName())]
        T = bn.getWorldTransform()
        assert np.allclose(T.translation(), M.translation, atol=1e-9), bn.getName()
        assert np.allclose(T.rotation(), M.rotation, atol=1e-9), bn.getName()
        n += 1
    assert n > 30
    assert np.allclose(w.skel.getCOM(), pin.centerOfMass(m, data, q), atol=1e-9)
    # and back
    assert np.allclose(w.configuration()[7:], q[7:]) and np.allclose(w.configuration()[:3], q[:3])
    # DART orders like pinocchio (q[7+i] <-> dof 6+i), the mapping is by name anyway
    assert [w.skel.getDof(int(j)).getName() for j in w.dart_idx] == w.map_names
    assert len(w.map_names) == w.ndof - 6 == m.nv - 6


def test_contact_zmp_matches_com_zmp_standing(talos):
    """Standing still with the COM shifted forward: the ZMP from DART's contact forces equals the
    COM-based ZMP x - z x'' / (g + z'') within 1 mm."""
    from workbench.sim.ik import WholeBodyIK, foot_pose

    spec, km = talos
    d = Design.from_dict({**D_KEYS, "robot.model": "talos"}, source="s")
    S = prepare(d)
    ik = WholeBodyIK(km)
    q, err = ik.solve(S.q0, np.array([0.03, 0.015, spec.com_height]),
                      foot_pose(0, spec.lateral / 2, 0, S.sole_z),
                      foot_pose(0, -spec.lateral / 2, 0, S.sole_z), np.eye(3), iters=30)
    assert err < 1e-8
    w = DartWorld(spec, km)
    w.set_configuration(q)
    w.place_on_ground()
    zero = np.zeros(len(w.dart_idx))
    errs = []
    for k in range(700):
        w.command(q, zero)
        w.step()
        if k > 400:
            zmp, fz, _ = w.contact_state()
            c = w.skel.getCOM()
            a = w.skel.getCOMLinearAcceleration()
            p_com = c[:2] - c[2] * a[:2] / (9.81 + a[2])
            errs.append(np.linalg.norm(zmp - p_com))
            assert fz == pytest.approx(w.skel.getMass() * 9.81, rel=1e-3)
    assert max(errs) < 1e-3
    assert np.allclose(zmp, [0.03, 0.015], atol=2e-3)   # where the IK put the COM


def test_the_models_touchdown_freeze_floors_an_adapting_designs_freeze(tmp_path, talos):
    """``walk.touchdown_freeze`` (TALOS 0.2 s) raises an adapting design's mpc.t_touchdown_min
    to it on that robot, keeps a larger one, and leaves a fixed design as it is; a negative
    one is refused naming the key."""
    from workbench.sim.fullbody.preparation import design_for_robot

    spec, km = talos
    assert spec.touchdown_freeze == 0.2
    for own, expected in ((0.1, 0.2), (0.35, 0.35)):
        d = Design.from_dict({**D_KEYS, "robot.model": "talos", "mpc.adapt": "location",
                              "mpc.t_touchdown_min": own}, source="s")
        assert design_for_robot(d, spec, km.mass).mpc.t_touchdown_min == expected
    d = Design.from_dict({**D_KEYS, "robot.model": "talos"}, source="s")
    assert design_for_robot(d, spec, km.mass).mpc.t_touchdown_min == d.mpc.t_touchdown_min
    p = _variant(tmp_path, "touchdown_freeze = 0.2\n", "touchdown_freeze = -0.1\n")
    with pytest.raises(SpecError) as e:
        load_robot_spec(p)
    assert e.value.key == "walk.touchdown_freeze" and e.value.source == str(p)
