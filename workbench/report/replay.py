"""The interactive 3D replay of a full-body run: one offline HTML page per run.

A report directory gets ``replay/`` with four kinds of files:

* ``meshcat.min.js``: the viewer, meshcat's JS bundle (three.js inside) as its wheel ships it,
  copied once per directory (about 0.85 MB);
* ``<robot>_robot.js``: the robot's kinematic tree and decimated meshes (`replay_robot`), once
  per directory and robot (about 0.26 MB for TALOS);
* ``replay_page.js``: the pages' code (`JS`), once per directory;
* ``<stage>_<design>_<scenario>.html``: one run, its 50 Hz samples (`ReplayRecorder` in the
  trace) quantised to int16 (about 0.1 MB for an 11 s walk).

A page loads the three shared files by relative ``<script src>`` (works from ``file://``), nothing
from the network. The browser computes the forward kinematics from the joint positions. The
floor shows the walk's planned footprints (grey), the soles as they are (orange in contact), the
support polygon (the convex hull of the soles in contact, green), the CP (red), the desired ZMP
(yellow) and the measured ZMP (blue, 20 ms average); the push is an arrow at its application
point from its start until `PUSH_SHOWN` after its end. Play/pause (space), a time slider,
the time and a follow-camera switch (``#t=2.5`` in the address opens at 2.5 s); the mouse
orbits (meshcat's OrbitControls). A run that fell says so in its title and, from the fall on
(the run stops there), in red over the robot: "fell at 2.31 s (torso_tilt)".
"""

from __future__ import annotations

import html
import json
import shutil
from pathlib import Path

import numpy as np

from workbench.report.replay_robot import b64, robot_asset
from workbench.sim.robot_design import DEFAULT_ROBOT

#: the trace keys a replay needs (recorded by `workbench.sim.fullbody.replay_rec`)
REPLAY_KEYS = ("replay_t", "replay_base", "replay_q", "replay_joint_names", "replay_soles",
               "replay_contact", "replay_support", "t", "xi", "p", "p_meas")
#: the directory of a report's replays, the viewer's file and the pages' code there
REPLAY_DIR, VIEWER_FILE, PAGE_FILE = "replay", "meshcat.min.js", "replay_page.js"
#: the push arrow stays this long after the push ends [s] (a 0.1 s push spans 5 frames)
PUSH_SHOWN = 0.5
#: the measured ZMP is shown averaged over this window [s] (DART's 1 ms contact chatter)
ZMP_WINDOW = 0.02
#: int16 code of NaN in the quantised arrays
NAN_CODE = -32768


def has_replay(trace: dict) -> bool:
    """Whether a trace holds what a replay draws (a full-body trace of this version)."""
    return all(k in trace for k in REPLAY_KEYS) and len(trace["replay_t"]) > 1


def quantise(a: np.ndarray) -> dict:
    """An array as int16 with one scale (max |a| -> 32767; NaN -> `NAN_CODE`): ``{"s": scale,
    "d": base64}``; the error is at most scale / 2 (0.03 mm on a 2 m walk)."""
    a = np.asarray(a, float).ravel()
    fin = np.isfinite(a)
    top = float(np.abs(a[fin]).max()) if fin.any() else 0.0
    scale = top / 32767.0 if top > 0 else 1.0
    q = np.full(a.shape, NAN_CODE, np.int16)
    q[fin] = np.round(a[fin] / scale).astype(np.int16)
    return {"s": scale, "d": b64(q.astype("<i2"))}


def dequantise(d: dict) -> np.ndarray:
    """The inverse of `quantise` (as the page decodes it)."""
    import base64

    q = np.frombuffer(base64.b64decode(d["d"]), "<i2").astype(float)
    return np.where(q == NAN_CODE, np.nan, q * d["s"])


def _at(trace: dict, key: str, ts: np.ndarray, window: int = 1) -> np.ndarray:
    """The 1 kHz trace series `key` (n, 2) at the replay times (mean over the `window` ticks up
    to each time, NaN ignored)."""
    t, x = np.asarray(trace["t"], float), np.asarray(trace[key], float)
    idx = np.clip(np.searchsorted(t, ts - 1e-9), 0, len(t) - 1)
    if window <= 1:
        return x[idx]
    out = np.full((len(ts), x.shape[1]), np.nan)
    for k, i in enumerate(idx):
        seg = x[max(0, i - window + 1):i + 1]
        ok = np.all(np.isfinite(seg), axis=1)
        if ok.any():
            out[k] = seg[ok].mean(axis=0)
    return out


