// The audit log: filter by CP (target) and action as the API does, paged by its cursor;
// an edit shows its before and after side by side.

import { api, go, link } from "./app.js";
import { h, put, errorBox, when } from "./ui.js";

export async function show(view, _params, query) {
  const target = h("input", { id: "audit-target", type: "text", size: 38, value: query.get("target") || "" });
  const action = h("input", { id: "audit-action", type: "text", size: 14, value: query.get("action") || "",
    placeholder: "cp.update" });
  const form = h("form", { class: "inline", role: "search", "aria-label": "Filter the audit log" },
    h("label", { for: "audit-target" }, "CP or target id", target),
    h("label", { for: "audit-action" }, "Action", action),
    h("button", { type: "submit" }, "Apply filters"));
  form.addEventListener("submit", (event) => {
    event.preventDefault();
    const next = new URLSearchParams();
    if (target.value.trim()) next.set("target", target.value.trim());
    if (action.value.trim()) next.set("action", action.value.trim());
    go(`/console/audit${next.size ? "?" + next : ""}`);
  });
  const results = h("div", { id: "audit-results" });
  put(view, h("h1", {}, "Audit log"), form, results);

  const cursors = [null];
  const load = async (index) => {
    const params = new URLSearchParams();
    for (const name of ["target", "action"]) if (query.get(name)) params.set(name, query.get(name));
    params.set("limit", "50");
    if (cursors[index]) params.set("cursor", cursors[index]);
    let page;
    try {
      page = await api("GET", `/v1/audit?${params}`);
    } catch (err) {
      put(results, errorBox(err));
      return;
    }
    cursors[index + 1] = page.next_cursor;
    put(results,
      h("div", { class: "scroll" }, h("table", {},
        h("thead", {}, h("tr", {}, ["when", "who", "action", "target", "versions", "detail"].map((n) =>
          h("th", { scope: "col" }, n)))),
        h("tbody", {}, page.items.map((e) => h("tr", {},
          h("td", {}, when(e.at)), h("td", {}, `${e.actor} (${e.role})`), h("td", {}, e.action),
          h("td", {}, e.action.startsWith("cp.") && e.action !== "cp.delete"
            ? link(`/console/cps/${e.target}`, e.target.slice(0, 8)) : e.target.slice(0, 12)),
          h("td", {}, `${e.before_version ?? "—"} → ${e.after_version ?? "—"}`),
          h("td", {}, detail(e.detail))))))),
      h("div", { class: "row" },
        h("button", { type: "button", class: "secondary", disabled: index === 0, onclick: () => load(index - 1) },
          "Previous page"),
        h("button", { type: "button", class: "secondary", disabled: !page.next_cursor, onclick: () => load(index + 1) },
          "Next page")));
  };
  await load(0);
}

function detail(d) {
  if (!d || (typeof d === "object" && !Object.keys(d).length)) return "";
  if (d.before !== undefined || d.after !== undefined) {
    return h("div", { class: "side" },
      h("div", {}, h("strong", {}, "before"), h("pre", {}, JSON.stringify(d.before, null, 1))),
      h("div", {}, h("strong", {}, "after"), h("pre", {}, JSON.stringify(d.after, null, 1))));
  }
  return h("pre", { class: "json" }, JSON.stringify(d, null, 1));
}
