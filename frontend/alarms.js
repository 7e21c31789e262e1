// Alarm panel (ISA-18.2 states), the acknowledge/shelve dialog and the audit trail.
//
// Alarms come from the /ws/alarms stream (a snapshot of every alarm not normal, then each
// transition) and from the run streams; operator actions go to the REST API. Rows are sorted as
// an operator works: unacknowledged first, then by priority, newest first.

import { api, showError } from "./api.js";
import { CONNECTION_ICON, Stream } from "./stream.js";

const STATE_ORDER = { unacknowledged: 0, rtn_unacknowledged: 1, acknowledged: 2, shelved: 3, suppressed: 4, normal: 5 };
const PRIORITY_ORDER = { critical: 0, high: 1, medium: 2, low: 3 };
// Priority is told by a text label and a shape as well as by colour.
const PRIORITY_BADGE = {
  critical: { icon: "◆", text: "CRIT" },
  high: { icon: "▲", text: "HIGH" },
  medium: { icon: "■", text: "MED" },
  low: { icon: "●", text: "LOW" },
};
const STATE_TEXT = {
  unacknowledged: "UNACK — active",
  rtn_unacknowledged: "UNACK — returned to normal",
  acknowledged: "ACKED — active",
  shelved: "SHELVED",
  suppressed: "SUPPRESSED (plant shut down)",
  normal: "NORMAL",
};
const NAME_KEY = "idopt.operator";
const MAX_AUDIT_ROWS = 300;

const unacked = (a) => a.state === "unacknowledged" || a.state === "rtn_unacknowledged";

export function sortAlarms(list) {
  return [...list].sort((a, b) => (STATE_ORDER[a.state] ?? 9) - (STATE_ORDER[b.state] ?? 9)
    || (PRIORITY_ORDER[a.priority] ?? 9) - (PRIORITY_ORDER[b.priority] ?? 9)
    || b.id - a.id);
}

function el(tag, attrs = {}, ...children) {
  const node = document.createElement(tag);
  for (const [k, v] of Object.entries(attrs)) {
    if (v === undefined || v === null || v === false) continue;
    if (k === "class") node.className = v;
    else if (k === "dataset") Object.assign(node.dataset, v);
    else if (k === "text") node.textContent = v;
    else node.setAttribute(k, v === true ? "" : String(v));
  }
  node.append(...children.filter((c) => c !== null && c !== undefined));
  return node;
}

const time = (iso) => (iso ? iso.replace("T", " ").replace(/\.\d+/, "").replace("Z", "") : "");

export class AlarmPanel {
  /**
   * @param {object} opts  runLabel(runId) -> text; watched() -> Set of run ids
   */
  constructor(opts) {
    this.opts = opts;
    this.alarms = new Map();
    this.audit = new Map();
    this.lastAuditId = 0;
    this.rowsEl = document.getElementById("alarm-rows");
    this.countEl = document.getElementById("alarm-count");
    this.connEl = document.getElementById("alarm-conn");
    this.scopeEl = document.getElementById("alarm-scope");
    this.errorEl = document.getElementById("alarm-error");
    this.auditEl = document.getElementById("audit-rows");
    this.dialog = document.getElementById("alarm-dialog");
    this.form = document.getElementById("alarm-form");
    this.renderTimer = null;
    this.auditTimer = null;
    this.scopeEl.addEventListener("change", () => this.render());
    this.rowsEl.addEventListener("click", (ev) => this._onRowClick(ev));
    this._initDialog();
  }

  start() {
    this.stream = new Stream("/ws/alarms", {
      onSnapshot: (msg) => {
        this.alarms.clear();
        for (const a of msg.alarms) this.alarms.set(a.id, a);
        this.scheduleRender();
        this.fetchAudit();
      },
      onMessage: (msg) => {
        if (msg.type !== "alarm" || !msg.alarm) return;
        this.upsert(msg.alarm);
        if (msg.audit) this.addAudit([msg.audit]);
        else this.fetchAudit();
      },
      onState: (state, detail) => {
        this.connEl.dataset.state = state;
        const icon = CONNECTION_ICON[state] || "○";
        this.connEl.textContent = `${icon} alarm stream: ${state}${detail ? ` (${detail})` : ""}`;
      },
    }).open();
  }

  /** An alarm changed (from any stream or a REST answer): keep the newest version. */
  upsert(alarm) {
    const old = this.alarms.get(alarm.id);
    if (old && old.updated_at && alarm.updated_at && alarm.updated_at < old.updated_at) return;
    this.alarms.set(alarm.id, alarm);
    this.scheduleRender();
  }

  addAudit(entries) {
    for (const e of entries) {
      this.audit.set(e.id, e);
      if (e.id > this.lastAuditId) this.lastAuditId = e.id;
    }
    if (this.audit.size > 2000) {
      const keep = [...this.audit.keys()].sort((a, b) => b - a).slice(0, 1000);
      const kept = new Map(keep.map((k) => [k, this.audit.get(k)]));
      this.audit = kept;
    }
    this.scheduleRender();
  }

