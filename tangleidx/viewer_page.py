"""The HTML page of :mod:`tangleidx.viewer`: markup, style and a small canvas 3-D viewer.

In: nothing (a constant). Out: ``PAGE``, a complete HTML document with two placeholders,
``__TITLE__`` (escaped text) and ``__DATA__`` (the JSON of :func:`tangleidx.viewer.viewer_data`,
inlined in a ``<script type="application/json">``). No library and no network: the viewer
projects the skeletons itself (orthographic, the camera as matplotlib's elevation/azimuth, Z up)
and paints them on 2-D canvases far to near. Kept as a Python string so that it installs with the
package like any module. docs/VIZ.md describes what the page does.
"""

PAGE = r"""<!doctype html>
<html lang="en">
<head>
<meta charset="utf-8">
<title>__TITLE__</title>
<script>
// first, so that an error anywhere below (even a syntax error) is recorded for the test
window.tangleidxErrors = [];
window.addEventListener("error", function (ev) {
  window.tangleidxErrors.push(String(ev.message) + " (line " + ev.lineno + ")");
  document.documentElement.setAttribute("data-errors", window.tangleidxErrors.join(" | "));
});
</script>
<style>
  body { font: 13px/1.35 system-ui, sans-serif; margin: 0; color: #222; background: #fff; }
  header { padding: 8px 14px; border-bottom: 1px solid #ddd; }
  h1 { font-size: 16px; margin: 0 0 6px 0; font-weight: 600; }
  #controls { display: flex; gap: 10px; align-items: center; flex-wrap: wrap; }
  #controls input[type=range] { width: 320px; }
  .help { color: #666; margin: 4px 0 0 0; font-size: 12px; }
  main { display: flex; gap: 12px; padding: 10px 14px; align-items: flex-start; }
  #panels { display: flex; flex-wrap: wrap; gap: 10px; flex: 1; }
  .panel { border: 1px solid #ddd; border-radius: 4px; padding: 4px; }
  .panel.flash { border-color: #D55E00; }
  .panel { max-width: 322px; }
  .panel h2 { font-size: 13px; margin: 2px 4px; font-weight: 600; overflow-wrap: anywhere; }
  .panel .sub { font-size: 11px; color: #555; margin: 0 4px; }
  .panel canvas { display: block; cursor: grab; touch-action: none; }
  .panel .cap { font: 11px/1.3 ui-monospace, monospace; color: #333; margin: 2px 4px; min-height: 2.6em; }
  aside { width: 330px; flex: none; }
  table { border-collapse: collapse; width: 100%; font-size: 12px; }
  th, td { text-align: left; padding: 3px 6px; border-bottom: 1px solid #eee; }
  td.num { text-align: right; font-variant-numeric: tabular-nums; }
  tr.row { cursor: pointer; }
  tr.row:hover { background: #f6f0ea; }
  #legend { margin-top: 12px; font-size: 12px; }
  #legend div { display: flex; align-items: center; gap: 6px; margin: 2px 0; }
  #legend span.sw { display: inline-block; width: 28px; border-radius: 3px; }
</style>
</head>
<body>
<header>
  <h1 id="title"></h1>
  <div id="controls">
    <button id="play" type="button">Play</button>
    <input id="time" type="range" min="-1" max="1" step="1" value="0" aria-label="time from the match">
    <span id="tlabel"></span>
    <label>speed <select id="speed"><option value="0.25">0.25x</option><option value="0.5">0.5x</option>
      <option value="1" selected>1x</option><option value="2">2x</option></select></label>
    <button id="reset" type="button">Reset view</button>
  </div>
  <p class="help">Drag a panel to turn all of them (one camera), wheel to zoom; the slider moves
    every panel's time from its match. Each result is turned and shifted onto the query.</p>
</header>
<main>
  <div id="panels"></div>
  <aside>
    <table id="results"><thead><tr><th>#</th><th>clip</th><th>frame</th><th>time</th>
      <th>similarity</th></tr></thead><tbody></tbody></table>
    <div id="legend"></div>
  </aside>
</main>
<script id="tangleidx-data" type="application/json">__DATA__</script>
<script>
(function () {
  "use strict";
  var D = JSON.parse(document.getElementById("tangleidx-data").textContent);
  var W = 320, H = 360;                       // CSS pixels per panel canvas
  var DPR = window.devicePixelRatio || 1;
  var start = { elev: D.camera.elev, azim: D.camera.azim, zoom: 1 };
  var cam = { elev: start.elev, azim: start.azim, zoom: 1 };
  var q = D.panels[0];
  var steps = Math.max(1, Math.round(D.seconds / q.frame_time));
  var offset = 0;                             // seconds from every panel's match
  var playing = false, speed = 1, lastTick = null;

  // ------------------------------------------------------------------ URL parameters
  var hash = {};
  (location.hash || "").replace(/^#/, "").split("&").forEach(function (kv) {
    if (!kv) return;
    var i = kv.indexOf("=");
    hash[decodeURIComponent(i < 0 ? kv : kv.slice(0, i))] = i < 0 ? "" : decodeURIComponent(kv.slice(i + 1));
  });
  function num(x, fallback) { var v = parseFloat(x); return isFinite(v) ? v : fallback; }
  if ("elev" in hash) cam.elev = num(hash.elev, cam.elev);
  if ("azim" in hash) cam.azim = num(hash.azim, cam.azim);
  if ("zoom" in hash) cam.zoom = num(hash.zoom, 1);
  if ("t" in hash) offset = num(hash.t, 0);

  // ------------------------------------------------------------------ geometry
  var lo = D.box.lo, hi = D.box.hi;
  var centre = [0.5 * (lo[0] + hi[0]), 0.5 * (lo[1] + hi[1]), 0.5 * (lo[2] + hi[2])];
  var radius = 0.5 * Math.hypot(hi[0] - lo[0], hi[1] - lo[1], hi[2] - lo[2]) || 1;
  function basis() {
    var e = cam.elev * Math.PI / 180, a = cam.azim * Math.PI / 180;
    var d = [Math.cos(e) * Math.cos(a), Math.cos(e) * Math.sin(a), Math.sin(e)];
    var r = [-Math.sin(a), Math.cos(a), 0];
    var u = [d[1] * r[2] - d[2] * r[1], d[2] * r[0] - d[0] * r[2], d[0] * r[1] - d[1] * r[0]];
    // the scene's bounding sphere fills most of the panel; bodies, narrower than it, fit
    return { d: d, r: r, u: u, s: 0.5 * Math.min(W, H) / radius * 1.3 * cam.zoom };
  }
  function project(B, x, y, z) {
    var p = [x - centre[0], y - centre[1], z - centre[2]];
    return [W / 2 + B.s * (p[0] * B.r[0] + p[1] * B.r[1] + p[2] * B.r[2]),
            H / 2 - B.s * (p[0] * B.u[0] + p[1] * B.u[1] + p[2] * B.u[2]),
            p[0] * B.d[0] + p[1] * B.d[1] + p[2] * B.d[2]];
  }
  function niceStep(x) {
    var e = Math.floor(Math.log10(x)), m = x / Math.pow(10, e);
    return (m < 1.5 ? 1 : m < 3.5 ? 2 : m < 7.5 ? 5 : 10) * Math.pow(10, e);
  }
  D.panels.forEach(function (p) {               // per panel: the floor under all its frames
    var zmin = Infinity, x0 = Infinity, y0 = Infinity, x1 = -Infinity, y1 = -Infinity;
    [p.a, p.b].forEach(function (frames) {
      frames.forEach(function (f) {
        for (var j = 0; j < f.length; j += 3) {
          x0 = Math.min(x0, f[j]); x1 = Math.max(x1, f[j]);
          y0 = Math.min(y0, f[j + 1]); y1 = Math.max(y1, f[j + 1]);
          zmin = Math.min(zmin, f[j + 2]);
        }
      });
    });
    var pad = 0.08 * D.height;
    p.floor = { z: zmin, x0: x0 - pad, y0: y0 - pad, x1: x1 + pad, y1: y1 + pad, step: niceStep(D.height / 4) };
  });

  // ------------------------------------------------------------------ drawing
  var GRADE = {};
  D.grades.forEach(function (g, i) { GRADE[i + 1] = g; });
  function frameOf(p) {
    var k = p.match + Math.round(offset / p.frame_time);
    var kk = Math.max(0, Math.min(p.frames.length - 1, k));
    return { k: kk, cut: kk !== k };
  }
  function line(ctx, a, b, colour, width, alpha) {
    ctx.globalAlpha = alpha; ctx.strokeStyle = colour; ctx.lineWidth = width;
    ctx.beginPath(); ctx.moveTo(a[0], a[1]); ctx.lineTo(b[0], b[1]); ctx.stroke();
  }
  function draw(p, canvas, caption) {
    var ctx = canvas.getContext("2d");
    ctx.setTransform(DPR, 0, 0, DPR, 0, 0);
    ctx.globalAlpha = 1; ctx.fillStyle = "#ffffff"; ctx.fillRect(0, 0, W, H);
    ctx.lineCap = "round"; ctx.lineJoin = "round";
    var B = basis(), f = frameOf(p), k = f.k, F = p.floor;
    // floor and grid
    var c = [project(B, F.x0, F.y0, F.z), project(B, F.x1, F.y0, F.z), project(B, F.x1, F.y1, F.z), project(B, F.x0, F.y1, F.z)];
    ctx.globalAlpha = 1; ctx.fillStyle = "#eeeeee"; ctx.beginPath(); ctx.moveTo(c[0][0], c[0][1]);
    for (var i = 1; i < 4; i++) ctx.lineTo(c[i][0], c[i][1]);
    ctx.closePath(); ctx.fill();
    for (var gx = Math.ceil(F.x0 / F.step) * F.step; gx <= F.x1; gx += F.step)
      line(ctx, project(B, gx, F.y0, F.z), project(B, gx, F.y1, F.z), "#cfcfcf", 0.7, 1);
    for (var gy = Math.ceil(F.y0 / F.step) * F.step; gy <= F.y1; gy += F.step)
      line(ctx, project(B, F.x0, gy, F.z), project(B, F.x1, gy, F.z), "#cfcfcf", 0.7, 1);
    var items = [];
    [["A", p.a[k], 0], ["B", p.b[k], 21]].forEach(function (who) {
      var name = who[0], P = who[1], off = who[2];
      function at(j) { return [P[3 * j], P[3 * j + 1], P[3 * j + 2]]; }
      D.bones.forEach(function (se, s) {
        var a = at(se[0]), b = at(se[1]);
        // contact shadow: darker the nearer the floor the bone is
        var h = (Math.min(a[2], b[2]) - F.z) / D.height;
        var sh = 0.35 * Math.max(0, 1 - h / 0.35);
        if (sh > 0.005) line(ctx, project(B, a[0], a[1], F.z), project(B, b[0], b[1], F.z), "#000000", 6, sh);
        var pa = project(B, a[0], a[1], a[2]), pb = project(B, b[0], b[1], b[2]);
        items.push({ kind: "bone", who: name, a: pa, b: pb, depth: 0.5 * (pa[2] + pb[2]), grade: p.grades[k][off + s] });
      });
      var h0 = at(D.head[0]), h1 = at(D.head[1]);
      var hc = [(h0[0] + h1[0]) / 2, (h0[1] + h1[1]) / 2, (h0[2] + h1[2]) / 2];
      var hp = project(B, hc[0], hc[1], hc[2]);
      var headBone = D.bone_names.indexOf("head");
      items.push({ kind: "head", who: name, c: hp, r: p.head_radius[name === "A" ? 0 : 1] * B.s,
                   depth: hp[2] + 1e-6, grade: p.grades[k][off + headBone] });
    });
    items.sort(function (x, y) { return x.depth - y.depth; });     // far first
    items.forEach(function (it) {
      var base = D.colors[it.who];
      if (it.kind === "bone") {
        if (it.grade > 0) {
          var g = GRADE[it.grade];
          line(ctx, it.a, it.b, D.colors.tangle, g.width * 1.33, g.alpha);
          line(ctx, it.a, it.b, base, 1.6, 1);
        } else {
          line(ctx, it.a, it.b, base, 2.6, 1);
        }
      } else {
        ctx.globalAlpha = 0.9; ctx.fillStyle = D.colors["head" + it.who];
        ctx.beginPath(); ctx.arc(it.c[0], it.c[1], it.r, 0, 2 * Math.PI); ctx.fill();
        ctx.globalAlpha = 1; ctx.strokeStyle = it.grade > 0 ? D.colors.tangle : base;
        ctx.lineWidth = it.grade > 0 ? 3 : 1.6; ctx.stroke();
      }
    });
    // labels beside the heads, outward: the head further left gets its label on its left
    var heads = items.filter(function (it) { return it.kind === "head"; });
    heads.sort(function (x, y) { return x.c[0] - y.c[0]; });
    ctx.globalAlpha = 1; ctx.font = "bold 14px system-ui, sans-serif"; ctx.textBaseline = "middle";
    ctx.lineWidth = 3; ctx.strokeStyle = "#ffffff";
    heads.forEach(function (h, i) {
      var out = heads.length > 1 && i === 0 ? -1 : 1;
      var x = h.c[0] + out * (h.r + 5), y = h.c[1] - 0.6 * h.r;
      ctx.textAlign = out < 0 ? "right" : "left";
      ctx.strokeText(h.who, x, y); ctx.fillStyle = D.colors[h.who]; ctx.fillText(h.who, x, y);
    });
    var t = (p.frames[k] - p.frames[p.match]) * p.frame_time;
    caption.textContent = "t " + (t >= 0 ? "+" : "") + t.toFixed(2) + " s, frame " + p.frames[k] +
      (f.cut ? " (clip ends)" : "") + "\n" + p.summary[k];
  }

  // ------------------------------------------------------------------ page
  document.getElementById("title").textContent = D.title;
  var holder = document.getElementById("panels");
  var views = D.panels.map(function (p, i) {
    var div = document.createElement("div"); div.className = "panel"; div.id = "panel-" + i;
    var h = document.createElement("h2"); h.textContent = p.label; div.appendChild(h);
    var sub = document.createElement("div"); sub.className = "sub";
    sub.textContent = (p.clip !== null ? "clip " + p.clip + ", " : "") + "frame " + p.frame +
      (p.similarity !== null ? ", similarity " + p.similarity.toFixed(3) : "");
    div.appendChild(sub);
    var canvas = document.createElement("canvas");
    canvas.width = Math.round(W * DPR); canvas.height = Math.round(H * DPR);
    canvas.style.width = W + "px"; canvas.style.height = H + "px";
    div.appendChild(canvas);
    var cap = document.createElement("div"); cap.className = "cap"; cap.style.whiteSpace = "pre"; div.appendChild(cap);
    holder.appendChild(div);
    return { p: p, canvas: canvas, cap: cap, div: div };
  });
  function drawAll() {
    views.forEach(function (v) { draw(v.p, v.canvas, v.cap); });
    document.getElementById("tlabel").textContent = "t " + (offset >= 0 ? "+" : "") + offset.toFixed(2) + " s from the match";
    document.documentElement.setAttribute("data-camera", cam.elev.toFixed(1) + "," + cam.azim.toFixed(1));
  }
  var slider = document.getElementById("time");
  slider.min = -steps; slider.max = steps; slider.value = Math.round(offset / q.frame_time);
  slider.addEventListener("input", function () { offset = slider.value * q.frame_time; drawAll(); });
  document.getElementById("speed").addEventListener("change", function (ev) { speed = parseFloat(ev.target.value); });
  var playButton = document.getElementById("play");
  function tick(now) {
    if (!playing) return;
    if (lastTick !== null) {
      offset += (now - lastTick) / 1000 * speed;
      if (offset > D.seconds) offset = -D.seconds;
      slider.value = Math.round(offset / q.frame_time);
    }
    lastTick = now; drawAll(); requestAnimationFrame(tick);
  }
  playButton.addEventListener("click", function () {
    playing = !playing; playButton.textContent = playing ? "Pause" : "Play"; lastTick = null;
    if (playing) requestAnimationFrame(tick);
  });
  document.getElementById("reset").addEventListener("click", function () {
    cam.elev = start.elev; cam.azim = start.azim; cam.zoom = 1; drawAll();
  });
  // one camera: a drag in any panel turns all of them; the wheel zooms all
  var drag = null;
  views.forEach(function (v) {
    v.canvas.addEventListener("mousedown", function (ev) { drag = { x: ev.clientX, y: ev.clientY }; ev.preventDefault(); });
    v.canvas.addEventListener("wheel", function (ev) {
      cam.zoom = Math.max(0.2, Math.min(8, cam.zoom * Math.exp(-ev.deltaY * 0.0015))); drawAll(); ev.preventDefault();
    }, { passive: false });
  });
  window.addEventListener("mousemove", function (ev) {
    if (!drag) return;
    cam.azim = ((cam.azim - (ev.clientX - drag.x) * 0.5) % 360 + 360) % 360;
    cam.elev = Math.max(-89, Math.min(89, cam.elev + (ev.clientY - drag.y) * 0.5));
    drag = { x: ev.clientX, y: ev.clientY }; drawAll();
  });
  window.addEventListener("mouseup", function () { drag = null; });
  // the results table
  var body = document.querySelector("#results tbody");
  D.panels.forEach(function (p, i) {
    var tr = document.createElement("tr"); tr.className = "row";
    var cells = [i === 0 ? "query" : String(p.rank), p.clip === null ? "(files)" : p.clip, String(p.frame),
                 p.time.toFixed(3), p.similarity === null ? "" : p.similarity.toFixed(3)];
    cells.forEach(function (text, j) {
      var td = document.createElement("td"); td.textContent = text; if (j >= 2) td.className = "num"; tr.appendChild(td);
    });
    tr.addEventListener("click", function () {
      var div = views[i].div; div.scrollIntoView({ block: "nearest" }); div.classList.add("flash");
      setTimeout(function () { div.classList.remove("flash"); }, 900);
    });
    body.appendChild(tr);
  });
  var legend = document.getElementById("legend");
  function swatch(colour, width, alpha, text) {
    var row = document.createElement("div"), sw = document.createElement("span");
    sw.className = "sw"; sw.style.height = width + "px"; sw.style.background = colour; sw.style.opacity = alpha;
    row.appendChild(sw); row.appendChild(document.createTextNode(text)); legend.appendChild(row);
  }
  swatch(D.colors.A, 3, 1, "A"); swatch(D.colors.B, 3, 1, "B");
  var note = document.createElement("div");
  note.textContent = "vermilion: the bones that carry " + Math.round(D.mark_share * 100) +
    " % of the tangle's |GLI|, by their share:"; legend.appendChild(note);
  D.grades.slice().reverse().forEach(function (g) { swatch(D.colors.tangle, g.width * 1.33, g.alpha, g.label); });

  drawAll();
  // a scripted drag (#drag=dx,dy): the same events a mouse sends, for tests and links
  if ("drag" in hash) {
    var dd = hash.drag.split(",").map(function (x) { return num(x, 0); });
    var r = views[0].canvas.getBoundingClientRect(), x0 = r.left + W / 2, y0 = r.top + H / 2;
    views[0].canvas.dispatchEvent(new MouseEvent("mousedown", { clientX: x0, clientY: y0, bubbles: true }));
    window.dispatchEvent(new MouseEvent("mousemove", { clientX: x0 + dd[0], clientY: y0 + (dd[1] || 0), bubbles: true }));
    window.dispatchEvent(new MouseEvent("mouseup", { clientX: x0 + dd[0], clientY: y0 + (dd[1] || 0), bubbles: true }));
  }
  if (hash.play === "1") playButton.click();
  // for tests: how much the first canvas shows (pixels not white), and that the page is up
  var img = views[0].canvas.getContext("2d").getImageData(0, 0, views[0].canvas.width, views[0].canvas.height).data;
  var ink = 0;
  for (var i = 0; i < img.length; i += 4) if (img[i] < 235 || img[i + 1] < 235 || img[i + 2] < 235) ink++;
  document.documentElement.setAttribute("data-ink", String(ink));
  document.documentElement.setAttribute("data-status", "ready");
})();
</script>
</body>
</html>
"""
