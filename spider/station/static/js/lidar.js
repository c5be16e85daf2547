// Lidar view: the latest revolution in the robot frame (x up), range rings every metre, a scale;
// lidar mode controls (scan rate, sector) -> lidar_mode; the mode in force as the robot reports it.
"use strict";
(function () {
  const el = (id) => document.getElementById(id);
  const cv = el("lidar"), g = cv.getContext("2d");
  const view = { range_m: 5, drawn: 0, samples: 0 };
  station.lidar = view;
  const SECTORS = { 360: null, 180: [-Math.PI / 2, Math.PI / 2], 90: [-Math.PI / 4, Math.PI / 4] };
  function draw(scan) {
    const W = cv.width, c = W / 2, s = (W / 2 - 10) / view.range_m;
    g.clearRect(0, 0, W, W);
    g.strokeStyle = "#2a3a44"; g.fillStyle = "#678"; g.font = "10px sans-serif";
    for (let r = 1; r <= view.range_m; r++) { g.beginPath(); g.arc(c, c, r * s, 0, 2 * Math.PI); g.stroke(); g.fillText(r + " m", c + 2, c - r * s + 10); }
    g.fillStyle = "#fc6"; g.beginPath(); g.moveTo(c, c - 8); g.lineTo(c - 5, c + 5); g.lineTo(c + 5, c + 5); g.fill();
    let n = 0;
    g.fillStyle = "#4f8";
    for (let i = 0; i < scan.angles.length; i++) {
      const r = scan.ranges[i]; if (r === null) continue;
      const a = scan.angles[i], x = r * Math.cos(a), y = r * Math.sin(a);
      g.fillRect(c - y * s - 1, c - x * s - 1, 3, 3); n++;
    }
    view.drawn = n; view.samples = scan.angles.length;
    g.fillStyle = "#9ab"; g.fillRect(10, W - 12, s, 2); g.fillText("1 m", 12, W - 16);
    el("lidar-info").textContent = `${scan.angles.length} samples, ${n} returns`;
  }
  station.on("scan", draw);
  el("lidar-apply").onclick = () => {
    station.send("lidar_mode", { rate_hz: parseFloat(el("lidar-rate").value), sector: SECTORS[el("lidar-sector").value] });
  };
  station.on("hello", (h) => { view.range_m = Math.min(6, h.lidar.max_range_m); });
  station.on("state", (s) => {
    // the refusal is shown while it is the latest outcome: a later accepted request clears it (spider/station/history.py)
    const lid = s.panel.lidar || {}, m = (s.status && s.status.lidar_mode) || (station.hello && station.hello.lidar_mode);
    const err = lid.last === "refused" ? lid.refused : null;
    el("lidar-mode").className = "hint" + (err ? " warn" : "");
    const refused = (err ? ` — last request refused: ${err}` : "") + (lid.refusals ? ` (${lid.refusals} refused so far)` : "");
    if (!m) { el("lidar-mode").textContent = "mode: not reported yet (or no lidar mode on this backend)" + refused; return; }
    const sec = m.sector ? m.sector.map((a) => (a * 180 / Math.PI).toFixed(0)).join("..") + "°" : "360°";
    // LidarModeInfo (spider.robot.hal): rate_hz, sector, samples_per_rev, adjustable, note ("rate fixed on A1" ...)
    const fixed = m.adjustable === false ? " (scan rate fixed on this lidar)" : "";
    el("lidar-mode").textContent = `mode in force: ${m.rate_hz != null ? Number(m.rate_hz).toFixed(1) + " Hz" : "?"}, sector ${sec}` +
      (m.samples_per_rev ? `, ${m.samples_per_rev} samples/rev` : "") + fixed + (m.note ? ` — ${m.note}` : "") + refused;
  });
})();