def fall_text(fall: tuple | None) -> str:
    """"fell at 2.31 s (torso_tilt)" of a (time [s], reason) fall, "" without one."""
    if fall is None:
        return ""
    t, reason = fall
    return f"fell at {t:.2f} s" + (f" ({reason})" if reason else "")


def run_data(trace: dict, title: str, fall: tuple | None = None) -> dict:
    """What the page draws of one run (JSON-able; the series quantised); `fall` is the run's
    (time [s], reason) when it fell (the page says "fell at t s" from then on)."""
    ts = np.asarray(trace["replay_t"], float)
    dt = float(trace["t"][1] - trace["t"][0]) if len(trace["t"]) > 1 else 1e-3
    pushes = []
    for (t0, t1), f, p in zip(trace.get("push_t", np.zeros((0, 2))),
                              trace.get("push_force", np.zeros((0, 3))),
                              trace.get("push_point", np.zeros((0, 3)))):
        pushes.append({"t0": float(t0), "t1": float(t1) + dt,
                       "f": [round(float(x), 3) for x in f], "p": [round(float(x), 4) for x in p]})
    plan = np.asarray(trace.get("replay_plan", np.zeros((0, 3))), float)
    return {
        "title": title, "n": int(len(ts)), "t": quantise(ts),
        "base": quantise(trace["replay_base"]),
        "joints": [str(n) for n in trace["replay_joint_names"]],
        "q": quantise(trace["replay_q"]),
        "soles": quantise(trace["replay_soles"]),
        "contact": quantise(np.asarray(trace["replay_contact"], float)),
        "support": quantise(trace["replay_support"]),
        "cp": quantise(_at(trace, "xi", ts)), "p": quantise(_at(trace, "p", ts)),
        "p_meas": quantise(_at(trace, "p_meas", ts, max(1, round(ZMP_WINDOW / dt)))),
        "plan": [[round(float(x), 4) for x in f] for f in plan],
        "foot": [float(x) for x in trace.get("replay_foot", (0.0, 0.0))],
        "pushes": pushes, "push_shown": PUSH_SHOWN,
        "fall": None if fall is None else {"t": float(fall[0]), "reason": str(fall[1]),
                                           "text": fall_text(fall)},
    }


def write_assets(replay_dir: Path, model: str) -> str:
    """The viewer and the robot's file in `replay_dir` (written when missing) and the pages'
    code (written when it differs: it changes with this module); returns the robot file's
    name."""
    import meshcat

    replay_dir.mkdir(parents=True, exist_ok=True)
    viewer = replay_dir / VIEWER_FILE
    if not viewer.exists():
        src = Path(meshcat.__file__).parent / "viewer" / "dist" / "main.min.js"
        shutil.copyfile(src, viewer)
    asset = robot_asset(model)
    name = json.loads(asset)["name"]
    robot_file = replay_dir / f"{name}_robot.js"
    if not robot_file.exists():
        robot_file.write_text(f"window.REPLAY_ROBOT = {asset};\n")
    page_js = replay_dir / PAGE_FILE
    if not page_js.exists() or page_js.read_text() != JS:
        page_js.write_text(JS)
    return robot_file.name


