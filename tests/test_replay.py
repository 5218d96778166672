"""The replay data of a full-body run and the replay page, against independent computations:
the recorded joints (by name) put pinocchio's soles where DART's sole boxes are, the support
polygon is scipy's hull of the soles in contact, the push is the scenario's, recording changes
nothing of the run, the int16 quantisation is within its bound, and the report links a replay
and embeds a filmstrip. One tiny study (a 3 s walk) for the module."""

import json
import re

import numpy as np
import pinocchio as pin
import pytest
from replay_study import PUSH_DURATION, PUSH_F, PUSH_T, run_tiny_study
from scipy.spatial import ConvexHull

from workbench.report.replay import dequantise, quantise, run_data
from workbench.report.replay_robot import robot_asset, skeleton
from workbench.sim.fullbody.replay_rec import REPLAY_PERIOD
from workbench.sim.robot import load_robot_spec
from workbench.study.traces import load_trace


@pytest.fixture(scope="module")
def study(tmp_path_factory):
    out = run_tiny_study(tmp_path_factory.mktemp("replay"))
    (trace_file,) = out.glob("runs/**/trace.npz")
    return out, load_trace(trace_file)


def test_joint_positions_at_50_hz_by_name_put_the_soles_where_dart_has_them(study):
    _, tr = study
    t = tr["replay_t"]
    assert np.allclose(np.diff(t), REPLAY_PERIOD, atol=1e-6)
    assert t[0] == 0.0 and t[-1] >= tr["t"][-1] - REPLAY_PERIOD
    assert tr["replay_q"].dtype == np.float32 and tr["replay_base"].dtype == np.float32
    names = [str(n) for n in tr["replay_joint_names"]]
    spec = load_robot_spec("talos")
    m = pin.buildModelFromUrdf(str(spec.urdf), pin.JointModelFreeFlyer())
    assert sorted(names) == sorted(m.names[2:])       # every joint, by name
    assert np.ptp(tr["replay_q"][:, names.index("leg_left_4_joint")]) > 0.05   # the knee moves
    d = m.createData()
    soles = [m.getFrameId(f) for f in (spec.left_sole, spec.right_sole)]
    for k in range(0, len(t), 17):
        q = pin.neutral(m)
        q[:7] = tr["replay_base"][k]
        q[:7][3:] /= np.linalg.norm(q[3:7])
        for j, name in enumerate(names):
            q[m.joints[m.getJointId(name)].idx_q] = tr["replay_q"][k, j]
        pin.framesForwardKinematics(m, d, q)
        for s, f in enumerate(soles):
            # DART's sole box corners (their centre in xy) against pinocchio's sole frame
            centre = tr["replay_soles"][k, s].mean(axis=0)
            assert np.linalg.norm(d.oMf[f].translation[:2] - centre) < 2e-3, (k, s)


def test_support_polygon_is_the_hull_of_the_soles_in_contact(study):
    _, tr = study
    n_single = n_double = 0
    for k in range(len(tr["replay_t"])):
        c = tr["replay_contact"][k]
        poly = tr["replay_support"][k]
        poly = poly[np.isfinite(poly[:, 0])]
        if not c.any():
            assert len(poly) == 0
            continue
        pts = np.concatenate([tr["replay_soles"][k, s] for s in (0, 1) if c[s]]).astype(float)
        hull = ConvexHull(pts)
        # its vertices are sole corners (a collinear one may stay), its area the hull's
        assert np.abs(poly[:, None, :] - pts[None]).sum(axis=2).min(axis=1).max() < 1e-6
        x, y = poly[:, 0].astype(float), poly[:, 1].astype(float)
        area = 0.5 * (np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1)))   # CCW: > 0
        assert area == pytest.approx(hull.volume, rel=1e-4)
        n_double += int(c.all())
        n_single += int(c.sum() == 1)
    assert n_single > 10 and n_double > 10


def test_push_is_recorded_as_the_scenario_gave_it(study):
    _, tr = study
    (t0, t1), f, p = tr["push_t"][0], tr["push_force"][0], tr["push_point"][0]
    dt = tr["t"][1] - tr["t"][0]
    assert len(tr["push_t"]) == 1
    assert t0 == pytest.approx(PUSH_T, abs=1e-9)
    assert t1 == pytest.approx(PUSH_T + PUSH_DURATION - dt, abs=1e-9)
    assert np.allclose(f, [*PUSH_F, 0.0])
    # the torso origin at the push, about the COM height above the floor, near the walk
    assert 0.8 < p[2] < 1.3 and abs(p[0]) < 0.4 and abs(p[1]) < 0.2
    data = run_data(tr, "x")
    assert data["pushes"][0]["t1"] == pytest.approx(PUSH_T + PUSH_DURATION, abs=1e-9)


