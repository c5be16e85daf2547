// Drive: buttons (hold to walk, click to latch), speed sliders, teleop keys, the stop (button and
// space bar), gait pattern and body posture. Speeds never exceed the robot's limits (hello.limits).
// The buttons show what the robot does: a latched button un-latches when the server says the panel
// no longer walks (watchdog, take-over, a watching page's STOP), and the header says why. The sliders
// show the panel's settings as the server keeps them (a reload or a watching page sees the robot's).
"use strict";
(function () {
  const el = (id) => document.getElementById(id);
  const DIRS = { forward: [1, 0, 0], backward: [-1, 0, 0], strafe_left: [0, 1, 0], strafe_right: [0, -1, 0],
                 rotate_left: [0, 0, 1], rotate_right: [0, 0, -1], stop: [0, 0, 0] };
  // spider/runtime/keyboard.py MOVE_BINDINGS (teleop_twist_keyboard): key -> (x, y, turn)
  const KEYS = { i: [1, 0, 0], o: [1, 0, -1], j: [0, 0, 1], l: [0, 0, -1], u: [1, 0, 1], ",": [-1, 0, 0], ".": [-1, 0, 1], m: [-1, 0, -1],
                 O: [1, -1, 0], I: [1, 0, 0], J: [0, 1, 0], L: [0, -1, 0], U: [1, 1, 0], "<": [-1, 0, 0], ">": [-1, -1, 0], M: [-1, 1, 0] };
  const SPEED_KEYS = { q: [1.1, 1.1], z: [0.9, 0.9], w: [1.1, 1], x: [0.9, 1], e: [1, 1.1], c: [1, 0.9] };
  const WHY = {
    watchdog: () => "the watchdog stopped the robot: the driving page sent nothing for 0.5 s",
    closed: (by) => `the driving page (browser ${by}) closed: the robot was stopped`,
    take_over: (by, me) => (by === me ? "you took control: the robot was stopped as control changed hands"
      : `browser ${by} took control: the robot was stopped; this page watches now`),
    watcher: (by, me) => (by === me ? "STOP from this watching page: the robot was stopped" : `STOP pressed on a watching page (browser ${by}): the robot was stopped`),
  };
  const drive = { latched: null, held: null, latchedAt: 0, stopSeq: null };
  station.drive = drive;
  const speed = () => parseFloat(el("speed").value), turn = () => parseFloat(el("turn").value);
  function show() { el("speed-v").textContent = speed().toFixed(2) + " m/s"; el("turn-v").textContent = turn().toFixed(2) + " rad/s"; }
  function say(text, warn) { el("drive-msg").textContent = text; el("drive-msg").className = "hint" + (warn ? " warn" : ""); }
  function unlatch() {
    drive.latched = drive.held = null;
    document.querySelectorAll("[data-drive]").forEach((b) => b.classList.remove("latched", "held"));
  }
  drive.unlatch = unlatch;
  // false (and a hint, nothing sent) while the servos are off: a Walk would move nothing but the gait's odometry
  drive.walk = function (d) {
    const lim = station.hello ? station.hello.limits : { max_speed_mps: 0.3, max_yaw_rate_rad_s: 1 };
    const s = Math.min(speed(), lim.max_speed_mps), w = Math.min(turn(), lim.max_yaw_rate_rad_s);
    if (!d[0] && !d[1] && !d[2]) { drive.stop(); return false; }
    const st = station.last.state;
    if (st && !st.powered) {
      say("servos are off: the robot cannot walk. Press 'servos ON' (key p) and let it stand up first.", true);
      station.notice("not walking: the servos are off (press 'servos ON')");
      return false;
    }
    const n = Math.hypot(d[0], d[1]) || 1;
    station.send("walk", { vx: d[0] * s / Math.max(n, 1), vy: d[1] * s / Math.max(n, 1), wz: d[2] * w });
    return true;
  };
  drive.stop = function () {
    const was = drive.latched || drive.held || drive.keyDir;
    unlatch(); drive.keyDir = null; station.send("stop", {});
    if (was) say("stopped: hold a button to walk, click to latch");
  };
  document.querySelectorAll("[data-drive]").forEach((b) => {
    const d = DIRS[b.dataset.drive];
    let down = 0;
    b.addEventListener("pointerdown", (ev) => {
      ev.preventDefault();
      if (b.dataset.drive === "stop" || drive.latched === b) { drive.stop(); down = 0; return; }
      unlatch();
      if (!drive.walk(d)) { down = 0; return; }
      down = performance.now(); drive.held = b; b.classList.add("held");
      say("walking: release to stop (a short click latches)");
    });
    const up = () => {
      if (!down) return;
      const quick = performance.now() - down < 300;
      down = 0; b.classList.remove("held");
      if (quick) {  // click latches, hold walks
        drive.held = null; drive.latched = b; drive.latchedAt = performance.now(); b.classList.add("latched");
        say(`latched: ${b.textContent.slice(1)} until you click it again or stop`);
      } else drive.stop();
    };
    b.addEventListener("pointerup", up); b.addEventListener("pointerleave", up);
  });
  el("stop").addEventListener("click", () => drive.stop());
  let settingsSent = 0, settingsTimer = null;
  const edited = {};  // slider id -> when this page last changed it
  function sendSettings() {  // the server keeps them: a reload and the watching pages show the same speeds
    clearTimeout(settingsTimer);
    const now = performance.now();
    if (now - settingsSent < 100) { settingsTimer = setTimeout(sendSettings, 110); return; }
    settingsSent = now;
    station.send("drive_settings", { speed_mps: speed(), turn_rad_s: turn() });
  }
  el("speed").oninput = el("turn").oninput = (ev) => {
    edited[ev.target.id] = performance.now(); show(); sendSettings();
    if (drive.latched) drive.walk(DIRS[drive.latched.dataset.drive]);
  };
  document.addEventListener("keydown", (ev) => {
    if (ev.target.tagName === "INPUT" && ev.target.type !== "range") return;
    if (ev.target.tagName === "SELECT") return;
    const k = ev.key;
    if (k === " " || k === "k" || k === "K") { ev.preventDefault(); drive.stop(); return; }
    if (!station.inControl) return;
    if (KEYS[k]) { if (drive.walk(KEYS[k])) drive.keyDir = KEYS[k]; return; }
    if (SPEED_KEYS[k]) {
      el("speed").value = speed() * SPEED_KEYS[k][0]; el("turn").value = turn() * SPEED_KEYS[k][1];
      edited.speed = edited.turn = performance.now(); show(); sendSettings();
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
    unlatch();
    station.notice("watching: another page drives; press 'take control' to drive from here");
  });
  el("pattern").onchange = () => station.send("pattern", { name: el("pattern").value });
  const POSTURE = ["height", "roll", "pitch"];
  function showPosture() { POSTURE.forEach((id) => (el(id + "-v").textContent = parseFloat(el(id).value).toFixed(3) + (id === "height" ? " m" : " rad"))); }
  function posture(ev) {
    if (ev) edited[ev.target.id] = performance.now();
    station.send("posture", { height_m: parseFloat(el("height").value), roll: parseFloat(el("roll").value), pitch: parseFloat(el("pitch").value) });
    showPosture();
  }
  POSTURE.forEach((id) => (el(id).oninput = posture));
  function applySettings(st) {  // the server's settings, except on a slider the person is moving right now
    if (!st) return;
    // a slider being moved, or moved in the last 0.6 s (its new value is on its way to the server), keeps its value
    const busy = (e) => station.inControl && ((document.activeElement === e && e.matches(":active")) || performance.now() - (edited[e.id] || -1e9) < 600);
    const put = (id, v) => { const e = el(id); if (v !== null && v !== undefined && !busy(e) && Math.abs(parseFloat(e.value) - v) > 1e-6) e.value = v; };
    put("speed", st.speed_mps); put("turn", st.turn_rad_s); put("height", st.height_m); put("roll", st.roll); put("pitch", st.pitch);
    if (st.pattern && el("pattern").value !== st.pattern && document.activeElement !== el("pattern")) el("pattern").value = st.pattern;
    show(); showPosture();
  }
  station.on("hello", (h) => {
    const L = h.limits;
    el("speed").max = L.max_speed_mps; el("turn").max = L.max_yaw_rate_rad_s;
    Object.assign(el("height"), { min: L.height_min_m, max: L.height_max_m });
    for (const id of ["roll", "pitch"]) Object.assign(el(id), { min: -L.max_lean_rad, max: L.max_lean_rad });
    drive.stopSeq = null;
    applySettings(h.settings);
  });
  station.on("state", (s) => {
    const p = s.panel;
    if (p.settings) applySettings(p.settings);
    const st = p.stopped;
    if (st && drive.stopSeq === null) drive.stopSeq = st.seq;  // stops before this page connected are history
    else if (st && st.seq > drive.stopSeq) {
      drive.stopSeq = st.seq;
      unlatch();
      const text = (WHY[st.why] || (() => "the robot was stopped"))(st.by, p.you);
      station.notice(text); say(text, true);
    }
    if (!p.in_control && (drive.latched || drive.held)) unlatch();
    if (drive.latched && !p.walking && performance.now() - drive.latchedAt > 800) { unlatch(); say("the robot stopped walking: the button is released", true); }
    if (s.powered && el("drive-msg").textContent.startsWith("servos are off")) say("servos on: hold a button to walk, click to latch");
  });
  show();
})();
