// @ts-check
// Setpoint approvals of a supervised run (a plant over OPC UA): the pending recommendation beside
// the setpoint the plant holds and what the limits allow, with Approve and Reject.
//
// Self-contained on purpose (the page around it changes): it reads the watched run from the
// address (?run=<id>), the token from sessionStorage ("idopt.token", kept there by api.js) and the
// operator's name from "idopt.operator" (shared with the alarm dialog). It mounts its panel at the
// top of the controls (or of the body) and shows it only while a supervised run is watched.
//
// Stable data-testids: approval-panel, approval-status, approval-current, approval-recommended,
// approval-proposed, approval-limited (cells, each with data-input), approval-operator, approval-comment,
// approval-approve, approval-reject, approval-error, approval-history (li with data-action).

const TOKEN_KEY = "idopt.token";
const NAME_KEY = "idopt.operator";
const WATCH_MS = 1000; // how often the watched run is checked (the address only: no request)
const POLL_MS = 2000; // how often a supervised run's approvals are read

const fmt = (v) => (typeof v === "number" && Number.isFinite(v) ? v.toPrecision(6).replace(/\.?0+$/, "") : "–");

async function call(method, path, body) {
  /** @type {Record<string, string>} */
  const headers = { Accept: "application/json" };
  const token = sessionStorage.getItem(TOKEN_KEY);
  if (token) headers.Authorization = `Bearer ${token}`;
  /** @type {RequestInit} */
  const init = { method, headers, cache: "no-store" };
  if (body !== undefined) {
    headers["Content-Type"] = "application/json";
    init.body = JSON.stringify(body);
  }
  const response = await fetch(path, init);
  const text = await response.text();
  let data = null;
  try {
    data = text ? JSON.parse(text) : null;
  } catch {
    data = null;
  }
  if (!response.ok) {
    const detail = data && data.detail;
    const lines = Array.isArray(detail)
      ? detail.map((p) => `${(p.loc || []).filter((x) => x !== "body").join(".")}: ${p.msg}`)
      : [typeof detail === "string" ? detail : text.slice(0, 300) || response.statusText];
    throw new Error(`${response.status}: ${lines.join("; ")}`);
  }
  return data;
}

function el(tag, attrs = {}, ...children) {
  const node = document.createElement(tag);
  for (const [k, v] of Object.entries(attrs)) {
    if (k === "text") node.textContent = v;
    else node.setAttribute(k, v);
  }
  node.append(...children);
  return node;
}

class ApprovalPanel {
  constructor() {
    this.runId = null;
    this.run = null;
    this.approval = null;
    this.busy = false;
    this.timer = null;
    document.head.append(el("link", { rel: "stylesheet", href: "/static/approvals.css" }));
    this.status = el("p", { class: "status", "data-testid": "approval-status", role: "status", "aria-live": "polite" });
    this.table = el("table", { "aria-label": "Recommended setpoint change" });
    this.operator = el("input", { id: "approval-operator", "data-testid": "approval-operator", autocomplete: "name" });
    this.comment = el("textarea", { id: "approval-comment", "data-testid": "approval-comment", rows: "2" });
    this.approveButton = el("button", { type: "button", "data-testid": "approval-approve", text: "Approve and write" });
    this.rejectButton = el("button", { type: "button", "data-testid": "approval-reject", text: "Reject (hold)" });
    this.error = el("div", { class: "error", "data-testid": "approval-error", role: "alert" });
    this.history = el("ol", { "data-testid": "approval-history", "aria-label": "Recent decisions" });
    this.root = el("section", { id: "approval-panel", class: "group", "data-testid": "approval-panel",
                                "aria-labelledby": "approval-title", hidden: "" },
      el("h2", { id: "approval-title", text: "Setpoint approval" }), this.status, this.table,
      el("label", { for: "approval-operator", text: "Operator" }), this.operator,
      el("label", { for: "approval-comment", text: "Comment (required to reject)" }), this.comment,
      el("div", { class: "buttons" }, this.approveButton, this.rejectButton), this.error, this.history);
    this.approveButton.addEventListener("click", () => this.decide("approve"));
    this.rejectButton.addEventListener("click", () => this.decide("reject"));
    const host = document.querySelector("aside.controls") || document.body;
    host.prepend(this.root);
    setInterval(() => this.watch(), WATCH_MS);
    this.watch();
  }

