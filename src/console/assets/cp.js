// One CP at /console/cps/{id}: its knowledge graph, content, similar CPs, audit history,
// and the operator's actions (edit with If-Match, disable/enable, pin, delete).

import { api, go, isAdmin, link } from "./app.js";
import { h, s, put, table, errorBox, slot, when, describe } from "./ui.js";
import { detail } from "./audit.js";

export async function show(view, [id]) {
  const cp = await api("GET", `/v1/cps/${encodeURIComponent(id)}`);
  const head = h("div", {});
  const content = h("div", {});
  const actions = h("section", { "aria-labelledby": "actions-title" });
  const similar = h("section", { "aria-labelledby": "similar-title" },
    h("h2", { id: "similar-title" }, "Most similar CPs (latest training run)"));
  const audit = h("section", { "aria-labelledby": "history-title" },
    h("h2", { id: "history-title" }, "History"), h("div", { id: "cp-history" }));
  put(view, h("p", {}, link("/console/cps", "← All CPs")), head, content, actions, similar, audit);

  // An action redraws only what it changed (a 10,000-CP store made full reloads slow):
  // the head and the actions always, the graph and content after an edit, and the history.
  const page = {
    pins: api("GET", "/v1/preload").then((preload) => preload.cps || []),
    changed(next, { edited = false } = {}) {
      drawHead(head, next);
      if (edited) drawContent(content, next);
      drawActions(actions, next, page);
      drawAudit(audit.lastChild, next);
    },
  };
  drawHead(head, cp);
  drawContent(content, cp);
  drawActions(actions, cp, page);
  drawSimilar(similar, cp);
  drawAudit(audit.lastChild, cp);
}

function drawHead(head, cp) {
  const title = cp.cp_num != null ? `CP ${cp.cp_num}: ` : "CP: ";
  document.title = `${title}${cp.name} · cpmem console`;
  put(head,
    h("h1", { id: "cp-title" }, title, h("span", { id: "cp-name" }, cp.name)),
    h("p", {},
      "Status: ", h("strong", { id: "cp-status", class: `status-${cp.status}` }, cp.status),
      cp.status_reason ? h("span", { id: "cp-status-reason" }, ` — ${cp.status_reason}`) : null,
      " · version ", h("span", { id: "cp-version" }, String(cp.version)),
      " · updated ", when(cp.updated_at)));
}

function drawContent(el, cp) {
  put(el,
    h("section", { "aria-labelledby": "graph-title" },
      h("h2", { id: "graph-title" }, "Knowledge graph"), graph(cp)),
    details(cp));
}

function details(cp) {
  const conditions = (list) => list.length
    ? table(null, ["object", "location", "actor"],
      list.map((c) => [c.object ?? "—", c.location ?? "—", c.actor ?? "—"]))
    : h("p", { class: "note" }, "None.");
  const o = cp.outcome;
  return h("div", { class: "grid2" },
    h("section", { class: "card", "aria-labelledby": "about-title" },
      h("h2", { id: "about-title" }, "About"),
      h("dl", { class: "facts" },
        h("dt", {}, "cp_num"), h("dd", {}, cp.cp_num ?? "—"),
        h("dt", {}, "participant"), h("dd", {}, cp.participant ?? "—"),
        h("dt", {}, "round"), h("dd", {}, cp.round ?? "—"),
        h("dt", {}, "event time"), h("dd", {}, when(cp.event_time)),
        h("dt", {}, "created"), h("dd", {}, when(cp.created_at)),
        h("dt", {}, "id"), h("dd", {}, h("code", {}, cp.id))),
      h("h3", {}, "Outcome"),
      o ? h("dl", { class: "facts" },
        h("dt", {}, "success"), h("dd", {}, o.success ? "yes" : "no"),
        h("dt", {}, "time elapsed"), h("dd", {}, o.time_elapsed),
        h("dt", {}, "remaining rocks"), h("dd", {}, o.remaining_rocks),
        h("dt", {}, "victim harm"), h("dd", {}, o.victim_harm),
        h("dt", {}, "ticks lasted"), h("dd", {}, o.ticks_lasted))
        : h("p", { class: "note" }, "No outcome recorded.")),
    h("section", { class: "card", "aria-labelledby": "content-title" },
      h("h2", { id: "content-title" }, "Content"),
      h("h3", {}, "Situation"), conditions(cp.situation),
      h("h3", {}, "Steps"),
      table(null, ["#", "human", "robot"], cp.steps.map((step, k) =>
        [String(k + 1), describe(step.human), describe(step.robot)]), [0]),
      h("h3", {}, "End conditions"), conditions(cp.end_conditions)));
}