  /** Read the audit entries after the last one we have (debounced). */
  fetchAudit() {
    clearTimeout(this.auditTimer);
    this.auditTimer = setTimeout(async () => {
      try {
        for (let pages = 0; pages < 20; pages += 1) {
          // eslint-disable-next-line no-await-in-loop
          const entries = await api("GET", `/api/alarms/audit?after=${this.lastAuditId}&limit=1000`);
          this.addAudit(entries);
          if (entries.length < 1000) break;
        }
        showError(this.errorEl, null);
      } catch (exc) {
        showError(this.errorEl, exc, "Could not read the audit trail");
      }
    }, 150);
  }

  scheduleRender() {
    if (this.renderTimer) return;
    this.renderTimer = setTimeout(() => {
      this.renderTimer = null;
      this.render();
    }, 40);
  }

  visible() {
    const watched = this.opts.watched();
    const scoped = this.scopeEl.checked;
    return sortAlarms([...this.alarms.values()].filter((a) => a.state !== "normal"
      && (!scoped || watched.has(a.run_id))));
  }

  render() {
    const focusKey = document.activeElement && this.rowsEl.contains(document.activeElement)
      ? document.activeElement.dataset.focusKey : null;
    const list = this.visible();
    const rows = list.map((a) => this._row(a));
    if (!rows.length) {
      rows.push(el("tr", { class: "empty-row" }, el("td", { colspan: 7, class: "empty", text: "no active alarms" })));
    }
    this.rowsEl.replaceChildren(...rows);
    const open = list.filter(unacked).length;
    this.countEl.textContent = `${list.length} shown, ${open} unacknowledged`;
    this.countEl.dataset.unacked = String(open);
    if (focusKey) {
      const again = this.rowsEl.querySelector(`[data-focus-key="${focusKey}"]`);
      if (again) again.focus();
    }
    this._renderAudit();
  }

  _row(a) {
    const badge = PRIORITY_BADGE[a.priority] || { icon: "?", text: a.priority.toUpperCase() };
    const marker = unacked(a)
      ? el("span", { class: "unack-marker", role: "img", "aria-label": "unacknowledged", title: "unacknowledged",
        dataset: { testid: "unack-marker" } }, el("span", { class: "blink", "aria-hidden": "true", text: "●" }),
      el("span", { class: "static-marker", "aria-hidden": "true", text: "!" }))
      : el("span", { class: "ack-marker", role: "img", "aria-label": a.state, text: a.state === "shelved" ? "⏸"
        : a.state === "suppressed" ? "–" : "✓" });
    const who = a.acked_by ? el("div", { class: "acked", text: `acknowledged by ${a.acked_by}: ${a.ack_comment || ""}` })
      : null;
    const shelvedUntil = a.state === "shelved" && a.shelved_until
      ? el("div", { class: "acked", text: `shelved until ${time(a.shelved_until)} UTC` }) : null;
    const actions = el("td", { class: "actions" });
    const button = (action, label) => el("button", {
      type: "button", class: `small ${action}`, dataset: { action, alarmId: String(a.id), focusKey: `${action}-${a.id}`,
        testid: `alarm-${action}` }, "aria-label": `${label} alarm ${a.id}: ${a.message}`, text: label });
    if (unacked(a)) actions.append(button("acknowledge", "Acknowledge"));
    if (["unacknowledged", "acknowledged", "rtn_unacknowledged"].includes(a.state)) actions.append(button("shelve", "Shelve"));
    if (a.state === "shelved") actions.append(button("unshelve", "Unshelve"));
    const cycle = a.cleared_cycle ? `${a.raised_cycle}–${a.cleared_cycle}` : `${a.raised_cycle}`;
    return el("tr", {
      class: `alarm prio-${a.priority} state-${a.state}${unacked(a) ? " unacked" : ""}`,
      dataset: { testid: "alarm-row", alarmId: String(a.id), runId: String(a.run_id), kind: a.kind,
        priority: a.priority, state: a.state },
    },
    el("td", { class: "marker" }, marker),
    el("td", {}, el("span", { class: `prio prio-${a.priority}`, dataset: { testid: "alarm-priority" } },
      el("span", { "aria-hidden": "true", text: `${badge.icon} ` }), badge.text)),
    el("td", { class: "state", dataset: { testid: "alarm-state" }, text: STATE_TEXT[a.state] || a.state }),
    el("td", { text: this.opts.runLabel(a.run_id) }),
    el("td", { text: cycle }),
    el("td", { class: "message" }, el("div", { text: `${a.message}${a.kind ? ` [${a.kind}]` : ""}` }), who, shelvedUntil),
    actions);
  }

  _renderAudit() {
    const watched = this.opts.watched();
    const scoped = this.scopeEl.checked;
    const entries = [...this.audit.values()].filter((e) => !scoped || watched.has(e.run_id))
      .sort((a, b) => b.id - a.id).slice(0, MAX_AUDIT_ROWS);
    const rows = entries.map((e) => el("tr", {
      dataset: { testid: "audit-row", auditId: String(e.id), alarmId: String(e.alarm_id), action: e.action,
        toState: e.to_state },
    },
    el("td", { text: time(e.at) }),
    el("td", { text: `${e.actor} (${e.role})` }),
    el("td", { text: e.action.replaceAll("_", " ") }),
    el("td", { text: `#${e.alarm_id}` }),
    el("td", { text: this.opts.runLabel(e.run_id) }),
    el("td", { text: `${e.from_state || "—"} → ${e.to_state}` }),
    el("td", { class: "message", text: e.comment || "" })));
    if (!rows.length) rows.push(el("tr", {}, el("td", { colspan: 7, class: "empty", text: "no entries" })));
    this.auditEl.replaceChildren(...rows);
  }

