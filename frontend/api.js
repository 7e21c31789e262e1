// @ts-check
// REST access: the bearer token (from #token=..., kept in sessionStorage), JSON requests and
// API errors rendered in words.

import { icon } from "./icons.js";

const TOKEN_KEY = "idopt.token";

/** Take a token from the URL fragment (#token=...), keep it for this tab, and remove it from the
 * address bar. Returns the token in use (or null: loopback mode, nothing is sent). */
export function initToken() {
  const hash = new URLSearchParams(location.hash.replace(/^#/, ""));
  const fromUrl = hash.get("token");
  if (fromUrl) {
    sessionStorage.setItem(TOKEN_KEY, fromUrl);
    hash.delete("token");
    const rest = hash.toString();
    history.replaceState(history.state, "", location.pathname + location.search + (rest ? `#${rest}` : ""));
  }
  return token();
}

export function token() {
  return sessionStorage.getItem(TOKEN_KEY);
}

/** An error from the API (non-2xx) or from the network, with a readable message. */
export class ApiError extends Error {
  /** @param {number} status @param {any} detail @param {string[]} lines */
  constructor(status, detail, lines) {
    super(lines.join("\n"));
    this.status = status;
    this.detail = detail;
    this.lines = lines;
  }
}

/** The lines an operator reads for a `detail`: a string as is, a 422 list as "field.path: message".
 * @param {any} detail
 * @returns {string[]} */
export function detailLines(detail) {
  if (detail == null) return [];
  if (typeof detail === "string") return [detail];
  if (Array.isArray(detail)) {
    return detail.map((p) => {
      if (p && typeof p === "object") {
        let loc = Array.isArray(p.loc) ? [...p.loc] : [];
        if (loc.length > 1 && (loc[0] === "body" || loc[0] === "query" || loc[0] === "path")) loc = loc.slice(1);
        const where = loc.join(".");
        return where ? `${where}: ${p.msg}` : String(p.msg);
      }
      return String(p);
    });
  }
  if (typeof detail === "object" && detail.msg) return [String(detail.msg)];
  return [JSON.stringify(detail)];
}

/** JSON request to the service; throws ApiError with words for every failure.
 * @param {string} method @param {string} path @param {unknown} [body]
 * @returns {Promise<any>} */
export async function api(method, path, body) {
  /** @type {Record<string, string>} */
  const headers = { Accept: "application/json" };
  const t = token();
  if (t) headers.Authorization = `Bearer ${t}`;
  /** @type {RequestInit} */
  const init = { method, headers, cache: "no-store" };
  // The service takes state-changing requests only as JSON, with or without a body.
  if (method !== "GET" && method !== "HEAD") headers["Content-Type"] = "application/json";
  if (body !== undefined) init.body = JSON.stringify(body);
  let response;
  try {
    response = await fetch(path, init);
  } catch (exc) {
    throw new ApiError(0, null, [`the service cannot be reached (${exc instanceof Error ? exc.message : exc})`]);
  }
  let data = null;
  const text = await response.text();
  if (text) {
    try {
      data = JSON.parse(text);
    } catch {
      data = null;
    }
  }
  if (!response.ok) {
    let lines = detailLines(data && data.detail);
    if (!lines.length) lines = [text ? text.slice(0, 300) : response.statusText || "request failed"];
    if (response.status === 401) lines.push("Open the page with a URL that carries your token (…/#token=…).");
    throw new ApiError(response.status, data && data.detail, lines);
  }
  return data;
}

/** The websocket URL of a stream path (never with the token: URLs end up in logs).
 * @param {string} path @param {Record<string, unknown>} [params] */
export function wsUrl(path, params = {}) {
  const q = new URLSearchParams();
  for (const [k, v] of Object.entries(params)) if (v !== null && v !== undefined) q.set(k, String(v));
  const proto = location.protocol === "https:" ? "wss:" : "ws:";
  const qs = q.toString();
  return `${proto}//${location.host}${path}${qs ? `?${qs}` : ""}`;
}

/** The first message of a websocket: the token, when there is one (else null: nothing to send).
 * @returns {string | null} */
export function authMessage() {
  const t = token();
  return t ? JSON.stringify({ type: "auth", token: t }) : null;
}

/** Show an error (or clear it) in a control group's aria-live region.
 * @param {HTMLElement | null} region
 * @param {ApiError | Error | {message: string} | null} error
 * @param {string} [prefix] */
export function showError(region, error, prefix) {
  if (!region) return;
  region.replaceChildren();
  region.classList.remove("ok");
  if (!error) {
    region.classList.remove("shown");
    return;
  }
  const lines = error instanceof ApiError ? error.lines : [String(error.message || error)];
  const head = document.createElement("p");
  head.className = "error-head";
  const status = error instanceof ApiError && error.status ? ` (HTTP ${error.status})` : "";
  head.append(icon("warning"), `${prefix || "Refused"}${status}:`);
  region.append(head);
  const list = document.createElement("ul");
  for (const line of lines) {
    const li = document.createElement("li");
    li.textContent = line;
    list.append(li);
  }
  region.append(list);
  region.classList.add("shown");
}

/** A confirmation (e.g. "pace set to 5 cycles/s") in a control group's aria-live region.
 * @param {HTMLElement} region @param {string} text */
export function showOk(region, text) {
  region.replaceChildren(text);
  region.classList.remove("shown");
  region.classList.add("ok");
}

/** Fields named by a 422 detail list (e.g. "seed"), to mark as invalid.
 * @param {unknown} error @returns {string[]} */
export function fieldsOf(error) {
  if (!(error instanceof ApiError) || !Array.isArray(error.detail)) return [];
  return error.detail
    .map((/** @type {any} */ p) => (p && Array.isArray(p.loc) ? p.loc.filter((/** @type {unknown} */ x) => x !== "body")[0] : null))
    .filter((x) => typeof x === "string");
}
