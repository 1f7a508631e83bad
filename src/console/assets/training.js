// Training: the runs, starting one, its live progress and cancel, a finished run's plots,
// clusters and picks, activate/reject, and the active selection with its history and rollback.

import { api, go, link } from "./app.js";
import { h, put, table, errorBox, slot, when, pct, num } from "./ui.js";

export async function show(view, [id]) {
  if (id) return showRun(view, id);
  const startSlot = slot();
  const input = (name, label, min) =>
    h("label", { for: `run-${name}` }, label,
      h("input", { id: `run-${name}`, type: "number", min, placeholder: "default", size: 6 }));
  const form = h("form", { class: "inline", "aria-label": "Start a training run" },
    input("epochs", "Epochs", 1), input("seed", "Seed", 0), input("k", "Clusters (k)", 2),
    input("runs", "Seeded trainings (runs)", 1),
    h("button", { type: "submit" }, "Start run"));
  form.addEventListener("submit", async (event) => {
    event.preventDefault();
    const body = {};
    for (const name of ["epochs", "seed", "k", "runs"]) {
      const value = form.querySelector(`#run-${name}`).value;
      if (value !== "") body[name] = Number(value);
    }
    try {
      const run = await api("POST", "/v1/training-runs", { body });
      go(`/console/training/${run.id}`);
    } catch (err) {
      startSlot.error(err);
    }
  });
  const runs = h("div", { id: "runs" });
  const selection = h("div", { id: "selection" });
  put(view,
    h("h1", {}, "Training"),
    h("section", { "aria-labelledby": "start-title" },
      h("h2", { id: "start-title" }, "Start a run"),
      h("p", { class: "note" }, "The seeded trainings and their consensus pick; one run at a time. ",
        "Empty fields take the service's settings."),
      form, startSlot),
    h("section", { "aria-labelledby": "selection-title" },
      h("h2", { id: "selection-title" }, "Active selection"), selection),
    h("section", { "aria-labelledby": "runs-title" }, h("h2", { id: "runs-title" }, "Runs"), runs));
  await Promise.all([drawRuns(runs), drawSelection(selection)]);
}

async function drawRuns(el) {
  try {
    const page = await api("GET", "/v1/training-runs?limit=50");
    put(el, page.items.length
      ? table(null, ["run", "status", "trigger", "requested", "by", "finished"], page.items.map((r) => [
        link(`/console/training/${r.id}`, r.id.slice(0, 8)), r.status, r.trigger, when(r.created_at),
        r.requested_by, when(r.finished_at)]))
      : h("p", { class: "note" }, "No training run yet."));
  } catch (err) {
    put(el, errorBox(err));
  }
}

async function drawSelection(el) {
  try {
    const sel = await api("GET", "/v1/selection");
    const rollbackSlot = slot();
    const active = sel.active;
    put(el,
      active
        ? h("p", { id: "active-selection" }, "Run ", link(`/console/training/${active.run_id}`, active.run_id.slice(0, 8)),
          `, activated by ${active.activated_by} at ${when(active.activated_at)}: `,
          active.cps.map((cp, i) => [i ? ", " : "", link(`/console/cps/${cp}`, selectedName(active, cp))]))
        : h("p", { class: "note", id: "active-selection" }, "No active selection: robots preload the pinned CPs."),
      h("h3", {}, "History"),
      sel.history.length
        ? table(null, ["run", "activated", "by", "until", ""], sel.history.map((a) => [
          link(`/console/training/${a.run_id}`, a.run_id.slice(0, 8)), when(a.activated_at), a.activated_by,
          a.deactivated_at ? when(a.deactivated_at) : "active",
          a.deactivated_at && (!active || active.run_id !== a.run_id)
            ? h("button", { type: "button", class: "secondary", "aria-label": `Roll back to run ${a.run_id.slice(0, 8)}`,
              onclick: async () => {
                try {
                  await api("POST", `/v1/training-runs/${a.run_id}/activate`);
                  drawSelection(el);
                } catch (err) {
                  rollbackSlot.error(err);
                }
              } }, "Roll back to this")
            : ""]))
        : h("p", { class: "note" }, "Nothing activated yet."),
      rollbackSlot);
  } catch (err) {
    put(el, errorBox(err));
  }
}

