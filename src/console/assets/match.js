// The match playground: facts as rows or as the JSON a robot sends, `POST /v1/match`
// with `explain`, and each match's truth table and the near misses.

import { api, link } from "./app.js";
import { h, put, table, errorBox, describe } from "./ui.js";

const KEYS = ["object", "actor", "location"];

export async function show(view) {
  const rows = h("tbody", {});
  let next = 0;
  const addRow = (fact = {}) => {
    const n = ++next;
    const cells = KEYS.map((key) => {
      let value = fact[key] ?? "";
      if (Array.isArray(value)) value = value.join(" | ");
      return h("input", { type: "text", value, "aria-label": `Fact ${n} ${key}`, "data-key": key });
    });
    const tr = h("tr", {}, cells.map((c) => h("td", {}, c)),
      h("td", {}, h("button", { type: "button", class: "secondary", "aria-label": `Remove fact ${n}`,
        onclick: () => tr.remove() }, "Remove")));
    rows.append(tr);
  };
  const readRows = () => [...rows.children].map((tr) => {
    const fact = {};
    for (const input of tr.querySelectorAll("input")) {
      const value = input.value.trim();
      if (!value) continue;
      const key = input.dataset.key;
      fact[key] = key === "location" && value.includes("|")
        ? value.split("|").map((v) => v.trim()).filter(Boolean) : value;
    }
    return fact;
  }).filter((f) => Object.keys(f).length);

  const json = h("textarea", { id: "facts-json", spellcheck: "false",
    placeholder: '{"facts": [{"object": "Large rock", "location": "Top of rock pile"}]}' });
  const jsonSlot = h("div", { "aria-live": "polite" });
  const limit = h("input", { id: "match-limit", type: "number", min: 1, max: 500, value: 20 });
  const results = h("div", { id: "match-results", "aria-live": "polite" });

  const useJson = () => {
    let parsed;
    try {
      parsed = JSON.parse(json.value);
    } catch (err) {
      put(jsonSlot, errorBox(`Not JSON: ${err.message}`));
      return false;
    }
    const facts = Array.isArray(parsed) ? parsed : parsed.facts;
    if (!Array.isArray(facts)) {
      put(jsonSlot, errorBox("Expected a list of facts or an object with \"facts\"."));
      return false;
    }
    rows.replaceChildren();
    facts.forEach((f) => addRow(f));
    if (!Array.isArray(parsed) && parsed.limit) limit.value = parsed.limit;
    jsonSlot.replaceChildren();
    return true;
  };

  const form = h("form", { "aria-label": "Match facts" },
    h("div", { class: "scroll" }, h("table", {},
      h("caption", { class: "note" }, "Facts (a location may list alternatives separated by |)"),
      h("thead", {}, h("tr", {}, KEYS.map((k) => h("th", { scope: "col" }, k)), h("th", { scope: "col" }, "remove"))),
      rows)),
    h("div", { class: "row" },
      h("button", { type: "button", class: "secondary", onclick: () => addRow() }, "Add fact"),
      h("label", { for: "match-limit" }, "Limit", limit),
      h("button", { type: "submit" }, "Match")));
  form.addEventListener("submit", async (event) => {
    event.preventDefault();
    const body = { facts: readRows(), limit: Number(limit.value) || 20, explain: true, include: ["cp"] };
    put(results, h("p", { class: "note" }, "Matching…"));
    try {
      const answer = await api("POST", "/v1/match", { body });
      drawResults(results, answer, body.facts);
    } catch (err) {
      put(results, errorBox(err));
    }
  });

  put(view,
    h("h1", {}, "Match playground"),
    h("p", { class: "note" }, "Which active CPs hold for these facts, best first, as a robot's tick would see it."),
    form,
    h("details", {},
      h("summary", {}, "Paste facts as JSON"),
      h("label", { for: "facts-json" }, "Facts JSON", json),
      h("p", {}, h("button", { type: "button", class: "secondary", onclick: useJson }, "Use this JSON")),
      jsonSlot),
    results);
  addRow({ object: "Large rock", location: "Top of rock pile" });
}

function truth(conditions, facts) {
  return table(null, ["condition", "holds", "fact that satisfied it"], conditions.map((c) => [
    describe(c.condition),
    c.fact === null || c.fact === undefined
      ? h("span", { class: "fails" }, "no") : h("span", { class: "holds" }, "yes"),
    c.fact === null || c.fact === undefined ? "—" : `#${c.fact + 1}: ${describe(facts[c.fact])}`,
  ]));
}

function drawResults(el, answer, facts) {
  const matches = answer.matches || [];
  const misses = answer.near_misses || [];
  put(el,
    h("h2", { id: "match-total" }, `${answer.total} CP${answer.total === 1 ? "" : "s"} hold`,
      matches.length < answer.total ? ` (${matches.length} shown)` : ""),
    (answer.unknown || []).length
      ? h("p", { class: "note", id: "match-unknown" }, "No active CP uses these terms, so they can never match: ",
        answer.unknown.map((u) => `${u.key} "${u.value}"`).join(", "))
      : null,
    matches.map((m, i) => h("div", { class: "match" },
      h("h3", {}, `${i + 1}. `, link(`/console/cps/${m.id}`, m.name),
        m.cp_num != null ? ` (CP ${m.cp_num})` : ""),
      h("p", { class: "note" }, `score ${m.score}`, m.source ? ` · ${m.source}` : "",
        ` · end conditions ${m.end_conditions_hold ? "hold" : "do not hold"}`,
        m.cp && m.cp.outcome ? ` · ${m.cp.outcome.success ? "success" : "no success"}` : ""),
      m.conditions ? truth(m.conditions, facts) : null)),
    h("h2", {}, `Near misses (${misses.length})`),
    misses.length
      ? misses.map((m) => h("div", { class: "match" },
        h("h3", {}, link(`/console/cps/${m.cp_id}`, m.name)),
        truth(m.conditions, facts)))
      : h("p", { class: "note" }, "None."));
}
