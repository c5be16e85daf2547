// The connection: one websocket, messages [type, payload] as JSON, a 10 Hz heartbeat (the server's
// watchdog stops the robot 0.5 s after the last one), automatic reconnect. Widgets register with
// station.on(type, fn) and send with station.send(type, payload). A watching page (another page
// drives) shows every control that drives disabled ([data-control]); only STOP stays live.
"use strict";
const station = {
  ws: null, hello: null, last: {}, handlers: {}, counts: {}, connected: false, inControl: false,
  on(type, fn) { (this.handlers[type] = this.handlers[type] || []).push(fn); },
  send(type, payload) {
    if (this.ws && this.ws.readyState === 1) this.ws.send(JSON.stringify([type, payload || {}]));
  },
  connect() {
    const ws = new WebSocket((location.protocol === "https:" ? "wss://" : "ws://") + location.host + "/ws");
    this.ws = ws;
    ws.onopen = () => { this.connected = true; this.emit("connection", true); };
    ws.onclose = () => { this.connected = false; this.setControl(false); this.emit("connection", false); setTimeout(() => this.connect(), 500); };
    ws.onmessage = (ev) => {
      const [type, payload] = JSON.parse(ev.data);
      this.last[type] = payload;
      this.counts[type] = (this.counts[type] || 0) + 1;
      if (type === "hello") this.hello = payload;
      if (type === "state") this.setControl(payload.panel.in_control);
      this.emit(type, payload);
    };
  },
  setControl(on) {
    if (on === this.inControl && this.gated) return;
    this.inControl = on; this.gated = true;
    document.body.classList.toggle("watching", !on);
    this.gate();
    this.emit("control", on);
  },
  // [data-control] elements: disabled while watching, or while their widget says so (data-blocked="1")
  gate() {
    document.querySelectorAll("[data-control]").forEach((e) => { e.disabled = !this.inControl || e.dataset.blocked === "1"; });
  },
  block(e, blocked) { e.dataset.blocked = blocked ? "1" : ""; e.disabled = !this.inControl || blocked; },
  // a message in the header (why the robot stopped, why a click did nothing); stays for ms
  notice(text, kind, ms) {
    const n = document.getElementById("notice");
    n.textContent = text; n.title = text; n.className = "notice shown" + (kind === "info" ? " info" : "");
    clearTimeout(this._noticeTimer);
    this._noticeTimer = setTimeout(() => { n.classList.remove("shown"); }, ms || 10000);
  },
  emit(type, payload) { for (const fn of this.handlers[type] || []) { try { fn(payload); } catch (e) { console.error(type, e); } } },
};
window.station = station;
setInterval(() => station.send("ping", {}), 100);
window.addEventListener("load", () => { station.gate(); station.connect(); });
