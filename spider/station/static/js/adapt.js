// "adapt": Intelligent Trial and Error on this robot (spider/station/adapt_runner.py), with the person
// watching: which trial, the behaviour tried (its repertoire cell and leg-contact descriptor), what SLAM
// measured, the prior's best prediction left, and why it ended. The drive panel's STOP (any stop) ends
// it at once; at a normal end the chosen gait is on the robot and its gait: section is a download.
"use strict";
(function () {
  const el = (id) => document.getElementById(id);
  const esc = (t) => String(t).replace(/[&<>]/g, (c) => ({ "&": "&amp;", "<": "&lt;", ">": "&gt;" }[c]));
  const mps = (v) => (v == null ? "?" : `${Number(v).toFixed(3)} m/s`);
  const view = { text: "", state: "idle" };
  station.adapt = view;
  let available = false;
  station.on("hello", (h) => {
    const a = h.adapt, btn = el("adapt");
    available = !!(a && a.available);
    btn.title = available
      ? `try gaits from the repertoire (${a.candidates} candidates, up to ${a.budget_s} s of walking, each trial ${a.walk_s} s out and back inside the mapped area); STOP ends it`
      : (a ? a.why : "no adaptation in this station");
    station.block(btn, !available);
    el("adapt-info").innerHTML = available ? '<span class="hint">press adapt: the robot tries gaits in the free space it has mapped</span>'
      : `<span class="hint">${esc(btn.title)}</span>`;
  });
  station.on("adapt", (r) => station.notice(r.reason, r.ok ? "info" : "", 6000));
  station.on("state", (s) => {
    const a = s.panel && s.panel.adapt;
    if (!a) return;
    if (view.state === "running" && a.state !== "running") station.notice(`adaptation ${a.state === "done" ? "ended" : "stopped"}: ${a.reason}`, a.state === "done" ? "info" : "", 8000);
    view.state = a.state;
    station.block(el("adapt"), !available || a.state === "running");
    if (a.state === "idle") return;
    const trials = a.trials || [], last = trials[trials.length - 1];
    const lines = [];
    if (a.state === "running") {
      lines.push(`<span class="status st-active">trial ${a.trial}</span> ${esc(a.behaviour || "")} (predicted ${mps(a.predicted_mps)})` +
        (a.phase ? `: ${esc(a.phase)}` : ""));
      if (a.descriptor) lines.push(`<small>leg contact ${a.descriptor.map((v) => v.toFixed(2)).join(" ")}</small>`);
    } else {
      const cls = a.state === "done" ? "st-succeeded" : "st-canceled";
      const during = a.state === "stopped" && a.trial > trials.length ? ` during trial ${a.trial} (${esc(a.behaviour || "")})` : "";
      lines.push(`<span class="status ${cls}">${a.state === "done" ? "adapted" : "stopped"}</span>${during} after ${trials.length} finished trial(s), ${a.robot_s || 0} s`);
    }
    if (last) lines.push(`trial ${last.trial} measured ${mps(last.performance_mps)} (speed ${mps(last.speed_mps)})${last.guarded ? ", cut short at the map's edge" : ""}`);
    lines.push(`prior's best left: ${mps(a.prior_best_mps)}` + (a.best ? `; best measured: ${esc(a.best.label)} ${mps(a.best.performance_mps)}` : ""));
    if (a.reason) lines.push(`why it ended: ${esc(a.reason)}`);
    if (a.applied) lines.push(`the robot now walks with ${esc(a.applied)}`);
    else if (a.state === "stopped" && a.gait_now) lines.push(`the robot stands and keeps ${esc(a.gait_now)}; press adapt to start again`);
    const html = lines.join("<br>");
    if (el("adapt-info").innerHTML !== html) el("adapt-info").innerHTML = html;
    view.text = el("adapt-info").textContent;
    const links = (a.downloads || []).map((u) => `<a href="${esc(u)}" download>${esc(u.split("/").pop())}</a>`).join(" ");
    if (el("adapt-files").innerHTML !== links) el("adapt-files").innerHTML = links;
  });
  el("adapt").onclick = () => station.send("adapt", {});
})();