  async watch() {
    const id = Number(new URLSearchParams(location.search).get("run")) || null;
    if (id === this.runId) return;
    this.runId = id;
    this.run = null;
    this.approval = null;
    clearTimeout(this.timer);
    this.root.hidden = true;
    if (!id) return;
    try {
      const run = await call("GET", `/api/runs/${id}`);
      if (this.runId !== id) return;
      this.run = run;
    } catch {
      return; // the page reports a run that cannot be read
    }
    const mode = this.run.plant && this.run.plant.opcua && this.run.plant.opcua.mode;
    if (mode !== "supervised") return;
    this.root.hidden = false;
    this.poll();
  }

  async poll() {
    const id = this.runId;
    clearTimeout(this.timer);
    try {
      const rows = await call("GET", `/api/runs/${id}/approvals?limit=6`);
      if (this.runId !== id) return;
      this.render(rows);
    } catch (exc) {
      this.error.textContent = `Approvals cannot be read: ${exc.message}`;
    }
    if (this.runId === id) this.timer = setTimeout(() => this.poll(), POLL_MS);
  }

  render(rows) {
    const open = rows.find((a) => a.status === "pending") || null;
    const shown = open || rows[0] || null;
    this.approval = open;
    if (!this.operator.value) this.operator.value = sessionStorage.getItem(NAME_KEY) || "";
    this.approveButton.disabled = this.rejectButton.disabled = !open || this.busy;
    if (!shown) {
      this.status.textContent = "No setpoint change proposed yet.";
      this.table.replaceChildren();
    } else {
      this.status.textContent = open
        ? `Cycle ${open.cycle}: a setpoint change waits for your decision.`
        : `Cycle ${shown.cycle}: ${shown.status}${shown.decided_by ? ` by ${shown.decided_by}` : ""}` +
          `${shown.message ? ` (${shown.message})` : ""}. Nothing waits for a decision.`;
      // one column per input (the panel is narrow; a case has one or two inputs)
      const names = Object.keys(shown.recommended);
      const head = el("tr", {}, el("th", { scope: "col", text: "" }),
        ...names.map((n) => el("th", { scope: "col", text: n })));
      const line = (label, testid, values, cls) => el("tr", {}, el("th", { scope: "row", text: label }),
        ...names.map((n) => el("td", { "data-testid": testid, "data-input": n, class: cls || "", text: values(n) })));
      const body = [
        line("setpoint now", "approval-current", (n) => fmt(shown.current[n])),
        line("recommended", "approval-recommended", (n) => fmt(shown.recommended[n])),
        line("to write", "approval-proposed", (n) => fmt(shown.proposed[n]), "proposed"),
      ];
      if (Object.keys(shown.limited_by).length) {
        body.push(line("limited by", "approval-limited", (n) => shown.limited_by[n] || "", "limited"));
      }
      this.table.replaceChildren(el("thead", {}, head), el("tbody", {}, ...body));
    }
    this.history.replaceChildren(...rows.filter((a) => a.status !== "pending").slice(0, 5).map((a) =>
      el("li", { "data-action": a.status, text: `cycle ${a.cycle}: ${a.status}` +
        `${a.decided_by ? ` by ${a.decided_by}` : ""}${a.comment ? ` — ${a.comment}` : ""}` })));
  }

  async decide(action) {
    const a = this.approval;
    if (!a || this.busy) return;
    const operator = this.operator.value.trim();
    const comment = this.comment.value.trim();
    const missing = [];
    if (!operator) missing.push("operator: enter your name");
    if (action === "reject" && !comment) missing.push("comment: say why the setpoints are held");
    this.operator.setAttribute("aria-invalid", String(!operator));
    this.comment.setAttribute("aria-invalid", String(action === "reject" && !comment));
    if (missing.length) {
      this.error.textContent = missing.join("\n");
      return;
    }
    this.busy = true;
    this.error.textContent = "";
    try {
      await call("POST", `/api/approvals/${a.id}/${action}`, { operator, comment: comment || null });
      sessionStorage.setItem(NAME_KEY, operator);
      this.comment.value = "";
    } catch (exc) {
      this.error.textContent = `Refused: ${exc.message}`;
    } finally {
      this.busy = false;
      this.poll();
    }
  }
}

/** @type {any} */ (window).idoptApprovals = new ApprovalPanel();
