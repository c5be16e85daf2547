// Map view: the live SLAM map (PNG), robot pose, trajectory, latest scan, particles and loop
// closures on top; wheel zoom, drag pan, the pointer's world coordinates; click -> goal; shift-drag
// (or "set pose") -> set_pose; start/stop mapping, save map (into the run folder, and a download).
"use strict";
(function () {
  const el = (id) => document.getElementById(id);
  const cv = el("map"), g = cv.getContext("2d");
  const view = { scale: 60, cx: 0, cy: 0, fitted: false, img: null, map: null, traj: [], closures: [], lc: 0, goal: null, drawn: 0 };
  station.map = view;
  view.worldToCanvas = (x, y) => [cv.width / 2 + (x - view.cx) * view.scale, cv.height / 2 - (y - view.cy) * view.scale];
  view.canvasToWorld = (px, py) => [view.cx + (px - cv.width / 2) / view.scale, view.cy - (py - cv.height / 2) / view.scale];
  view.worldToClient = (x, y) => { const b = cv.getBoundingClientRect(), p = view.worldToCanvas(x, y); return { x: b.left + p[0] * b.width / cv.width, y: b.top + p[1] * b.height / cv.height }; };
  const canvasXY = (ev) => { const b = cv.getBoundingClientRect(); return [(ev.clientX - b.left) * cv.width / b.width, (ev.clientY - b.top) * cv.height / b.height]; };
  station.on("map", (m) => {
    const img = new Image();
    img.onload = () => {
      view.img = img; view.map = m;
      if (!view.fitted) {
        const w = m.width * m.resolution, h = m.height * m.resolution;
        view.cx = m.origin[0] + w / 2; view.cy = m.origin[1] + h / 2;
        view.scale = Math.min(cv.width / w, cv.height / h) * 0.9; view.fitted = m.width > 40;
      }
      draw();
    };
    img.src = "data:image/png;base64," + m.png;
  });
  function draw() {
    const s = station.last.state;
    g.fillStyle = "#203040"; g.fillRect(0, 0, cv.width, cv.height);  // no map: blue-grey, so walls (black) stand out
    if (view.img) {
      const m = view.map, [px, py] = view.worldToCanvas(m.origin[0], m.origin[1] + m.height * m.resolution);
      g.imageSmoothingEnabled = false;
      g.drawImage(view.img, px, py, m.width * m.resolution * view.scale, m.height * m.resolution * view.scale);
      view.drawn++;
    }
    g.strokeStyle = "#38f"; g.lineWidth = 2; g.beginPath();
    view.traj.forEach((p, i) => (i ? g.lineTo : g.moveTo).call(g, ...view.worldToCanvas(p[0], p[1]))); g.stroke();
    g.fillStyle = "#f0f"; for (const p of view.closures) { const q = view.worldToCanvas(p[0], p[1]); g.fillRect(q[0] - 4, q[1] - 4, 8, 8); }
    if (!s) return;
    if (s.localization && s.localization.particles) {
      g.fillStyle = "rgba(255,80,80,0.6)";
      for (const p of s.localization.particles) { const q = view.worldToCanvas(p[0], p[1]); g.fillRect(q[0] - 1, q[1] - 1, 2, 2); }
    }
    const scan = station.last.scan, pose = s.pose;
    if (scan && el("map-scan").checked) {
      g.fillStyle = "#4f8"; const c = Math.cos(pose[2]), sn = Math.sin(pose[2]);
      for (let i = 0; i < scan.angles.length; i++) {
        const r = scan.ranges[i]; if (r === null) continue;
        const lx = r * Math.cos(scan.angles[i]), ly = r * Math.sin(scan.angles[i]);
        const q = view.worldToCanvas(pose[0] + c * lx - sn * ly, pose[1] + sn * lx + c * ly); g.fillRect(q[0] - 1, q[1] - 1, 2, 2);
      }
    }
    const nav = s.nav;  // the navigator's status (spider/navigation/navigator.py status_dict) when one runs
    if (nav && nav.plan && nav.plan.length) {
      g.strokeStyle = "#fc6"; g.lineWidth = 2; g.setLineDash([6, 4]); g.beginPath();
      nav.plan.forEach((p, i) => (i ? g.lineTo : g.moveTo).call(g, ...view.worldToCanvas(p[0], p[1]))); g.stroke(); g.setLineDash([]);
    }
    if (nav && nav.frontiers) { g.fillStyle = "#0cf"; for (const f of nav.frontiers) { const q = view.worldToCanvas(f[0], f[1]); g.fillRect(q[0] - 3, q[1] - 3, 6, 6); } }
    if (nav && nav.goal) view.goal = [nav.goal[0], nav.goal[1]];
    if (view.goal) { const q = view.worldToCanvas(...view.goal); g.strokeStyle = "#fc6"; g.beginPath(); g.arc(q[0], q[1], 7, 0, 2 * Math.PI); g.stroke(); }
    const [rx, ry] = view.worldToCanvas(pose[0], pose[1]), a = -pose[2], L = Math.max(8, 0.2 * view.scale);
    g.fillStyle = "#fc6"; g.beginPath();
    g.moveTo(rx + L * Math.cos(a), ry + L * Math.sin(a)); g.lineTo(rx + 0.5 * L * Math.cos(a + 2.4), ry + 0.5 * L * Math.sin(a + 2.4));
    g.lineTo(rx + 0.5 * L * Math.cos(a - 2.4), ry + 0.5 * L * Math.sin(a - 2.4)); g.fill();
    if (view.drag && view.drag.pose) { g.strokeStyle = "#f55"; g.beginPath(); g.moveTo(...view.drag.p0); g.lineTo(...view.drag.p1); g.stroke(); }
  }
  station.on("state", (s) => {
    const p = s.pose, last = view.traj[view.traj.length - 1];
    if (!last || Math.hypot(p[0] - last[0], p[1] - last[1]) > 0.02) { view.traj.push([p[0], p[1]]); if (view.traj.length > 5000) view.traj.shift(); }
    const lc = (s.status && s.status.loop_closures) || 0;
    if (lc > view.lc) view.closures.push([p[0], p[1]]);
    view.lc = lc;
    el("mapping").textContent = s.mapping ? "stop mapping" : "start mapping";
    if (!view.fitted && !view.img) { view.cx = p[0]; view.cy = p[1]; }
    const now = performance.now();
    if (!(now - (view.drawnAt || 0) < 100)) { view.drawnAt = now; draw(); }  // the map at <= 10 Hz: it is the big canvas
  });
  cv.addEventListener("wheel", (ev) => {
    ev.preventDefault();
    const [px, py] = canvasXY(ev), [wx, wy] = view.canvasToWorld(px, py), f = ev.deltaY < 0 ? 1.2 : 1 / 1.2;
    view.scale = Math.min(2000, Math.max(5, view.scale * f));
    view.cx = wx - (px - cv.width / 2) / view.scale; view.cy = wy + (py - cv.height / 2) / view.scale; view.fitted = true; draw();
  }, { passive: false });
  cv.addEventListener("pointerdown", (ev) => {
    const p = canvasXY(ev);
    view.drag = { p0: p, p1: p, moved: false, pose: ev.shiftKey || el("pose-mode").checked, c0: [view.cx, view.cy] };
    cv.setPointerCapture(ev.pointerId);
  });
  cv.addEventListener("pointermove", (ev) => {
    const p = canvasXY(ev), [wx, wy] = view.canvasToWorld(...p);
    el("map-xy").textContent = `x ${wx.toFixed(2)} m, y ${wy.toFixed(2)} m`;
    const d = view.drag; if (!d) return;
    d.p1 = p; if (Math.hypot(p[0] - d.p0[0], p[1] - d.p0[1]) > 4) d.moved = true;
    if (d.moved && !d.pose) { view.cx = d.c0[0] - (p[0] - d.p0[0]) / view.scale; view.cy = d.c0[1] + (p[1] - d.p0[1]) / view.scale; view.fitted = true; }
    draw();
  });
  cv.addEventListener("pointerup", (ev) => {
    const d = view.drag; view.drag = null; if (!d) return;
    const [x, y] = view.canvasToWorld(...d.p0);
    if (d.pose) {
      const [x1, y1] = view.canvasToWorld(...canvasXY(ev));
      station.send("set_pose", { x, y, yaw: d.moved ? Math.atan2(y1 - y, x1 - x) : (station.last.state ? station.last.state.pose[2] : 0) });
    } else if (!d.moved) {
      view.goal = [x, y]; station.send("goal", { x, y });
      el("map-xy").textContent = `goal x ${x.toFixed(2)} m, y ${y.toFixed(2)} m`;
    }
    draw();
  });
  el("map-scan").onchange = draw;
  el("mapping").onclick = () => station.send("mapping", { on: !(station.last.state && station.last.state.mapping) });
  el("global-loc").onclick = () => station.send("global_localize", {});
  el("save-map").onclick = () => station.send("save_map", {});
  station.on("saved", (r) => {
    el("saved").innerHTML = r.ok ? `saved ${r.yaml} ` + r.files.map((f) => `<a href="${f}" download>${f.split("/").pop()}</a>`).join(" ") : "not saved: " + r.reason;
  });
})();
