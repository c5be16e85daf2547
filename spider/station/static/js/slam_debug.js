// The scan matcher's two views of the latest match: the correlation grid (the submap's
// probabilities) and the score grid of the search window at the best angle.
"use strict";
(function () {
  const views = { drawn: 0 };
  station.slamDebug = views;
  function put(id, b64) {
    const cv = document.getElementById(id), g = cv.getContext("2d"), img = new Image();
    img.onload = () => {
      const s = Math.min(cv.width / img.width, cv.height / img.height);
      g.fillStyle = "#0d0f11"; g.fillRect(0, 0, cv.width, cv.height); g.imageSmoothingEnabled = false;
      g.drawImage(img, (cv.width - img.width * s) / 2, (cv.height - img.height * s) / 2, img.width * s, img.height * s);
      views.drawn++;
    };
    img.src = "data:image/png;base64," + b64;
  }
  station.on("debug", (d) => { put("correlation", d.correlation_png); put("score", d.score_png); });
})();
