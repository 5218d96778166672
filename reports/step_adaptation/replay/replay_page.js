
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
