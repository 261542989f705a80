// arbiter-toolbox replay viewer. Reads the JSON of the element #replay-data (written by
// toolbox/replay/data.py) and draws it on a canvas in metres with ArbiterDraw (draw.js,
// inlined before this script); fetches nothing.
(function () {
  'use strict';

  var COLORS = ['#1f77b4', '#d62728', '#2ca02c', '#9467bd', '#ff7f0e',
    '#17becf', '#8c564b', '#e377c2', '#7f7f7f', '#bcbd22'];
  var SPEEDS = [0.25, 0.5, 1, 2, 4, 8];
  var BACKGROUND = '#ffffff';
  var MARGIN = { l: 58, r: 14, t: 12, b: 42 };  // room for the axes' labels [CSS px]

  var data = JSON.parse(document.getElementById('replay-data').textContent);
  if (data.version !== 1) {
    throw new Error('replay data of version ' + data.version + ' is not supported');
  }
  var robots = data.robots;
  var world = data.world;
  var ticks = data.frame_ticks;
  var frames = ticks.length;
  var dt = data.dt;
  var endTime = ticks[frames - 1] * dt;

  var st = {
    frame: 0, playing: false, speed: 1, focus: 0,
    allRays: robots.length === 1, simTime: 0, last: null
  };

  var $ = function (id) { return document.getElementById(id); };
  var view = $('view');
  var wrap = $('view-wrap');
  var plot = new ArbiterDraw.Plot(view, MARGIN);
  var ctx = plot.ctx;
  var hist = $('histogram');
  var histWrap = $('histogram-wrap');
  var hctx = hist.getContext('2d');
  var scrub = $('scrub');
  var playButton = $('play');
  var speedSelect = $('speed');
  var geo = null;

  function color(i) { return COLORS[i % COLORS.length]; }

  function fmt(value, digits) {
    if (value === null || value === undefined || !isFinite(value)) { return '—'; }
    return Number(value).toFixed(digits);
  }

  // ----------------------------------------------------------------- geometry

  function layout() {
    geo = plot.layout(world.bounds, Math.max(1, wrap.clientWidth), Math.max(1, wrap.clientHeight));
  }

  // The histogram's box exists only while it is shown: size its canvas when it is drawn.
  function sizeHistogram() {
    var dpr = geo.dpr;
    var hw = Math.max(1, histWrap.clientWidth);
    var hh = Math.max(1, histWrap.clientHeight);
    if (hist.width !== Math.round(hw * dpr) || hist.height !== Math.round(hh * dpr)) {
      hist.style.width = hw + 'px';
      hist.style.height = hh + 'px';
      hist.width = Math.max(1, Math.round(hw * dpr));
      hist.height = Math.max(1, Math.round(hh * dpr));
    }
  }

  function X(x) { return plot.X(x); }
  function Y(y) { return plot.Y(y); }

  // ----------------------------------------------------------------- drawing

  function polyline(xs, ys, upto) { plot.polyline(xs, ys, upto); }

  function circle(x, y, r) { plot.circle(x, y, r); }

  // SPEC §9's map as an image of one pixel per cell, drawn scaled into its frame.
  var mapImage = null;
  if (world.map) {
    var m = world.map;
    var bytes = atob(m.cells);
    mapImage = document.createElement('canvas');
    mapImage.width = m.cols;
    mapImage.height = m.rows;
    var mctx = mapImage.getContext('2d');
    var pixels = mctx.createImageData(m.cols, m.rows);
    for (var c = 0; c < bytes.length; c++) {
      // Row 0 of the cells is the map's bottom; the image's row 0 is drawn at its origin.
      pixels.data[4 * c] = pixels.data[4 * c + 1] = pixels.data[4 * c + 2] = 74;
      pixels.data[4 * c + 3] = bytes.charCodeAt(c) ? 255 : 0;
    }
    mctx.putImageData(pixels, 0, 0);
  }

  function drawShapes() {
    if (mapImage) {
      var m = world.map;
      ctx.save();
      ctx.translate(X(m.origin[0]), Y(m.origin[1]));
      ctx.rotate(-m.origin[2]);
      ctx.scale(m.resolution * geo.s, -m.resolution * geo.s);
      ctx.imageSmoothingEnabled = false;
      ctx.drawImage(mapImage, 0, 0);
      ctx.restore();
    }
    ctx.fillStyle = '#4a4f55';
    (world.polygons || []).forEach(function (ring) {
      ctx.beginPath();
      ring.forEach(function (p, k) {
        if (k === 0) { ctx.moveTo(X(p[0]), Y(p[1])); } else { ctx.lineTo(X(p[0]), Y(p[1])); }
      });
      ctx.closePath();
      ctx.fill();
    });
    ctx.strokeStyle = '#4a4f55';
    ctx.lineCap = 'round';  // a thick wall is a capsule: round ends
    (world.walls || []).forEach(function (w) {
      ctx.lineWidth = Math.max(w[4] * geo.s, 1.5);
      ctx.beginPath();
      ctx.moveTo(X(w[0]), Y(w[1]));
      ctx.lineTo(X(w[2]), Y(w[3]));
      ctx.stroke();
    });
    ctx.lineCap = 'butt';
  }

  function drawMovers() {
    (world.movers || []).forEach(function (m) {
      var f = Math.min(st.frame, m.x.length - 1);
      circle(m.x[f], m.y[f], m.radius);
      ctx.fillStyle = 'rgba(127,127,127,0.65)';
      ctx.fill();
      ctx.strokeStyle = '#4a4f55';
      ctx.lineWidth = 1;
      ctx.stroke();
    });
  }


  function running(r, f) { return ticks[f] < r.end_tick; }

  // A robot's arrays stop at its end: frame f of the replay is entry idx(r, f) of its own.
  function idx(r, f) { return Math.min(f, r.x.length - 1); }

  // Scan ranges come as base64 of little-endian uint16 (data.py, encode_ranges).
  function decodeRanges(enc) {
    var bin = window.atob(enc.data);
    var out = [];
    var n = bin.length / 2;
    for (var s = 0; s * enc.rays < n; s++) {
      var row = new Array(enc.rays);
      for (var k = 0; k < enc.rays; k++) {
        var j = 2 * (s * enc.rays + k);
        var u = bin.charCodeAt(j) | (bin.charCodeAt(j + 1) << 8);
        row[k] = u === 65535 ? null : u * enc.scale;
      }
      out.push(row);
    }
    return out;
  }
  robots.forEach(function (r) { if (r.scans) { r.scans.rangeRows = decodeRanges(r.scans.ranges); } });

  function drawRays(r) {
    var sc = r.scans;
    if (!sc) { return; }
    var s = sc.frame_scan[idx(r, st.frame)];
    if (s < 0) { return; }
    plot.rays(sc.poses[s], data.lidar.angles, sc.rangeRows[s], data.lidar.range_max);
  }

  function drawRobot(r, i) {
    var f = st.frame;
    var g = idx(r, f);
    var c = color(i);
    var x = r.x[g], y = r.y[g], th = r.theta[g];
    plot.star(r.goal[0], r.goal[1], 7, c);
    if (x === null || y === null) { return; }
    var live = running(r, f);
    var cv = r.controller_vectors || {};
    if (live && cv.plan_x && cv.plan_x[g]) {
      ctx.strokeStyle = c;
      ctx.lineWidth = 1.4;
      ctx.setLineDash([3, 2]);
      polyline(cv.plan_x[g], cv.plan_y[g], cv.plan_x[g].length - 1);
      ctx.setLineDash([]);
    }
    if (live && r.target) { plot.cross(r.target[0][g], r.target[1][g], c); }
    var fm = r.filter_memory || {};
    if (live && i === st.focus && fm.gap_angle && fm.active && fm.active.values[g] &&
        fm.gap_width && fm.gap_width.values[g] > 0) {
      var ga = th + fm.gap_angle.values[g];
      ctx.strokeStyle = '#2ca02c';
      ctx.lineWidth = 2;
      ctx.beginPath();
      ctx.moveTo(X(x), Y(y));
      ctx.lineTo(X(x + 0.8 * Math.cos(ga)), Y(y + 0.8 * Math.sin(ga)));
      ctx.stroke();
    }
    plot.robot(x, y, th, r.radius, c, i === st.focus);
  }

  function draw() {
    if (!geo) { return; }
    plot.begin(BACKGROUND);
    drawShapes();
    drawMovers();
    plot.world(world.obstacles, world.zones, world.path);
    robots.forEach(function (r, i) {
      ctx.strokeStyle = color(i);
      ctx.lineWidth = 1.6;
      polyline(r.x, r.y, idx(r, st.frame));
    });
    robots.forEach(function (r, i) {
      if (st.allRays || i === st.focus) { drawRays(r); }
    });
    robots.forEach(drawRobot);
    plot.end();
    drawHistogram();
  }

  function drawHistogram() {
    var r = robots[st.focus];
    var h = (r.filter_vectors || {}).histogram;
    histWrap.hidden = !h;
    if (!h) { return; }
    sizeHistogram();
    var dpr = geo.dpr;
    var w = hist.width / dpr, hh = hist.height / dpr;
    hctx.setTransform(dpr, 0, 0, dpr, 0, 0);
    hctx.fillStyle = '#ffffff';
    hctx.fillRect(0, 0, w, hh);
    var f = idx(r, st.frame);
    var bins = h[f];
    var peak = r.histogramPeak;
    var fm = r.filter_memory;
    var start = fm.gap_start ? fm.gap_start.values[f] : -1;
    var width = fm.gap_width ? fm.gap_width.values[f] : 0;
    var n = bins.length;
    var left = 6, right = 6, top = 6, bottom = 18;
    var bw = (w - left - right) / n;
    for (var k = 0; k < n; k++) {
      var inGap = start >= 0 && ((k - start + n) % n) < width;
      var v = bins[k] === null ? 0 : bins[k];
      var bh = peak > 0 ? (hh - top - bottom) * Math.min(v / peak, 1) : 0;
      hctx.fillStyle = inGap ? 'rgba(44,160,44,0.35)' : 'rgba(0,0,0,0)';
      hctx.fillRect(left + k * bw, top, bw, hh - top - bottom);
      hctx.fillStyle = '#4a6d8c';
      hctx.fillRect(left + k * bw + 0.5, hh - bottom - bh, Math.max(bw - 1, 0.5), bh);
    }
    hctx.strokeStyle = '#888';
    hctx.lineWidth = 1;
    hctx.beginPath();
    hctx.moveTo(left, hh - bottom + 0.5);
    hctx.lineTo(w - right, hh - bottom + 0.5);
    hctx.stroke();
    hctx.fillStyle = '#3b434b';
    hctx.font = '10px system-ui, sans-serif';
    hctx.textBaseline = 'top';
    [[-180, 'left'], [-90, 'center'], [0, 'center'], [90, 'center'], [180, 'right']].forEach(function (t) {
      hctx.textAlign = t[1];
      hctx.fillText(t[0] + '°', left + (t[0] + 180) / 360 * (w - left - right), hh - bottom + 3);
    });
  }

  // ----------------------------------------------------------------- panel

  function poseText(r, f) {
    var g = idx(r, f);
    var p = running(r, f) ? [r.x[g], r.y[g], r.theta[g]] : r.final_pose;
    return 'x ' + fmt(p[0], 3) + ' m, y ' + fmt(p[1], 3) + ' m, θ ' + fmt(p[2], 3) + ' rad';
  }

  function fieldText(entry, f) {
    var v = entry.values[f];
    if (v === null || v === undefined) { return '—'; }
    if (entry.kind === 'enum') { return entry.names[String(v)] || String(v); }
    if (entry.kind === 'bool') { return v ? 'yes' : 'no'; }
    if (entry.kind === 'int') { return String(v); }
    return fmt(v, 3);
  }

  function fillFields(el, side, memory, vectors, f) {
    el.textContent = '';
    function row(key, text) {
      var dt_ = document.createElement('dt');
      dt_.textContent = key;
      var dd = document.createElement('dd');
      dd.id = side + '-' + key;
      dd.className = 'mono';
      dd.textContent = text;
      el.appendChild(dt_);
      el.appendChild(dd);
    }
    var keys = Object.keys(memory);
    // The safety filter's active constraints: barrier rows binding at the solution.
    if (memory.n_active && memory.n_rows) {
      row('active', memory.n_active.values[f] + ' of ' + memory.n_rows.values[f] + ' rows');
    }
    if (memory.gap_angle) {
      row('gap', memory.gap_width.values[f] > 0
        ? 'bins ' + memory.gap_start.values[f] + '+' + memory.gap_width.values[f] + ' at ' +
          fmt(memory.gap_angle.values[f] * 180 / Math.PI, 1) + '°'
        : 'none free');
    }
    if (vectors.plan_x && vectors.plan_x[f]) {
      var px = vectors.plan_x[f], py = vectors.plan_y[f];
      row('plan', px.length + ' steps to (' + fmt(px[px.length - 1], 2) + ', ' +
        fmt(py[py.length - 1], 2) + ') m');
    }
    keys.forEach(function (key) { row(key, fieldText(memory[key], f)); });
    if (!el.childElementCount) { row('memory', 'none logged'); }
  }

  var legendItems = [];

  function buildLegend() {
    var ul = $('legend');
    robots.forEach(function (r, i) {
      var li = document.createElement('li');
      li.className = 'legend-entry';
      li.dataset.robot = String(i);
      li.title = 'focus this robot' + (i < 9 ? ' (' + (i + 1) + ')' : '');
      var sw = document.createElement('span');
      sw.className = 'swatch';
      sw.style.background = color(i);
      var name = document.createElement('span');
      name.className = 'name';
      name.textContent = r.label;
      var out = document.createElement('span');
      out.className = 'outcome';
      out.id = 'outcome-' + i;
      var pose = document.createElement('span');
      pose.className = 'pose mono';
      pose.id = 'pose-' + i;
      li.appendChild(sw);
      li.appendChild(name);
      li.appendChild(out);
      li.appendChild(pose);
      li.addEventListener('click', function () { setFocus(i); });
      ul.appendChild(li);
      legendItems.push({ li: li, outcome: out, pose: pose });
      var h = (r.filter_vectors || {}).histogram;
      var peak = 0;
      if (h) {
        h.forEach(function (bins) {
          bins.forEach(function (v) { if (v !== null && v > peak) { peak = v; } });
        });
      }
      r.histogramPeak = peak;
    });
  }

  function update() {
    var f = st.frame;
    var t = ticks[f] * dt;
    $('time').textContent = 't = ' + t.toFixed(2) + ' s / ' + endTime.toFixed(2) + ' s';
    scrub.value = String(f);
    robots.forEach(function (r, i) {
      var item = legendItems[i];
      var ended = !running(r, f);
      item.outcome.textContent = ended ? r.outcome : 'running';
      item.outcome.className = 'outcome' + (ended ? ' ' + r.outcome : '');
      item.pose.textContent = poseText(r, f);
      item.li.classList.toggle('focused', i === st.focus);
    });
    var r = robots[st.focus];
    var live = running(r, f);
    var g = idx(r, f);
    $('focus-title').textContent = 'Focus: ' + r.label;
    $('f-time').textContent = fmt(t, 2) + ' s (run ends at ' + fmt(r.end_time, 2) + ' s)';
    $('f-speed').textContent = fmt(r.v[g], 3) + ' m/s';
    $('f-turn').textContent = fmt(r.omega[g], 3) + ' rad/s';
    $('f-command').textContent = live && r.command
      ? 'v ' + fmt(r.command[0][g], 3) + ' m/s, ω ' + fmt(r.command[1][g], 3) + ' rad/s' : '—';
    $('f-target').textContent = live && r.target
      ? '(' + fmt(r.target[0][g], 3) + ', ' + fmt(r.target[1][g], 3) + ') m' : '—';
    $('f-pose').textContent = poseText(r, f);
    $('f-outcome').textContent = live ? 'running' : r.outcome + ' at ' + fmt(r.end_time, 2) + ' s';
    $('f-outcome').className = 'outcome' + (live ? '' : ' ' + r.outcome);
    $('controller-name').textContent = r.controller;
    $('filter-name').textContent = r.filter;
    fillFields($('controller-fields'), 'controller', r.controller_memory || {}, r.controller_vectors || {}, g);
    fillFields($('filter-fields'), 'filter', r.filter_memory || {}, r.filter_vectors || {}, g);
    draw();
  }

  // ----------------------------------------------------------------- playback

  function frameAt(time) {
    if (time >= endTime) { return frames - 1; }
    var f = Math.floor(time / (data.stride * dt) + 1e-9);
    return Math.max(0, Math.min(frames - 1, f));
  }

  function seek(f) {
    st.frame = Math.max(0, Math.min(frames - 1, Math.round(f)));
    st.simTime = ticks[st.frame] * dt;
    update();
  }

  function setFocus(i) {
    if (i >= 0 && i < robots.length) { st.focus = i; update(); }
  }

  function setSpeed(s) {
    st.speed = s;
    speedSelect.value = String(s);
  }

  function showPlay() {
    playButton.textContent = st.playing ? 'Pause' : 'Play';
    playButton.setAttribute('aria-pressed', st.playing ? 'true' : 'false');
  }

  function loop(now) {
    if (!st.playing) { st.last = null; return; }
    if (st.last !== null) { st.simTime += (now - st.last) / 1000 * st.speed; }
    st.last = now;
    if (st.simTime >= endTime) {
      st.simTime = endTime;
      st.playing = false;
      showPlay();
    }
    var f = frameAt(st.simTime);
    if (f !== st.frame) { st.frame = f; update(); }
    if (st.playing) { window.requestAnimationFrame(loop); }
  }

  function play() {
    if (st.playing) { return; }
    if (st.frame >= frames - 1) { seek(0); }
    st.playing = true;
    st.last = null;
    showPlay();
    window.requestAnimationFrame(loop);
  }

  function pause() {
    st.playing = false;
    showPlay();
  }

  function stepSpeed(dir) {
    var k = SPEEDS.indexOf(st.speed) + dir;
    setSpeed(SPEEDS[Math.max(0, Math.min(SPEEDS.length - 1, k))]);
  }

  playButton.addEventListener('click', function () { if (st.playing) { pause(); } else { play(); } });
  scrub.max = String(frames - 1);
  scrub.addEventListener('input', function () { seek(Number(scrub.value)); });
  speedSelect.addEventListener('change', function () { setSpeed(Number(speedSelect.value)); });

  document.addEventListener('keydown', function (e) {
    if (e.ctrlKey || e.metaKey || e.altKey) { return; }
    var perSecond = Math.max(1, Math.round(1 / (data.stride * dt)));
    var handled = true;
    switch (e.key) {
      case ' ': if (st.playing) { pause(); } else { play(); } break;
      case 'ArrowRight': pause(); seek(st.frame + (e.shiftKey ? perSecond : 1)); break;
      case 'ArrowLeft': pause(); seek(st.frame - (e.shiftKey ? perSecond : 1)); break;
      case 'Home': pause(); seek(0); break;
      case 'End': pause(); seek(frames - 1); break;
      case '+': case '=': stepSpeed(1); break;
      case '-': case '_': stepSpeed(-1); break;
      case 'r': case 'R': st.allRays = !st.allRays; draw(); break;
      default:
        if (e.key >= '1' && e.key <= '9') { setFocus(Number(e.key) - 1); } else { handled = false; }
    }
    if (handled) { e.preventDefault(); }
  });

  function resized() { layout(); draw(); }
  if (window.ResizeObserver) { new window.ResizeObserver(resized).observe(wrap); }
  window.addEventListener('resize', resized);  // also when the pixel ratio changes (zoom)

  var scanTicks = null;
  robots.some(function (r) { if (r.scans && r.scans.ticks.length > 1) { scanTicks = r.scans.ticks; } return scanTicks; });
  var scanRate = scanTicks ? 1 / ((scanTicks[1] - scanTicks[0]) * dt) : null;
  $('subtitle').textContent = robots.length + (robots.length === 1 ? ' robot' : ' robots') +
    ' · ' + frames + ' frames at ' + fmt(1 / (data.stride * dt), 1) + ' Hz (tick ' + dt + ' s)' +
    (scanRate ? ' · held scans at ' + fmt(scanRate, 1) + ' Hz' : ' · no scans recorded') +
    ' · ' + endTime.toFixed(2) + ' s';

  buildLegend();
  layout();
  update();
  showPlay();

  // For tests and the curious: the state, and where a point of the world lands on the canvas.
  window.replay = {
    frames: frames,
    frame: function () { return st.frame; },
    playing: function () { return st.playing; },
    speed: function () { return st.speed; },
    seek: seek,
    toPixel: function (x, y) { return [X(x) * geo.dpr, Y(y) * geo.dpr]; }
  };
}());
