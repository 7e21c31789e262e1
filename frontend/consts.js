// @ts-check
// The service's constants (GET /api/console): alarm states and priorities with their words and
// shapes, alarm kinds, which control each run status allows, the algorithms. The page copies none.

import { api } from "./api.js";

/** @typedef {import("./types/api").ConsoleOut} ConsoleOut */

/** @type {ConsoleOut | null} */
let loaded = null;

/** Fetch the constants once (the page cannot work without them). */
export async function loadConsole() {
  loaded = /** @type {ConsoleOut} */ (await api("GET", "/api/console"));
  return loaded;
}

/** @returns {ConsoleOut} */
export function consts() {
  if (!loaded) throw new Error("the console constants are not loaded yet");
  return loaded;
}

/** @param {string} value */
export function priority(value) {
  return consts().priorities.find((p) => p.value === value)
    || { value, text: value, rank: 9, label: value.toUpperCase(), shape: "circle" };
}

/** @param {string} value */
export function alarmState(value) {
  return consts().alarm_states.find((s) => s.value === value)
    || { value, text: value, rank: 9, needs_ack: false, actions: [] };
}

/** @param {string} value */
export function alarmKind(value) {
  const k = consts().alarm_kinds.find((x) => x.value === value);
  return k ? k.text : value;
}

/** @param {string} value */
export function alarmAction(value) {
  const k = consts().alarm_actions.find((x) => x.value === value);
  return k ? k.text : value;
}

/** @param {string} value */
export function runStatus(value) {
  return consts().run_statuses.find((s) => s.value === value) || { value, text: value, actions: [], ended: false };
}

/** @param {string} value */
export function algorithm(value) {
  return consts().algorithms.find((a) => a.value === value) || { value, text: value, uses_belief: true };
}
