// The scan matcher's two views of the latest match, captioned with what they show and their scale:
// the correlation grid (the submap the scan was matched against: occupancy probability) and the
// score grid (the match score over the x/y shifts of the search window at the best angle). When
// localising on a saved map there is no scan matcher (AMCL weighs particles): the panel says so.
"use strict";
(function () {
  const el = (id) => document.getElementById(id);
  const views = { drawn: 0 };
  station.slamDebug = views;
  const cm = (m) => (m >= 1 ? m.toFixed(2) + " m" : (m * 100).toFixed(m < 0.1 ? 1 : 0) + " cm");
  function put(id, b64) {
    const cv = el(id), g = cv.getContext("2d"), img = new Image();
    img.onload = () => {
      const s = Math.min(cv.width / img.width, cv.height / img.height);
      g.fillStyle = "#0d0f11"; g.fillRect(0, 0, cv.width, cv.height); g.imageSmoothingEnabled = false;
      g.drawImage(img, (cv.width - img.width * s) / 2, (cv.height - img.height * s) / 2, img.width * s, img.height * s);
      if (id === "score") {  // the centre cell: the odometry's prediction (zero shift)
        g.strokeStyle = "#f55"; g.lineWidth = 1; const c = cv.width / 2;
        g.beginPath(); g.moveTo(c - 6, c); g.lineTo(c + 6, c); g.moveTo(c, c - 6); g.lineTo(c, c + 6); g.stroke();
      }
      views.drawn++;
    };
    img.src = "data:image/png;base64," + b64;
  }
  station.on("hello", (h) => {
    const loc = h.mode === "localization";
    el("slam-msg").hidden = !loc;
    el("slam-msg").textContent = loc ? "no scan matcher while localising on a saved map: AMCL weighs its particles (red on the map) " +
      "against the map instead; these grids show when mapping (spider station without --map)." : "";
    if (loc) { el("correlation-cap").textContent = "correlation grid: none (localising)"; el("score-cap").textContent = "score grid: none (localising)"; }
  });
  station.on("debug", (d) => {
    put("correlation", d.correlation_png); put("score", d.score_png);
    const res = d.resolution || 0, cs = d.correlation_shape || [0, 0], ss = d.score_shape || [0, 0];
    el("slam-sub").textContent = d.submap != null ? `submap ${d.submap}` : "";
    el("correlation-cap").textContent = `correlation grid: the submap the last scan was matched against, occupancy probability ` +
      `black 0 (free / unknown) .. white 1 (wall); ${cs[1]} x ${cs[0]} cells of ${cm(res)} = ${cm(cs[1] * res)} x ${cm(cs[0] * res)}`;
    el("score-cap").textContent = `score grid: match score of the last scan over x/y shifts of ±${cm(d.window_m || 0)} ` +
      `(${ss[1]} x ${ss[0]} cells of ${cm(res)}) at the best angle, black ${d.score_min ?? "?"} .. white ${d.score_max ?? "?"} ` +
      `(1: every point on a wall); red cross: the odometry's prediction`;
  });
})();
