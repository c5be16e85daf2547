// Status: connection, control, servo power as the robot reports it, counters of the loop, SLAM and link.
"use strict";
(function () {
  const el = (id) => document.getElementById(id);
  const rate = { t: null, tick: null, hz: 0 };
  station.on("connection", (ok) => { el("conn").textContent = ok ? "connected" : "disconnected"; el("conn").className = ok ? "good" : "bad"; });
  el("take-control").onclick = () => station.send("take_control", {});
  el("power").onclick = () => { const s = station.last.state; station.send("power", { on: !(s && s.powered) }); };
  station.on("state", (s) => {
    const p = s.panel;
    el("control").textContent = p.in_control ? "you drive" : `watching (browser ${p.controller ?? "none"} drives)`;
    el("control").className = p.in_control ? "good" : "warn";
    el("take-control").hidden = p.in_control;
    el("power").textContent = s.powered ? "servos ON" : "servos OFF";
    el("power").className = "power " + (s.powered ? "on" : "off");
    if (rate.t !== null && s.t > rate.t + 1) { rate.hz = (s.tick - rate.tick) / (s.t - rate.t); rate.t = s.t; rate.tick = s.tick; }
    if (rate.t === null) { rate.t = s.t; rate.tick = s.tick; }
    const st = s.status || {}, link = st.backend || st.link;
    const lines = [
      `robot time   ${s.t.toFixed(2)} s   tick ${s.tick}   loop ${rate.hz.toFixed(1)} Hz`,
      `overruns     ${st.overruns ?? "-"}`,
      `command      ${s.command}  [${s.source}]`,
      `pose         ${s.pose.map((v) => v.toFixed(3)).join(" ")}`,
      `SLAM         scans ${s.scan_seq}  dropped ${st.dropped_scans ?? "-"}  loop closures ${st.loop_closures ?? "-"}  mapping ${s.mapping ? "on" : "off"}`,
    ];
    if (s.truth) lines.push(`sim truth    ${s.truth.pose.map((v) => v.toFixed(3)).join(" ")}  z ${s.truth.z.toFixed(3)}  falls ${st.falls ?? 0}`);
    if (s.nav) lines.push(`navigation   ${s.nav.state ?? ""} ${s.nav.reason ?? ""}${s.nav.goal ? "  goal " + s.nav.goal.slice(0, 2).map((v) => v.toFixed(2)).join(", ") : ""}`);
    if (s.localization && s.localization.pose) lines.push(`localisation ${s.localization.pose.map((v) => v.toFixed(3)).join(" ")}`);
    if (link) {
      const rx = link.rx || {}, srx = link.station_rx || {};
      lines.push(`link         ${link.link_ok ? "ok" : "LOST"}  robot rx ${JSON.stringify(rx)}`);
      lines.push(`             station rx ${JSON.stringify(srx)}  watchdog ${JSON.stringify(link.trips || {})}`);
    }
    lines.push(`panel        browsers ${p.clients}  watchdog trips ${p.watchdog_trips}${p.watchdog_tripped ? " (tripped)" : ""}`);
    lines.push(`rejected     ${p.rejected_total}  ${JSON.stringify(p.rejected)}`);
    if (p.last_rejection) lines.push(`             last: ${p.last_rejection}`);
    el("status").textContent = lines.join("\n");
  });
})();
