// The CP list: filters, the count of matches, and cursor paging as the API gives it.

import { api, link, go } from "./app.js";
import { h, put, table, errorBox } from "./ui.js";

const FILTERS = ["status", "participant", "round", "q"];

export async function show(view, _params, query) {
  const field = (name, label, control) => {
    control.id = `filter-${name}`;
    control.name = name;
    control.value = query.get(name) || "";
    return h("label", { for: control.id }, label, control);
  };
  const status = h("select", {},
    h("option", { value: "" }, "any"),
    h("option", { value: "active" }, "active"),
    h("option", { value: "disabled" }, "disabled"));
  const controls = {
    status,
    participant: h("input", { type: "text", size: 8 }),
    round: h("input", { type: "number", min: 1, size: 4 }),
    q: h("input", { type: "search", size: 18 }),
  };
  const size = h("select", { id: "page-size" },
    ["50", "100", "500"].map((n) => h("option", { value: n }, n)));
  size.value = query.get("limit") || "500";
  const form = h("form", { class: "inline", role: "search", "aria-label": "Filter CPs" },
    field("status", "Status", controls.status),
    field("participant", "Participant", controls.participant),
    field("round", "Round", controls.round),
    field("q", "Search text", controls.q),
    h("label", { for: "page-size" }, "Per page", size),
    h("button", { type: "submit" }, "Apply filters"),
    h("button", { type: "button", class: "secondary", onclick: () => go("/console/cps") }, "Clear"));
  form.addEventListener("submit", (event) => {
    event.preventDefault();
    const next = new URLSearchParams();
    for (const name of FILTERS) {
      const value = controls[name].value.trim();
      if (value) next.set(name, value);
    }
    if (size.value !== "500") next.set("limit", size.value);
    go(`/console/cps${next.size ? "?" + next : ""}`);
  });

  const count = h("p", { id: "cp-count", role: "status", "aria-live": "polite" }, "Counting…");
  const results = h("div", { id: "cp-results" });
  put(view, h("h1", {}, "Collaboration patterns"), form, count, results);

  const filter = new URLSearchParams();
  for (const name of FILTERS) if (query.get(name)) filter.set(name, query.get(name));
  api("GET", `/v1/cps/count?${filter}`)
    .then(({ count: n }) => put(count, `${n} CP${n === 1 ? "" : "s"} match.`))
    .catch((err) => put(count, errorBox(err)));

  // Pages already seen, so "Previous page" can go back along the API's forward cursor.
  const cursors = [null];
  const loadPage = async (index) => {
    const params = new URLSearchParams(filter);
    params.set("limit", size.value);
    if (cursors[index]) params.set("cursor", cursors[index]);
    let page;
    try {
      page = await api("GET", `/v1/cps?${params}`);
    } catch (err) {
      put(results, errorBox(err));
      return;
    }
    cursors[index + 1] = page.next_cursor;
    const rows = page.items.map((cp) => [
      String(cp.cp_num ?? "—"),
      link(`/console/cps/${cp.id}`, cp.name),
      cp.participant ?? "—",
      cp.round ?? "—",
      h("span", { class: `status-${cp.status}` }, cp.status),
      cp.outcome ? (cp.outcome.success ? "yes" : "no") : "—",
      String(cp.steps.length),
    ]);
    const pager = h("div", { class: "row" },
      h("button", { type: "button", class: "secondary", disabled: index === 0,
        onclick: () => loadPage(index - 1) }, "Previous page"),
      h("span", { class: "note" }, `Page ${index + 1}, ${page.items.length} shown`),
      h("button", { type: "button", class: "secondary", disabled: !page.next_cursor,
        onclick: () => loadPage(index + 1) }, "Next page"));
    put(results,
      page.items.length
        ? table(null, ["cp_num", "name", "participant", "round", "status", "success", "steps"], rows, [0, 3, 6])
        : h("p", { class: "note" }, "No CP matches these filters."),
      pager);
  };
  await loadPage(0);
}