def write_replay(trace: dict, path: Path, title: str, model: str = DEFAULT_ROBOT,
                 fall: tuple | None = None) -> Path:
    """Write the replay page of one full-body trace at `path` (its directory gets the shared
    viewer and robot files); `fall` = (time [s], reason) of a run that fell: the title says
    it, and a red "fell at t s (reason)" shows over the robot from that time on."""
    path = Path(path)
    robot_file = write_assets(path.parent, model)
    data = json.dumps(run_data(trace, title, fall), separators=(",", ":"))
    e = html.escape
    fell = fall_text(fall)
    page = (
        "<!DOCTYPE html>\n<html><head><meta charset='utf-8'>"
        f"<title>{e(title)}</title><style>{CSS}</style></head><body>\n"
        "<div id='pane'></div>\n"
        f"<div id='fell' hidden>{e(fell)}</div>\n"
        f"<div id='hud'><div id='title'>{e(title)}"
        + (f" <span id='fellnote'>&#8212; {e(fell)}</span>" if fell else "") + "</div>"
        "<button id='play' type='button'>play</button> "
        "<input id='slider' type='range' min='0' value='0' step='1'> "
        "<span id='time'>0.00 s</span> "
        "<label><input id='follow' type='checkbox' checked> follow</label>"
        "<div id='legend'><b style='color:#e33'>&#9679;</b> CP "
        "<b style='color:#ec0'>&#9679;</b> desired ZMP <b style='color:#29f'>&#9679;</b> "
        "measured ZMP <b style='color:#3b3'>&#9632;</b> support polygon "
        "<b style='color:#f80'>&#9633;</b> soles <b style='color:#999'>&#9633;</b> planned "
        "footprints <b style='color:#d0d'>&#10140;</b> push <span id='push'></span></div></div>\n"
        f"<script src='{VIEWER_FILE}'></script>\n<script src='{e(robot_file)}'></script>\n"
        f"<script>window.REPLAY_RUN = {data};</script>\n<script src='{PAGE_FILE}'></script>\n"
        "</body></html>\n")
    path.write_text(page)
    return path


CSS = """
body { margin: 0; overflow: hidden; font-family: system-ui, sans-serif; }
#pane { width: 100vw; height: 100vh; }
#hud { position: absolute; left: 0; bottom: 0; right: 0; padding: 6px 10px;
       background: rgba(255, 255, 255, 0.85); font-size: 13px; }
#slider { width: 55%; vertical-align: middle; }
#title { font-weight: bold; margin-bottom: 3px; }
#legend { margin-top: 3px; }
#fell { position: absolute; top: 12px; left: 50%; transform: translateX(-50%); color: #fff;
        background: rgba(200, 20, 20, 0.9); padding: 6px 14px; font-size: 20px;
        font-weight: bold; border-radius: 4px; }
#fellnote { color: #c11; }
"""

