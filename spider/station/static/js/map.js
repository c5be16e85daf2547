// Map view: the live SLAM map (PNG; in localisation mode the saved map), a metric grid with the
// world axes and a scale bar, the trail since the run started (kept by the server; a jump such as a
// set pose starts a new segment, it is not drawn as a path), plan, goal, latest scan, loop closures,
// particles, frontiers and the robot. Wheel zoom, drag pan, "fit", "centre on robot", the pointer's
// world coordinates; click -> goal (unknown grey space too: the navigator decides), shift-drag (or
// "set pose") -> set_pose when localising; start/stop mapping; save map (run folder + download).
"use strict";
(function () {
  const el = (id) => document.getElementById(id);
  const cv = el("map"), g = cv.getContext("2d");
  const view = { scale: 60, cx: 0, cy: 0, auto: true, img: null, map: null, cells: null, trail: [], closures: [], lc: null, goal: null,
                 drawn: 0, jump_m: 0.25, step_m: 0.02, grid_m: 1, overlays: [] };  // overlays: fn(g, view, state) drawn over the trail (twin.js)
  station.map = view;
  const COLORS = { traj: "#38f", plan: "#fc6", goal: "#fc6", scan: "#4f8", lc: "#f0f", robot: "#fc6", particles: "rgba(255,80,80,0.6)", frontier: "#0cf" };
  view.worldToCanvas = (x, y) => [cv.width / 2 + (x - view.cx) * view.scale, cv.height / 2 - (y - view.cy) * view.scale];
  view.canvasToWorld = (px, py) => [view.cx + (px - cv.width / 2) / view.scale, view.cy - (py - cv.height / 2) / view.scale];
  view.worldToClient = (x, y) => { const b = cv.getBoundingClientRect(), p = view.worldToCanvas(x, y); return { x: b.left + p[0] * b.width / cv.width, y: b.top + p[1] * b.height / cv.height }; };
  const canvasXY = (ev) => { const b = cv.getBoundingClientRect(); return [(ev.clientX - b.left) * cv.width / b.width, (ev.clientY - b.top) * cv.height / b.height]; };
  const localising = () => station.hello && station.hello.mode === "localization";
  // the canvas has the size of its box (1 canvas pixel = 1 CSS pixel), redrawn on resize
  function resize() {
    const box = el("map-box"), w = Math.max(100, Math.floor(box.clientWidth)), h = Math.max(100, Math.floor(box.clientHeight));
    if (cv.width !== w || cv.height !== h) { cv.width = w; cv.height = h; if (view.auto) fit(); draw(); }
  }
  new ResizeObserver(resize).observe(el("map-box"));
  view.onScreen = true;  // scrolled away (a phone): not redrawn at 10 Hz
  new IntersectionObserver((es) => { view.onScreen = es[es.length - 1].isIntersecting; if (view.onScreen) draw(); }).observe(el("map-box"));
  // what a map cell is at a world point: "wall", "free", "unknown" or "outside" (the Nav2 pixels of the last map)
  view.cellAt = (x, y) => {
    const m = view.map; if (!m || !view.cells) return "outside";
    const c = Math.floor((x - m.origin[0]) / m.resolution), r = m.height - 1 - Math.floor((y - m.origin[1]) / m.resolution);
    if (c < 0 || r < 0 || c >= m.width || r >= m.height) return "outside";
    const v = view.cells[4 * (r * m.width + c)];
    return v < 50 ? "wall" : v > 250 ? "free" : "unknown";
  };
  function bounds() {
    let x0 = Infinity, y0 = Infinity, x1 = -Infinity, y1 = -Infinity;
    const add = (x, y) => { x0 = Math.min(x0, x); y0 = Math.min(y0, y); x1 = Math.max(x1, x); y1 = Math.max(y1, y); };
    const m = view.map;
    if (m) { add(m.origin[0], m.origin[1]); add(m.origin[0] + m.width * m.resolution, m.origin[1] + m.height * m.resolution); }
    for (const seg of view.trail) for (const p of seg) add(p[0], p[1]);
    const s = station.last.state; if (s) { add(s.pose[0] - 1, s.pose[1] - 1); add(s.pose[0] + 1, s.pose[1] + 1); }
    return isFinite(x0) ? [x0, y0, x1, y1] : [-2, -2, 2, 2];
  }
  function fit() {
    const [x0, y0, x1, y1] = bounds();
    view.cx = (x0 + x1) / 2; view.cy = (y0 + y1) / 2;
    view.scale = Math.min(2000, Math.max(5, Math.min(cv.width / Math.max(x1 - x0, 0.5), cv.height / Math.max(y1 - y0, 0.5)) * 0.92));
  }
  view.fit = () => { view.auto = true; fit(); draw(); };
  view.centre = () => { const s = station.last.state; if (!s) return; view.auto = false; view.cx = s.pose[0]; view.cy = s.pose[1]; draw(); };
  station.on("map", (m) => {
    const img = new Image();
    img.onload = () => {
      view.img = img; view.map = m;
      const off = document.createElement("canvas"); off.width = m.width; off.height = m.height;  // for cellAt
      const og = off.getContext("2d"); og.drawImage(img, 0, 0); view.cells = og.getImageData(0, 0, m.width, m.height).data;
      if (view.auto) fit();
      draw();
    };
    img.src = "data:image/png;base64," + m.png;
  });
  station.on("hello", (h) => {  // the run's trail and loop closures so far (a reload or a late page sees the whole run)
    const hist = h.history || { trail: [], closures: [] };
    view.trail = hist.trail.map((s) => s.slice()); view.closures = hist.closures.slice(); view.lc = null;
    view.jump_m = hist.jump_m || view.jump_m; view.step_m = hist.step_m || view.step_m;
    el("legend-particles").hidden = !localising();
    el("pose-mode").parentElement.title = el("global-loc").title = localising() ? "" : "only when localising on a saved map (spider station --map MAP.yaml)";
    draw();
  });
  function niceStep(minPx) {  // the grid step [m] of at least minPx pixels: 1, 2, 5 x 10^k
    const raw = minPx / view.scale, k = Math.pow(10, Math.floor(Math.log10(raw)));
    for (const f of [1, 2, 5, 10]) if (f * k >= raw) return f * k;
    return 10 * k;
  }
  function drawGrid() {
    const step = niceStep(45); view.grid_m = step;
    const [wx0, wy1] = view.canvasToWorld(0, 0), [wx1, wy0] = view.canvasToWorld(cv.width, cv.height);
    g.lineWidth = 1; g.strokeStyle = "rgba(90,140,200,0.22)"; g.beginPath();
    for (let x = Math.ceil(wx0 / step) * step; x <= wx1; x += step) { const px = Math.round(view.worldToCanvas(x, 0)[0]) + 0.5; g.moveTo(px, 0); g.lineTo(px, cv.height); }
    for (let y = Math.ceil(wy0 / step) * step; y <= wy1; y += step) { const py = Math.round(view.worldToCanvas(0, y)[1]) + 0.5; g.moveTo(0, py); g.lineTo(cv.width, py); }
    g.stroke();
    // the world axes at the origin: x red, y green (REP 103), 1 m long
    const [ox, oy] = view.worldToCanvas(0, 0), L = Math.max(20, view.scale);
    g.lineWidth = 2;
    g.strokeStyle = "#e55"; g.beginPath(); g.moveTo(ox, oy); g.lineTo(ox + L, oy); g.stroke();
    g.strokeStyle = "#5d5"; g.beginPath(); g.moveTo(ox, oy); g.lineTo(ox, oy - L); g.stroke();
    g.font = "11px sans-serif"; g.fillStyle = "#e55"; g.fillText("x", ox + L + 3, oy + 4); g.fillStyle = "#5d5"; g.fillText("y", ox - 3, oy - L - 4);
  }
  function drawScaleBar() {
    const m = niceStep(80), w = m * view.scale, x = 12, y = cv.height - 14;
    g.fillStyle = "rgba(13,15,17,0.75)"; g.fillRect(x - 6, y - 18, w + 80, 26);
    g.strokeStyle = "#eee"; g.lineWidth = 2; g.beginPath(); g.moveTo(x, y - 5); g.lineTo(x, y); g.lineTo(x + w, y); g.lineTo(x + w, y - 5); g.stroke();
    g.fillStyle = "#eee"; g.font = "11px sans-serif";
    g.fillText((m >= 1 ? m + " m" : Math.round(m * 100) + " cm") + `   grid ${view.grid_m >= 1 ? view.grid_m + " m" : Math.round(view.grid_m * 100) + " cm"}`, x + 4, y - 7);
    view.scaleBar = { metres: m, pixels: w };
  }
  function draw() {
    const s = station.last.state;
    g.fillStyle = "#203040"; g.fillRect(0, 0, cv.width, cv.height);  // no map: blue-grey, so walls (black) stand out
    if (view.img) {
      const m = view.map, [px, py] = view.worldToCanvas(m.origin[0], m.origin[1] + m.height * m.resolution);
      g.imageSmoothingEnabled = false;
      g.drawImage(view.img, px, py, m.width * m.resolution * view.scale, m.height * m.resolution * view.scale);
      view.drawn++;
    }
    drawGrid();
    g.strokeStyle = COLORS.traj; g.lineWidth = 2;
    for (const seg of view.trail) { g.beginPath(); seg.forEach((p, i) => (i ? g.lineTo : g.moveTo).call(g, ...view.worldToCanvas(p[0], p[1]))); g.stroke(); }
    for (const f of view.overlays) { try { f(g, view, s); } catch (e) { console.error("map overlay", e); } }
    g.fillStyle = COLORS.lc; for (const p of view.closures) { const q = view.worldToCanvas(p[0], p[1]); g.fillRect(q[0] - 4, q[1] - 4, 8, 8); }
    if (s) {
      if (s.localization && s.localization.particles) {
        g.fillStyle = COLORS.particles;
        for (const p of s.localization.particles) { const q = view.worldToCanvas(p[0], p[1]); g.fillRect(q[0] - 1, q[1] - 1, 2, 2); }
      }
      const scan = station.last.scan, pose = s.pose;
      if (scan && el("map-scan").checked) {
        g.fillStyle = COLORS.scan; const c = Math.cos(pose[2]), sn = Math.sin(pose[2]);
        for (let i = 0; i < scan.angles.length; i++) {
          const r = scan.ranges[i]; if (r === null) continue;
          const lx = r * Math.cos(scan.angles[i]), ly = r * Math.sin(scan.angles[i]);
          const q = view.worldToCanvas(pose[0] + c * lx - sn * ly, pose[1] + sn * lx + c * ly); g.fillRect(q[0] - 1, q[1] - 1, 2, 2);
        }
      }
      const nav = s.nav;  // the navigator's status (spider/navigation/navigator.py status_dict) when one runs
      if (nav && nav.plan && nav.plan.length) {
        g.strokeStyle = COLORS.plan; g.lineWidth = 2; g.setLineDash([6, 4]); g.beginPath();
        nav.plan.forEach((p, i) => (i ? g.lineTo : g.moveTo).call(g, ...view.worldToCanvas(p[0], p[1]))); g.stroke(); g.setLineDash([]);
      }
      if (nav && nav.frontiers) { g.fillStyle = COLORS.frontier; for (const f of nav.frontiers) { const q = view.worldToCanvas(f[0], f[1]); g.fillRect(q[0] - 3, q[1] - 3, 6, 6); } }
      if (nav && nav.goal) view.goal = [nav.goal[0], nav.goal[1]];
      if (view.goal) {
        const q = view.worldToCanvas(...view.goal); g.strokeStyle = COLORS.goal; g.lineWidth = 2;
        g.beginPath(); g.arc(q[0], q[1], 7, 0, 2 * Math.PI); g.moveTo(q[0] - 11, q[1]); g.lineTo(q[0] + 11, q[1]); g.moveTo(q[0], q[1] - 11); g.lineTo(q[0], q[1] + 11); g.stroke();
      }
      const [rx, ry] = view.worldToCanvas(pose[0], pose[1]), a = -pose[2], L = Math.max(9, 0.2 * view.scale);
      g.fillStyle = COLORS.robot; g.strokeStyle = "#000"; g.lineWidth = 1; g.beginPath();
      g.moveTo(rx + L * Math.cos(a), ry + L * Math.sin(a)); g.lineTo(rx + 0.5 * L * Math.cos(a + 2.4), ry + 0.5 * L * Math.sin(a + 2.4));
      g.lineTo(rx + 0.5 * L * Math.cos(a - 2.4), ry + 0.5 * L * Math.sin(a - 2.4)); g.closePath(); g.fill(); g.stroke();
    }
    drawScaleBar();
    if (view.drag && view.drag.pose) { g.strokeStyle = "#f55"; g.lineWidth = 2; g.beginPath(); g.moveTo(...view.drag.p0); g.lineTo(...view.drag.p1); g.stroke(); }
  }
  view.draw = draw;
  station.on("state", (s) => {
    const p = s.pose, seg = view.trail[view.trail.length - 1], last = seg && seg[seg.length - 1];
    if (!last) view.trail.push([[p[0], p[1]]]);
    else {
      const d = Math.hypot(p[0] - last[0], p[1] - last[1]);
      if (d > view.jump_m) view.trail.push([[p[0], p[1]]]);  // a jump (set pose, relocalisation): not a path
      else if (d >= view.step_m) seg.push([p[0], p[1]]);
    }
    const lc = (s.status && s.status.loop_closures) || 0;
    if (view.lc !== null && lc > view.lc) view.closures.push([p[0], p[1]]);
    view.lc = lc;
    el("mapping").textContent = localising() ? (s.mapping ? "pause localisation" : "resume localisation") : (s.mapping ? "stop mapping" : "start mapping");
    el("mapping").title = localising() ? "scans to the localiser on (resume) or off (pause)" : "scans to SLAM on (start) or off (stop)";
    if (view.auto && !view.img) fit();
    const now = performance.now();
    if (view.onScreen && !(now - (view.drawnAt || 0) < 100)) { view.drawnAt = now; draw(); }  // the map at <= 10 Hz: it is the big canvas
  });
  function say(text, warn) { el("map-msg").textContent = text; el("map-msg").className = "hint wide" + (warn ? " warn" : ""); }
  const NOT_LOCALISING = "does nothing while mapping: SLAM estimates the pose itself. It works when localising on a saved map (spider station --map MAP.yaml).";
  cv.addEventListener("wheel", (ev) => {
    ev.preventDefault();
    const [px, py] = canvasXY(ev), [wx, wy] = view.canvasToWorld(px, py), f = ev.deltaY < 0 ? 1.2 : 1 / 1.2;
    view.scale = Math.min(2000, Math.max(5, view.scale * f));
    view.cx = wx - (px - cv.width / 2) / view.scale; view.cy = wy + (py - cv.height / 2) / view.scale; view.auto = false; draw();
  }, { passive: false });
  cv.addEventListener("pointerdown", (ev) => {
    const p = canvasXY(ev);
    view.drag = { p0: p, p1: p, moved: false, pose: ev.shiftKey || el("pose-mode").checked, c0: [view.cx, view.cy] };
    cv.setPointerCapture(ev.pointerId);
  });
  cv.addEventListener("pointermove", (ev) => {
    const p = canvasXY(ev), [wx, wy] = view.canvasToWorld(...p);
    el("map-xy").textContent = `x ${wx.toFixed(2)} m, y ${wy.toFixed(2)} m (${view.cellAt(wx, wy)})`;
    const d = view.drag; if (!d) return;
    d.p1 = p; if (Math.hypot(p[0] - d.p0[0], p[1] - d.p0[1]) > 4) d.moved = true;
    if (d.moved && !d.pose) { view.cx = d.c0[0] - (p[0] - d.p0[0]) / view.scale; view.cy = d.c0[1] + (p[1] - d.p0[1]) / view.scale; view.auto = false; }
    draw();
  });
  cv.addEventListener("pointerup", (ev) => {
    const d = view.drag; view.drag = null; if (!d) return;
    const [x, y] = view.canvasToWorld(...d.p0);
    if (d.pose) {
      if (!station.inControl) say("watching: press 'take control' to set the pose", true);
      else if (!localising()) say("set pose " + NOT_LOCALISING, true);
      else {
        const [x1, y1] = view.canvasToWorld(...canvasXY(ev));
        const yaw = d.moved ? Math.atan2(y1 - y, x1 - x) : (station.last.state ? station.last.state.pose[2] : 0);
        station.send("set_pose", { x, y, yaw });
        say(`pose estimate sent: x ${x.toFixed(2)} m, y ${y.toFixed(2)} m, heading ${(yaw * 180 / Math.PI).toFixed(0)}°`);
      }
    } else if (!d.moved) {
      if (!station.inControl) say("watching: press 'take control' to send a goal", true);
      else {
        const cell = view.cellAt(x, y);
        view.goal = [x, y]; station.send("goal", { x, y });
        el("map-xy").textContent = `goal x ${x.toFixed(2)} m, y ${y.toFixed(2)} m`;
        say(`goal sent: x ${x.toFixed(2)} m, y ${y.toFixed(2)} m (${cell === "unknown" || cell === "outside" ? "in unknown space: the planner goes through it as the map grows" : cell === "wall" ? "on a wall: the navigator will say it is unreachable" : "free space"}); its status is beside the map`, cell === "wall");
      }
    }
    draw();
  });
  el("map-scan").onchange = draw;
  el("map-fit").onclick = () => view.fit();
  el("map-centre").onclick = () => view.centre();
  el("mapping").onclick = () => station.send("mapping", { on: !(station.last.state && station.last.state.mapping) });
  el("global-loc").onclick = () => {
    if (!localising()) { say("global localisation " + NOT_LOCALISING, true); return; }
    station.send("global_localize", {}); say("global localisation: the particles are spread over the free space; walk a little so they converge");
  };
  el("pose-mode").onchange = () => { if (el("pose-mode").checked && !localising()) say("set pose " + NOT_LOCALISING, true); };
  el("save-map").onclick = () => station.send("save_map", {});
  station.on("saved", (r) => {
    el("saved").innerHTML = r.ok ? `saved ${r.yaml}: ` + r.files.map((f) => `<a href="${f}" download>${f.split("/").pop()}</a>`).join(" ") : "not saved: " + r.reason;
  });
})();
