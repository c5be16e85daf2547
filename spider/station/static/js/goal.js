// The navigation goal beside the map: what the navigator is doing with it (planning, following,
// blocked, recovering ...) and why, how each earlier goal ended (succeeded / failed / canceled and
// the reason), and "cancel goal" (CancelGoal: the robot stands). All from Snapshot.nav, the
// navigator's status_dict (spider/navigation/navigator.py).
"use strict";
(function () {
  const el = (id) => document.getElementById(id);
  const FINAL = ["idle", "succeeded", "failed", "canceled"];
  const esc = (t) => String(t).replace(/[&<>]/g, (c) => ({ "&": "&amp;", "<": "&lt;", ">": "&gt;" }[c]));
  const xy = (g) => (g ? `(${g[0].toFixed(2)}, ${g[1].toFixed(2)})` : "");
  const goalView = { text: "", active: false };
  station.goal = goalView;
  function ended(r) {  // one finished goal record: status, reason (once: never "canceled canceled"), time, distance walked
    const why = r.reason && r.reason !== r.status ? `: ${esc(r.reason)}` : "";
    const took = r.time_s != null ? ` after ${r.time_s.toFixed(1)} s` : "";
    const walked = r.path_m != null ? `, ${r.path_m.toFixed(2)} m walked` : "";
    return `<span class="st-${esc(r.status)}">${esc(r.status)}</span>${why}${took}${walked}`;
  }
  station.on("state", (s) => {
    const nav = s.nav, info = el("goal-info");
    if (!nav) {
      info.innerHTML = '<span class="hint">no navigator in this run</span>';
      station.block(el("cancel-goal"), true); goalView.active = false; return;
    }
    const goals = nav.goals || [], rec = goals[goals.length - 1];
    const active = !FINAL.includes(nav.state);
    goalView.active = active;
    station.block(el("cancel-goal"), !active);
    let html;
    if (active) {
      const target = nav.goal ? `to ${xy(nav.goal)}` : nav.exploring ? "exploring (the explorer picks the goals)" : "";
      const since = rec && rec.status === "active" && rec.t_start != null ? ` for ${(s.t - rec.t_start).toFixed(1)} s` : "";
      const why = nav.reason && nav.reason !== nav.state ? `<br>why: ${esc(nav.reason)}` : "";
      html = `<span class="status st-active">${esc(nav.state)}</span> ${target}${since}${why}`;
    } else if (rec) {
      html = `last goal ${xy(rec.goal)}: ${ended(rec)}`;
    } else html = '<span class="hint">no goal: click the map to send one (grey unknown space too)</span>';
    info.innerHTML = html;
    goalView.text = info.textContent;
    const done = goals.filter((r) => r.status !== "active").slice(-5).reverse();
    const list = done.map((r) => `<li>${esc(r.kind || "goal")} ${xy(r.goal)}: ${ended(r)}</li>`).join("");
    if (el("goal-list").innerHTML !== list) el("goal-list").innerHTML = list;
  });
  el("cancel-goal").onclick = () => station.send("cancel_goal", {});
})();
