// The shadow twin (spider/twin/shadow.py, state.twin): what a nominal robot fed the same joint targets
// would have done against what the estimator saw. On the map, the twin's rolling window: the predicted
// path (re-anchored on the estimate at the window's start) and the estimated one, in the world frame
// as the trail. Below the map, the residual over the last ~20 s (translation [m], heading [deg]) with
// the alarm thresholds as dashed lines. Beside the map, the alarm in force (kind, time, detail) and the
// diagnosis's top three; the leg its best hypothesis names is highlighted in the legs view until the
// alarm is acknowledged. The server latches the last alarm (spider/station/twin_latch.py): it stays
// listed after the twin clears it until it is acknowledged, and an acknowledged alarm still in force
// stays listed, greyed. The acknowledgement is kept by the server (a reload or a second page agrees);
// a new alarm (another time or kind) shows again. A run without a shadow twin says "twin off".
"use strict";
(function () {
  const el = (id) => document.getElementById(id);
  const plot = el("twin-plot"), gp = plot.getContext("2d");
  const COLORS = { pred: "#f80", est: "#c6f", trans: "#6cf", heading: "#fc6", limit: "#f66" };
  const twin = { on: false, th: null, last: null, alarmLeg: null, acked: false, drawn: { predicted: 0, estimated: 0, translation: 0, heading: 0 } };
  station.twin = twin;
  const fmtFault = (f) => String(f).replace(".", " ");
  const same = (a, b) => a && b && a.kind === b.kind && Math.abs(a.t_s - b.t_s) < 1e-6;
  station.on("hello", (h) => {
    twin.on = !!h.twin; twin.th = h.twin ? h.twin.thresholds : null;
    document.querySelectorAll(".twin-on").forEach((e) => { e.hidden = !twin.on; });
    el("twin-state").textContent = twin.on ? "waiting for the first window" : "twin off";
    el("twin-state").title = twin.on ? "" : "this run has no shadow twin (spider station --shadow)";
    el("twin-state").className = "";
    if (!twin.on) { el("twin-alarm").hidden = true; setLeg(null); }
  });
  // the map: the window's predicted and estimated paths
  station.map.overlays.push((g, view) => {
    const tw = twin.last; twin.drawn.predicted = twin.drawn.estimated = 0;
    if (!tw) return;
    const line = (pts, color, dash, width) => {
      if (!pts || pts.length < 2) return 0;
      g.strokeStyle = color; g.lineWidth = width; g.setLineDash(dash); g.beginPath();
      pts.forEach((p, i) => (i ? g.lineTo : g.moveTo).call(g, ...view.worldToCanvas(p[0], p[1]))); g.stroke(); g.setLineDash([]);
      return pts.length;
    };
    twin.drawn.estimated = line(tw.estimated_path, COLORS.est, [], 3);
    twin.drawn.predicted = line(tw.predicted_path, COLORS.pred, [6, 3], 2.5);
  });
  // the residual strip: two rows sharing the time axis (now at the right edge)
  function resize() {
    const box = el("twin-plot-box"), w = Math.max(100, Math.floor(box.clientWidth)), h = Math.max(60, Math.floor(box.clientHeight));
    if (plot.width !== w || plot.height !== h) { plot.width = w; plot.height = h; drawPlot(); }
  }
  new ResizeObserver(resize).observe(el("twin-plot-box"));
  const SPAN_S = 20;
  function drawPlot() {
    const W = plot.width, H = plot.height, tw = twin.last, th = twin.th;
    gp.fillStyle = "#0d0f11"; gp.fillRect(0, 0, W, H);
    twin.drawn.translation = twin.drawn.heading = 0;
    if (!th) return;
    const left = 46, right = W - 6, top = 3, foot = 15, rowH = (H - top - foot - 4) / 2, s = tw ? tw.series : null;
    const tNow = s && s.t.length ? s.t[s.t.length - 1] : (station.last.state ? station.last.state.t : 0);
    const x = (t) => right - (tNow - t) / SPAN_S * (right - left);
    // the newest window's own thresholds (they follow how steady the walk is: spider/twin/alarm.py), else the caps
    const wr = tw && tw.residual ? tw.residual : {}, pick = (k, cap) => (wr["threshold_" + k] != null ? wr["threshold_" + k] : cap);
    const thLat = pick("lateral_m", th.lateral_m), thShort = pick("shortfall_m", th.shortfall_m);
    const hdg = pick("heading_rad", th.heading_rad) * 180 / Math.PI;
    // each limit: value, label, label above (-1) or below (+1) its line
    const rows = [
      { key: "translation_m", name: "translation", title: "translation residual [m]", color: COLORS.trans, y0: top, min: 0.1, fmt: (v) => v.toFixed(2),
        limits: [[thLat, `sideways ${thLat.toFixed(3)} m`, -1], [thShort, `shortfall ${thShort.toFixed(3)} m`, 1]] },
      { key: "heading_deg", name: "heading", title: "heading residual [°]", color: COLORS.heading, y0: top + rowH + 4, sym: true, min: 3, fmt: (v) => v.toFixed(1),
        limits: [[hdg, `+${hdg.toFixed(1)}°`, -1], [-hdg, `−${hdg.toFixed(1)}°`, 1]] },
    ];
    gp.font = "11px sans-serif"; gp.textBaseline = "alphabetic";
    const label = (text, px, py, color, alignRight) => {
      const w = gp.measureText(text).width, x0 = alignRight ? px - w : px;
      gp.fillStyle = "rgba(13,15,17,0.8)"; gp.fillRect(x0 - 2, py - 10, w + 4, 12);
      gp.fillStyle = color; gp.fillText(text, x0, py);
    };
    for (const r of rows) {
      const vals = s ? s[r.key] : [], big = Math.max(r.min, 1.15 * Math.max(0, ...vals.map(Math.abs)));
      const lo = r.sym ? -big : 0, hi = big, y = (v) => r.y0 + rowH - (v - lo) / (hi - lo) * rowH;
      gp.strokeStyle = "#333"; gp.lineWidth = 1; gp.strokeRect(left + 0.5, r.y0 + 0.5, right - left, rowH);
      if (r.sym) { gp.strokeStyle = "#444"; gp.beginPath(); gp.moveTo(left, y(0)); gp.lineTo(right, y(0)); gp.stroke(); }
      gp.strokeStyle = COLORS.limit; gp.setLineDash([5, 3]);
      for (const [v] of r.limits) { gp.beginPath(); gp.moveTo(left, y(v)); gp.lineTo(right, y(v)); gp.stroke(); }
      gp.setLineDash([]);
      if (s && s.t.length) {
        gp.strokeStyle = r.color; gp.lineWidth = 2; gp.beginPath(); let n = 0;
        for (let i = 0; i < s.t.length; i++) { if (tNow - s.t[i] > SPAN_S) continue; (n++ ? gp.lineTo : gp.moveTo).call(gp, x(s.t[i]), y(vals[i])); }
        gp.stroke(); twin.drawn[r.name] = n;
        if (n === 1) { gp.fillStyle = r.color; gp.fillRect(x(s.t[s.t.length - 1]) - 2, y(vals[vals.length - 1]) - 2, 4, 4); }
      }
      // captions on the left part (the newest data is at the right edge): the row's title, then the limits past it
      label(r.title, left + 4, r.y0 + 12, r.color, false);
      const lx = left + Math.max(gp.measureText(r.title).width + 20, 0.3 * (right - left));
      for (const [v, text, side] of r.limits) label(text, lx, side < 0 ? y(v) - 3 : y(v) + 12, COLORS.limit, false);
      gp.fillStyle = "#9ab";
      for (const v of r.sym ? [hi, 0, lo] : [hi, 0]) { const t = r.fmt(v); gp.fillText(t, left - gp.measureText(t).width - 4, Math.min(Math.max(y(v) + 4, r.y0 + 10), r.y0 + rowH)); }
    }
    gp.fillStyle = "#9ab";
    gp.fillText(`−${SPAN_S} s`, left, H - 3);
    const mid = `each point: one ${th.window_s.toFixed(0)} s window of the twin; robot time`;
    gp.fillText(mid, (left + right - gp.measureText(mid).width) / 2, H - 3);
    gp.fillText("now", right - gp.measureText("now").width, H - 3);
    plot.dataset.points = String(twin.drawn.translation);
  }
  twin.drawPlot = drawPlot;
  // the highlight in the legs view: the alarm's leg red, with its tag
  function setLeg(name) {
    twin.alarmLeg = name;
    el("legs-top").dataset.alarmLeg = name || "";
    el("twin-leg").textContent = name ? `${name}: twin alarm` : "";
  }
  station.legs.looks.push((L) => (twin.alarmLeg && station.hello.leg_names[L] === twin.alarmLeg ? { stroke: "#f44", fill: "#f77", tag: "twin alarm", wide: true } : null));
  el("twin-ack").onclick = () => { const a = twin.alarm; if (a) station.send("ack_alarm", { t_s: a.t_s, kind: a.kind }); };
  function alarmText(tw, a) {
    const d = tw.diagnosis;
    el("twin-alarm-text").innerHTML = "";
    const k = document.createElement("span"); k.className = "kind"; k.textContent = a.kind;
    el("twin-alarm-text").append(k, ` at ${a.t_s.toFixed(1)} s: ${a.detail}`);
    let diag = "";
    const of = d && d.t_s !== undefined && Math.abs(d.t_s - a.t_s) > 1e-6 ? ` (of the alarm at ${d.t_s.toFixed(1)} s)` : "";
    if (d && d.ranked && d.ranked.length) diag = "diagnosis: " + d.ranked.slice(0, 3).map((r) => `${fmtFault(r.fault)} ${r.p.toFixed(2)}`).join(", ") + of;
    else if (d && d.state === "running") diag = "diagnosis running (replaying the last seconds under each fault)…";
    else if (d && d.state) diag = `diagnosis ${d.state}${d.detail ? ": " + d.detail : ""}`;
    el("twin-diagnosis").textContent = diag;
    return diag;
  }
  let shownAt = 0;
  station.on("state", (s) => {
    if (!twin.on) return;
    const tw = s.twin || null; twin.last = tw;
    const now = performance.now();
    if (now - shownAt < 100) return;  // the text and the strip at <= 10 Hz: the twin's residual is 10 Hz
    shownAt = now;
    // the server's latch: the last alarm raised, in force or cleared; shown until acknowledged and cleared (ISA-18.2)
    const latch = s.panel.twin_alarm, a = latch && latch.alarm, ack = s.panel.twin_ack;
    twin.alarm = a; twin.active = !!(latch && latch.active);
    twin.acked = !!(a && same(a, ack));
    const shown = !!a && (twin.active || !twin.acked), box = el("twin-alarm");
    if (shown) {
      const diag = alarmText(tw || {}, a);
      box.hidden = false; box.dataset.kind = a.kind; box.dataset.t = String(a.t_s);
      box.classList.toggle("acked", twin.acked);
      el("twin-ack").hidden = twin.acked;
      if (!twin.active) el("twin-alarm-text").append(" (cleared)");
      if (twin.acked) el("twin-alarm-text").append(" (acknowledged)");
      box.title = diag;
    } else { box.hidden = true; box.dataset.kind = ""; }
    twin.shown = shown;
    const names = station.hello.leg_names;
    setLeg(shown && !twin.acked && tw && tw.leg && names.includes(tw.leg) ? tw.leg : null);
    const st = el("twin-state"), r = tw && tw.residual;
    if (shown) { st.textContent = twin.acked ? `${a.kind} (acknowledged)` : `${a.kind.toUpperCase()} alarm${twin.active ? "" : " (cleared)"}`; st.className = twin.acked ? "" : "alarm"; }
    else if (r) { st.textContent = `quiet: ${r.translation_m.toFixed(3)} m, ${Math.abs(r.heading_rad * 180 / Math.PI).toFixed(1)}° over ${r.span_s.toFixed(0)} s`; st.className = "quiet"; }
    else { st.textContent = "waiting for a full window of walking"; st.className = ""; }
    if (!shown && tw && tw.alarms) st.textContent += `  (${tw.alarms} alarm${tw.alarms > 1 ? "s" : ""} so far)`;
    if (tw && (tw.dropped || tw.gaps)) st.textContent += `  (dropped ${tw.dropped}, gaps ${tw.gaps})`;
    drawPlot();
  });
})();
