// DOM helpers. Every piece of data becomes a text node or an attribute value set
// through the DOM: nothing here parses HTML, so stored text can never run.

const SVG_NS = "http://www.w3.org/2000/svg";

function fill(el, attrs, children) {
  for (const [name, value] of Object.entries(attrs || {})) {
    if (value === undefined || value === null || value === false) continue;
    if (name.startsWith("on") && typeof value === "function") {
      el.addEventListener(name.slice(2), value);
    } else if (name === "class") {
      el.setAttribute("class", value);
    } else if (name in el && !(el instanceof SVGElement) && typeof value !== "string") {
      el[name] = value;
    } else {
      el.setAttribute(name, value === true ? "" : String(value));
    }
  }
  for (const child of children.flat(Infinity)) {
    if (child === undefined || child === null || child === false) continue;
    el.append(child instanceof Node ? child : document.createTextNode(String(child)));
  }
  return el;
}

/** `h("button", {onclick}, "Save")`: an HTML element; strings become text. */
export function h(tag, attrs, ...children) {
  return fill(document.createElement(tag), attrs, children);
}

/** An SVG element. */
export function s(tag, attrs, ...children) {
  return fill(document.createElementNS(SVG_NS, tag), attrs, children);
}

/** Replaces an element's children. */
export function put(el, ...children) {
  el.replaceChildren();
  return fill(el, {}, children);
}

/** A table with header cells; `rows` are arrays of cells (strings or nodes). */
export function table(caption, headers, rows, numeric = []) {
  return h("div", { class: "scroll" },
    h("table", {},
      caption ? h("caption", { class: "note" }, caption) : null,
      h("thead", {}, h("tr", {}, headers.map((name, i) =>
        h("th", { scope: "col", class: numeric.includes(i) ? "num" : null }, name)))),
      h("tbody", {}, rows.map((cells) => h("tr", {}, cells.map((cell, i) =>
        h("td", { class: numeric.includes(i) ? "num" : null }, cell)))))));
}

/** An error from the API, in its own words, placed next to what caused it. */
export function errorBox(err) {
  const where = err && err.field ? ` (field: ${err.field})` : "";
  const text = err instanceof Error ? err.message : String(err);
  return h("div", { class: "error", role: "alert" }, text + where);
}

/** A container that shows the outcome of an action: `slot.error(e)`, `slot.ok(text)`. */
export function slot() {
  const el = h("div", { "aria-live": "polite" });
  el.error = (e) => put(el, errorBox(e));
  el.ok = (text) => put(el, h("p", { class: "ok", role: "status" }, text));
  el.clear = () => el.replaceChildren();
  return el;
}

export function when(iso) {
  if (!iso) return "—";
  const d = new Date(iso);
  return isNaN(d) ? iso : d.toISOString().replace("T", " ").slice(0, 19) + " UTC";
}

export function pct(x) {
  return x === null || x === undefined ? "—" : `${(x * 100).toFixed(1)}%`;
}

export function num(x, digits = 1) {
  return x === null || x === undefined ? "—" : Number(x).toFixed(digits);
}

/** The text of an action or condition: "Pick up <object> in <location>" filled in. */
export function describe(item) {
  if (!item) return "—";
  const parts = [];
  if (item.action) {
    let text = item.action;
    if (item.object) text = text.replace("<object>", item.object);
    if (item.location) text = text.replace("<location>", item.location);
    parts.push(text);
    if (item.actor) parts.push(`(${item.actor})`);
    return parts.join(" ");
  }
  for (const key of ["actor", "object", "location"]) {
    if (item[key]) parts.push(`${key}: ${item[key]}`);
  }
  return parts.join(", ") || "—";
}
