// The connection: one websocket, messages [type, payload] as JSON, a 10 Hz heartbeat (the server's
// watchdog stops the robot 0.5 s after the last one), automatic reconnect. Widgets register with
// station.on(type, fn) and send with station.send(type, payload).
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
    ws.onclose = () => { this.connected = false; this.emit("connection", false); setTimeout(() => this.connect(), 500); };
    ws.onmessage = (ev) => {
      const [type, payload] = JSON.parse(ev.data);
      this.last[type] = payload;
      this.counts[type] = (this.counts[type] || 0) + 1;
      if (type === "hello") this.hello = payload;
      if (type === "state") this.inControl = payload.panel.in_control;
      this.emit(type, payload);
    };
  },
  emit(type, payload) { for (const fn of this.handlers[type] || []) { try { fn(payload); } catch (e) { console.error(type, e); } } },
};
window.station = station;
setInterval(() => station.send("ping", {}), 100);
window.addEventListener("load", () => station.connect());