  // ---- dialog ------------------------------------------------------------------------------

  _onRowClick(ev) {
    const btn = ev.target.closest("button[data-action]");
    if (!btn) return;
    const alarm = this.alarms.get(Number(btn.dataset.alarmId));
    if (alarm) this.openDialog(btn.dataset.action, alarm, btn.dataset.focusKey);
  }

  _initDialog() {
    const d = this.dialog;
    this.dOperator = document.getElementById("dialog-operator");
    this.dComment = document.getElementById("dialog-comment");
    this.dCommentLabel = document.getElementById("dialog-comment-label");
    this.dMinutesRow = document.getElementById("dialog-minutes-row");
    this.dMinutes = document.getElementById("dialog-minutes");
    this.dError = document.getElementById("dialog-error");
    this.dTitle = document.getElementById("dialog-title");
    this.dAlarm = document.getElementById("dialog-alarm");
    this.dConfirm = document.getElementById("dialog-confirm");
    document.getElementById("dialog-cancel").addEventListener("click", () => d.close("cancel"));
    this.form.addEventListener("submit", (ev) => {
      ev.preventDefault();
      this._confirm();
    });
    d.addEventListener("close", () => {
      // Focus goes back to the button that opened the dialog (or its row after a re-render).
      const key = this.dialogFocusKey;
      const again = key && this.rowsEl.querySelector(`[data-focus-key="${key}"]`);
      if (again) again.focus();
      else if (this.dialogAlarm) {
        const row = this.rowsEl.querySelector(`[data-alarm-id="${this.dialogAlarm.id}"] button`);
        (row || this.rowsEl.closest("section")).focus?.();
      }
      this.dialogAlarm = null;
    });
  }

  openDialog(action, alarm, focusKey) {
    this.dialogAction = action;
    this.dialogAlarm = alarm;
    this.dialogFocusKey = focusKey;
    const words = { acknowledge: "Acknowledge", shelve: "Shelve", unshelve: "Unshelve" }[action];
    this.dTitle.textContent = `${words} alarm #${alarm.id}`;
    this.dConfirm.textContent = words;
    this.dAlarm.textContent = `${(PRIORITY_BADGE[alarm.priority] || {}).text || alarm.priority} · `
      + `${this.opts.runLabel(alarm.run_id)} · cycle ${alarm.raised_cycle}: ${alarm.message}`;
    this.dMinutesRow.hidden = action !== "shelve";
    this.dCommentLabel.textContent = action === "unshelve" ? "Comment (optional)" : "Comment (required)";
    this.dComment.required = action !== "unshelve";
    this.dOperator.value = this.dOperator.value || sessionStorage.getItem(NAME_KEY) || "";
    this.dComment.value = "";
    showError(this.dError, null);
    this.dialog.showModal();
    (this.dOperator.value ? this.dComment : this.dOperator).focus();
  }

  async _confirm() {
    const action = this.dialogAction, alarm = this.dialogAlarm;
    if (!alarm) return;
    const operator = this.dOperator.value.trim();
    const comment = this.dComment.value.trim();
    const missing = [];
    if (!operator) missing.push("operator name: enter your name");
    if (!comment && action !== "unshelve") missing.push("comment: say why (required)");
    let minutes;
    if (action === "shelve") {
      minutes = Number(this.dMinutes.value);
      if (!this.dMinutes.value || !(minutes > 0)) missing.push("minutes: a positive number of minutes");
    }
    this.dOperator.setAttribute("aria-invalid", String(!operator));
    this.dComment.setAttribute("aria-invalid", String(!comment && action !== "unshelve"));
    if (missing.length) {
      showError(this.dError, { message: missing.join("; ") }, "Missing");
      (operator ? this.dComment : this.dOperator).focus();
      return;
    }
    const body = { operator };
    if (comment || action !== "unshelve") body.comment = comment;
    if (action === "shelve") body.minutes = minutes;
    this.dConfirm.disabled = true;
    try {
      const updated = await api("POST", `/api/alarms/${alarm.id}/${action}`, body);
      sessionStorage.setItem(NAME_KEY, operator);
      this.upsert(updated);
      this.render();
      this.fetchAudit();
      this.dialog.close("done");
    } catch (exc) {
      showError(this.dError, exc, `Could not ${action}`);
    } finally {
      this.dConfirm.disabled = false;
    }
  }

  state() {
    return {
      connection: this.stream ? this.stream.state : "idle",
      lastSeq: this.stream ? this.stream.lastSeq : null,
      shown: this.visible().length,
      unacknowledged: this.visible().filter(unacked).length,
      audit: this.audit.size,
    };
  }
}
