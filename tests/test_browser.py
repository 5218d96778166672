"""The report and a 3D replay in a real browser (headless Chromium over the DevTools protocol):
no console errors, screenshots that are not blank, the slider changes the picture, and the
robot the page draws is pinocchio's forward kinematics of the recorded joints.

Skipped only when no Chromium binary is found (``.ci/run`` installs Debian's ``chromium``)."""

import io
import json

import numpy as np
import pinocchio as pin
import pytest
from browser import Browser, find_chromium
from PIL import Image
from replay_study import run_tiny_study

from workbench.sim.robot import load_robot_spec
from workbench.study.traces import load_trace

CHROMIUM = find_chromium()
pytestmark = pytest.mark.skipif(CHROMIUM is None, reason="no chromium binary found (the Debian "
                                "package chromium; .ci/run installs it)")


@pytest.fixture(scope="module")
def out(tmp_path_factory):
    return run_tiny_study(tmp_path_factory.mktemp("browser"))


@pytest.fixture()
def browser():
    b = Browser(CHROMIUM)
    yield b
    b.close()


def _pixels(png: bytes) -> np.ndarray:
    return np.asarray(Image.open(io.BytesIO(png)).convert("RGB"), dtype=float)


def _not_blank(img: np.ndarray) -> None:
    """More than a flat colour: many distinct colours and a real spread."""
    colours = len(np.unique(img.reshape(-1, 3).astype(np.uint8), axis=0))
    assert colours > 200 and img.std() > 10, (colours, img.std())


def test_report_page_opens_without_errors(out, browser):
    browser.open((out / "report.html").as_uri())
    assert browser.problems() == []
    _not_blank(_pixels(browser.screenshot()))
    # the replay link is there and points at an existing file
    href = browser.eval("document.querySelector(\"a[href^='replay/']\").getAttribute('href')")
    assert (out / href).is_file()
    # the filmstrip image is embedded and decoded
    assert browser.eval("Array.from(document.images).filter(i => i.alt.startsWith('Filmstrip')"
                        " && i.complete && i.naturalWidth > 300).length") == 1


def test_replay_plays_and_the_slider_moves_the_robot(out, browser):
    page = out / "replay" / "dart_D_push.html"
    browser.open(page.as_uri(), settle=2.0)
    assert browser.eval("typeof window.replay") == "object"
    n = browser.eval("window.replay.frames")
    assert n > 100
    shots = {}
    for k in (0, n // 2):
        browser.eval(f"var s = document.getElementById('slider'); s.value = '{k}'; "
                     "s.dispatchEvent(new Event('input')); 0")
        browser.wait(0.5)
        assert browser.eval("window.replay.frame()") == k
        shots[k] = _pixels(browser.screenshot())
        _not_blank(shots[k])
    diff = np.abs(shots[0] - shots[n // 2]).max(axis=2)
    assert (diff > 30).mean() > 0.002, (diff > 30).mean()     # the robot moved on screen
    # play runs the time forward
    browser.eval("window.replay.show(0); document.getElementById('play').click(); 0")
    browser.wait(1.0)
    assert browser.eval("window.replay.frame()") > 10
    assert browser.problems() == []


def test_replay_draws_pinocchio_forward_kinematics(out, browser):
    """The page's world matrix of every visual geometry at one frame against pinocchio's
    placement of that geometry for the recorded configuration (float32 data: 1 mm)."""
    (trace_file,) = out.glob("runs/**/trace.npz")
    tr = load_trace(trace_file)
    browser.open((out / "replay" / "dart_D_push.html").as_uri())
    k = len(tr["replay_t"]) // 2
    browser.eval(f"window.replay.show({k}); 0")
    got = json.loads(browser.eval("JSON.stringify(window.replay.matrices())"))
    spec = load_robot_spec("talos")
    m = pin.buildModelFromUrdf(str(spec.urdf), pin.JointModelFreeFlyer())
    vis = pin.buildGeomFromUrdf(m, str(spec.urdf), pin.GeometryType.VISUAL,
                                package_dirs=[str(p.parent) for p in spec.packages.values()])
    q = pin.neutral(m)
    q[:7] = tr["replay_base"][k]
    q[3:7] /= np.linalg.norm(q[3:7])
    for j, name in enumerate(tr["replay_joint_names"]):
        q[m.joints[m.getJointId(str(name))].idx_q] = tr["replay_q"][k, j]
    d, gd = m.createData(), vis.createData()
    pin.forwardKinematics(m, d, q)
    pin.updateGeometryPlacements(m, d, vis, gd)
    assert len(got) == len(vis.geometryObjects)
    for g, M in zip(gd.oMg, got):
        M = np.array(M).reshape(4, 4).T                  # three.js: column-major
        assert np.abs(M[:3, 3] - g.translation).max() < 1e-3
        assert np.abs(M[:3, :3] - g.rotation).max() < 1e-3


def test_replay_of_a_fall_says_fell_at_t(out, browser):
    """A replay page of a run that fell (the real trace, the fall given by hand at 2.0 s):
    nothing before the fall, "fell at 2.00 s (torso_tilt)" on screen from it on."""
    from workbench.report.replay import write_replay

    (trace_file,) = out.glob("runs/**/trace.npz")
    tr = load_trace(trace_file)
    page = write_replay(tr, out / "replay" / "fall_test.html", "D / dart / push", "talos",
                        (2.0, "torso_tilt"))
    browser.open(page.as_uri(), settle=2.0)
    t = tr["replay_t"]
    k_before = int(np.searchsorted(t, 1.5))
    k_after = int(np.searchsorted(t, 2.0))
    browser.eval(f"window.replay.show({k_before}); 0")
    assert browser.eval("window.replay.fell()") == ""
    browser.eval(f"window.replay.show({k_after}); 0")
    assert browser.eval("window.replay.fell()") == "fell at 2.00 s (torso_tilt)"
    assert browser.eval("getComputedStyle(document.getElementById('fell')).display") != "none"
    assert browser.problems() == []
