// The audit log: filter by CP (target), actor, action and time as the API does, paged by
// its cursor; an edit shows its before and after side by side.

import { api, go, link } from "./app.js";
import { h, put, errorBox, when } from "./ui.js";

/** The API's filters; `from` and `to` are RFC 3339 instants. */
const FILTERS = ["target", "actor", "action", "from", "to"];

/** `datetime-local` holds no zone; the console shows UTC everywhere, so these are UTC too. */
const toInstant = (local) => (local ? new Date(`${local}Z`).toISOString() : "");
const toLocal = (iso) => {
  const d = iso ? new Date(iso) : null;
  return d && !isNaN(d) ? d.toISOString().slice(0, 16) : "";
};

export async function show(view, _params, query) {
  const text = (name, size, placeholder) =>
    h("input", { id: `audit-${name}`, type: "text", size, value: query.get(name) || "", placeholder });
  const time = (name) =>
    h("input", { id: `audit-${name}`, type: "datetime-local", value: toLocal(query.get(name)) });
  const controls = {
    target: text("target", 38), actor: text("actor", 14, "key name"), action: text("action", 14, "cp.update"),
    from: time("from"), to: time("to"),
  };
  const form = h("form", { class: "inline", role: "search", "aria-label": "Filter the audit log" },
    h("label", { for: "audit-target" }, "CP or target id", controls.target),
    h("label", { for: "audit-actor" }, "Actor", controls.actor),
    h("label", { for: "audit-action" }, "Action", controls.action),
    h("label", { for: "audit-from" }, "From (UTC)", controls.from),
    h("label", { for: "audit-to" }, "To (UTC)", controls.to),
    h("button", { type: "submit" }, "Apply filters"),
    h("button", { type: "button", class: "secondary", onclick: () => go("/console/audit") }, "Clear"));
  form.addEventListener("submit", (event) => {
    event.preventDefault();
    const next = new URLSearchParams();
    for (const name of FILTERS) {
      const raw = controls[name].value.trim();
      const value = controls[name].type === "datetime-local" ? toInstant(raw) : raw;
      if (value) next.set(name, value);
    }
    go(`/console/audit${next.size ? "?" + next : ""}`);
  });
  const results = h("div", { id: "audit-results" });
  put(view, h("h1", {}, "Audit log"), form, results);

  const cursors = [null];
  const load = async (index) => {
    const params = new URLSearchParams();
    for (const name of FILTERS) if (query.get(name)) params.set(name, query.get(name));
    params.set("limit", "50");
    if (cursors[index]) params.set("cursor", cursors[index]);
    let page;
    try {
      page = await api("GET", `/v1/audit?${params}`);
    } catch (err) {
      // Next to the filter it names, in the API's words.
      put(results, errorBox(err));
      return;
    }
    cursors[index + 1] = page.next_cursor;
    put(results,
      page.items.length ? h("div", { class: "scroll" }, h("table", {},
        h("thead", {}, h("tr", {}, ["when", "who", "action", "target", "versions", "detail"].map((n) =>
          h("th", { scope: "col" }, n)))),
        h("tbody", {}, page.items.map((e) => h("tr", {},
          h("td", { class: "when" }, when(e.at)), h("td", {}, `${e.actor} (${e.role})`), h("td", {}, e.action),
          h("td", {}, e.action.startsWith("cp.") && e.action !== "cp.delete"
            ? link(`/console/cps/${e.target}`, e.target.slice(0, 8)) : e.target.slice(0, 12)),
          h("td", {}, `${e.before_version ?? "—"} → ${e.after_version ?? "—"}`),
          h("td", {}, detail(e.detail)))))))
        : h("p", { class: "note" }, "No audit entry matches these filters."),
      h("div", { class: "row" },
        h("button", { type: "button", class: "secondary", disabled: index === 0, onclick: () => load(index - 1) },
          "Previous page"),
        h("span", { class: "note" }, `Page ${index + 1}, ${page.items.length} shown`),
        h("button", { type: "button", class: "secondary", disabled: !page.next_cursor, onclick: () => load(index + 1) },
          "Next page")));
  };
  await load(0);
}

/** An edit's changed fields as field | before | after rows; other details as JSON. */
export function detail(d) {
  if (!d || (typeof d === "object" && !Object.keys(d).length)) return "";
  if (d.before && d.after && typeof d.before === "object" && typeof d.after === "object") {
    const fields = [...new Set([...Object.keys(d.before), ...Object.keys(d.after)])];
    const shown = (v) => (v === undefined || v === null ? "—" : typeof v === "string" ? v : JSON.stringify(v, null, 1));
    return h("table", { class: "side" },
      h("thead", {}, h("tr", {}, ["field", "before", "after"].map((n) => h("th", { scope: "col" }, n)))),
      h("tbody", {}, fields.map((f) => h("tr", {},
        h("th", { scope: "row" }, f), h("td", {}, h("pre", {}, shown(d.before[f]))),
        h("td", {}, h("pre", {}, shown(d.after[f])))))));
  }
  return h("pre", { class: "json" }, JSON.stringify(d, null, 1));
}
