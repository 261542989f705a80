// arbiter-toolbox 2-D drawing in metres on a canvas: axes, the obstacles and their zones, a
// path, the LiDAR rays, a robot, the goal and the target. Shared by the replay viewer
// (toolbox/replay/viewer.js, inlined with it into each replay file) and the live page of
// `arbiter serve` (toolbox/serve/static/live.js, served beside it), so the world is drawn
// one way. Defines the global ArbiterDraw; fetches nothing.
var ArbiterDraw = (function () {
  'use strict';

  // A plot of the world on `canvas`, `margin` CSS pixels left for the axes' labels.
  function Plot(canvas, margin) {
    this.canvas = canvas;
    this.ctx = canvas.getContext('2d');
    this.margin = margin;
    this.geo = null;
  }

  function niceStep(span, count) {
    var raw = span / Math.max(1, count);
    var p = Math.pow(10, Math.floor(Math.log10(raw)));
    var m = raw / p;
    return (m < 1.5 ? 1 : m < 3 ? 2 : m < 7 ? 5 : 10) * p;
  }

  function tickValues(lo, hi, step) {
    var out = [];
    for (var v = Math.ceil(lo / step - 1e-9) * step; v <= hi + 1e-9; v += step) {
      out.push(Math.abs(v) < step * 1e-9 ? 0 : v);
    }
    return out;
  }

  // Size the canvas to w × h CSS pixels (device pixels behind them) and fit `bounds`
  // [x0, y0, x1, y1] in metres into the plot area, equal scales on both axes.
  Plot.prototype.layout = function (bounds, w, h) {
    var M = this.margin;
    var dpr = window.devicePixelRatio || 1;
    var c = this.canvas;
    c.style.width = w + 'px';
    c.style.height = h + 'px';
    c.width = Math.max(1, Math.round(w * dpr));
    c.height = Math.max(1, Math.round(h * dpr));
    var pw = Math.max(10, w - M.l - M.r);
    var ph = Math.max(10, h - M.t - M.b);
    var s = Math.min(pw / (bounds[2] - bounds[0]), ph / (bounds[3] - bounds[1]));
    var cx = (bounds[0] + bounds[2]) / 2;
    var cy = (bounds[1] + bounds[3]) / 2;
    this.geo = {
      w: w, h: h, dpr: dpr, s: s, pw: pw, ph: ph,
      ox: M.l + pw / 2 - cx * s, oy: M.t + ph / 2 + cy * s,
      x0: cx - pw / (2 * s), x1: cx + pw / (2 * s),
      y0: cy - ph / (2 * s), y1: cy + ph / (2 * s)
    };
    return this.geo;
  };

  Plot.prototype.X = function (x) { return this.geo.ox + x * this.geo.s; };
  Plot.prototype.Y = function (y) { return this.geo.oy - y * this.geo.s; };
  // CSS pixels of the canvas back to metres (a click on the world).
  Plot.prototype.toWorld = function (px, py) {
    return [(px - this.geo.ox) / this.geo.s, (this.geo.oy - py) / this.geo.s];
  };

  // Clear to `background`, draw the grid and clip to the plot area; end() draws the axes.
  Plot.prototype.begin = function (background) {
    var ctx = this.ctx, g = this.geo, M = this.margin;
    ctx.setTransform(g.dpr, 0, 0, g.dpr, 0, 0);
    ctx.fillStyle = background;
    ctx.fillRect(0, 0, g.w, g.h);
    this.step = niceStep(Math.max(g.x1 - g.x0, g.y1 - g.y0), Math.max(g.pw, g.ph) / 80);
    this.xs = tickValues(g.x0, g.x1, this.step);
    this.ys = tickValues(g.y0, g.y1, this.step);
    ctx.save();
    ctx.beginPath();
    ctx.rect(M.l, M.t, g.pw, g.ph);
    ctx.clip();
    var self = this;
    ctx.lineWidth = 1;
    ctx.strokeStyle = '#eceff2';
    ctx.beginPath();
    this.xs.forEach(function (v) { ctx.moveTo(self.X(v), M.t); ctx.lineTo(self.X(v), M.t + g.ph); });
    this.ys.forEach(function (v) { ctx.moveTo(M.l, self.Y(v)); ctx.lineTo(M.l + g.pw, self.Y(v)); });
    ctx.stroke();
  };

  Plot.prototype.end = function () {
    var ctx = this.ctx, g = this.geo, M = this.margin, self = this;
    ctx.restore();
    var digits = Math.max(0, -Math.floor(Math.log10(this.step) + 1e-9));
    ctx.strokeStyle = '#6b737b';
    ctx.lineWidth = 1;
    ctx.strokeRect(M.l, M.t, g.pw, g.ph);
    ctx.fillStyle = '#3b434b';
    ctx.font = '11px system-ui, sans-serif';
    ctx.textAlign = 'center';
    ctx.textBaseline = 'top';
    ctx.beginPath();
    this.xs.forEach(function (v) {
      ctx.moveTo(self.X(v), M.t + g.ph);
      ctx.lineTo(self.X(v), M.t + g.ph + 4);
      ctx.fillText(v.toFixed(digits), self.X(v), M.t + g.ph + 6);
    });
    ctx.textAlign = 'right';
    ctx.textBaseline = 'middle';
    this.ys.forEach(function (v) {
      ctx.moveTo(M.l - 4, self.Y(v));
      ctx.lineTo(M.l, self.Y(v));
      ctx.fillText(v.toFixed(digits), M.l - 6, self.Y(v));
    });
    ctx.stroke();
    ctx.font = '12px system-ui, sans-serif';
    ctx.textAlign = 'center';
    ctx.textBaseline = 'bottom';
    ctx.fillText('x [m]', M.l + g.pw / 2, g.h - 3);
    ctx.save();
    ctx.translate(13, M.t + g.ph / 2);
    ctx.rotate(-Math.PI / 2);
    ctx.textBaseline = 'middle';
    ctx.fillText('y [m]', 0, 0);
    ctx.restore();
  };

  Plot.prototype.circle = function (x, y, r) {
    this.ctx.beginPath();
    this.ctx.arc(this.X(x), this.Y(y), Math.max(r * this.geo.s, 0.5), 0, 2 * Math.PI);
  };

  // A polyline through (xs[k], ys[k]) for k <= upto; a null point lifts the pen.
  Plot.prototype.polyline = function (xs, ys, upto) {
    var ctx = this.ctx;
    ctx.beginPath();
    var pen = false;
    for (var k = 0; k <= upto; k++) {
      if (xs[k] === null || ys[k] === null) { pen = false; continue; }
      if (pen) { ctx.lineTo(this.X(xs[k]), this.Y(ys[k])); } else {
        ctx.moveTo(this.X(xs[k]), this.Y(ys[k]));
        pen = true;
      }
    }
    ctx.stroke();
  };

  // The path (dashed), then each obstacle's detection, warning and critical zones (SPEC §4,
  // measured from its surface) and the obstacle itself. `obstacles` rows are [x, y, r].
  Plot.prototype.world = function (obstacles, zones, path) {
    var ctx = this.ctx, self = this;
    if (path) {
      ctx.strokeStyle = '#b4b9be';
      ctx.lineWidth = 1.2;
      ctx.setLineDash([6, 4]);
      this.polyline(path.map(function (p) { return p[0]; }),
        path.map(function (p) { return p[1]; }), path.length - 1);
      ctx.setLineDash([]);
    }
    var rings = [[zones.r_det, '#6b8fb3', 'rgba(107,143,179,0.06)'],
      [zones.r_warn, '#e08a00', 'rgba(224,138,0,0.07)'],
      [zones.r_crit, '#d62728', 'rgba(214,39,40,0.08)']];
    obstacles.forEach(function (o) {
      rings.forEach(function (ring) {
        self.circle(o[0], o[1], o[2] + ring[0]);
        ctx.fillStyle = ring[2];
        ctx.fill();
        ctx.setLineDash([4, 3]);
        ctx.strokeStyle = ring[1];
        ctx.lineWidth = 1;
        ctx.stroke();
        ctx.setLineDash([]);
      });
    });
    obstacles.forEach(function (o) {
      self.circle(o[0], o[1], o[2]);
      ctx.fillStyle = '#4a4f55';
      ctx.fill();
    });
  };

  // The rays of a scan from `pose` [x, y, θ]: body-frame `angles`, `ranges` (null: unknown);
  // a return nearer than range_max in red with a dot at its end, no return faint.
  Plot.prototype.rays = function (pose, angles, ranges, rangeMax) {
    var ctx = this.ctx;
    ctx.lineWidth = 0.8;
    for (var k = 0; k < angles.length; k++) {
      var a = pose[2] + angles[k];
      var rk = ranges[k];
      var valid = rk !== null && rk < rangeMax - 1e-9;
      var len = valid ? rk : rangeMax;
      var ex = this.X(pose[0] + len * Math.cos(a)), ey = this.Y(pose[1] + len * Math.sin(a));
      ctx.strokeStyle = valid ? 'rgba(214,39,40,0.55)' : 'rgba(130,130,130,0.14)';
      ctx.beginPath();
      ctx.moveTo(this.X(pose[0]), this.Y(pose[1]));
      ctx.lineTo(ex, ey);
      ctx.stroke();
      if (valid) {
        ctx.fillStyle = 'rgba(214,39,40,0.8)';
        ctx.fillRect(ex - 1.2, ey - 1.2, 2.4, 2.4);
      }
    }
  };

  // The goal: a five-pointed star of `size` CSS pixels.
  Plot.prototype.star = function (x, y, size, fill) {
    var ctx = this.ctx;
    ctx.beginPath();
    for (var k = 0; k < 10; k++) {
      var rad = k % 2 === 0 ? size : size * 0.45;
      var a = -Math.PI / 2 + k * Math.PI / 5;
      var px = this.X(x) + rad * Math.cos(a);
      var py = this.Y(y) + rad * Math.sin(a);
      if (k === 0) { ctx.moveTo(px, py); } else { ctx.lineTo(px, py); }
    }
    ctx.closePath();
    ctx.fillStyle = fill;
    ctx.fill();
    ctx.strokeStyle = '#222';
    ctx.lineWidth = 0.6;
    ctx.stroke();
  };

  // The target: a cross.
  Plot.prototype.cross = function (x, y, color) {
    var ctx = this.ctx, tx = this.X(x), ty = this.Y(y);
    ctx.strokeStyle = color;
    ctx.lineWidth = 2;
    ctx.beginPath();
    ctx.moveTo(tx - 5, ty - 5); ctx.lineTo(tx + 5, ty + 5);
    ctx.moveTo(tx - 5, ty + 5); ctx.lineTo(tx + 5, ty - 5);
    ctx.stroke();
  };

  // The robot: its disc of `radius` metres and a heading line; a focused one outlined.
  Plot.prototype.robot = function (x, y, th, radius, color, focused) {
    var ctx = this.ctx;
    var rad = Math.max(radius * this.geo.s, 3);
    ctx.beginPath();
    ctx.arc(this.X(x), this.Y(y), rad, 0, 2 * Math.PI);
    ctx.globalAlpha = 0.45;
    ctx.fillStyle = color;
    ctx.fill();
    ctx.globalAlpha = 1;
    ctx.lineWidth = focused ? 2.2 : 1.2;
    ctx.strokeStyle = focused ? '#111' : color;
    ctx.stroke();
    ctx.strokeStyle = '#111';
    ctx.lineWidth = 1.6;
    ctx.beginPath();
    ctx.moveTo(this.X(x), this.Y(y));
    ctx.lineTo(this.X(x) + 1.7 * rad * Math.cos(th), this.Y(y) - 1.7 * rad * Math.sin(th));
    ctx.stroke();
  };

  return { Plot: Plot, niceStep: niceStep, tickValues: tickValues };
})();