def test_recording_changes_nothing_of_the_run(monkeypatch):
    from workbench.config import Design, Scenario
    from workbench.sim.fullbody import run_fullbody
    from workbench.sim.fullbody.replay_rec import ReplayRecorder

    d = Design.from_dict({"mpc.schedule": "table2_3", "mpc.solve_period": 0.002,
                          "walk.n_steps": 1, "walk.t_final": 0.3, "mpc.backend": "python",
                          "robot.model": "talos"}, source="t")
    sc = Scenario.from_dict({"name": "push", "pushes": [
        {"t": 0.5, "force": [0.0, 90.0], "duration": 0.1}], "duration": 0.8}, "t")
    a = run_fullbody(d, sc).trace
    monkeypatch.setattr(ReplayRecorder, "sample", lambda self, i, c: None)
    monkeypatch.setattr(ReplayRecorder, "push", lambda self, i, f: None)
    b = run_fullbody(d, sc).trace
    assert len(b["replay_t"]) == 0 and len(a["replay_t"]) > 10
    for k in ("xi", "x", "p", "p_meas", "solve_P", "feet"):
        assert np.array_equal(a[k], b[k], equal_nan=True), k


def test_quantisation_is_within_half_a_step_and_keeps_nan():
    rng = np.random.default_rng(1)
    a = rng.normal(size=(50, 7)) * 3.0
    a[3, 2] = np.nan
    d = quantise(a)
    back = dequantise(d).reshape(a.shape)
    assert np.isnan(back[3, 2]) and np.isfinite(np.delete(back.ravel(), 3 * 7 + 2)).all()
    ok = np.isfinite(a)
    assert np.abs(back[ok] - a[ok]).max() <= d["s"] / 2 + 1e-12
    assert d["s"] == pytest.approx(np.nanmax(np.abs(a)) / 32767)


def test_robot_asset_keeps_every_visual_geometry_on_its_joint():
    spec = load_robot_spec("talos")
    m = pin.buildModelFromUrdf(str(spec.urdf), pin.JointModelFreeFlyer())
    vis = pin.buildGeomFromUrdf(m, str(spec.urdf), pin.GeometryType.VISUAL,
                                package_dirs=[str(p.parent) for p in spec.packages.values()])
    a = json.loads(robot_asset("talos"))
    assert [g["name"] for g in a["geoms"]] == [g.name for g in vis.geometryObjects]
    assert [a["joints"][g["joint"]]["name"] for g in a["geoms"]] == \
        [m.names[g.parentJoint] for g in vis.geometryObjects]
    n_tri = sum(m_["n_tri"] for m_ in a["meshes"])
    assert 5_000 < n_tri < 30_000                     # decimated from 159 k, still a robot
    # every mesh decodes to in-range indices
    import base64
    for me in a["meshes"]:
        v = np.frombuffer(base64.b64decode(me["v"]), "<f4").reshape(-1, 3)
        f = np.frombuffer(base64.b64decode(me["f"]), "<u4" if me["wide"] else "<u2")
        assert len(f) == 3 * me["n_tri"] and f.max() < len(v)
        assert np.abs(v).max() < 0.5                  # link-local, metres


