// @ts-check
// Inline SVG icons and priority shapes: drawn, so they never depend on the fonts installed.

const NS = "http://www.w3.org/2000/svg";

/** The path (24×24 box) of each icon. */
const PATHS = {
  play: "M7 4.5v15l13-7.5z",
  pause: "M6 4h4.5v16H6zM13.5 4H18v16h-4.5z",
  step: "M5 4.5v15l10-7.5zM16.5 4.5H20v15h-3.5z",
  stop: "M5 5h14v14H5z",
  shelve: "M3 5h18v4H3zM5 10h14v9H5zM9 13h6v2H9z",
  check: "M4 12.5l5 5L20 6.5l-1.8-1.8L9 13.9l-3.2-3.2z",
  cross: "M6.2 4.8L12 10.6l5.8-5.8 1.4 1.4-5.8 5.8 5.8 5.8-1.4 1.4-5.8-5.8-5.8 5.8-1.4-1.4 5.8-5.8-5.8-5.8z",
  live: "M12 6a6 6 0 1 0 0 12a6 6 0 1 0 0-12z",
  idle: "M12 5a7 7 0 1 0 0 14a7 7 0 1 0 0-14zm0 2.2a4.8 4.8 0 1 1 0 9.6a4.8 4.8 0 1 1 0-9.6z",
  reconnect: "M12 4a8 8 0 0 1 7.7 6h-2.1A6 6 0 0 0 6.3 9.5L9 12H3V6l1.9 1.9A8 8 0 0 1 12 4zm-7.7 10h2.1a6 6 0 0 0 11.3.5L15 12h6v6l-1.9-1.9A8 8 0 0 1 4.3 14z",
  warning: "M12 2.5L1.5 21h21zM11 9h2v6h-2zm0 8h2v2h-2z",
  bell: "M12 22a2.4 2.4 0 0 0 2.4-2.4H9.6A2.4 2.4 0 0 0 12 22zm7-5.5V11a7 7 0 0 0-5.5-6.8V3h-3v1.2A7 7 0 0 0 5 11v5.5L3 18.5v1h18v-1z",
  download: "M11 3h2v10l3.5-3.5 1.4 1.4L12 16.8 6.1 10.9l1.4-1.4L11 13zM4 19h16v2H4z",
  clock: "M12 3a9 9 0 1 0 0 18a9 9 0 1 0 0-18zm0 2a7 7 0 1 1 0 14a7 7 0 1 1 0-14zm-1 2v6l5 3 1-1.6-4-2.4V7z",
};

/** The badge shape of each priority (priority is never told by colour alone). */
const SHAPES = {
  diamond: "M12 1.5L22.5 12 12 22.5 1.5 12z",
  triangle: "M12 2L23 21H1z",
  square: "M3 3h18v18H3z",
  circle: "M12 2a10 10 0 1 0 0 20a10 10 0 1 0 0-20z",
};

/**
 * An inline SVG icon, hidden from assistive technology (its text is beside it).
 * @param {keyof typeof PATHS} name
 * @param {string} [cls]
 * @returns {SVGSVGElement}
 */
export function icon(name, cls = "icon") {
  return svg(PATHS[name], cls);
}

/**
 * The shape of a priority badge, filled with the current colour.
 * @param {string} shape  diamond | triangle | square | circle
 * @param {string} [cls]
 */
export function shapeIcon(shape, cls = "shape") {
  return svg(SHAPES[/** @type {keyof typeof SHAPES} */ (shape)] || SHAPES.circle, cls);
}

/** @param {string} d @param {string} cls */
function svg(d, cls) {
  const el = document.createElementNS(NS, "svg");
  el.setAttribute("viewBox", "0 0 24 24");
  el.setAttribute("class", cls);
  el.setAttribute("aria-hidden", "true");
  el.setAttribute("focusable", "false");
  const path = document.createElementNS(NS, "path");
  path.setAttribute("d", d);
  el.append(path);
  return el;
}