JS = r"""
(function () {
  "use strict";
  var R = window.REPLAY_ROBOT, D = window.REPLAY_RUN, THREE = MeshCat.THREE;
  function bytes(s) {
    var bin = atob(s), u = new Uint8Array(bin.length);
    for (var i = 0; i < bin.length; i++) u[i] = bin.charCodeAt(i);
    return u.buffer;
  }
  function series(a) {
    var q = new Int16Array(bytes(a.d)), out = new Float32Array(q.length);
    for (var i = 0; i < q.length; i++) out[i] = q[i] === -32768 ? NaN : q[i] * a.s;
    return out;
  }
  var n = D.n, T = series(D.t), B = series(D.base), Q = series(D.q), SO = series(D.soles),
      C = series(D.contact), SU = series(D.support), CP = series(D.cp), P = series(D.p),
      PM = series(D.p_meas), nq = D.joints.length;
  var viewer = new MeshCat.Viewer(document.getElementById("pane"));
  var scene = viewer.scene;
  // ---- the robot: one group per visual geometry, placed by the forward kinematics ----
  var geos = R.meshes.map(function (m) {
    var g = new THREE.BufferGeometry();
    g.setAttribute("position", new THREE.BufferAttribute(new Float32Array(bytes(m.v)), 3));
    g.setIndex(new THREE.BufferAttribute(m.wide ? new Uint32Array(bytes(m.f))
                                                : new Uint16Array(bytes(m.f)), 1));
    g.computeVertexNormals();
    return g;
  });
  var robot = R.geoms.map(function (g) {
    var mat = new THREE.MeshPhongMaterial({color: new THREE.Color(g.color[0], g.color[1],
                                           g.color[2]), flatShading: true});
    var mesh = new THREE.Mesh(geos[g.mesh], mat);
    mesh.matrixAutoUpdate = false;
    scene.add(mesh);
    return {mesh: mesh, joint: g.joint, M: new THREE.Matrix4().fromArray(g.M)};
  });
  var joints = R.joints.map(function (j) {
    return {parent: j.parent, M: new THREE.Matrix4().fromArray(j.M), axis: j.axis,
            col: D.joints.indexOf(j.name), W: new THREE.Matrix4()};
  });
  var tmp = new THREE.Matrix4(), quat = new THREE.Quaternion(), vec = new THREE.Vector3();
  var one = new THREE.Vector3(1, 1, 1);
  function pose(k) {
    joints.forEach(function (j) {
      var local;
      if (j.axis === "free") {
        var b = 7 * k;
        quat.set(B[b + 3], B[b + 4], B[b + 5], B[b + 6]).normalize();
        local = tmp.compose(vec.set(B[b], B[b + 1], B[b + 2]), quat, one);
      } else if (j.axis && j.col >= 0) {
        local = tmp.makeRotationAxis(vec.set(j.axis[0], j.axis[1], j.axis[2]),
                                     Q[k * nq + j.col]);
      } else {
        local = tmp.identity();
      }
      if (j.parent >= 0) j.W.multiplyMatrices(joints[j.parent].W, j.M);
      else j.W.copy(j.M);
      j.W.multiply(local);
    });
    robot.forEach(function (g) { g.mesh.matrix.multiplyMatrices(joints[g.joint].W, g.M); });
  }
  // ---- the floor: drawn over the robot (depth test off), it is what the replay is for ----
  function onTop(m) { m.depthTest = false; m.transparent = true; return m; }
  function loop(color, count, z) {
    var g = new THREE.BufferGeometry();
    g.setAttribute("position", new THREE.BufferAttribute(new Float32Array(3 * count), 3));
    var l = new THREE.LineLoop(g, onTop(new THREE.LineBasicMaterial({color: color})));
    l.position.z = z; l.frustumCulled = false; l.renderOrder = 10; scene.add(l);
    return l;
  }
  function setLoop(l, xy, off, count) {
    var a = l.geometry.attributes.position.array, m = 0;
    for (var i = 0; i < count; i++) {
      var x = xy[off + 2 * i], y = xy[off + 2 * i + 1];
      if (isNaN(x)) break;
      a[3 * m] = x; a[3 * m + 1] = y; a[3 * m + 2] = 0; m++;
    }
    l.geometry.setDrawRange(0, m);
    l.geometry.attributes.position.needsUpdate = true;
    l.visible = m > 1;
    return m;
  }
  D.plan.forEach(function (f) {
    var c = Math.cos(f[2]), s = Math.sin(f[2]), h = [D.foot[0] / 2, D.foot[1] / 2], xy = [];
    [[1, 1], [-1, 1], [-1, -1], [1, -1]].forEach(function (e) {
      var u = e[0] * h[0], v = e[1] * h[1];
      xy.push(f[0] + c * u - s * v, f[1] + s * u + c * v);
    });
    setLoop(loop(0x999999, 4, 0.001), xy, 0, 4);
  });
  var soles = [loop(0xff8800, 4, 0.003), loop(0xff8800, 4, 0.003)];
  var fillGeo = new THREE.BufferGeometry();
  fillGeo.setAttribute("position", new THREE.BufferAttribute(new Float32Array(24), 3));
  var fan = []; for (var i = 1; i < 7; i++) fan.push(0, i, i + 1);
  fillGeo.setIndex(fan);
  var fill = new THREE.Mesh(fillGeo, onTop(new THREE.MeshBasicMaterial({color: 0x33bb33,
    opacity: 0.4, side: THREE.DoubleSide, depthWrite: false})));
  fill.position.z = 0.002; fill.frustumCulled = false; fill.renderOrder = 9; scene.add(fill);
  function dot(color) {
    var m = new THREE.Mesh(new THREE.SphereGeometry(0.02, 16, 8),
                           onTop(new THREE.MeshBasicMaterial({color: color})));
    m.renderOrder = 11; scene.add(m); return m;
  }
  var dots = [[dot(0xee3333), CP, 0.012], [dot(0xeecc00), P, 0.008], [dot(0x2299ff), PM, 0.004]];
  var arrow = new THREE.ArrowHelper(new THREE.Vector3(0, 1, 0), new THREE.Vector3(), 0.5,
                                    0xdd00dd, 0.12, 0.07);
  arrow.traverse(function (o) { if (o.material) { onTop(o.material); o.renderOrder = 12; } });
  arrow.visible = false; scene.add(arrow);
  var pushText = document.getElementById("push");
  function floor(k) {
    soles.forEach(function (l, s) {
      setLoop(l, SO, 16 * k + 8 * s, 4);
      l.material.color.set(C[2 * k + s] > 0.5 ? 0xff8800 : 0x777777);
    });
    var a = fillGeo.attributes.position.array, m = 0;
    for (var i = 0; i < 8; i++) {
      var x = SU[16 * k + 2 * i], y = SU[16 * k + 2 * i + 1];
      if (isNaN(x)) break;
      a[3 * m] = x; a[3 * m + 1] = y; a[3 * m + 2] = 0; m++;
    }
    fillGeo.setDrawRange(0, m > 2 ? 3 * (m - 2) : 0);
    fillGeo.attributes.position.needsUpdate = true;
    dots.forEach(function (d) {
      var x = d[1][2 * k], y = d[1][2 * k + 1];
      d[0].visible = !isNaN(x);
      if (!isNaN(x)) d[0].position.set(x, y, d[2]);
    });
    var t = T[k], shown = null;
    D.pushes.forEach(function (p) { if (t >= p.t0 - 1e-6 && t <= p.t1 + D.push_shown) shown = p; });
    arrow.visible = shown !== null;
    pushText.textContent = "";
    if (shown) {
      var f = new THREE.Vector3(shown.f[0], shown.f[1], shown.f[2]), len = f.length();
      var L = Math.min(0.8, Math.max(0.25, 0.004 * len));
      f.normalize();
      arrow.setDirection(f); arrow.setLength(L, 0.12, 0.07);
      arrow.position.set(shown.p[0] - L * f.x, shown.p[1] - L * f.y, shown.p[2] - L * f.z);
      pushText.textContent = "(" + len.toFixed(0) + " N at " + shown.t0.toFixed(2) + " s)";
    }
  }
  // ---- camera: beside the robot, following its base ----
  var follow = document.getElementById("follow"), last = null;
  function toCam(x, y, z) { return new THREE.Vector3(x, z, -y); }   // z-up -> the camera's frame
  viewer.camera.position.copy(toCam(B[0] + 2.0, B[1] - 1.5, 1.5));
  viewer.controls.target.copy(toCam(B[0] + 0.2, B[1], 0.5));
  viewer.controls.update();
  function camera(k) {
    var x = B[7 * k], y = B[7 * k + 1];
    if (last && follow.checked) {
      var d = toCam(x - last[0], y - last[1], 0);
      viewer.camera.position.add(d); viewer.controls.target.add(d); viewer.controls.update();
    }
    last = [x, y];
  }
  // ---- time ----
  var slider = document.getElementById("slider"), label = document.getElementById("time");
  var button = document.getElementById("play"), frame = 0, playing = false, t0 = 0, w0 = 0;
  var fell = document.getElementById("fell");
  slider.max = String(n - 1);
  function show(k) {
    frame = Math.max(0, Math.min(n - 1, k | 0));
    pose(frame); floor(frame); camera(frame);
    slider.value = String(frame);
    label.textContent = T[frame].toFixed(2) + " / " + T[n - 1].toFixed(2) + " s";
    // the fall: from its time on (or at the last sample, the run stops there)
    fell.hidden = !(D.fall && (T[frame] >= D.fall.t - 1e-6 || frame === n - 1));
    viewer.set_dirty();
  }
  function setPlaying(on) {
    playing = on; button.textContent = on ? "pause" : "play";
    if (on) { if (frame >= n - 1) show(0); t0 = T[frame]; w0 = performance.now(); }
  }
  button.addEventListener("click", function () { setPlaying(!playing); });
  slider.addEventListener("input", function () { setPlaying(false); show(+slider.value); });
  document.addEventListener("keydown", function (ev) {
    if (ev.code === "Space") { ev.preventDefault(); setPlaying(!playing); }
  });
  function tick() {
    if (playing) {
      var t = t0 + (performance.now() - w0) / 1000, k = frame;
      while (k < n - 1 && T[k + 1] <= t) k++;
      if (k !== frame) show(k);
      if (k >= n - 1) setPlaying(false);
    }
    requestAnimationFrame(tick);
  }
  var at = /t=([0-9.]+)/.exec(location.hash), k0 = 0;
  if (at) while (k0 < n - 1 && T[k0 + 1] <= +at[1] + 1e-6) k0++;
  show(k0);
  requestAnimationFrame(tick);
  window.replay = {frames: n, show: show, frame: function () { return frame; },
    fell: function () { return fell.hidden ? "" : fell.textContent; },
    matrices: function () { return robot.map(function (g) {
      return Array.prototype.slice.call(g.mesh.matrix.elements); }); }};
})();
"""
