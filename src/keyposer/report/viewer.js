// keyposer skeleton viewer: plays the original motion and its reconstruction
// from the key-frames, side by side or overlaid, on a 2D canvas.
// Data comes from data.js (window.KEYPOSER_DATA); nothing is fetched.
(function () {
  "use strict";
  var D = window.KEYPOSER_DATA;
  if (!D) { return; }

  function decode(b64) {
    var bin = atob(b64), bytes = new Uint8Array(bin.length);
    for (var i = 0; i < bin.length; i++) { bytes[i] = bin.charCodeAt(i); }
    return new Float32Array(bytes.buffer);
  }

  var original = decode(D.original), rebuilt = decode(D.reconstructed);
  var P = D.points, F = D.frames.length, bones = D.bones;
  var canvas = document.getElementById("viewer"), ctx = canvas.getContext("2d");
  var slider = document.getElementById("frame"), label = document.getElementById("frame-label");
  var playBtn = document.getElementById("play"), mode = document.getElementById("mode");
  var yawInput = document.getElementById("yaw"), timeline = document.getElementById("timeline");
  var tctx = timeline.getContext("2d");
  var keySet = {};
  D.keys.forEach(function (k) { keySet[k] = true; });

  var state = { index: 0, playing: false, yaw: 0.6, pitch: 0.22, zoom: 1.0, last: null, acc: 0 };
  slider.max = String(F - 1);

  function point(data, f, p) {
    var o = (f * P + p) * 3;
    return [data[o], data[o + 1], data[o + 2]];
  }

  function project(v, centre, scale, ox, oy) {
    var x = v[0] - centre[0], y = v[1] - D.floor, z = v[2] - centre[2];
    var cy = Math.cos(state.yaw), sy = Math.sin(state.yaw);
    var rx = cy * x - sy * z, rz = sy * x + cy * z;
    var cp = Math.cos(state.pitch), sp = Math.sin(state.pitch);
    var ry = cp * y - sp * rz;
    return [ox + rx * scale, oy - ry * scale];
  }

  function drawFloor(centre, scale, ox, oy) {
    ctx.strokeStyle = "#e3e3e3";
    ctx.lineWidth = 1;
    var g = D.grid, n = 4;
    for (var i = -n; i <= n; i++) {
      var a = project([centre[0] + i * g, D.floor, centre[2] - n * g], centre, scale, ox, oy);
      var b = project([centre[0] + i * g, D.floor, centre[2] + n * g], centre, scale, ox, oy);
      var c = project([centre[0] - n * g, D.floor, centre[2] + i * g], centre, scale, ox, oy);
      var d = project([centre[0] + n * g, D.floor, centre[2] + i * g], centre, scale, ox, oy);
      ctx.beginPath(); ctx.moveTo(a[0], a[1]); ctx.lineTo(b[0], b[1]);
      ctx.moveTo(c[0], c[1]); ctx.lineTo(d[0], d[1]); ctx.stroke();
    }
  }

  function centreOf(f) {  // the body's root (below a dummy root), or a marker cloud's centroid
    if (!D.dots) { return point(original, f, D.centre_point); }
    var c = [0, 0, 0];
    for (var p = 0; p < P; p++) { var v = point(original, f, p); c[0] += v[0]; c[1] += v[1]; c[2] += v[2]; }
    return [c[0] / P, c[1] / P, c[2] / P];
  }

  function drawDots(data, f, centre, scale, ox, oy, colour) {
    ctx.fillStyle = colour;
    for (var p = 0; p < P; p++) {
      var s = project(point(data, f, p), centre, scale, ox, oy);
      ctx.beginPath(); ctx.arc(s[0], s[1], 2.5, 0, 2 * Math.PI); ctx.fill();
    }
  }

  function drawSkeleton(data, f, centre, scale, ox, oy, colour, width) {
    if (D.dots) { drawDots(data, f, centre, scale, ox, oy, colour); return; }
    ctx.strokeStyle = colour;
    ctx.lineWidth = width;
    ctx.lineCap = "round";
    ctx.beginPath();
    for (var i = 0; i < bones.length; i++) {
      var a = project(point(data, f, bones[i][0]), centre, scale, ox, oy);
      var b = project(point(data, f, bones[i][1]), centre, scale, ox, oy);
      ctx.moveTo(a[0], a[1]);
      ctx.lineTo(b[0], b[1]);
    }
    ctx.stroke();
  }

  function caption(text, x, y) {
    ctx.fillStyle = "#333";
    ctx.font = "13px sans-serif";
    ctx.textAlign = "center";
    ctx.fillText(text, x, y);
  }

  function draw() {
    var w = canvas.width, h = canvas.height, f = state.index;
    ctx.clearRect(0, 0, w, h);
    var centre = centreOf(f);
    var side = mode.value === "side";
    var scale = (h * 0.75 / D.height) * state.zoom * (side ? 0.9 : 1.0);
    var oy = h * 0.88;
    if (side) {
      drawFloor(centre, scale, w * 0.27, oy);
      drawFloor(centre, scale, w * 0.73, oy);
      drawSkeleton(original, f, centre, scale, w * 0.27, oy, "#1f4e79", 3);
      drawSkeleton(rebuilt, f, centre, scale, w * 0.73, oy, "#d35400", 3);
      caption("original", w * 0.27, 20);
      caption("rebuilt from the key-frames", w * 0.73, 20);
    } else {
      drawFloor(centre, scale, w * 0.5, oy);
      drawSkeleton(original, f, centre, scale, w * 0.5, oy, "rgba(31,78,121,0.9)", 3);
      drawSkeleton(rebuilt, f, centre, scale, w * 0.5, oy, "rgba(211,84,0,0.75)", 2);
      caption("original (blue) and rebuilt (orange), overlaid", w * 0.5, 20);
    }
    var frame = D.frames[f];
    label.textContent = "frame " + frame + " / " + (D.total_frames - 1) + "  (" +
      (frame / D.fps).toFixed(2) + " s)" + (keySet[frame] ? "  key-frame" : "");
    slider.value = String(f);
    drawTimeline();
  }

  function drawTimeline() {
    var w = timeline.width, h = timeline.height, last = Math.max(D.total_frames - 1, 1);
    tctx.clearRect(0, 0, w, h);
    tctx.fillStyle = "#eef2f6";
    tctx.fillRect(0, h * 0.35, w, h * 0.3);
    tctx.strokeStyle = "#c0392b";
    tctx.lineWidth = 2;
    D.keys.forEach(function (k) {
      var x = (k / last) * (w - 2) + 1;
      tctx.beginPath(); tctx.moveTo(x, h * 0.1); tctx.lineTo(x, h * 0.9); tctx.stroke();
    });
    var px = (D.frames[state.index] / last) * (w - 2) + 1;
    tctx.fillStyle = "#1f4e79";
    tctx.fillRect(px - 2, 0, 4, h);
  }

  function tick(now) {
    if (state.playing) {
      if (state.last !== null) {
        // play in time, not in shown frames: a long motion shows every n-th frame and every key
        state.acc += (now - state.last) / 1000 * D.fps;
        var target = D.frames[state.index] + state.acc, next = state.index;
        while (next + 1 < F && D.frames[next + 1] <= target) { next++; }
        if (next !== state.index) {
          state.acc = target - D.frames[next];
          state.index = next;
          draw();
        } else if (target > D.frames[F - 1]) {
          state.acc = 0;
          state.index = 0;
          draw();
        }
      }
      state.last = now;
      window.requestAnimationFrame(tick);
    }
  }

  function setPlaying(on) {
    state.playing = on;
    state.last = null;
    playBtn.textContent = on ? "Pause" : "Play";
    if (on) { window.requestAnimationFrame(tick); }
  }

  playBtn.addEventListener("click", function () { setPlaying(!state.playing); });
  slider.addEventListener("input", function () { state.index = parseInt(slider.value, 10); draw(); });
  mode.addEventListener("change", draw);
  yawInput.addEventListener("input", function () { state.yaw = parseFloat(yawInput.value) * Math.PI / 180; draw(); });
  timeline.addEventListener("click", function (e) {
    var r = timeline.getBoundingClientRect(), frac = (e.clientX - r.left) / r.width;
    var target = frac * (D.total_frames - 1), best = 0;
    for (var i = 0; i < F; i++) { if (Math.abs(D.frames[i] - target) < Math.abs(D.frames[best] - target)) { best = i; } }
    state.index = best;
    draw();
  });
  var drag = null;
  canvas.addEventListener("mousedown", function (e) { drag = [e.clientX, e.clientY]; });
  window.addEventListener("mouseup", function () { drag = null; });
  window.addEventListener("mousemove", function (e) {
    if (!drag) { return; }
    state.yaw += (e.clientX - drag[0]) * 0.01;
    state.pitch = Math.max(-1.2, Math.min(1.2, state.pitch + (e.clientY - drag[1]) * 0.01));
    yawInput.value = String(Math.round(((state.yaw * 180 / Math.PI) % 360 + 540) % 360 - 180));
    drag = [e.clientX, e.clientY];
    draw();
  });
  canvas.addEventListener("wheel", function (e) {
    e.preventDefault();
    state.zoom = Math.max(0.3, Math.min(4, state.zoom * (e.deltaY < 0 ? 1.1 : 1 / 1.1)));
    draw();
  }, { passive: false });
  document.addEventListener("keydown", function (e) {
    if (e.target && e.target.tagName === "INPUT") { return; }
    if (e.key === " ") { e.preventDefault(); setPlaying(!state.playing); }
    if (e.key === "ArrowRight") { state.index = Math.min(F - 1, state.index + 1); draw(); }
    if (e.key === "ArrowLeft") { state.index = Math.max(0, state.index - 1); draw(); }
    if (e.key === "." || e.key === ",") {  // the next or the previous key-frame
      var step = e.key === "." ? 1 : -1, i = state.index + step;
      while (i >= 0 && i < F && !keySet[D.frames[i]]) { i += step; }
      if (i >= 0 && i < F) { state.index = i; draw(); }
    }
  });

  yawInput.value = String(Math.round(state.yaw * 180 / Math.PI));
  draw();
  window.keyposerViewer = { state: state, draw: draw, setPlaying: setPlaying };
})();
