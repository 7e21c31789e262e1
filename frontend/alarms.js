// @ts-check
// The alarm summary (ISA-18.2 states, ISA-101 display): the banner in the fixed header, the
// alarm table (sortable, filterable, active and shelved alarms in their own lists), the
// acknowledge / shelve dialog (one alarm, or every unacknowledged alarm the table shows) and the
// audit trail. Alarms come from /ws/alarms (a snapshot, then each transition) and the run streams;
// operator actions go to the REST API. Words, shapes and orders come from /api/console.

import { api, showError } from "./api.js";
import { alarmAction, alarmKind, alarmState, consts, priority } from "./consts.js";
import { icon, shapeIcon } from "./icons.js";
import { CONNECTION_ICON, Stream } from "./stream.js";

/** @typedef {import("./types/api").AlarmOut} AlarmOut */
/** @typedef {import("./types/api").AuditOut} AuditOut */
/** @typedef {"active" | "shelved" | "history"} ListName */
/** @typedef {"priority" | "state" | "time" | "run" | "cycle" | "source" | "message"} SortKey */

/** The operator's name, remembered by this browser (not only this tab). */
const NAME_KEY = "idopt.operator";
const MAX_AUDIT_ROWS = 300;
/** @type {[SortKey | null, string][]} */
const COLUMNS = [[null, "Unacknowledged?"], ["priority", "Priority"], ["state", "State"], ["time", "Changed"],
  ["run", "Run"], ["cycle", "Cycle"], ["source", "What"], ["message", "Message"], [null, "Actions"]];

const needsAck = (/** @type {AlarmOut} */ a) => alarmState(a.state).needs_ack;

/** Priority first (an acknowledged critical alarm stays above an unacknowledged medium one), then
 * the state's attention order, newest first. @param {AlarmOut[]} list */
export function sortAlarms(list) {
  return [...list].sort((a, b) => priority(a.priority).rank - priority(b.priority).rank
    || alarmState(a.state).rank - alarmState(b.state).rank || b.id - a.id);
}

/** A time as an operator reads it: hh:mm:ss today, with the day before it otherwise (local time).
 * @param {string | null | undefined} iso */
export function clock(iso) {
  if (!iso) return "";
  const t = new Date(iso);
  if (Number.isNaN(t.getTime())) return "";
  const p2 = (/** @type {number} */ n) => String(n).padStart(2, "0");
  const hms = `${p2(t.getHours())}:${p2(t.getMinutes())}:${p2(t.getSeconds())}`;
  const today = new Date();
  if (t.toDateString() === today.toDateString()) return hms;
  return `${t.toLocaleDateString("en-GB", { day: "numeric", month: "short" })} ${hms}`;
}

/**
 * @param {string} tag @param {Record<string, any>} [attrs] @param {...(Node | string | null | undefined)} children
 * @returns {HTMLElement}
 */
function el(tag, attrs = {}, ...children) {
  const node = document.createElement(tag);
  for (const [k, v] of Object.entries(attrs)) {
    if (v === undefined || v === null || v === false) continue;
    if (k === "class") node.className = v;
    else if (k === "dataset") Object.assign(node.dataset, v);
    else if (k === "text") node.textContent = v;
    else node.setAttribute(k, v === true ? "" : String(v));
  }
  node.append(.../** @type {(Node | string)[]} */ (children.filter((c) => c !== null && c !== undefined)));
  return node;
}

/** The badge of a priority: its colour, shape and label. @param {string} value */
export function priorityBadge(value) {
  const p = priority(value);
  return el("span", { class: `prio prio-${value}`, dataset: { testid: "alarm-priority" }, title: `${p.text} priority` },
    shapeIcon(p.shape), p.label);
}

/** What an alarm is about, in words: its kind and its source (model, constraint). @param {AlarmOut} a */
export function alarmWhat(a) {
  return `${alarmKind(a.kind)}${a.source ? `: ${a.source}` : ""}`;
}

/** @param {string} id */
const byId = (id) => /** @type {HTMLElement} */ (document.getElementById(id));

