// arbiter-toolbox live page. The loop runs in Python (arbiter serve); this page only shows
// the state the WebSocket /ws streams and sends the user's changes back. The 2-D world is
// drawn by ArbiterDraw (draw.js, shared with the replay viewer); the 3-D view uses Three.js,
// served by the server itself from the copy `make install` fetched.
(function () {
  'use strict';

  var MARGIN = { l: 50, r: 10, t: 10, b: 36 };
  var BACKGROUND = '#ffffff';
  var PLOT_SECONDS = 10;
  var $ = function (id) { return document.getElementById(id); };

  var view = $('view');
  var wrap = $('view-wrap');
  var plot = new ArbiterDraw.Plot(view, MARGIN);
  var world = null;
  var state = null;
  var trail = { xs: [], ys: [] };
  var samples = [];  // [t, v, ω, v_cmd, ω_cmd, d, α]
  var socket = null;
  var gainsFor = null;
  var three = { ready: false, frames: 0, note: null };

  function fmt(v, d) { return v === null || v === undefined || !isFinite(v) ? '—' : Number(v).toFixed(d); }
  function showError(text) { $('error').textContent = text || ''; }

  // ----------------------------------------------------------------- talking to the server

  function send(message) {
    if (socket && socket.readyState === WebSocket.OPEN) {
      socket.send(JSON.stringify(message));
      return;
    }
    // Not connected (yet): the same message as an HTTP request.
    var kind = message.type;
    var body = Object.assign({}, message);
    delete body.type;
    fetch('/api/' + kind, { method: 'POST', body: JSON.stringify(body) })
      .then(function (r) { return r.json(); })
      .then(function (reply) { showError(reply.error); })
      .catch(function (e) { showError(String(e)); });
  }

  function connect() {
    var url = (location.protocol === 'https:' ? 'wss://' : 'ws://') + location.host + '/ws';
    socket = new WebSocket(url);
    socket.onopen = function () { $('status').textContent = 'live'; $('status').className = 'status ok'; };
    socket.onclose = function () {
      $('status').textContent = 'disconnected: retrying';
      $('status').className = 'status down';
      setTimeout(connect, 1000);
    };
    socket.onmessage = function (event) {
      var msg = JSON.parse(event.data);
      if (msg.type === 'state') { onState(msg); } else if (msg.type === 'error') {
        showError(msg.error);
      } else if (msg.type === 'ok') {
        showError('');
        if (msg.file) { $('saved').textContent = 'saved ' + msg.file; }
      }
    };
  }

  function loadWorld() {
    return fetch('/api/world').then(function (r) { return r.json(); }).then(function (w) {
      world = w;
      trail = { xs: [], ys: [] };
      fillChoices();
      resized();
      rebuild3d();
    });
  }

  function onState(s) {
    var first = state === null;
    state = s;
    if (world && s.world !== world.version) { loadWorld(); }
    var r = s.robots[0];
    var last = trail.xs.length - 1;
    if (last < 0 || trail.xs[last] !== r.x || trail.ys[last] !== r.y) {
      trail.xs.push(r.x);
      trail.ys.push(r.y);
      if (trail.xs.length > 20000) { trail.xs.shift(); trail.ys.shift(); }
    }
    samples.push([s.t, r.v, r.omega, s.command.applied[0], s.command.applied[1],
      s.errors.distance, s.errors.heading]);
    while (samples.length && samples[0][0] < s.t - PLOT_SECONDS) { samples.shift(); }
    if (samples.length && samples[samples.length - 1][0] < samples[0][0]) { samples = [samples.pop()]; }
    if (first || document.activeElement === document.body) { syncControls(); }
    panel();
    draw();
    plots();
    update3d();
  }

  // ----------------------------------------------------------------- controls

  function options(select, names, value) {
    if (select.options.length !== names.length) {
      select.textContent = '';
      names.forEach(function (n) {
        var o = document.createElement('option');
        o.value = n;
        o.textContent = n;
        select.appendChild(o);
      });
    }
    select.value = value;
  }

  function fillChoices() {
    var c = world.choices;
    options($('scenario'), c.scenarios, world.scenario);
    if (state) {
      options($('controller'), c.controllers, state.controller);
      options($('filter'), c.filters, state.filter);
    } else {
      options($('controller'), c.controllers, c.controllers[0]);
      options($('filter'), c.filters, c.filters[0]);
    }
    fillGains(state ? state.controller : c.controllers[0]);
  }

  // One slider per gain of the controller over the range its parameter class declares.
  function fillGains(name) {
    var box = $('gains');
    var spec = world.choices.gains[name] || {};
    if (gainsFor === name && box.childElementCount) { return; }
    gainsFor = name;
    box.textContent = '';
    Object.keys(spec).forEach(function (key) {
      var g = spec[key];
      var label = document.createElement('label');
      var title = document.createElement('span');
      title.textContent = key + ' [' + g.unit + ']';
      var input = document.createElement('input');
      input.type = 'range';
      input.min = g.lo;
      input.max = g.hi;
      input.step = (g.hi - g.lo) / 200;
      input.value = g.value;
      input.id = 'gain-' + key;
      var out = document.createElement('span');
      out.className = 'mono';
      out.textContent = fmt(g.value, 3);
      input.oninput = function () { out.textContent = fmt(Number(input.value), 3); };
      input.onchange = function () {
        var gains = {};
        gains[key] = Number(input.value);
        send({ type: 'config', gains: gains });
      };
      label.appendChild(title);
      label.appendChild(input);
      label.appendChild(out);
      box.appendChild(label);
    });
  }

  function syncControls() {
    if (!world) { return; }
    $('controller').value = state.controller;
    $('filter').value = state.filter;
    $('pause').textContent = state.paused ? 'Play' : 'Pause';
    $('speed').value = String(state.speed);
    if (gainsFor !== state.controller) {
      world.choices.gains[state.controller] = world.choices.gains[state.controller] || {};
      var spec = world.choices.gains[state.controller];
      Object.keys(state.gains || {}).forEach(function (k) { if (spec[k]) { spec[k].value = state.gains[k]; } });
      fillGains(state.controller);
    }
  }

  $('pause').onclick = function () { send({ type: 'pause', paused: !(state && state.paused) }); };
  $('step').onclick = function () { send({ type: 'step' }); };
  $('reset').onclick = function () { send({ type: 'reset' }); };
  $('speed').onchange = function () { send({ type: 'speed', speed: Number($('speed').value) }); };
  $('scenario').onchange = function () { send({ type: 'config', scenario: $('scenario').value }); };
  $('controller').onchange = function () { send({ type: 'config', controller: $('controller').value }); };
  $('filter').onchange = function () { send({ type: 'config', filter: $('filter').value }); };
  $('save').onclick = function () { send({ type: 'save' }); };

  view.addEventListener('click', function (event) {
    if (!plot.geo) { return; }
    var box = view.getBoundingClientRect();
    var p = plot.toWorld(event.clientX - box.left, event.clientY - box.top);
    send({ type: 'target', x: Math.round(p[0] * 1000) / 1000, y: Math.round(p[1] * 1000) / 1000 });
  });

  // ----------------------------------------------------------------- 2-D view and panel

  function resized() {
    if (!world) { return; }
    plot.layout(world.bounds, Math.max(1, wrap.clientWidth), Math.max(1, wrap.clientHeight));
    draw();
    resize3d();
  }

  function draw() {
    if (!world || !plot.geo) { return; }
    plot.begin(BACKGROUND);
    plot.world(world.obstacles, world.zones, world.path);
    plot.ctx.strokeStyle = '#1f77b4';
    plot.ctx.lineWidth = 1.6;
    plot.polyline(trail.xs, trail.ys, trail.xs.length - 1);
    if (state) {
      var r = state.robots[0];
      if (state.scan) {
        plot.rays(state.scan.pose, world.lidar.angles, state.scan.ranges, world.lidar.range_max);
      }
      plot.star(state.target[0], state.target[1], 7, '#1f77b4');
      plot.cross(state.target[0], state.target[1], '#1f77b4');
      plot.robot(r.x, r.y, r.theta, world.robot_radius, '#1f77b4', true);
    }
    plot.end();
  }

  function panel() {
    var s = state, r = s.robots[0];
    $('clock').textContent = 't = ' + fmt(s.t, 2) + ' s' + (s.paused ? ' (paused)' : '') + ' · ' + s.speed + '×';
    $('outcome').textContent = s.outcome;
    if (s.fault) { showError('the loop is paused: a tick failed (' + s.fault + '); Reset clears it'); }
    $('f-pose').textContent = 'x ' + fmt(r.x, 3) + ', y ' + fmt(r.y, 3) + ' m, θ ' + fmt(r.theta, 3) + ' rad';
    $('f-speeds').textContent = fmt(r.v, 3) + ' m/s, ' + fmt(r.omega, 3) + ' rad/s';
    $('f-command').textContent = fmt(s.command.applied[0], 3) + ' m/s, ' + fmt(s.command.applied[1], 3) +
      ' rad/s (' + s.controller + ' → ' + s.filter + ')';
    $('f-target').textContent = fmt(s.target[0], 3) + ', ' + fmt(s.target[1], 3) + ' m';
    var l = s.loop;
    $('f-loop').textContent = fmt(l.rate_hz, 1) + ' Hz, jitter ' + fmt(l.jitter_ms, 2) + ' ms, ' +
      l.clients + ' client' + (l.clients === 1 ? '' : 's');
  }

  // Two quantities against time, solid and dashed: v or ω as measured and as commanded, or
  // the tracking errors the server computes (SPEC (7)-(8): distance and heading error).
  function plotOne(canvas, col, cmdCol, label, legend) {
    var dpr = window.devicePixelRatio || 1;
    var w = canvas.clientWidth, h = canvas.clientHeight;
    if (canvas.width !== Math.round(w * dpr)) { canvas.width = Math.round(w * dpr); canvas.height = Math.round(h * dpr); }
    var ctx = canvas.getContext('2d');
    ctx.setTransform(dpr, 0, 0, dpr, 0, 0);
    ctx.fillStyle = '#fff';
    ctx.fillRect(0, 0, w, h);
    if (!samples.length) { return; }
    var t1 = samples[samples.length - 1][0], t0 = t1 - PLOT_SECONDS;
    var lo = 0, hi = 0;
    samples.forEach(function (s) { lo = Math.min(lo, s[col], s[cmdCol]); hi = Math.max(hi, s[col], s[cmdCol]); });
    if (hi - lo < 0.2) { hi += 0.1; lo -= 0.1; }
    var L = 36, B = 4, T = 4;
    function px(t) { return L + (t - t0) / PLOT_SECONDS * (w - L - 4); }
    function py(v) { return T + (hi - v) / (hi - lo) * (h - T - B); }
    ctx.strokeStyle = '#ccd1d6';
    ctx.beginPath();
    ctx.moveTo(L, py(0)); ctx.lineTo(w, py(0));
    ctx.stroke();
    [[col, [], '#1f77b4'], [cmdCol, [4, 3], '#d62728']].forEach(function (line) {
      ctx.strokeStyle = line[2];
      ctx.setLineDash(line[1]);
      ctx.lineWidth = 1.4;
      ctx.beginPath();
      samples.forEach(function (s, i) {
        if (i === 0) { ctx.moveTo(px(s[0]), py(s[line[0]])); } else { ctx.lineTo(px(s[0]), py(s[line[0]])); }
      });
      ctx.stroke();
    });
    ctx.setLineDash([]);
    ctx.fillStyle = '#3b434b';
    ctx.font = '10px system-ui, sans-serif';
    ctx.textAlign = 'right';
    ctx.textBaseline = 'top';
    ctx.fillText(fmt(hi, 2), L - 3, T);
    ctx.textBaseline = 'bottom';
    ctx.fillText(fmt(lo, 2), L - 3, h - B);
    ctx.textAlign = 'left';
    ctx.textBaseline = 'top';
    ctx.fillText(label + ' (' + legend + '; last ' + PLOT_SECONDS + ' s)', L + 4, T);
  }

  function plots() {
    plotOne($('plot-v'), 1, 3, 'v [m/s]', 'solid: state, dashed: command');
    plotOne($('plot-w'), 2, 4, 'ω [rad/s]', 'solid: state, dashed: command');
    plotOne($('plot-e'), 5, 6, 'errors', 'solid: distance d [m], dashed: heading α [rad]');
  }

  // ----------------------------------------------------------------- 3-D view

  var T3 = null;  // the Three.js module, once loaded
  var scene3 = null;

  function note3d(text) {
    three.note = text;
    $('three-note').textContent = text;
    $('three-note').hidden = false;
  }

  function start3d() {
    if (!world.three) {
      note3d('Three.js is missing: `make install` fetches it with npm. The 2-D view works.');
      return;
    }
    import('/vendor/three.module.js').then(function (mod) {
      T3 = mod;
      var canvas = $('view3d');
      var renderer;
      try {
        renderer = new T3.WebGLRenderer({ canvas: canvas, antialias: true });
      } catch (e) {
        note3d('The 3-D view needs WebGL, which this browser does not offer.');
        return;
      }
      renderer.setClearColor(0xf2f4f7);
      var camera = new T3.PerspectiveCamera(45, 1, 0.05, 200);
      camera.up.set(0, 0, 1);  // the world's z is up: x and y are the 2-D view's metres
      scene3 = { renderer: renderer, camera: camera, yaw: -Math.PI / 2, pitch: 0.75, dist: 0 };
      var drag = null;
      canvas.addEventListener('pointerdown', function (e) { drag = [e.clientX, e.clientY]; });
      window.addEventListener('pointerup', function () { drag = null; });
      canvas.addEventListener('pointermove', function (e) {
        if (!drag) { return; }
        scene3.yaw -= (e.clientX - drag[0]) * 0.01;
        scene3.pitch = Math.min(1.5, Math.max(0.1, scene3.pitch + (e.clientY - drag[1]) * 0.01));
        drag = [e.clientX, e.clientY];
        aim();
      });
      rebuild3d();
      resize3d();
      three.ready = true;
      requestAnimationFrame(render3d);
    }).catch(function (e) { note3d('Three.js could not be loaded: ' + e.message); });
  }

  function aim() {
    var b = world.bounds, c = scene3.center;
    var d = scene3.dist;
    scene3.camera.position.set(
      c[0] + d * Math.cos(scene3.pitch) * Math.cos(scene3.yaw),
      c[1] + d * Math.cos(scene3.pitch) * Math.sin(scene3.yaw),
      d * Math.sin(scene3.pitch));
    scene3.camera.lookAt(c[0], c[1], 0);
    void b;
  }

  // The world's objects: the floor and its grid, the obstacles as pillars, the robot, the
  // target, the path so far and the rays.
  function rebuild3d() {
    if (!T3 || !scene3 || !world) { return; }
    var scene = new T3.Scene();
    scene.add(new T3.HemisphereLight(0xffffff, 0x667788, 2.2));
    var sun = new T3.DirectionalLight(0xffffff, 1.2);
    sun.position.set(3, -4, 8);
    scene.add(sun);
    var b = world.bounds;
    var size = Math.max(b[2] - b[0], b[3] - b[1]);
    scene3.center = [(b[0] + b[2]) / 2, (b[1] + b[3]) / 2];
    scene3.dist = size * 1.1;
    var floor = new T3.Mesh(new T3.PlaneGeometry(b[2] - b[0], b[3] - b[1]),
      new T3.MeshLambertMaterial({ color: 0xe9ecef }));
    floor.position.set(scene3.center[0], scene3.center[1], 0);
    scene.add(floor);
    var grid = new T3.GridHelper(Math.ceil(size), Math.ceil(size), 0xb8bec5, 0xd0d5da);
    grid.rotation.x = Math.PI / 2;
    grid.position.set(scene3.center[0], scene3.center[1], 0.001);
    scene.add(grid);
    var rock = new T3.MeshLambertMaterial({ color: 0x4a4f55 });
    var warn = new T3.MeshBasicMaterial({ color: 0xe08a00, transparent: true, opacity: 0.18 });
    world.obstacles.forEach(function (o) {
      var pillar = new T3.Mesh(new T3.CylinderGeometry(o[2], o[2], 0.5, 32), rock);
      pillar.rotation.x = Math.PI / 2;
      pillar.position.set(o[0], o[1], 0.25);
      scene.add(pillar);
      var ring = new T3.Mesh(new T3.CircleGeometry(o[2] + world.zones.r_warn, 48), warn);
      ring.position.set(o[0], o[1], 0.002);
      scene.add(ring);
    });
    var r = world.robot_radius;
    var robot = new T3.Group();
    var body = new T3.Mesh(new T3.CylinderGeometry(r, r, 0.12, 32),
      new T3.MeshLambertMaterial({ color: 0x1f77b4 }));
    body.rotation.x = Math.PI / 2;
    body.position.z = 0.08;
    robot.add(body);
    var nose = new T3.Mesh(new T3.BoxGeometry(r, 0.04, 0.04), new T3.MeshLambertMaterial({ color: 0x111111 }));
    nose.position.set(r * 0.6, 0, 0.16);
    robot.add(nose);
    scene.add(robot);
    var target = new T3.Mesh(new T3.ConeGeometry(0.08, 0.3, 16), new T3.MeshLambertMaterial({ color: 0xd62728 }));
    target.rotation.x = -Math.PI / 2;
    scene.add(target);
    var n = world.lidar.angles.length;
    var rays = new T3.LineSegments(new T3.BufferGeometry(),
      new T3.LineBasicMaterial({ color: 0xd62728, transparent: true, opacity: 0.5 }));
    rays.geometry.setAttribute('position', new T3.BufferAttribute(new Float32Array(n * 6), 3));
    scene.add(rays);
    var path = new T3.Line(new T3.BufferGeometry(), new T3.LineBasicMaterial({ color: 0x1f77b4 }));
    path.geometry.setAttribute('position', new T3.BufferAttribute(new Float32Array(3 * 20000), 3));
    path.geometry.setDrawRange(0, 0);
    scene.add(path);
    scene3.scene = scene;
    scene3.robot = robot;
    scene3.target = target;
    scene3.rays = rays;
    scene3.path = path;
    aim();
    update3d();
  }

  function resize3d() {
    if (!scene3) { return; }
    var box = $('view3d-wrap');
    var w = Math.max(1, box.clientWidth), h = Math.max(1, box.clientHeight);
    scene3.renderer.setPixelRatio(window.devicePixelRatio || 1);
    scene3.renderer.setSize(w, h);
    scene3.camera.aspect = w / h;
    scene3.camera.updateProjectionMatrix();
  }

  function update3d() {
    if (!scene3 || !scene3.scene || !state) { return; }
    var r = state.robots[0];
    scene3.robot.position.set(r.x, r.y, 0);
    scene3.robot.rotation.z = r.theta;
    scene3.target.position.set(state.target[0], state.target[1], 0.15);
    var pos = scene3.rays.geometry.attributes.position;
    var a = world.lidar.angles, rmax = world.lidar.range_max;
    for (var k = 0; k < a.length; k++) {
      var p = state.scan ? state.scan.pose : [r.x, r.y, r.theta];
      var rk = state.scan ? state.scan.ranges[k] : null;
      var len = rk === null ? 0 : (rk < rmax - 1e-9 ? rk : 0);
      pos.setXYZ(2 * k, p[0], p[1], 0.15);
      pos.setXYZ(2 * k + 1, p[0] + len * Math.cos(p[2] + a[k]), p[1] + len * Math.sin(p[2] + a[k]), 0.15);
    }
    pos.needsUpdate = true;
    var pp = scene3.path.geometry.attributes.position;
    var m = Math.min(trail.xs.length, 20000);
    var from = trail.xs.length - m;
    for (var i = 0; i < m; i++) { pp.setXYZ(i, trail.xs[from + i], trail.ys[from + i], 0.01); }
    pp.needsUpdate = true;
    scene3.path.geometry.setDrawRange(0, m);
  }

  function render3d() {
    scene3.renderer.render(scene3.scene, scene3.camera);
    three.frames += 1;
    requestAnimationFrame(render3d);
  }

  // ----------------------------------------------------------------- start

  window.addEventListener('resize', resized);
  // For tests and scripts: the state shown, and where a point of the world is on the canvas.
  window.arbiterLive = {
    state: function () { return state; },
    world: function () { return world; },
    three: three,
    toPixel: function (x, y) { return [plot.X(x), plot.Y(y)]; }
  };
  loadWorld().then(function () { start3d(); connect(); });
})();