function selectedName(activation, cp) {
  const s = activation.selected;
  if (s && s.cp && s.cp.id === cp) return s.cp.cp_num != null ? `CP ${s.cp.cp_num}: ${s.cp.name}` : s.cp.name;
  return cp.slice(0, 8);
}

async function showRun(view, id) {
  const run = await api("GET", `/v1/training-runs/${encodeURIComponent(id)}`);
  const head = h("div", {});
  const body = h("div", {});
  put(view, h("p", {}, link("/console/training", "← Training")),
    h("h1", {}, `Training run ${run.id.slice(0, 8)}`), head, body);
  drawRun(head, body, run);
  if (!["succeeded", "failed", "cancelled"].includes(run.status)) follow(view, head, body, run.id);
}

/** Polls a queued or running run until it finishes or the page is left. */
function follow(view, head, body, id) {
  const tick = async () => {
    if (!view.isConnected) return;
    let run;
    try {
      run = await api("GET", `/v1/training-runs/${id}`);
    } catch (err) {
      put(head, errorBox(err));
      return;
    }
    if (!view.isConnected) return;
    drawRun(head, body, run);
    if (!["succeeded", "failed", "cancelled"].includes(run.status)) setTimeout(tick, 400);
  };
  setTimeout(tick, 400);
}

function drawRun(head, body, run) {
  const p = run.progress || {};
  const o = run.overrides || {};
  const actionSlot = slot();
  const live = !["succeeded", "failed", "cancelled"].includes(run.status);
  const total = (p.epochs || 0) * (p.trainings || 1);
  const done = (p.epochs || 0) * Math.max(0, (p.training || 1) - 1) + (p.epoch || 0);
  put(head,
    h("p", {}, "Status: ", h("strong", { id: "run-status" }, run.status),
      run.reason ? ` — ${run.reason}` : "",
      ` · ${run.trigger}, requested by ${run.requested_by} at ${when(run.created_at)}`,
      ` · epochs ${o.epochs ?? "default"}, seed ${o.seed ?? "default"}, k ${o.k ?? "default"}, `,
      `runs ${o.runs ?? "default"}`),
    live ? h("div", { id: "run-progress" },
      h("label", { for: "run-bar" }, `Progress (${p.phase || run.status})`,
        h("progress", { id: "run-bar", max: total || 1, value: done })),
      h("p", { id: "run-progress-text" },
        `training ${p.training || 0} of ${p.trainings || 0}, epoch ${p.epoch || 0} of ${p.epochs || 0}`,
        p.loss != null ? `, loss ${num(p.loss, 4)}` : "", p.accuracy != null ? `, accuracy ${pct(p.accuracy)}` : ""),
      h("button", { type: "button", class: "danger", onclick: async () => {
        try {
          await api("POST", `/v1/training-runs/${run.id}/cancel`);
        } catch (err) {
          actionSlot.error(err);
        }
      } }, "Cancel run")) : null,
    actionSlot);
  if (live || body.dataset.drawn === run.status) return;
  body.dataset.drawn = run.status;
  put(body);
  if (run.status !== "succeeded" || !run.result) return;
  drawResult(body, run);
}

