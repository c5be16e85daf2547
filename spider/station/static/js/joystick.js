// On-screen joystick (mouse and touch, pointer events): the pad gives vx (up) and vy (left), the
// strip under it gives wz (left = counter-clockwise). Sends at 10 Hz while held, Stop on release.
"use strict";
(function () {
  const cv = document.getElementById("joystick"), g = cv.getContext("2d");
  const C = { x: 90, y: 80, r: 70 }, STRIP = { y: 162, h: 16 };
  const joy = { active: false, x: 0, y: 0, w: 0, timer: null };
  station.joystick = joy;
  joy.center = () => { const b = cv.getBoundingClientRect(); return { x: b.left + C.x * b.width / cv.width, y: b.top + C.y * b.height / cv.height, r: C.r * b.width / cv.width }; };
  function draw() {
    g.clearRect(0, 0, cv.width, cv.height);
    g.strokeStyle = "#456"; g.lineWidth = 2;
    g.beginPath(); g.arc(C.x, C.y, C.r, 0, 2 * Math.PI); g.stroke();
    g.beginPath(); g.moveTo(C.x - C.r, C.y); g.lineTo(C.x + C.r, C.y); g.moveTo(C.x, C.y - C.r); g.lineTo(C.x, C.y + C.r); g.stroke();
    g.strokeRect(C.x - C.r, STRIP.y, 2 * C.r, STRIP.h);
    g.fillStyle = joy.active ? "#6af" : "#678";
    g.beginPath(); g.arc(C.x + joy.x * C.r, C.y + joy.y * C.r, 14, 0, 2 * Math.PI); g.fill();
    g.fillRect(C.x - joy.w * C.r - 4, STRIP.y, 8, STRIP.h);
    g.fillStyle = "#9ab"; g.font = "10px sans-serif"; g.fillText("vx/vy", 4, 12); g.fillText("wz", 4, STRIP.y + 12);
  }
  function send() {
    if (!joy.active) return;
    const lim = station.hello ? station.hello.limits : { max_speed_mps: 0.3, max_yaw_rate_rad_s: 1 };
    const s = Math.min(parseFloat(document.getElementById("speed").value), lim.max_speed_mps);
    const w = Math.min(parseFloat(document.getElementById("turn").value), lim.max_yaw_rate_rad_s);
    station.send("walk", { vx: -joy.y * s, vy: -joy.x * s, wz: joy.w * w });
  }
  function update(ev) {
    const b = cv.getBoundingClientRect(), px = (ev.clientX - b.left) * cv.width / b.width, py = (ev.clientY - b.top) * cv.height / b.height;
    if (joy.mode === "strip") { joy.w = Math.max(-1, Math.min(1, -(px - C.x) / C.r)); }
    else {
      let x = (px - C.x) / C.r, y = (py - C.y) / C.r; const n = Math.hypot(x, y);
      if (n > 1) { x /= n; y /= n; }
      joy.x = x; joy.y = y;
    }
    draw();
  }
  cv.addEventListener("pointerdown", (ev) => {
    if (!station.inControl) { station.notice("watching: press 'take control' to drive from this page"); return; }
    const st = station.last.state;
    if (st && !st.powered) { station.notice("not walking: the servos are off (press 'servos ON')"); return; }
    const b = cv.getBoundingClientRect(), py = (ev.clientY - b.top) * cv.height / b.height;
    joy.mode = py >= STRIP.y - 4 ? "strip" : "pad"; joy.active = true; cv.setPointerCapture(ev.pointerId);
    update(ev); send(); joy.timer = setInterval(send, 100);
  });
  cv.addEventListener("pointermove", (ev) => { if (joy.active) update(ev); });
  const release = () => { if (!joy.active) return; joy.active = false; joy.x = joy.y = joy.w = 0; clearInterval(joy.timer); station.send("stop", {}); draw(); };
  cv.addEventListener("pointerup", release); cv.addEventListener("pointercancel", release);
  draw();
})();
