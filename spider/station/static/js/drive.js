// Drive: buttons (hold to walk, click to latch), speed sliders, teleop keys, the stop (button and
// space bar), gait pattern and body posture. Speeds never exceed the robot's limits (hello.limits).
"use strict";
(function () {
  const el = (id) => document.getElementById(id);
  const DIRS = { forward: [1, 0, 0], backward: [-1, 0, 0], strafe_left: [0, 1, 0], strafe_right: [0, -1, 0],
                 rotate_left: [0, 0, 1], rotate_right: [0, 0, -1], stop: [0, 0, 0] };
  // spider/runtime/keyboard.py MOVE_BINDINGS (teleop_twist_keyboard): key -> (x, y, turn)
  const KEYS = { i: [1, 0, 0], o: [1, 0, -1], j: [0, 0, 1], l: [0, 0, -1], u: [1, 0, 1], ",": [-1, 0, 0], ".": [-1, 0, 1], m: [-1, 0, -1],
                 O: [1, -1, 0], I: [1, 0, 0], J: [0, 1, 0], L: [0, -1, 0], U: [1, 1, 0], "<": [-1, 0, 0], ">": [-1, -1, 0], M: [-1, 1, 0] };
  const SPEED_KEYS = { q: [1.1, 1.1], z: [0.9, 0.9], w: [1.1, 1], x: [0.9, 1], e: [1, 1.1], c: [1, 0.9] };
  const drive = { latched: null, held: null };
  station.drive = drive;
  const speed = () => parseFloat(el("speed").value), turn = () => parseFloat(el("turn").value);
  function show() { el("speed-v").textContent = speed().toFixed(2) + " m/s"; el("turn-v").textContent = turn().toFixed(2) + " rad/s"; }
  drive.walk = function (d) {
    const lim = station.hello ? station.hello.limits : { max_speed_mps: 0.3, max_yaw_rate_rad_s: 1 };
    const s = Math.min(speed(), lim.max_speed_mps), w = Math.min(turn(), lim.max_yaw_rate_rad_s);
    if (!d[0] && !d[1] && !d[2]) return drive.stop();
    const n = Math.hypot(d[0], d[1]) || 1;
    station.send("walk", { vx: d[0] * s / Math.max(n, 1), vy: d[1] * s / Math.max(n, 1), wz: d[2] * w });
  };
  drive.stop = function () {
    drive.latched = drive.held = null;
    document.querySelectorAll("[data-drive]").forEach((b) => b.classList.remove("latched", "held"));
    station.send("stop", {});
  };
  document.querySelectorAll("[data-drive]").forEach((b) => {
    const d = DIRS[b.dataset.drive];
    let down = 0;
    b.addEventListener("pointerdown", (ev) => {
      ev.preventDefault();
      if (b.dataset.drive === "stop" || drive.latched === b) { drive.stop(); down = 0; return; }
      drive.stop(); down = performance.now(); drive.held = b; b.classList.add("held"); drive.walk(d);
    });
    const up = () => {
      if (!down) return;
      const quick = performance.now() - down < 300;
      down = 0; b.classList.remove("held");
      if (quick) { drive.latched = b; b.classList.add("latched"); } else drive.stop();  // click latches, hold walks
    };
    b.addEventListener("pointerup", up); b.addEventListener("pointerleave", up);
  });
  el("stop").addEventListener("click", () => drive.stop());
  el("speed").oninput = el("turn").oninput = () => { show(); if (drive.latched) drive.walk(DIRS[drive.latched.dataset.drive]); };
  document.addEventListener("keydown", (ev) => {
    if (ev.target.tagName === "INPUT" && ev.target.type !== "range") return;
    const k = ev.key;
    if (k === " " || k === "k" || k === "K") { ev.preventDefault(); drive.stop(); return; }
    if (KEYS[k]) { drive.keyDir = KEYS[k]; drive.walk(KEYS[k]); return; }
    if (SPEED_KEYS[k]) {
      el("speed").value = speed() * SPEED_KEYS[k][0]; el("turn").value = turn() * SPEED_KEYS[k][1]; show();
      if (drive.keyDir) drive.walk(drive.keyDir);
      return;
    }
    if (k === "p") station.send("power", { on: true });
    else if (k === "P") station.send("power", { on: false });
    else if (k === "r") station.send("mapping", { on: true });
    else if (k === "R") station.send("mapping", { on: false });
  });
  station.on("rejected", (r) => {  // a watching page did not drive: show no latched button
    if (r.kind !== "not_in_control") return;
    drive.latched = drive.held = null;
    document.querySelectorAll("[data-drive]").forEach((b) => b.classList.remove("latched", "held"));
  });
  el("pattern").onchange = () => station.send("pattern", { name: el("pattern").value });
  function posture() {
    station.send("posture", { height_m: parseFloat(el("height").value), roll: parseFloat(el("roll").value), pitch: parseFloat(el("pitch").value) });
    ["height", "roll", "pitch"].forEach((id) => (el(id + "-v").textContent = parseFloat(el(id).value).toFixed(3)));
  }
  ["height", "roll", "pitch"].forEach((id) => (el(id).oninput = posture));
  station.on("hello", (h) => {
    const L = h.limits;
    el("speed").max = L.max_speed_mps; el("turn").max = L.max_yaw_rate_rad_s;
    Object.assign(el("height"), { min: L.height_min_m, max: L.height_max_m });
    el("height").value = (L.height_max_m / 1.4).toFixed(3);
    for (const id of ["roll", "pitch"]) Object.assign(el(id), { min: -L.max_lean_rad, max: L.max_lean_rad, value: 0 });
    ["height", "roll", "pitch"].forEach((id) => (el(id + "-v").textContent = parseFloat(el(id).value).toFixed(3)));
    show();
  });
  show();
})();