/** The paper's graph of one CP: cp -has_situation-> situation -has_*_action_k-> action. */
function graph(cp) {
  const actions = [];
  cp.steps.forEach((step, k) => {
    if (step.human) actions.push({ kind: "human", label: `has_human_action_${k}`, item: step.human });
  });
  cp.steps.forEach((step, k) => {
    if (step.robot) actions.push({ kind: "robot", label: `has_robot_action_${k}`, item: step.robot });
  });
  const clip = (text, n) => (text.length > n ? text.slice(0, n - 1) + "…" : text);
  const conditions = cp.situation.map((c) =>
    [[c.object, c.actor].filter(Boolean).join(", "), c.location && `in ${c.location}`].filter(Boolean).join(" "));
  const shown = conditions.slice(0, 5);
  if (conditions.length > shown.length) shown.push(`and ${conditions.length - shown.length} more`);
  const rowH = 62;
  const sitH = 30 + 17 * Math.max(1, shown.length);
  const height = Math.max(sitH + 40, actions.length * rowH + 30);
  const width = 960;
  const mid = height / 2;
  // A vertex: a heading and lines of text, with the full text as its tooltip.
  const node = (x, y, w, hgt, cls, heading, lines, full) => s("g", {},
    s("title", {}, `${heading}: ${full}`),
    s("rect", { x, y: y - hgt / 2, width: w, height: hgt, rx: 8, class: cls, "stroke-width": 1.5 }),
    s("text", { x: x + 9, y: y - hgt / 2 + 19, "font-weight": 600 }, heading),
    lines.map((line, i) => s("text", { x: x + 9, y: y - hgt / 2 + 37 + 17 * i }, clip(line, Math.floor(w / 6.4)))));
  const edge = (x1, y1, x2, y2, label) => s("g", {},
    s("path", { d: `M${x1},${y1} C${(x1 + x2) / 2},${y1} ${(x1 + x2) / 2},${y2} ${x2},${y2}`,
      class: "edge", "marker-end": "url(#arrow)" }),
    s("text", { x: x2 - 8, y: y2 - 7, "text-anchor": "end", class: "edge-label" }, label));
  const [cpX, cpW, sitX, sitW, actX, actW] = [8, 110, 230, 260, 660, 292];
  return s("svg", { class: "graph", viewBox: `0 0 ${width} ${height}`, role: "img",
    "aria-labelledby": "graph-desc", id: "cp-graph" },
  s("title", { id: "graph-desc" },
    `Knowledge graph: the cp vertex, its situation and ${actions.length} action vertices`),
  s("defs", {}, s("marker", { id: "arrow", viewBox: "0 0 10 10", refX: 10, refY: 5,
    markerWidth: 7, markerHeight: 7, orient: "auto-start-reverse" },
  s("path", { d: "M0,0 L10,5 L0,10 z", fill: "#8a939e" }))),
  edge(cpX + cpW, mid, sitX, mid, "has_situation"),
  node(cpX, mid, cpW, 48, "n-cp", "cp", [cp.cp_num != null ? `CP ${cp.cp_num}` : cp.name], cp.name),
  node(sitX, mid, sitW, sitH, "n-situation", "situation", shown.length ? shown : ["—"], conditions.join("; ")),
  actions.map((a, i) => {
    const y = (height - actions.length * rowH) / 2 + rowH / 2 + i * rowH;
    const text = describe(a.item);
    return [edge(sitX + sitW, mid, actX, y, a.label),
      node(actX, y, actW, 48, `n-${a.kind}`, `${a.kind}_action`, [text], text)];
  }));
}