def test_skeleton_is_pinocchio_forward_kinematics(study):
    _, tr = study
    k = [0, len(tr["replay_t"]) // 2]
    pts, segs, labels = skeleton("talos", tr["replay_base"][k], tr["replay_q"][k],
                                 tr["replay_joint_names"])
    spec = load_robot_spec("talos")
    # the sole points: the recorded soles' centres (DART), as in the test above
    for i, kk in enumerate(k):
        for s, name in enumerate((spec.left_sole, spec.right_sole)):
            j = labels.index(name)
            centre = tr["replay_soles"][kk, s].mean(axis=0)
            assert np.linalg.norm(pts[i, j, :2] - centre) < 2e-3
    assert all(0 <= a < pts.shape[1] and 0 <= b < pts.shape[1] for a, b in segs)


def test_report_links_the_replay_and_embeds_the_filmstrip(study):
    out, _ = study
    md = (out / "report.md").read_text()
    page = (out / "report.html").read_text()
    assert "[D / dart / push](replay/dart_D_push.html)" in md
    assert "href='replay/dart_D_push.html'" in page
    assert re.search(r"!\[Filmstrip of D, dart, push[^\]]*\]\(figures/film_dart_D_push\.png\)",
                     md)
    assert "alt='Filmstrip of D, dart, push" in page
    replay = out / "replay" / "dart_D_push.html"
    text = replay.read_text()
    # nothing from the network: the scripts are the three files beside the page, the pages'
    # code written once per directory, not into every page
    assert re.findall(r"<script src='([^']+)'", text) == ["meshcat.min.js", "talos_robot.js",
                                                           "replay_page.js"]
    from workbench.report.replay import JS
    assert (out / "replay" / "replay_page.js").read_text() == JS and "MeshCat.THREE" not in text
    assert "http://" not in text and "https://" not in text
    sizes = {p.name: p.stat().st_size for p in (out / "replay").iterdir()}
    print("replay sizes [B]:", sizes)
    assert sizes["talos_robot.js"] < 400_000 and sizes["dart_D_push.html"] < 100_000


def test_filmstrip_frames_include_the_push_and_the_fall(study):
    from workbench.report.build import FILMSTRIP_FRAMES, film_frames
    from workbench.study.result import OK
    from workbench.study.store import Row

    def row(**metrics):
        return Row("d", "dart", "s", "D", "push", {}, {}, OK, metrics, None, {}, 1.0, 0.0, 1.0,
                   "h", "v")

    _, tr = study
    t = tr["replay_t"]
    frames, marks = film_frames(row(fell=False), tr)
    # the push's first sample is a frame, and one 0.2 s after it; still FILMSTRIP_FRAMES frames
    k_push = int(np.searchsorted(t, PUSH_T - 1e-9))
    assert k_push in frames and marks[k_push] == "push"
    assert "push + 0.2 s" in marks.values()
    assert len(frames) == FILMSTRIP_FRAMES and frames[0] == 0 and frames[-1] == len(t) - 1
    # a run that fell: its fall is a frame, named (here by hand at 2.0 s on the real trace)
    frames, marks = film_frames(row(fell=True, fall_time_s=2.0, fall_reason="torso_tilt"), tr)
    k_fall = int(np.searchsorted(t, 2.0 - 1e-9))
    assert marks[k_fall] == "fell at 2.00 s" and k_fall in frames and k_push in frames
    # the equally spaced frames the events did not take stay equally spaced
    even = np.linspace(0, len(t) - 1, FILMSTRIP_FRAMES).round().astype(int)
    assert len(set(frames) & set(even)) >= FILMSTRIP_FRAMES - 3


def test_replay_page_says_fell_at_t(study, tmp_path):
    from workbench.report.replay import JS, write_replay

    out, tr = study
    data = run_data(tr, "x", (2.31, "torso_tilt"))
    assert data["fall"] == {"t": 2.31, "reason": "torso_tilt",
                            "text": "fell at 2.31 s (torso_tilt)"}
    assert run_data(tr, "x")["fall"] is None
    page = write_replay(tr, tmp_path / "replay" / "fell.html", "D / dart / push", "talos",
                        (2.31, "torso_tilt")).read_text()
    assert "<div id='fell' hidden>fell at 2.31 s (torso_tilt)</div>" in page
    assert "&#8212; fell at 2.31 s (torso_tilt)</span>" in page      # in the title line too
    # the page shows it from the fall's time on, and at the last sample (the run stops there)
    assert "fell.hidden = !(D.fall && (T[frame] >= D.fall.t - 1e-6 || frame === n - 1));" in JS
    # the report's own replay of a run that did not fall says nothing of a fall
    text = (out / "replay" / "dart_D_push.html").read_text()
    assert "<div id='fell' hidden></div>" in text and "id='fellnote'" not in text


def test_a_non_talos_replay_names_its_own_robots_meshes(tmp_path):
    """The replay directory's robot file of a G1 is the G1's (`g1_robot.js`), and its meshes
    are read from the G1 URDF's own mesh files (the URDF's `<mesh filename>`s), none of
    TALOS's."""
    from workbench.report.replay import write_assets
    from workbench.sim.robot_design import mesh_files

    name = write_assets(tmp_path, "g1")
    assert name == "g1_robot.js"
    text = (tmp_path / name).read_text()
    a = json.loads(text[text.index("{"):text.rindex("}") + 1])
    assert a["name"] == "g1"
    files = {m["file"] for m in a["meshes"]}
    g1 = {p.name for _, p in mesh_files(load_robot_spec("g1"))}
    talos = {p.name for _, p in mesh_files(load_robot_spec("talos"))}
    assert "pelvis.STL" in files and len(files) > 20
    assert files <= g1 and not files & talos