export class AlarmPanel {
  /**
   * @param {{runLabel: (runId: number) => string, watched: () => Set<number>, showAlarms: () => void}} opts
   */
  constructor(opts) {
    this.opts = opts;
    /** @type {Map<number, AlarmOut>} */
    this.alarms = new Map();
    /** @type {Map<number, AuditOut>} */
    this.audit = new Map();
    this.lastAuditId = 0;
    /** @type {ListName} */
    this.list = "active";
    /** @type {{key: SortKey, dir: 1 | -1} | null} null: the operator's order (priority, state, newest) */
    this.sort = null;
    this.rowsEl = byId("alarm-rows");
    this.headEl = byId("alarm-head");
    this.countEl = byId("alarm-count");
    this.connEl = byId("alarm-conn");
    this.scopeEl = /** @type {HTMLInputElement} */ (byId("alarm-scope"));
    this.priorityEl = /** @type {HTMLSelectElement} */ (byId("alarm-priority-filter"));
    this.stateEl = /** @type {HTMLSelectElement} */ (byId("alarm-state-filter"));
    this.textEl = /** @type {HTMLInputElement} */ (byId("alarm-text-filter"));
    this.ackVisibleEl = /** @type {HTMLButtonElement} */ (byId("ack-visible"));
    this.errorEl = byId("alarm-error");
    this.auditEl = byId("audit-rows");
    this.bannerTop = byId("banner-top");
    this.bannerCounts = byId("banner-counts");
    this.dialog = /** @type {HTMLDialogElement} */ (byId("alarm-dialog"));
    this.form = /** @type {HTMLFormElement} */ (byId("alarm-form"));
    /** @type {ReturnType<typeof setTimeout> | null} */
    this.renderTimer = null;
    /** @type {ReturnType<typeof setTimeout> | undefined} */
    this.auditTimer = undefined;
    /** @type {Stream | null} */
    this.stream = null;
    for (const p of consts().priorities) this.priorityEl.append(el("option", { value: p.value, text: p.text }));
    for (const s of consts().alarm_states) {
      if (s.value !== "normal" && s.value !== "shelved") this.stateEl.append(el("option", { value: s.value, text: s.text }));
    }
    for (const f of [this.scopeEl, this.priorityEl, this.stateEl]) f.addEventListener("change", () => this.render());
    this.textEl.addEventListener("input", () => this.render());
    this.rowsEl.addEventListener("click", (ev) => this._onRowClick(ev));
    this.headEl.addEventListener("click", (ev) => this._onHeadClick(ev));
    this.ackVisibleEl.addEventListener("click", () => this.openDialog("acknowledge", null, "ack-visible"));
    this.bannerTop.addEventListener("click", (ev) => {
      const btn = /** @type {HTMLElement} */ (ev.target).closest("button");
      if (!btn) return;
      const alarm = this.alarms.get(Number(btn.dataset.alarmId));
      if (btn.dataset.action === "acknowledge" && alarm) this.openDialog("acknowledge", alarm, "banner-ack");
      else this.opts.showAlarms();
    });
    for (const tab of document.querySelectorAll(".subtabs [role=tab]")) {
      tab.addEventListener("click", () => this.showList(/** @type {ListName} */ (/** @type {HTMLElement} */ (tab).dataset.list)));
    }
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
        this.connEl.replaceChildren(icon(CONNECTION_ICON[state] || "idle"),
          ` alarm stream: ${state === "open" ? "live" : state}${detail ? ` (${detail})` : ""}`);
      },
    }).open();
  }

  /** An alarm changed (from any stream or a REST answer): keep the newest version. @param {AlarmOut} alarm */
  upsert(alarm) {
    const old = this.alarms.get(alarm.id);
    if (old && old.updated_at && alarm.updated_at && alarm.updated_at < old.updated_at) return;
    this.alarms.set(alarm.id, alarm);
    this.scheduleRender();
  }

  /** @param {AuditOut[]} entries */
  addAudit(entries) {
    for (const e of entries) {
      this.audit.set(e.id, e);
      if (e.id > this.lastAuditId) this.lastAuditId = e.id;
    }
    if (this.audit.size > 2000) {
      const keep = [...this.audit.keys()].sort((a, b) => b - a).slice(0, 1000);
      this.audit = new Map(keep.map((k) => [k, /** @type {AuditOut} */ (this.audit.get(k))]));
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

  /** @param {ListName} list */
  showList(list) {
    this.list = list;
    for (const tab of document.querySelectorAll(".subtabs [role=tab]")) {
      const on = /** @type {HTMLElement} */ (tab).dataset.list === list;
      tab.setAttribute("aria-selected", String(on));
      tab.setAttribute("tabindex", on ? "0" : "-1");
    }
    byId("alarm-table-wrap").hidden = list === "history";
    byId("audit-wrap").hidden = list !== "history";
    byId("alarm-filters").hidden = list === "history";
    this.render();
  }

  /** The alarms of a list, filtered as the operator set the filters, in the table's order.
   * @param {ListName} [list] */
  visible(list = this.list) {
    const watched = this.opts.watched();
    const scoped = this.scopeEl.checked;
    const prio = this.priorityEl.value;
    const state = this.stateEl.value;
    const text = this.textEl.value.trim().toLowerCase();
    const rows = [...this.alarms.values()].filter((a) => {
      if (a.state === "normal") return false;
      if ((list === "shelved") !== (a.state === "shelved")) return false;
      if (scoped && !watched.has(a.run_id)) return false;
      if (prio && a.priority !== prio) return false;
      if (state && a.state !== state) return false;
      if (text) {
        const hay = `${a.message} ${alarmWhat(a)} ${this.opts.runLabel(a.run_id)} ${alarmState(a.state).text}`.toLowerCase();
        if (!hay.includes(text)) return false;
      }
      return true;
    });
    return this._sorted(rows);
  }

  /** @param {AlarmOut[]} rows */
  _sorted(rows) {
    if (!this.sort) return sortAlarms(rows);
    const { key, dir } = this.sort;
    /** @type {Record<SortKey, (a: AlarmOut) => number | string>} */
    const value = {
      priority: (a) => priority(a.priority).rank, state: (a) => alarmState(a.state).rank,
      time: (a) => a.updated_at || a.created_at, run: (a) => a.run_id, cycle: (a) => a.raised_cycle,
      source: (a) => alarmWhat(a), message: (a) => a.message,
    };
    const f = value[key];
    return sortAlarms(rows).sort((a, b) => {
      const x = f(a), y = f(b);
      return (x < y ? -1 : x > y ? 1 : 0) * dir;
    });
  }

  render() {
    const active = document.activeElement;
    const focusKey = active instanceof HTMLElement && this.rowsEl.contains(active) ? active.dataset.focusKey : null;
    this._renderHead();
    const list = this.list === "history" ? [] : this.visible();
    const rows = list.map((a) => this._row(a));
    if (!rows.length) {
      rows.push(el("tr", { class: "empty-row" }, el("td", { colspan: COLUMNS.length, class: "empty",
        text: this.list === "shelved" ? "no shelved alarms" : "no active alarms" })));
    }
    this.rowsEl.replaceChildren(...rows);
    const open = list.filter(needsAck).length;
    this.countEl.textContent = this.list === "history" ? "" : `${list.length} shown, ${open} unacknowledged`;
    this.countEl.dataset.unacked = String(open);
    this.ackVisibleEl.disabled = !open;
    this.ackVisibleEl.textContent = open ? `Acknowledge visible (${open})` : "Acknowledge visible";
    const counts = { active: this.visible("active").length, shelved: this.visible("shelved").length };
    for (const [k, v] of Object.entries(counts)) {
      const c = document.querySelector(`[data-count="${k}"]`);
      if (c) c.textContent = `(${v})`;
    }
    if (focusKey) {
      const again = /** @type {HTMLElement | null} */ (this.rowsEl.querySelector(`[data-focus-key="${focusKey}"]`));
      if (again) again.focus();
    }
    this._renderAudit();
    this._renderBanner();
  }

  _renderHead() {
    const cells = COLUMNS.map(([key, label]) => {
      if (!key) return el("th", { scope: "col" }, el("span", { class: label === "Actions" ? "" : "sr-only", text: label }));
      const sorted = this.sort && this.sort.key === key ? this.sort.dir : 0;
      const th = el("th", { scope: "col", "aria-sort": sorted === 1 ? "ascending" : sorted === -1 ? "descending" : "none" },
        el("button", { type: "button", dataset: { sort: key, testid: `sort-${key}` }, text: `${label}${sorted === 1 ? " ▲" : sorted === -1 ? " ▼" : ""}` }));
      return th;
    });
    this.headEl.replaceChildren(...cells);
  }

  /** @param {MouseEvent} ev */
  _onHeadClick(ev) {
    const btn = /** @type {HTMLElement} */ (ev.target).closest("button[data-sort]");
    if (!btn) return;
    const key = /** @type {SortKey} */ (/** @type {HTMLElement} */ (btn).dataset.sort);
    if (!this.sort || this.sort.key !== key) this.sort = { key, dir: 1 };
    else if (this.sort.dir === 1) this.sort = { key, dir: -1 };
    else this.sort = null; // a third click: back to the operator's order
    this.render();
    const again = /** @type {HTMLElement | null} */ (this.headEl.querySelector(`[data-sort="${key}"]`));
    if (again) again.focus();
  }

  /** @param {AlarmOut} a */
  _row(a) {
    const st = alarmState(a.state);
    const marker = st.needs_ack
      ? el("span", { class: "unack-marker", role: "img", "aria-label": "not acknowledged", title: "not acknowledged",
        dataset: { testid: "unack-marker" } }, el("span", { class: "blink", "aria-hidden": "true" }, icon("bell")),
      el("span", { class: "static-marker", "aria-hidden": "true", text: "!" }))
      : el("span", { class: "ack-marker", role: "img", "aria-label": st.text, title: st.text },
        icon(a.state === "shelved" ? "shelve" : a.state === "suppressed" ? "idle" : "check"));
    const who = a.acked_by ? el("div", { class: "acked",
      text: `acknowledged by ${a.acked_by}${a.acked_at ? ` at ${clock(a.acked_at)}` : ""}${a.ack_comment ? `: ${a.ack_comment}` : ""}` })
      : null;
    const shelvedUntil = a.state === "shelved" && a.shelved_until
      ? el("div", { class: "acked", text: `shelved until ${clock(a.shelved_until)}` }) : null;
    const values = /** @type {Record<string, unknown>} */ (a.values || {});
    const times = Number(values.activations || 1);
    const chatter = values.chattering ? el("div", { class: "acked", text: "chattering: held until it stays clear" }) : null;
    const actions = el("td", { class: "actions" });
    const button = (/** @type {string} */ action, /** @type {string} */ label) => el("button", {
      type: "button", class: `small ${action}`, dataset: { action, alarmId: String(a.id), focusKey: `${action}-${a.id}`,
        testid: `alarm-${action}` }, "aria-label": `${label} alarm ${a.id}: ${a.message}`, text: label });
    for (const action of st.actions) actions.append(button(action, action[0].toUpperCase() + action.slice(1)));
    const cycle = a.cleared_cycle ? `${a.raised_cycle}–${a.cleared_cycle}` : `${a.raised_cycle}`;
    return el("tr", {
      class: `alarm prio-row-${a.priority} state-${a.state}${st.needs_ack ? " unacked" : ""}`,
      dataset: { testid: "alarm-row", alarmId: String(a.id), runId: String(a.run_id), kind: a.kind,
        priority: a.priority, state: a.state },
    },
    el("td", { class: "marker" }, marker),
    el("td", {}, priorityBadge(a.priority)),
    el("td", { class: "state", dataset: { testid: "alarm-state" }, text: st.text }),
    el("td", { class: "time", dataset: { testid: "alarm-time" }, title: a.updated_at, text: clock(a.updated_at) }),
    el("td", { text: this.opts.runLabel(a.run_id) }),
    el("td", { class: "cyc", dataset: { testid: "alarm-cycle" }, text: cycle }),
    el("td", { dataset: { testid: "alarm-what" }, text: alarmWhat(a) }),
    el("td", { class: "message" }, el("div", { text: `${a.message}${times > 1 ? ` (${times}× raised)` : ""}` }),
      who, shelvedUntil, chatter),
    actions);
  }

  _renderAudit() {
    if (this.list !== "history") return;
    const watched = this.opts.watched();
    const scoped = this.scopeEl.checked;
    const entries = [...this.audit.values()].filter((e) => !scoped || watched.has(e.run_id))
      .sort((a, b) => b.id - a.id).slice(0, MAX_AUDIT_ROWS);
    const rows = entries.map((e) => el("tr", {
      dataset: { testid: "audit-row", auditId: String(e.id), alarmId: String(e.alarm_id), action: e.action,
        toState: e.to_state },
    },
    el("td", { class: "time", title: e.at, text: clock(e.at) }),
    el("td", { text: e.role === "system" ? "the service" : `${e.actor} (${e.role})` }),
    el("td", { text: alarmAction(e.action) }),
    el("td", { text: `#${e.alarm_id}` }),
    el("td", { text: this.opts.runLabel(e.run_id) }),
    el("td", { text: `${e.from_state ? alarmState(e.from_state).text : "—"} → ${alarmState(e.to_state).text}` }),
    el("td", { class: "message", text: e.comment || "" })));
    if (!rows.length) rows.push(el("tr", {}, el("td", { colspan: 7, class: "empty", text: "no entries" })));
    this.auditEl.replaceChildren(...rows);
  }

  /** The banner: the most urgent unacknowledged alarm of every run, and counts per priority. */
  _renderBanner() {
    const all = [...this.alarms.values()].filter((a) => a.state !== "normal" && a.state !== "shelved");
    const unacked = sortAlarms(all.filter(needsAck));
    const top = unacked[0] || sortAlarms(all)[0];
    if (!top) {
      this.bannerTop.className = "banner-top none";
      this.bannerTop.replaceChildren(icon("check"), el("span", { class: "text", text: "No active alarms" }));
      this.bannerTop.dataset.alarmId = "";
    } else {
      const st = alarmState(top.state);
      this.bannerTop.className = `banner-top${st.needs_ack ? " unacked" : ""}`;
      this.bannerTop.dataset.alarmId = String(top.id);
      this.bannerTop.dataset.priority = top.priority;
      const text = el("span", { class: "text", dataset: { testid: "banner-text" },
        text: `${this.opts.runLabel(top.run_id)} · cycle ${top.raised_cycle} · ${clock(top.updated_at)} — ${top.message} (${st.text.toLowerCase()})` });
      const buttons = [];
      if (st.needs_ack) {
        buttons.push(el("button", { type: "button", class: "small", dataset: { action: "acknowledge", alarmId: String(top.id),
          testid: "banner-ack" }, "aria-label": `Acknowledge alarm ${top.id}: ${top.message}` }, "Acknowledge"));
      }
      buttons.push(el("button", { type: "button", class: "small", dataset: { action: "show", testid: "banner-show" } },
        icon("bell"), "Alarms"));
      this.bannerTop.replaceChildren(priorityBadge(top.priority), text, ...buttons);
    }
    const counts = consts().priorities.slice().sort((a, b) => a.rank - b.rank).map((p) => {
      const n = unacked.filter((a) => a.priority === p.value).length;
      const active = all.filter((a) => a.priority === p.value).length;
      return el("span", { class: `cnt${n ? "" : " zero"}`, dataset: { testid: `count-${p.value}`, unacked: String(n) },
        title: `${p.text}: ${n} not acknowledged, ${active} active in all`, "aria-label": `${p.text}: ${n} not acknowledged of ${active}` },
      shapeIcon(p.shape, `shape prio-${p.value}`), `${p.label} ${n}/${active}`);
    });
    const shelved = [...this.alarms.values()].filter((a) => a.state === "shelved").length;
    counts.push(el("span", { class: `cnt${shelved ? "" : " zero"}`, dataset: { testid: "count-shelved" }, title: "shelved" },
      icon("shelve"), `shelved ${shelved}`));
    this.bannerCounts.replaceChildren(...counts);
    const tabCount = document.getElementById("tab-alarm-count");
    if (tabCount) tabCount.textContent = unacked.length ? `(${unacked.length} unack.)` : `(${all.length})`;
  }

  // ---- dialog ------------------------------------------------------------------------------

  /** @param {MouseEvent} ev */
  _onRowClick(ev) {
    const btn = /** @type {HTMLElement} */ (ev.target).closest("button[data-action]");
    if (!btn) return;
    const b = /** @type {HTMLElement} */ (btn);
    const alarm = this.alarms.get(Number(b.dataset.alarmId));
    if (alarm) this.openDialog(/** @type {string} */ (b.dataset.action), alarm, b.dataset.focusKey);
  }

  _initDialog() {
    const d = this.dialog;
    this.dOperator = /** @type {HTMLInputElement} */ (byId("dialog-operator"));
    this.dComment = /** @type {HTMLTextAreaElement} */ (byId("dialog-comment"));
    this.dCommentLabel = byId("dialog-comment-label");
    this.dMinutesRow = byId("dialog-minutes-row");
    this.dMinutes = /** @type {HTMLInputElement} */ (byId("dialog-minutes"));
    this.dError = byId("dialog-error");
    this.dTitle = byId("dialog-title");
    this.dAlarm = byId("dialog-alarm");
    this.dConfirm = /** @type {HTMLButtonElement} */ (byId("dialog-confirm"));
    /** @type {string} */
    this.dialogAction = "acknowledge";
    /** @type {AlarmOut | null} */
    this.dialogAlarm = null;
    /** @type {number[]} */
    this.dialogIds = [];
    /** @type {string | undefined} */
    this.dialogFocusKey = undefined;
    byId("dialog-cancel").addEventListener("click", () => d.close("cancel"));
    this.form.addEventListener("submit", (ev) => {
      ev.preventDefault();
      this._confirm();
    });
    d.addEventListener("close", () => {
      // Focus goes back to the button that opened the dialog (or its row after a re-render).
      const key = this.dialogFocusKey;
      const again = /** @type {HTMLElement | null} */ (key ? document.querySelector(`[data-focus-key="${key}"], #${key}, [data-testid="${key}"]`) : null);
      if (again) again.focus();
      this.dialogAlarm = null;
    });
  }

  /**
   * @param {string} action  acknowledge | shelve | unshelve
   * @param {AlarmOut | null} alarm  null: every unacknowledged alarm the table shows
   * @param {string} [focusKey]
   */
  openDialog(action, alarm, focusKey) {
    this.dialogAction = action;
    this.dialogAlarm = alarm;
    this.dialogFocusKey = focusKey;
    this.dialogIds = alarm ? [alarm.id] : this.visible().filter(needsAck).map((a) => a.id);
    const words = { acknowledge: "Acknowledge", shelve: "Shelve", unshelve: "Unshelve" }[action] || action;
    if (alarm) {
      this.dTitle.textContent = `${words} alarm #${alarm.id}`;
      this.dAlarm.textContent = `${priority(alarm.priority).label} · ${this.opts.runLabel(alarm.run_id)} · `
        + `cycle ${alarm.raised_cycle}: ${alarm.message}`;
    } else {
      this.dTitle.textContent = `Acknowledge ${this.dialogIds.length} visible alarm${this.dialogIds.length === 1 ? "" : "s"}`;
      this.dAlarm.textContent = "Every unacknowledged alarm the table shows with its filters.";
    }
    this.dConfirm.textContent = words;
    this.dMinutesRow.hidden = action !== "shelve";
    const required = action === "shelve";
    this.dCommentLabel.textContent = required ? "Reason (required)" : "Comment (optional)";
    this.dComment.required = required;
    this.dOperator.value = this.dOperator.value || localStorage.getItem(NAME_KEY) || "";
    this.dComment.value = "";
    this.dOperator.removeAttribute("aria-invalid");
    this.dComment.removeAttribute("aria-invalid");
    showError(this.dError, null);
    this.dialog.showModal();
    (this.dOperator.value ? this.dComment : this.dOperator).focus();
  }

  async _confirm() {
    const action = this.dialogAction;
    const operator = this.dOperator.value.trim();
    const comment = this.dComment.value.trim();
    const missing = [];
    if (!operator) missing.push("operator name: enter your name");
    if (!comment && action === "shelve") missing.push("reason: say why it is shelved (required)");
    let minutes = 0;
    if (action === "shelve") {
      minutes = Number(this.dMinutes.value);
      if (!this.dMinutes.value || !(minutes > 0)) missing.push("minutes: a positive number of minutes");
    }
    this.dOperator.setAttribute("aria-invalid", String(!operator));
    this.dComment.setAttribute("aria-invalid", String(!comment && action === "shelve"));
    if (missing.length) {
      showError(this.dError, { message: missing.join("; ") }, "Missing");
      (operator ? this.dComment : this.dOperator).focus();
      return;
    }
    /** @type {Record<string, unknown>} */
    const body = { operator };
    if (comment) body.comment = comment;
    if (action === "shelve") body.minutes = minutes;
    this.dConfirm.disabled = true;
    try {
      if (this.dialogAlarm) {
        this.upsert(await api("POST", `/api/alarms/${this.dialogAlarm.id}/${action}`, body));
      } else {
        for (const a of await api("POST", "/api/alarms/acknowledge", { ...body, ids: this.dialogIds })) this.upsert(a);
      }
      localStorage.setItem(NAME_KEY, operator);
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
    const shown = this.list === "history" ? [] : this.visible();
    return {
      connection: this.stream ? this.stream.state : "idle",
      lastSeq: this.stream ? this.stream.lastSeq : null,
      list: this.list,
      shown: shown.length,
      unacknowledged: shown.filter(needsAck).length,
      audit: this.audit.size,
      banner: this.bannerTop.dataset.alarmId ? Number(this.bannerTop.dataset.alarmId) : null,
    };
  }
}
