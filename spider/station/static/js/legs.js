// Interactive legs: top view of the robot and side view of the selected leg from the live joint
// targets (the gait's kinematics, spider's geometry sent once in hello). Click a foot to select its
// leg, drag it (top view: x, y; side view: reach and height) -> leg_foot; sliders -> leg_joints.
// The reachable set is shaded; the server clamps an unreachable target and says so.
"use strict";
(function () {
  const el = (id) => document.getElementById(id);
  const top = el("legs-top"), side = el("legs-side"), gt = top.getContext("2d"), gs = side.getContext("2d");
  const T = { s: 380, cx: 150, cy: 150 }, S = { s: 600, ox: 40, oy: 80 };
  const legs = { selected: null, target: null, reached: null, clamped: false, dragging: null, looks: [] };
  // legs.looks: functions (leg, state) -> {stroke, fill, tag} or null (legs_lost.js: a lost leg grey, twin.js: the alarm's leg red)
  const look = (L, s) => { for (const f of legs.looks) { const v = f(L, s); if (v) return v; } return null; };
  station.legs = legs;
  const G = () => station.hello && station.hello.geometry;
  // body frame (x forward, y left) <-> top canvas; leg plane (r out, z up) <-> side canvas
  const topPx = (x, y) => [T.cx - y * T.s, T.cy - x * T.s];
  const topXY = (px, py) => [(T.cy - py) / T.s, (T.cx - px) / T.s];
  const sidePx = (r, z) => [S.ox + r * S.s, S.oy - z * S.s];
  const sideRZ = (px, py) => [(px - S.ox) / S.s, (S.oy - py) / S.s];
  function client(cv, p) { const b = cv.getBoundingClientRect(); return { x: b.left + p[0] * b.width / cv.width, y: b.top + p[1] * b.height / cv.height }; }
  legs.topToClient = (x, y) => client(top, topPx(x, y));
  legs.sideToClient = (r, z) => client(side, sidePx(r, z));
  legs.heading = (leg) => { const s = station.last.state; return G().yaw[leg] + (s ? s.q[leg][0] : 0); };
  function chain(leg, q) {  // mount, femur axis, knee, foot in the body frame
    const g = G(), m = g.mount[leg], h = g.yaw[leg] + q[0];
    const pts = [[0, 0], [g.coxa, 0], [g.coxa + g.femur * Math.cos(q[1]), g.femur * Math.sin(q[1])],
      [g.coxa + g.femur * Math.cos(q[1]) + g.tibia * Math.cos(q[1] + q[2]), g.femur * Math.sin(q[1]) + g.tibia * Math.sin(q[1] + q[2])]];
    return { rz: pts, xyz: pts.map(([r, z]) => [m[0] + r * Math.cos(h), m[1] + r * Math.sin(h), m[2] + z]) };
  }
  function reachAt(z) {  // r range of the workspace outline near height z (for the top view's shading)
    const ws = G().workspace_rz; let lo = Infinity, hi = -Infinity;
    for (let i = 0; i < ws.length; i++) {
      const a = ws[i], b = ws[(i + 1) % ws.length];
      if ((a[1] - z) * (b[1] - z) <= 0 && a[1] !== b[1]) { const r = a[0] + (z - a[1]) / (b[1] - a[1]) * (b[0] - a[0]); lo = Math.min(lo, r); hi = Math.max(hi, r); }
    }
    return [lo, hi];
  }
  function drawTop(s) {
    const g = G(); gt.clearRect(0, 0, top.width, top.height);
    const [bl, bw] = g.body_size; const [x0, y0] = topPx(bl / 2, bw / 2);
    gt.fillStyle = "#334"; gt.fillRect(x0, y0, bw * T.s, bl * T.s);
    gt.fillStyle = "#9ab"; gt.fillText("front", T.cx - 12, y0 - 4);
    const selLook = legs.selected !== null ? look(legs.selected, s) : null;
    if (legs.selected !== null && !(selLook && selLook.noReach)) {  // reachable region of the selected leg at its foot height
      const L = legs.selected, m = g.mount[L], z = s.feet[L][2] - m[2], [lo, hi] = reachAt(z);
      if (isFinite(lo)) {
        gt.fillStyle = "rgba(60,160,90,0.18)"; gt.beginPath();
        const a0 = g.yaw[L] + g.lower[0], a1 = g.yaw[L] + g.upper[0];
        for (let k = 0; k <= 20; k++) { const a = a0 + (a1 - a0) * k / 20; gt.lineTo(...topPx(m[0] + hi * Math.cos(a), m[1] + hi * Math.sin(a))); }
        for (let k = 20; k >= 0; k--) { const a = a0 + (a1 - a0) * k / 20; gt.lineTo(...topPx(m[0] + Math.max(lo, 0) * Math.cos(a), m[1] + Math.max(lo, 0) * Math.sin(a))); }
        gt.fill();
      }
    }
    for (let L = 0; L < 8; L++) {
      // a look (lost grey, alarm red) keeps its colour when selected; the selection is then a yellow ring on the foot
      const c = chain(L, s.q[L]).xyz, sel = L === legs.selected, lk = look(L, s), f = topPx(c[3][0], c[3][1]);
      gt.strokeStyle = lk ? lk.stroke : sel ? "#fc6" : "#8ac"; gt.lineWidth = sel || (lk && lk.wide) ? 4 : 3;
      gt.beginPath(); c.forEach((p, i) => (i ? gt.lineTo : gt.moveTo).call(gt, ...topPx(p[0], p[1]))); gt.stroke();
      gt.fillStyle = lk ? lk.fill : sel ? "#fc6" : "#cde"; gt.beginPath(); gt.arc(...f, 5, 0, 2 * Math.PI); gt.fill();
      if (sel && lk) { gt.strokeStyle = "#fc6"; gt.lineWidth = 2; gt.beginPath(); gt.arc(...f, 8, 0, 2 * Math.PI); gt.stroke(); }
      const left = c[3][1] > 0, tx = f[0] + (left ? -10 : 10);  // the name beside the foot, away from the body; a tag under it
      gt.textAlign = left ? "right" : "left"; gt.fillStyle = sel ? "#fc6" : lk ? lk.fill : "#cde";
      gt.fillText(station.hello.leg_names[L], tx, f[1] + 4);
      if (lk && lk.tag) gt.fillText(lk.tag, tx, f[1] + 16);
      gt.textAlign = "left";
    }
    drawTargets(gt, (p) => topPx(p[0], p[1]));
  }
  function drawTargets(g2, px) {
    const lk = legs.selected !== null && station.last.state ? look(legs.selected, station.last.state) : null;
    if (legs.target && legs.reached && legs.targetLeg === legs.selected && !(lk && lk.noReach)) {  // a folded leg has no target
      g2.strokeStyle = "#f55"; g2.lineWidth = 2; const [a, b] = px(legs.target);
      g2.beginPath(); g2.moveTo(a - 5, b - 5); g2.lineTo(a + 5, b + 5); g2.moveTo(a + 5, b - 5); g2.lineTo(a - 5, b + 5); g2.stroke();
      g2.fillStyle = legs.clamped ? "#f90" : "#5f5"; g2.beginPath(); g2.arc(...px(legs.reached), 3, 0, 2 * Math.PI); g2.fill();
    }
  }
  function toPlane(L, p) {  // body point -> leg plane (r, z) at the leg's current heading
    const g = G(), m = g.mount[L], h = legs.heading(L);
    return [(p[0] - m[0]) * Math.cos(h) + (p[1] - m[1]) * Math.sin(h), p[2] - m[2]];
  }
  function drawSide(s) {
    gs.clearRect(0, 0, side.width, side.height);
    const L = legs.selected; if (L === null) { gs.fillStyle = "#9ab"; gs.fillText("select a leg in the top view", 60, 100); return; }
    const g = G();
    gs.fillStyle = "rgba(60,160,90,0.25)"; gs.beginPath(); g.workspace_rz.forEach((p, i) => (i ? gs.lineTo : gs.moveTo).call(gs, ...sidePx(p[0], p[1]))); gs.fill();
    gs.strokeStyle = "#444"; gs.beginPath(); gs.moveTo(0, S.oy); gs.lineTo(side.width, S.oy); gs.stroke();
    const gz = S.oy + (s.truth ? s.truth.z : 0.11) * S.s;  // the floor
    gs.strokeStyle = "#664"; gs.beginPath(); gs.moveTo(0, gz); gs.lineTo(side.width, gz); gs.stroke();
    const c = chain(L, s.q[L]).rz;
    gs.strokeStyle = "#fc6"; gs.lineWidth = 4; gs.beginPath(); c.forEach((p, i) => (i ? gs.lineTo : gs.moveTo).call(gs, ...sidePx(p[0], p[1]))); gs.stroke();
    gs.fillStyle = "#fc6"; gs.beginPath(); gs.arc(...sidePx(c[3][0], c[3][1]), 5, 0, 2 * Math.PI); gs.fill();
    drawTargets(gs, (p) => sidePx(...toPlane(L, p)));
    gs.fillStyle = "#9ab"; gs.fillText(`${station.hello.leg_names[L]}  side view (r out, z up)`, 6, 12);
  }
  function servoTable(s) {
    const names = station.hello.leg_names, rows = ["<tr><td></td><td>coxa</td><td>femur</td><td>tibia</td></tr>"];
    for (let L = 0; L < 8; L++) {
      const cells = [0, 1, 2].map((j) => `<td class="${s.clamped[L][j] ? "clamped" : ""}">${(s.q[L][j] * 180 / Math.PI).toFixed(1)}&deg; ${s.ticks[L][j]}t${s.clamped[L][j] ? " clamped" : ""}</td>`);
      rows.push(`<tr${L === legs.selected ? ' class="warn"' : ""}><td>${names[L]}</td>${cells.join("")}</tr>`);
    }
    el("servos").innerHTML = rows.join("");
  }
  let lastSend = 0;
  function sendFoot(p, force) {
    const now = performance.now(); if (!force && now - lastSend < 50) return; lastSend = now;
    station.send("leg_foot", { leg: legs.selected, xyz: p.map((v) => Math.round(v * 1e4) / 1e4) });
  }
  legs.select = function (L) {
    legs.selected = L; el("leg-sel").textContent = L === null ? "click a foot" : station.hello.leg_names[L];
    for (let j = 0; j < 3; j++) station.block(el("q" + j), L === null);
    const s = station.last.state;
    if (!s || L === null) { for (let j = 0; j < 3; j++) el("q" + j + "-v").textContent = "select a leg"; return; }
    const g = G();
    for (let j = 0; j < 3; j++) {
      Object.assign(el("q" + j), { min: g.lower[j], max: g.upper[j], value: s.q[L][j] });
      el("q" + j + "-v").textContent = (s.q[L][j] * 180 / Math.PI).toFixed(1) + "°";
    }
    el("leg-msg").textContent = `${station.hello.leg_names[L]} selected: drag its foot (top view: x, y; side view: reach, height) or move the joint sliders`;
    el("leg-msg").className = "hint";
  };
  top.addEventListener("pointerdown", (ev) => {
    const s = station.last.state; if (!s) return;
    const b = top.getBoundingClientRect(), px = (ev.clientX - b.left) * top.width / b.width, py = (ev.clientY - b.top) * top.height / b.height;
    let best = null, bd = 18;
    for (let L = 0; L < 8; L++) { const f = topPx(s.feet[L][0], s.feet[L][1]); const d = Math.hypot(f[0] - px, f[1] - py); if (d < bd) { bd = d; best = L; } }
    if (best === null) return;
    if (best !== legs.selected) legs.select(best);
    if (!station.inControl) { station.notice("watching: press 'take control' to move a leg"); return; }  // a watcher may look, not move
    legs.dragging = { view: "top", z: s.feet[best][2] }; top.setPointerCapture(ev.pointerId);
  });
  top.addEventListener("pointermove", (ev) => {
    if (!legs.dragging || legs.dragging.view !== "top") return;
    const b = top.getBoundingClientRect(), [x, y] = topXY((ev.clientX - b.left) * top.width / b.width, (ev.clientY - b.top) * top.height / b.height);
    sendFoot([x, y, legs.dragging.z]);
  });
  top.addEventListener("pointerup", (ev) => {
    if (!legs.dragging) return;
    const b = top.getBoundingClientRect(), [x, y] = topXY((ev.clientX - b.left) * top.width / b.width, (ev.clientY - b.top) * top.height / b.height);
    sendFoot([x, y, legs.dragging.z], true); legs.dragging = null;
  });
  side.addEventListener("pointerdown", (ev) => { if (legs.selected !== null && station.inControl) { legs.dragging = { view: "side", h: legs.heading(legs.selected) }; side.setPointerCapture(ev.pointerId); sideMove(ev, false); } });
  function sideMove(ev, force) {
    const b = side.getBoundingClientRect(), [r, z] = sideRZ((ev.clientX - b.left) * side.width / b.width, (ev.clientY - b.top) * side.height / b.height);
    const m = G().mount[legs.selected], h = legs.dragging.h;
    sendFoot([m[0] + r * Math.cos(h), m[1] + r * Math.sin(h), m[2] + z], force);
  }
  side.addEventListener("pointermove", (ev) => { if (legs.dragging && legs.dragging.view === "side") sideMove(ev, false); });
  side.addEventListener("pointerup", (ev) => { if (legs.dragging && legs.dragging.view === "side") { sideMove(ev, true); legs.dragging = null; } });
  for (let j = 0; j < 3; j++) {
    el("q" + j).oninput = () => {
      if (legs.selected === null) return;
      const q = [0, 1, 2].map((k) => parseFloat(el("q" + k).value));
      [0, 1, 2].forEach((k) => (el("q" + k + "-v").textContent = (q[k] * 180 / Math.PI).toFixed(1) + "°"));
      station.send("leg_joints", { leg: legs.selected, q });
    };
  }
  station.on("leg", (r) => {
    if (r.refused) { el("leg-msg").textContent = r.refused; el("leg-msg").className = "hint warn"; return; }
    legs.target = r.target; legs.reached = r.reached; legs.clamped = r.clamped; legs.targetLeg = r.leg;
    const f = (p) => "(" + p.map((v) => (v * 1000).toFixed(0)).join(", ") + ") mm";
    el("leg-msg").textContent = r.clamped ? `unreachable: ${f(r.target)} clamped to ${f(r.reached)}` : `foot target ${f(r.target)} (reachable)`;
    el("leg-msg").className = "hint " + (r.clamped ? "warn" : "");
  });
  // drawn at <= 10 Hz (the servo table at <= 4 Hz), and only while on screen: at 30 Hz these views
  // were most of the page's work, and a busy page's heartbeat comes late (the watchdog stops the robot)
  let onScreen = true, drawnAt = 0, tableAt = 0;
  new IntersectionObserver((es) => { onScreen = es[es.length - 1].isIntersecting; }).observe(el("legs-panel"));
  station.on("state", (s) => {
    const now = performance.now();
    if (!G() || (!onScreen && drawnAt) || now - drawnAt < (legs.dragging ? 50 : 100)) return;  // drawn once even off screen
    drawnAt = now; drawTop(s); drawSide(s);
    if (now - tableAt >= 250) { tableAt = now; servoTable(s); }
  });
})();
