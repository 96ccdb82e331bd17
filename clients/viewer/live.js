// The WebSocket to the gateway (ws(s)://<host>/ws): binary msgpack maps both ways, reconnection with
// exponential backoff, and the subscription re-sent on every (re)connection.

import { encode, decode } from "@msgpack/msgpack";

const BACKOFF_MIN_MS = 500, BACKOFF_MAX_MS = 10000;
export const STREAM_ID = /^[A-Za-z0-9_.-]{1,64}$/;
export const MAX_SUBSCRIBED = 16;

export class LiveConnection {
  // onMessage(map) for every well-formed v1 message; onState(connected, text, isError) when the
  // connection changes (text: what to show, null once connected).
  constructor(onMessage, onState) {
    this.onMessage = onMessage; this.onState = onState;
    this.streams = null;  // the subscription: null = none sent yet
    this.backoff = BACKOFF_MIN_MS;
    this.closed = false;
    this.badMessages = 0;
    this.connect();
  }

  url() {
    const scheme = location.protocol === "https:" ? "wss:" : "ws:";
    return `${scheme}//${location.host}/ws`;
  }

  connect() {
    this.onState(false, `connecting to ${this.url()}…`, false);
    const ws = new WebSocket(this.url());
    ws.binaryType = "arraybuffer";
    this.ws = ws;
    ws.onopen = () => {
      this.onState(true, null, false);
      this.opened = true;
      if (this.streams) this.send({ v: 1, type: "subscribe", streams: this.streams });
    };
    ws.onmessage = ev => {
      this.backoff = BACKOFF_MIN_MS;  // a working connection, not just an accepted one
      let m;
      try { m = decode(new Uint8Array(ev.data)); } catch { m = null; }
      if (!m || typeof m !== "object" || m.v !== 1 || typeof m.type !== "string") { ++this.badMessages; return; }
      this.onMessage(m);
    };
    ws.onclose = ev => {
      if (this.ws !== ws || this.closed) return;
      const delay = this.backoff;
      this.backoff = Math.min(BACKOFF_MAX_MS, this.backoff * 2);
      const why = ev.reason ? `: ${ev.reason}` : ev.code !== 1000 && ev.code !== 1005 ? ` (code ${ev.code})` : "";
      this.onState(false, `WebSocket closed${why}; reconnecting in ${(delay / 1000).toFixed(1)} s`, true);
      this.timer = setTimeout(() => this.connect(), delay);
    };
  }

  send(map) {
    if (this.ws?.readyState === WebSocket.OPEN) this.ws.send(encode(map));
  }

  // Replaces the subscription (["*"] = every stream); sent now if connected, else on connection.
  subscribe(streams) {
    this.streams = streams.slice(0, MAX_SUBSCRIBED);
    this.send({ v: 1, type: "subscribe", streams: this.streams });
  }

  close() {
    this.closed = true;
    clearTimeout(this.timer);
    this.ws?.close();
  }
}
