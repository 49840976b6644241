// The telemetry websocket: connects with the token as a subprotocol, reconnects with
// exponential backoff, hands every frame to a callback.

import { bearerProtocol, token } from "./api.js";

export const PROTOCOL = "skyhook.telemetry.v1";
const MIN_BACKOFF_MS = 500;
const MAX_BACKOFF_MS = 10000;

export class TelemetrySocket {
  /**
   * @param {(frame: object) => void} onFrame called with every parsed frame
   * @param {(state: string, detail: string) => void} onState "connecting" | "open" | "closed"
   */
  constructor(onFrame, onState) {
    this.onFrame = onFrame;
    this.onState = onState;
    this.backoff = MIN_BACKOFF_MS;
    this.ws = null;
    this.timer = null;
  }

  url() {
    const scheme = location.protocol === "https:" ? "wss" : "ws";
    return `${scheme}://${location.host}/api/v1/telemetry`;
  }

  /** (Re)connects now, dropping any current connection. */
  connect() {
    clearTimeout(this.timer);
    if (this.ws) {
      this.ws.onclose = null;
      this.ws.close();
    }
    const t = token();
    if (!t) {
      this.onState("closed", "enter the API token to see live telemetry");
      return;
    }
    this.onState("connecting", "connecting");
    let ws;
    try {
      ws = new WebSocket(this.url(), [PROTOCOL, bearerProtocol(t)]);
    } catch (e) {
      this.retry(`cannot open: ${e.message}`);
      return;
    }
    this.ws = ws;
    ws.onopen = () => {
      this.backoff = MIN_BACKOFF_MS;
      this.onState("open", "live");
    };
    ws.onmessage = (event) => {
      try {
        this.onFrame(JSON.parse(event.data));
      } catch (e) {
        console.error("bad telemetry frame", e);
      }
    };
    ws.onclose = () => this.retry("disconnected (wrong token, or the server is down)");
  }

  retry(detail) {
    const wait = this.backoff;
    this.backoff = Math.min(this.backoff * 2, MAX_BACKOFF_MS);
    this.onState("closed", `${detail}; retrying in ${(wait / 1000).toFixed(1)} s`);
    this.timer = setTimeout(() => this.connect(), wait);
  }
}
