// Status: connection, control, servo power as the robot reports it; beside the map the robot's pose
// and speed (from the pose over the last second of robot time); the counters of the loop, SLAM or
// the localiser, the link and the panel, in words a person can act on.
"use strict";
(function () {
  const el = (id) => document.getElementById(id);
  const rate = { t: null, tick: null, hz: 0 };
  const hist = [];  // (t, x, y, yaw) of the last ~1 s of robot time, for the speed
  station.on("connection", (ok) => { el("conn").textContent = ok ? "connected" : "disconnected"; el("conn").className = ok ? "good" : "bad"; });
  el("take-control").onclick = () => station.send("take_control", {});
  el("power").onclick = () => { const s = station.last.state; station.send("power", { on: !(s && s.powered) }); };
  const deg = (r) => (r * 180 / Math.PI).toFixed(1) + "°";
  function wrap(a) { return Math.atan2(Math.sin(a), Math.cos(a)); }
  station.on("hello", (h) => {
    el("mode-badge").textContent = h.mode === "localization" ? "localising on a saved map" : "mapping (SLAM)";
    hist.length = 0;
  });
  function speed(s) {
    hist.push([s.t, s.pose[0], s.pose[1], s.pose[2]]);
    while (hist.length > 2 && s.t - hist[0][0] > 1.0) hist.shift();
    const a = hist[0], b = hist[hist.length - 1], dt = b[0] - a[0];
    if (dt < 0.2) return [0, 0];
    return [Math.hypot(b[1] - a[1], b[2] - a[2]) / dt, wrap(b[3] - a[3]) / dt];
  }
  station.on("state", (s) => {
    const p = s.panel, h = station.hello || {};
    el("control").textContent = p.in_control ? "you drive" : `watching (browser ${p.controller ?? "none"} drives)`;
    el("control").className = p.in_control ? "good" : "warn";
    el("take-control").hidden = p.in_control;
    el("power").textContent = s.powered ? "servos ON" : "servos OFF";
    el("power").className = "power " + (s.powered ? "on" : "off");
    if (rate.t !== null && s.t > rate.t + 1) { rate.hz = (s.tick - rate.tick) / (s.t - rate.t); rate.t = s.t; rate.tick = s.tick; }
    if (rate.t === null) { rate.t = s.t; rate.tick = s.tick; }
    const [v, w] = speed(s);
    const now = performance.now();  // the text at <= 10 Hz: nobody reads faster, and a busy page's heartbeat comes late
    if (now - (rate.shownAt || 0) < 100) return;
    rate.shownAt = now;
    el("robot-info").textContent = [
      `pose    x ${s.pose[0].toFixed(2)} m  y ${s.pose[1].toFixed(2)} m  heading ${deg(s.pose[2])}`,
      `speed   ${v.toFixed(2)} m/s  turning ${w.toFixed(2)} rad/s`,
      `command ${s.command}${s.source ? "  [" + s.source + "]" : ""}`,
      s.powered ? "servos  on" : "servos  OFF: the robot lies down; press 'servos ON' to stand",
    ].join("\n");
    const st = s.status || {}, link = st.backend || st.link, loc = h.mode === "localization";
    const lines = [
      `time       ${s.t.toFixed(2)} s  tick ${s.tick}  loop ${rate.hz.toFixed(1)} Hz`,
      `overruns   ${st.overruns ?? "-"}`,
      `stability  margin ${st.stability_margin_m == null ? "- (servos off)" : (st.stability_margin_m * 1000).toFixed(0) + " mm"}` +
        `  lost legs ${(st.lost_legs || []).length ? st.lost_legs.map((L) => (h.leg_names || [])[L]).join(" ") : "none"}`,
    ];
    if (loc) {  // the estimator is the localiser: no SLAM counters, the "mapping" flag gates its scans
      const L = s.localization || {};
      lines.push(`localising on the saved map: ${s.mapping ? "scans in" : "PAUSED (no scans to the localiser)"}  scans ${s.scan_seq}  dropped ${st.dropped_scans ?? "-"}`);
      lines.push(`           ${L.pose ? "estimate " + L.pose.map((x) => x.toFixed(2)).join(" ") : "no estimate yet"}`);
    } else {
      lines.push(`SLAM       ${s.mapping ? "mapping on" : "mapping OFF (scans not used)"}  scans ${s.scan_seq}  dropped ${st.dropped_scans ?? "-"}  loop closures ${st.loop_closures ?? "-"}`);
    }
    if (s.truth) lines.push(`sim truth  ${s.truth.pose.map((x) => x.toFixed(3)).join(" ")}  z ${s.truth.z.toFixed(3)}  falls ${st.falls ?? 0}`);
    if (s.nav) {
      const why = s.nav.reason && s.nav.reason !== s.nav.state ? ` (${s.nav.reason})` : "";
      lines.push(`navigation ${s.nav.state ?? ""}${why}`);
    }
    const lid = p.lidar || {};
    lines.push(`lidar mode requests ${lid.requests ?? 0}  refused ${lid.refusals ?? 0}${lid.last ? "  last " + lid.last : ""}`);
    if (link) {
      const rx = link.rx || {}, srx = link.station_rx || {};
      lines.push(`link       ${link.link_ok ? "ok" : "LOST"}  robot rx ${JSON.stringify(rx)}`);
      lines.push(`           station rx ${JSON.stringify(srx)}  watchdog ${JSON.stringify(link.trips || {})}`);
    }
    lines.push(`panel      browsers ${p.clients}  watchdog trips ${p.watchdog_trips}${p.watchdog_tripped ? " (tripped: the robot was stopped)" : ""}`);
    lines.push(`rejected   ${p.rejected_total}  ${JSON.stringify(p.rejected)}`);
    if (p.last_rejection) lines.push(`           last: ${p.last_rejection}`);
    el("status").textContent = lines.join("\n");
  });
})();