function drawActions(section, cp, page) {
  const editSlot = slot();
  const name = h("input", { id: "edit-name", type: "text", value: cp.name, required: true, size: 40 });
  const participant = h("input", { id: "edit-participant", type: "text", value: cp.participant ?? "", size: 8 });
  const round = h("input", { id: "edit-round", type: "number", min: 1, value: cp.round ?? "" });
  const editForm = h("form", { class: "inline", "aria-label": "Edit CP" },
    h("label", { for: "edit-name" }, "Name", name),
    h("label", { for: "edit-participant" }, "Participant", participant),
    h("label", { for: "edit-round" }, "Round", round),
    h("button", { type: "submit" }, "Save changes"));
  editForm.addEventListener("submit", async (event) => {
    event.preventDefault();
    const patch = {};
    if (name.value !== cp.name) patch.name = name.value;
    if (participant.value.trim() !== (cp.participant ?? "")) patch.participant = participant.value.trim() || null;
    const r = round.value === "" ? null : Number(round.value);
    if (r !== (cp.round ?? null)) patch.round = r;
    try {
      const next = await api("PATCH", `/v1/cps/${cp.id}`, { body: patch, headers: { "If-Match": `"${cp.version}"` } });
      page.changed(next, { edited: true });
      section.querySelector("#edit-name").focus();
    } catch (err) {
      if (err.status === 412) {
        put(editSlot, h("div", { class: "error", role: "alert", id: "edit-conflict" },
          "This CP was changed by someone else since you opened it; your change was not saved. ",
          `(${err.message}) `,
          h("button", { type: "button", class: "secondary", onclick: () => go(location.pathname) },
            "Reload the current version")));
      } else {
        editSlot.error(err);
      }
    }
  });

  const statusSlot = slot();
  const reason = h("input", { id: "status-reason", type: "text", size: 40 });
  const disabling = cp.status === "active";
  const statusForm = h("form", { class: "inline", "aria-label": disabling ? "Disable CP" : "Enable CP" },
    h("label", { for: "status-reason" }, "Reason", reason),
    h("button", { type: "submit", class: disabling ? "danger" : null }, disabling ? "Disable" : "Enable"));
  statusForm.addEventListener("submit", async (event) => {
    event.preventDefault();
    try {
      const next = await api("POST", `/v1/cps/${cp.id}/${disabling ? "disable" : "enable"}`,
        { body: { reason: reason.value } });
      page.changed(next);
      section.querySelector("#status-reason").focus();
    } catch (err) {
      statusSlot.error(err);
    }
  });

  const pinSlot = slot();
  const pinRow = h("div", { class: "row" }, h("span", { class: "note" }, "Loading pins…"));
  page.pins.then((pins) => {
    const pinned = pins.includes(cp.id);
    put(pinRow,
      h("span", { id: "pin-state" }, pinned ? "Pinned: robots preload it when no training selection is active."
        : "Not pinned."),
      h("button", { type: "button", class: "secondary", onclick: async () => {
        const next = pinned ? pins.filter((p) => p !== cp.id) : [...pins, cp.id];
        try {
          const saved = await api("PUT", "/v1/preload", { body: { cps: next } });
          page.pins = Promise.resolve(saved.cps || next);
          page.changed(cp);
          section.querySelector("#pin-state + button").focus();
        } catch (err) {
          pinSlot.error(err);
        }
      } }, pinned ? "Unpin" : "Pin"));
  }).catch((err) => put(pinRow, errorBox(err)));

  put(section,
    h("h2", { id: "actions-title" }, "Actions"),
    h("h3", {}, "Edit"), editForm, editSlot,
    h("h3", {}, disabling ? "Disable" : "Enable"), statusForm, statusSlot,
    h("h3", {}, "Preload pin"), pinRow, pinSlot);

  if (isAdmin()) {
    const deleteSlot = slot();
    const confirmRow = h("div", { class: "row" });
    const ask = h("button", { type: "button", class: "danger", onclick: () => {
      put(confirmRow,
        h("span", { role: "alert" }, "Delete this CP for good? The audit log keeps that it existed."),
        h("button", { type: "button", class: "danger", onclick: async () => {
          try {
            await api("DELETE", `/v1/cps/${cp.id}`);
            go("/console/cps");
          } catch (err) {
            deleteSlot.error(err);
          }
        } }, "Yes, delete"),
        h("button", { type: "button", class: "secondary", onclick: () => confirmRow.replaceChildren() }, "Keep it"));
    } }, "Delete");
    section.append(h("h3", {}, "Delete (admin)"), ask, confirmRow, deleteSlot);
  }
}

async function drawSimilar(section, cp) {
  try {
    const similar = await api("GET", `/v1/cps/${cp.id}/similar?k=5`);
    section.append(
      h("p", { class: "note" }, `Cluster ${similar.cluster} of run `,
        link(`/console/training/${similar.run_id}`, similar.run_id.slice(0, 8))),
      table(null, ["CP", "cluster", "distance"], similar.neighbours.map((n) =>
        [link(`/console/cps/${n.cp}`, n.name), String(n.cluster), n.distance.toFixed(3)]), [1, 2]));
  } catch (err) {
    // 404: no run has succeeded yet (or this CP was not in it), which is no fault.
    section.append(err.status === 404
      ? h("p", { class: "note", id: "similar-none" },
        "None yet: similar CPs come from a succeeded training run that included this CP. ",
        `(The API says: ${err.message}.)`)
      : errorBox(err));
  }
}

async function drawAudit(el, cp) {
  try {
    const page = await api("GET", `/v1/audit?target=${encodeURIComponent(cp.id)}&limit=50`);
    put(el, page.items.length
      ? table(null, ["when", "who", "action", "versions", "detail"], page.items.map((e) => [
        when(e.at), `${e.actor} (${e.role})`, e.action,
        `${e.before_version ?? "—"} → ${e.after_version ?? "—"}`,
        detail(e.detail)]))
      : h("p", { class: "note" }, "No audit entries."));
  } catch (err) {
    put(el, errorBox(err));
  }
}
