// stratopt report.html: interactive figures (inline SVG, no library, nothing loaded).
// The data is the JSON of the page's script element "stratopt-data", written by
// stratopt/report/interactive.py from plan.json and trajectory.csv. Every figure: wheel to zoom
// (time figures along t, the path in both axes), drag to pan, double-click to reset; hovering
// shows the segment, stratum, time and state.
(function () {
  "use strict";
  var NS = "http://www.w3.org/2000/svg";
  var W = 900, H = 300, M = { l: 64, r: 16, t: 12, b: 36 };
  var COLORS = ["#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2",
    "#7f7f7f", "#bcbd22", "#17becf"];
  var node = document.getElementById("stratopt-data");
  if (!node) { return; }
  var D = JSON.parse(node.textContent);
  var tip = document.createElement("div");
  tip.className = "so-tip";
  document.body.appendChild(tip);

  function el(name, attrs, parent) {
    var e = document.createElementNS(NS, name);
    for (var k in attrs) { if (Object.prototype.hasOwnProperty.call(attrs, k)) { e.setAttribute(k, attrs[k]); } }
    if (parent) { parent.appendChild(e); }
    return e;
  }
  function fmt(v) {
    if (v === 0) { return "0"; }
    var a = Math.abs(v);
    return (a >= 1e4 || a < 1e-3) ? v.toExponential(3) : v.toPrecision(5).replace(/\.?0+$/, "");
  }
  function ticks(lo, hi, log) {
    var out = [], k;
    if (log) {
      for (k = Math.ceil(lo); k <= Math.floor(hi); k += Math.max(1, Math.round((hi - lo) / 6))) { out.push(k); }
      return out;
    }
    var span = hi - lo, step = Math.pow(10, Math.floor(Math.log(span / 5) / Math.LN10));
    if (span / step > 10) { step *= 2; }
    if (span / step > 10) { step *= 2.5; }
    for (k = Math.ceil(lo / step); k * step <= hi + 1e-9 * span; k += 1) { out.push(k * step); }
    return out;
  }
  function bisect(a, v) { // last index i with a[i] <= v (0 when v < a[0])
    var lo = 0, hi = a.length - 1;
    while (lo < hi) { var mid = (lo + hi + 1) >> 1; if (a[mid] <= v) { lo = mid; } else { hi = mid - 1; } }
    return lo;
  }
  function segmentAt(t) { // the segment in force at t: t0 <= t < t1, zero-length ones skipped
    var i = bisect(D.segs.t0, t);
    while (i + 1 < D.segs.t0.length && D.segs.t0[i + 1] <= t) { i += 1; }
    return Math.min(i, D.segs.t0.length - 1);
  }
  function inputsAt(i, t) {
    var s = D.segs, tau = t - s.t0[i], T = s.t1[i] - s.t0[i];
    return s.u[i].map(function (u, k) { return T > 0 ? u + (s.ue[i][k] - u) * Math.min(tau, T) / T : u; });
  }
  function stateAt(t) { // linear between the re-simulation's samples
    var i = bisect(D.t, t), j = Math.min(i + 1, D.t.length - 1);
    var w = D.t[j] > D.t[i] ? (t - D.t[i]) / (D.t[j] - D.t[i]) : 0;
    return D.x[i].map(function (v, k) { return v + w * (D.x[j][k] - v); });
  }
  function esc(text) {
    return String(text).replace(/&/g, "&amp;").replace(/</g, "&lt;").replace(/>/g, "&gt;");
  }
  function rows(names, values) {
    return names.map(function (n, k) { return "<tr><td>" + esc(n) + "</td><td>" + fmt(values[k]) + "</td></tr>"; }).join("");
  }
  function describeTime(t) {
    var i = segmentAt(t), s = D.segs;
    return "<b>t = " + fmt(t) + " s</b><br>segment " + i + " (" + esc(s.label[i]) + ")<br>stratum <b>" +
      esc(D.strata[s.stratum[i]]) + "</b>, [" + fmt(s.t0[i]) + ", " + fmt(s.t1[i]) + "] s" +
      "<table>" + rows(D.inputs, inputsAt(i, t)) + rows(D.states, stateAt(t)) + "</table>";
  }

  // A figure: data domain, SVG drawing by draw(g, X, Y), hover(px, py) -> {x, y, html} or null.
  function figure(id, opts) {
    var host = document.getElementById(id);
    if (!host) { return; }
    var height = opts.height || H;
    var svg = el("svg", { viewBox: "0 0 " + W + " " + height, role: "img", "aria-label": opts.title }, host);
    var home = opts.domain.slice(), dom = home.slice();
    var axes = el("g", {}, svg), plot = el("g", {}, svg);
    var clip = el("clipPath", { id: id + "-clip" }, el("defs", {}, svg));
    el("rect", { x: M.l, y: M.t, width: W - M.l - M.r, height: height - M.t - M.b }, clip);
    plot.setAttribute("clip-path", "url(#" + id + "-clip)");
    var marker = el("circle", { r: 4, fill: "none", stroke: "#000", "stroke-width": 1.5, visibility: "hidden" }, svg);
    var cursor = el("line", { stroke: "#888", "stroke-dasharray": "3 3", visibility: "hidden" }, svg);
    function X(v) { v = opts.xlog ? Math.log(Math.max(v, 1e-300)) / Math.LN10 : v; return M.l + (v - dom[0]) / (dom[1] - dom[0]) * (W - M.l - M.r); }
    function Y(v) { v = opts.ylog ? Math.log(Math.max(v, 1e-300)) / Math.LN10 : v; return height - M.b - (v - dom[2]) / (dom[3] - dom[2]) * (height - M.t - M.b); }
    function invX(px) { return dom[0] + (px - M.l) / (W - M.l - M.r) * (dom[1] - dom[0]); }
    function invY(py) { return dom[2] + (height - M.b - py) / (height - M.t - M.b) * (dom[3] - dom[2]); }
    function draw() {
      while (plot.firstChild) { plot.removeChild(plot.firstChild); }
      while (axes.firstChild) { axes.removeChild(axes.firstChild); }
      el("rect", { x: M.l, y: M.t, width: W - M.l - M.r, height: height - M.t - M.b, fill: "#fff", stroke: "#999" }, axes);
      ticks(dom[0], dom[1], opts.xlog).forEach(function (v) {
        var px = M.l + (v - dom[0]) / (dom[1] - dom[0]) * (W - M.l - M.r);
        el("line", { x1: px, x2: px, y1: M.t, y2: height - M.b, stroke: "#eee" }, axes);
        el("text", { x: px, y: height - M.b + 14, "text-anchor": "middle" }, axes).textContent = opts.xlog ? "1e" + v : fmt(v);
      });
      if (!opts.noYTicks) {
        ticks(dom[2], dom[3], opts.ylog).forEach(function (v) {
          var py = height - M.b - (v - dom[2]) / (dom[3] - dom[2]) * (height - M.t - M.b);
          el("line", { x1: M.l, x2: W - M.r, y1: py, y2: py, stroke: "#eee" }, axes);
          el("text", { x: M.l - 4, y: py + 4, "text-anchor": "end" }, axes).textContent = opts.ylog ? "1e" + v : fmt(v);
        });
      }
      el("text", { x: (M.l + W - M.r) / 2, y: height - 4, "text-anchor": "middle" }, axes).textContent = opts.xlabel;
      opts.draw(plot, X, Y, dom, axes);
    }
    function point(ev) {
      var r = svg.getBoundingClientRect();
      return [(ev.clientX - r.left) * W / r.width, (ev.clientY - r.top) * height / r.height];
    }
    var drag = null;
    svg.addEventListener("wheel", function (ev) {
      ev.preventDefault();
      var p = point(ev), f = ev.deltaY > 0 ? 1.25 : 0.8, cx = invX(p[0]), cy = invY(p[1]);
      dom[0] = cx + (dom[0] - cx) * f; dom[1] = cx + (dom[1] - cx) * f;
      if (opts.zoomY) { dom[2] = cy + (dom[2] - cy) * f; dom[3] = cy + (dom[3] - cy) * f; }
      draw();
    }, { passive: false });
    svg.addEventListener("mousedown", function (ev) { drag = { p: point(ev), d: dom.slice() }; });
    window.addEventListener("mouseup", function () { drag = null; });
    svg.addEventListener("dblclick", function () { dom = home.slice(); draw(); });
    svg.addEventListener("mouseleave", function () {
      tip.style.display = "none"; marker.setAttribute("visibility", "hidden"); cursor.setAttribute("visibility", "hidden");
    });
    svg.addEventListener("mousemove", function (ev) {
      var p = point(ev);
      if (drag) {
        var dx = (p[0] - drag.p[0]) / (W - M.l - M.r) * (dom[1] - dom[0]);
        dom[0] = drag.d[0] - dx; dom[1] = drag.d[1] - dx;
        if (opts.zoomY) {
          var dy = (p[1] - drag.p[1]) / (height - M.t - M.b) * (dom[3] - dom[2]);
          dom[2] = drag.d[2] + dy; dom[3] = drag.d[3] + dy;
        }
        draw();
        return;
      }
      var h = opts.hover(p[0], p[1], X, Y, invX, invY);
      if (!h) { tip.style.display = "none"; marker.setAttribute("visibility", "hidden"); return; }
      marker.setAttribute("cx", h.x); marker.setAttribute("cy", h.y);
      marker.setAttribute("visibility", h.noMarker ? "hidden" : "visible");
      cursor.setAttribute("x1", h.x); cursor.setAttribute("x2", h.x);
      cursor.setAttribute("y1", M.t); cursor.setAttribute("y2", height - M.b);
      cursor.setAttribute("visibility", opts.cursor ? "visible" : "hidden");
      tip.innerHTML = h.html;
      tip.style.display = "block";
      var left = ev.pageX + 14, room = document.documentElement.clientWidth - tip.offsetWidth - 8;
      tip.style.left = Math.max(0, Math.min(left, room)) + "px";
      tip.style.top = (ev.pageY + 14) + "px";
    });
    draw();
  }
  function polyline(g, xs, ys, X, Y, attrs) {
    var pts = [];
    for (var k = 0; k < xs.length; k++) { pts.push(X(xs[k]).toFixed(1) + "," + Y(ys[k]).toFixed(1)); }
    attrs.points = pts.join(" ");
    attrs.fill = "none";
    return el("polyline", attrs, g);
  }
  function range(values) {
    var lo = Infinity, hi = -Infinity;
    values.forEach(function (v) { if (isFinite(v)) { lo = Math.min(lo, v); hi = Math.max(hi, v); } });
    if (!isFinite(lo)) { lo = 0; hi = 1; }
    if (hi - lo < 1e-12) { lo -= 0.5; hi += 0.5; }
    var pad = 0.05 * (hi - lo);
    return [lo - pad, hi + pad];
  }
  var T = D.segs.t1.length ? D.segs.t1[D.segs.t1.length - 1] : 1;
  var col = function (k) { return D.x.map(function (r) { return r[k]; }); };

  // 1. the path in two coordinates, hover: nearest sample
  (function () {
    var i = D.axes[0], j = D.axes[1], xs = col(i), ys = col(j);
    var wpx = D.wp.state.map(function (s) { return s[i]; }), wpy = D.wp.state.map(function (s) { return s[j]; });
    var rx = range(xs.concat(wpx)), ry = range(ys.concat(wpy)), height = 420;
    if (i !== j) { // equal scales on both axes: widen the range that is short for its side
      var perX = (rx[1] - rx[0]) / (W - M.l - M.r), perY = (ry[1] - ry[0]) / (height - M.t - M.b);
      var grow = function (r, per) { var mid = (r[0] + r[1]) / 2, half = per / 2; return [mid - half, mid + half]; };
      if (perX > perY) { ry = grow(ry, perX * (height - M.t - M.b)); } else { rx = grow(rx, perY * (W - M.l - M.r)); }
    }
    figure("so-path", {
      title: "path", xlabel: D.states[i] + " (vertical: " + D.states[j] + ", same scale)", zoomY: true, height: height,
      domain: [rx[0], rx[1], ry[0], ry[1]],
      draw: function (g, X, Y) {
        var start = 0;
        for (var k = 1; k <= D.t.length; k++) { // one polyline per run of a stratum
          if (k === D.t.length || D.sst[k] !== D.sst[start]) {
            polyline(g, xs.slice(start, k + (k < D.t.length ? 1 : 0)), ys.slice(start, k + (k < D.t.length ? 1 : 0)), X, Y,
              { stroke: COLORS[D.sst[start] % 10], "stroke-width": 1.4 });
            start = k;
          }
        }
        D.wp.state.forEach(function (s, k) {
          var d = D.wp.kind[k] === "described";
          el("circle", { cx: X(s[i]), cy: Y(s[j]), r: d ? 5 : 3, fill: d ? "none" : "#2ca02c", stroke: d ? "#d62728" : "none" }, g);
        });
      },
      hover: function (px, py, X, Y) {
        var best = -1, dist = Infinity;
        for (var k = 0; k < xs.length; k++) {
          var d = Math.pow(X(xs[k]) - px, 2) + Math.pow(Y(ys[k]) - py, 2);
          if (d < dist) { dist = d; best = k; }
        }
        if (best < 0 || dist > 900) { return null; }
        return { x: X(xs[best]), y: Y(ys[best]), html: describeTime(D.t[best]) };
      }
    });
  })();

  // 2. the inputs against time (steps and ramps as executed), hover: the time
  (function () {
    var us = [];
    D.segs.u.forEach(function (u, k) { us = us.concat(u, D.segs.ue[k]); });
    var ry = range(us);
    figure("so-inputs", {
      title: "inputs", xlabel: "t [s]", cursor: true, domain: [0, T, ry[0], ry[1]],
      draw: function (g, X, Y, dom) {
        D.inputs.forEach(function (name, k) {
          var ts = [], vs = [];
          for (var s = 0; s < D.segs.t0.length; s++) {
            if (D.segs.t1[s] < dom[0] || D.segs.t0[s] > dom[1]) { continue; }
            ts.push(D.segs.t0[s], D.segs.t1[s]); vs.push(D.segs.u[s][k], D.segs.ue[s][k]);
          }
          polyline(g, ts, vs, X, Y, { stroke: COLORS[k % 10], "stroke-width": 1.3 });
        });
      },
      hover: function (px, py, X, Y, invX) {
        var t = Math.min(Math.max(invX(px), 0), T), i = segmentAt(t), u = inputsAt(i, t);
        return { x: X(t), y: Y(u[0]), html: describeTime(t), noMarker: true };
      }
    });
  })();

  // 3. the states against time
  (function () {
    var all = [];
    D.x.forEach(function (r) { all = all.concat(r); });
    var ry = range(all);
    figure("so-states", {
      title: "states", xlabel: "t [s]", cursor: true, domain: [0, T, ry[0], ry[1]],
      draw: function (g, X, Y) {
        D.states.forEach(function (name, k) { polyline(g, D.t, col(k), X, Y, { stroke: COLORS[k % 10], "stroke-width": 1.2 }); });
      },
      hover: function (px, py, X, Y, invX) {
        var t = Math.min(Math.max(invX(px), 0), T);
        return { x: X(t), y: Y(stateAt(t)[0]), html: describeTime(t), noMarker: true };
      }
    });
  })();

  // 4. the strata timeline: one row per stratum, a bar per segment
  (function () {
    var n = D.strata.length, height = M.t + M.b + 26 * Math.max(1, n);
    figure("so-strata", {
      title: "strata", xlabel: "t [s]", cursor: true, height: height, noYTicks: true, domain: [0, T, -0.5, n - 0.5],
      draw: function (g, X, Y, dom, axes) {
        for (var s = 0; s < D.segs.t0.length; s++) {
          var r = D.segs.stratum[s], x0 = X(D.segs.t0[s]), x1 = X(D.segs.t1[s]);
          if (x1 < M.l || x0 > W) { continue; }
          el("rect", { x: x0, y: Y(n - 1 - r + 0.35), width: Math.max(x1 - x0, 0.5), height: Y(0) - Y(0.7) + 0, fill: COLORS[r % 10] }, g);
        }
        D.strata.forEach(function (name, r) {
          el("text", { x: M.l - 4, y: Y(n - 1 - r) + 4, "text-anchor": "end" }, axes).textContent = name;
        });
      },
      hover: function (px, py, X, Y, invX) {
        var t = Math.min(Math.max(invX(px), 0), T);
        return { x: X(t), y: py, html: describeTime(t), noMarker: true };
      }
    });
  })();

  // 5. the errors at the waypoints (log scale)
  (function () {
    var e = D.wp.err.map(function (v) { return Math.log(Math.max(v, 1e-300)) / Math.LN10; });
    var lo = Math.floor(Math.min.apply(null, e.concat([0]))), hi = Math.ceil(Math.max.apply(null, e.concat([-16])));
    figure("so-errors", {
      title: "errors", xlabel: "waypoint", ylog: true, domain: [0.5, D.wp.err.length + 0.5, lo - 0.5, hi + 0.5],
      draw: function (g, X, Y) {
        D.wp.err.forEach(function (v, k) {
          var d = D.wp.kind[k] === "described";
          el("circle", { cx: X(k + 1), cy: Y(v), r: 4, fill: d ? "#1f77b4" : "#2ca02c" }, g);
        });
      },
      hover: function (px, py, X, Y, invX) {
        var k = Math.round(invX(px)) - 1;
        if (k < 0 || k >= D.wp.err.length) { return null; }
        var t = D.wp.t[k];
        return { x: X(k + 1), y: Y(D.wp.err[k]), html: "<b>waypoint " + (k + 1) + "</b> (" + D.wp.kind[k] + ")<br>error " +
          fmt(D.wp.err[k]) + "<br>" + describeTime(t) };
      }
    });
  })();

  // 6. the segment table: a filter on stratum or label
  (function () {
    var input = document.getElementById("so-filter"), body = document.getElementById("so-segments");
    if (!input || !body) { return; }
    var shown = document.getElementById("so-shown");
    function render() {
      var q = input.value.trim().toLowerCase(), html = [], count = 0;
      for (var s = 0; s < D.segs.t0.length; s++) {
        var st = D.strata[D.segs.stratum[s]], lab = D.segs.label[s];
        if (q && st.toLowerCase().indexOf(q) < 0 && lab.toLowerCase().indexOf(q) < 0) { continue; }
        count += 1;
        if (count > 500) { continue; }
        html.push("<tr><td>" + s + "</td><td>" + esc(st) + "</td><td>" + esc(lab) + "</td><td>" + fmt(D.segs.t0[s]) + "</td><td>" +
          fmt(D.segs.t1[s] - D.segs.t0[s]) + "</td><td>" + D.segs.u[s].map(fmt).join(", ") + "</td></tr>");
      }
      body.innerHTML = html.join("");
      shown.textContent = count > 500 ? "first 500 of " + count + " segments" : count + " segments";
    }
    input.addEventListener("input", render);
    render();
  })();
})();
