// Mark the selected leg lost (LegLost: the gait folds it clear at its next standing moment and walks on
// the others, gait/lost_legs.py) or restored (LegRestored). Lost legs are drawn grey and tagged in the
// top view; a leg asked for but not folded yet is tagged "folding". The server keeps the set (a reload
// shows it) and refuses a fourth lost leg, saying why; a lost leg takes no drag or joint slider.
"use strict";
(function () {
  const el = (id) => document.getElementById(id);
  const legs = station.legs, btn = el("leg-lost");
  const names = () => station.hello.leg_names;
  const folded = (s) => (s && s.status && s.status.lost_legs) || [];
  const asked = (s) => (s && s.panel && s.panel.lost_requested) || [];
  legs.looks.unshift((L, s) => {
    if (folded(s).includes(L)) return { stroke: "#5a5a5a", fill: "#999", tag: "lost", noReach: true };
    if (asked(s).includes(L)) return { stroke: "#777", fill: "#aaa", tag: "folding", noReach: true };
    return null;
  });
  function refresh(s) {
    const L = legs.selected, lost = asked(s), f = folded(s);
    if (L === null) { btn.textContent = "mark leg lost"; btn.title = "select a leg first: click its foot in the top view"; station.block(btn, true); }
    else {
      const is = lost.includes(L);
      btn.textContent = is ? `restore ${names()[L]}` : `mark ${names()[L]} lost`;
      btn.title = is ? "put it down again and walk on all the working legs" : "fold it clear of the floor and walk on the others";
      station.block(btn, false);
      btn.dataset.lost = is ? "1" : "";
      for (let j = 0; j < 3; j++) station.block(el("q" + j), is || f.includes(L));  // a folded leg is not driven by hand
    }
    const pending = lost.filter((x) => !f.includes(x)), back = f.filter((x) => !lost.includes(x));
    let text = f.length ? "lost: " + f.map((x) => names()[x]).join(" ") : "no leg lost";
    if (pending.length) text += "  (folding " + pending.map((x) => names()[x]).join(" ") + " at the next stand)";
    if (back.length) text += "  (restoring " + back.map((x) => names()[x]).join(" ") + ")";
    el("lost-info").textContent = text;
  }
  btn.onclick = () => {
    const L = legs.selected; if (L === null) return;
    station.send("leg_lost", { leg: L, lost: !asked(station.last.state).includes(L) });
  };
  station.on("leg_lost", (r) => {
    el("leg-msg").textContent = r.refused || `${names()[r.leg]} ${r.lost ? "marked lost: it folds when the robot next stands, the others walk on" : "restored: it is put down at the next stand"}`;
    el("leg-msg").className = "hint" + (r.refused ? " warn" : "");
  });
  let at = 0;
  station.on("state", (s) => { const now = performance.now(); if (now - at < 100) return; at = now; if (station.hello) refresh(s); });
  el("legs-top").addEventListener("pointerup", () => { if (station.last.state) refresh(station.last.state); });
})();
