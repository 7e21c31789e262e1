// @ts-check
// A websocket stream that reconnects by itself.
//
// Every message after "hello" carries a seq that grows by exactly one. The stream remembers the
// last seq it handed on; after a drop (network, server restart, 4008 "too slow") it reconnects
// with exponential backoff (capped) and ?resume_from=<last seq>, so the server sends exactly what
// was missed. A gap in seq, a server that is behind us (its data was reset), or a resume that
// keeps failing makes it reconnect without resume_from and get a fresh snapshot instead.

import { authMessage, wsUrl } from "./api.js";

const BACKOFF_START_MS = 250;
const BACKOFF_CAP_MS = 4000;
/** @type {Record<number, string>} */
const FINAL_CODES = { 4401: "not authorized: a valid token is required", 4404: "not found" };

/** @typedef {"idle" | "connecting" | "open" | "reconnecting" | "failed" | "closed"} StreamState */
/**
 * @typedef {object} StreamHandlers
 * @property {(msg: any) => void} onSnapshot  a "snapshot" message
 * @property {(msg: any) => void} onMessage  every numbered message after it (and unnumbered ones)
 * @property {(state: StreamState, detail: string) => void} [onState]
 */

/** The icon of each connection state, shown next to its words (never by colour alone).
 * @type {Record<StreamState, "idle" | "reconnect" | "live" | "cross">} */
export const CONNECTION_ICON = { idle: "idle", connecting: "reconnect", open: "live", reconnecting: "reconnect",
  failed: "cross", closed: "idle" };

export class Stream {
  /**
   * @param {string} path  e.g. "/ws/runs/5" or "/ws/alarms"
   * @param {StreamHandlers} handlers
   */
  constructor(path, handlers) {
    this.path = path;
    this.handlers = handlers;
    /** @type {number | null} last seq handed on (null: nothing yet, a snapshot is needed) */
    this.lastSeq = null;
    /** @type {StreamState} */
    this.state = "idle";
    this.detail = "";
    this.attempt = 0;
    this.failedResumes = 0;
    /** @type {WebSocket | null} */
    this.ws = null;
    /** @type {ReturnType<typeof setTimeout> | undefined} */
    this.timer = undefined;
    /** @type {number | null} Date.now() of the last message received */
    this.lastMessageAt = null;
    /** @type {number | null} Date.now() when the stream last went down (null while open) */
    this.downSince = null;
    this.resuming = false;
    this.gotMessage = false;
    this.opened = false;
    this.closed = false;
    this.reconnects = 0;
    this.snapshots = 0;
  }

  open() {
    this.closed = false;
    this._connect();
    return this;
  }

  close() {
    this.closed = true;
    clearTimeout(this.timer);
    if (this.ws) {
      const ws = this.ws;
      this.ws = null;
      ws.onclose = ws.onmessage = ws.onerror = null;
      try {
        ws.close(1000, "page closed the stream");
      } catch {
        /* already closed */
      }
    }
    this._setState("closed");
  }

  /** Drop what we have and reconnect for a fresh snapshot (after a gap).
   * @param {string} [reason] */
  refresh(reason) {
    this.lastSeq = null;
    this._restart(reason || "refreshing");
  }

  /** @param {StreamState} state @param {string} [detail] */
  _setState(state, detail = "") {
    if (state === "open") this.downSince = null;
    else if (this.state === "open" && this.downSince === null) this.downSince = Date.now();
    this.state = state;
    this.detail = detail;
    if (this.handlers.onState) this.handlers.onState(state, detail);
  }

  _connect() {
    if (this.closed) return;
    const resuming = this.lastSeq !== null;
    this.resuming = resuming;
    this.gotMessage = false;
    this.opened = false;
    this._setState(this.attempt ? "reconnecting" : "connecting", resuming ? `resuming after seq ${this.lastSeq}` : "");
    let ws;
    try {
      ws = new WebSocket(wsUrl(this.path, resuming ? { resume_from: this.lastSeq } : {}));
    } catch (exc) {
      this._schedule(`cannot open: ${exc instanceof Error ? exc.message : exc}`);
      return;
    }
    this.ws = ws;
    ws.onopen = () => {
      this.opened = true;
      const auth = authMessage(); // the token goes in the first message, never in the URL
      if (auth) ws.send(auth);
    };
    ws.onmessage = (ev) => {
      if (ws !== this.ws) return;
      let msg;
      try {
        msg = JSON.parse(ev.data);
      } catch {
        return;
      }
      this.gotMessage = true;
      this.lastMessageAt = Date.now();
      this._handle(msg);
    };
    ws.onerror = () => {
      /* onclose follows and reconnects */
    };
    ws.onclose = (ev) => {
      if (ws !== this.ws) return;
      this.ws = null;
      if (this.closed) return;
      if (FINAL_CODES[ev.code]) {
        this._setState("failed", `${FINAL_CODES[ev.code]}${ev.reason ? ` (${ev.reason})` : ""}`);
        return;
      }
      if (this.resuming && this.opened && !this.gotMessage) {
        // The server took the connection but closed it before a word, twice in a row: ask for a
        // fresh snapshot instead of resuming. (A server that is down is not a failed resume.)
        this.failedResumes += 1;
        if (this.failedResumes >= 2) this.lastSeq = null;
      }
      const why = ev.code === 4008 ? "dropped: this client was too slow" : `connection lost (code ${ev.code})`;
      this._schedule(why);
    };
  }

  /** @param {string} why */
  _schedule(why) {
    if (this.closed) return;
    const delay = Math.min(BACKOFF_CAP_MS, BACKOFF_START_MS * 2 ** this.attempt);
    const jittered = Math.round(delay * (0.75 + Math.random() * 0.25));
    this.attempt += 1;
    this.reconnects += 1;
    this._setState("reconnecting", `${why}; retrying in ${(jittered / 1000).toFixed(1)} s`);
    clearTimeout(this.timer);
    this.timer = setTimeout(() => this._connect(), jittered);
  }

  /** @param {string} why */
  _restart(why) {
    if (this.ws) {
      const ws = this.ws;
      this.ws = null;
      ws.onclose = ws.onmessage = ws.onerror = null;
      try {
        ws.close(1000, why);
      } catch {
        /* already closed */
      }
    }
    clearTimeout(this.timer);
    this.attempt = 0;
    this._connect();
  }

  /** @param {any} msg */
  _handle(msg) {
    if (msg.type === "hello") {
      this.attempt = 0;
      this.failedResumes = 0;
      if (this.lastSeq !== null && typeof msg.seq === "number" && msg.seq < this.lastSeq) {
        // The server is behind what we saw (its data were replaced): start again.
        this.refresh("server is behind the page");
        return;
      }
      this._setState("open");
      return;
    }
    if (msg.type === "snapshot") {
      this.lastSeq = msg.seq;
      this.snapshots += 1;
      this.handlers.onSnapshot(msg);
      return;
    }
    if (typeof msg.seq !== "number") {
      this.handlers.onMessage(msg);
      return;
    }
    if (this.lastSeq === null) {
      // Live messages before any snapshot cannot be placed: get a snapshot.
      this.refresh("no snapshot yet");
      return;
    }
    if (msg.seq <= this.lastSeq) return; // already seen
    if (msg.seq > this.lastSeq + 1) {
      this.refresh(`gap: expected seq ${this.lastSeq + 1}, got ${msg.seq}`);
      return;
    }
    this.lastSeq = msg.seq;
    this.handlers.onMessage(msg);
  }
}