function drawResult(body, run) {
  const r = run.result;
  const reviewSlot = slot();
  const reason = h("input", { id: "reject-reason", type: "text", size: 40 });
  const review = run.review
    ? h("p", { id: "run-review" }, `${run.review.decision} by ${run.review.by} at ${when(run.review.at)}`,
      run.review.reason ? ` — ${run.review.reason}` : "")
    : h("p", { class: "note", id: "run-review" }, "Not reviewed yet.");
  const selected = r.selected || {};
  const cp = selected.cp || {};
  body.append(
    h("section", { "aria-labelledby": "selected-title" },
      h("h2", { id: "selected-title" }, "Selection"),
      h("p", { id: "run-selected" }, "Selected: ", cp.id ? link(`/console/cps/${cp.id}`,
        cp.cp_num != null ? `CP ${cp.cp_num}: ${cp.name}` : cp.name) : "—",
      selected.cluster ? ` (cluster ${selected.cluster.cluster}, success ${pct(selected.cluster.success_rate)})` : "",
      selected.rule ? `, by the ${selected.rule} rule` : ""),
      h("p", {}, `Final loss ${num(r.final_loss, 4)}, accuracy ${pct(r.final_accuracy)}, `,
        `${r.graphs} CPs, ${num(r.train_seconds, 2)} s per training.`),
      review,
      h("div", { class: "row" },
        h("button", { type: "button", onclick: async () => {
          try {
            await api("POST", `/v1/training-runs/${run.id}/activate`);
            reviewSlot.ok("Activated: new episodes preload this selection.");
            const fresh = await api("GET", `/v1/training-runs/${run.id}`);
            if (fresh.review) put(review, `${fresh.review.decision} by ${fresh.review.by} at ${when(fresh.review.at)}`);
          } catch (err) {
            reviewSlot.error(err);
          }
        } }, "Activate"),
        h("label", { for: "reject-reason" }, "Reason for rejecting", reason),
        h("button", { type: "button", class: "danger", onclick: async () => {
          try {
            await api("POST", `/v1/training-runs/${run.id}/reject`, { body: { reason: reason.value } });
            reviewSlot.ok("Rejected.");
          } catch (err) {
            reviewSlot.error(err);
          }
        } }, "Reject")),
      reviewSlot),
    h("section", { "aria-labelledby": "plots-title" },
      h("h2", { id: "plots-title" }, "Plots"),
      h("div", { class: "grid2", id: "plots" },
        Object.entries(run.plots || {}).sort(([a], [b]) => (a === "loss" ? -1 : b === "loss" ? 1 : 0)).map(([name, url]) => plot(name, url)))),
    h("section", { "aria-labelledby": "clusters-title" },
      h("h2", { id: "clusters-title" }, "Clusters"),
      table(null, ["cluster", "size", "success", "time elapsed", "rocks left", "harm", "action labels"],
        (r.clusters || []).map((c) => [String(c.cluster), String(c.size), pct(c.success_rate),
          num(c.mean_time_elapsed, 0), num(c.mean_remaining_rocks, 1), num(c.mean_victim_harm, 0),
          c.edge_labels.filter((l) => l.count > 0).map((l) => `${l.label} ${l.count} (${num(l.percent, 0)}%)`).join(", ")]),
        [0, 1, 2, 3, 4, 5])),
    h("section", { "aria-labelledby": "picks-title" },
      h("h2", { id: "picks-title" }, "Per-seed picks"),
      table(null, ["seed", "CP", "cluster", "kind"], (r.per_seed_picks || []).map((p) => [
        String(p.seed), link(`/console/cps/${p.cp.id}`, p.cp.cp_num != null ? `CP ${p.cp.cp_num}` : p.cp.id.slice(0, 8)),
        String(p.cluster), p.cp.kind]), [0, 2])));
}

/** A plot needs the key, so it is fetched and shown from a `blob:` URL (CSP allows those). */
function plot(name, url) {
  const figure = h("figure", {}, h("figcaption", {}, name === "loss" ? "Loss and accuracy" : "Clusters (t-SNE)"));
  api("GET", url, { raw: true })
    .then((response) => response.blob())
    .then((blob) => figure.append(h("img", { class: "plot", src: URL.createObjectURL(blob),
      alt: name === "loss" ? "Loss curve" : "Cluster plot", "data-plot": name })))
    .catch((err) => figure.append(errorBox(err)));
  return figure;
}
