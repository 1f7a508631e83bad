// Admin: API keys (list, create with the secret shown once, revoke), the study import,
// and the service's readiness and version.

import { api } from "./app.js";
import { h, put, table, errorBox, slot, when } from "./ui.js";

export async function show(view) {
  const keys = h("div", { id: "keys" });
  const createSlot = slot();
  const name = h("input", { id: "key-name", type: "text", required: true });
  const role = h("select", { id: "key-role" }, ["robot", "operator", "admin"].map((r) => h("option", { value: r }, r)));
  const form = h("form", { class: "inline", "aria-label": "Create an API key" },
    h("label", { for: "key-name" }, "Key name", name), h("label", { for: "key-role" }, "Role", role),
    h("button", { type: "submit" }, "Create key"));
  form.addEventListener("submit", async (event) => {
    event.preventDefault();
    try {
      const created = await api("POST", "/v1/keys", { body: { name: name.value, role: role.value } });
      const secret = h("code", { class: "secret", id: "new-secret" }, created.secret);
      const copied = h("span", { role: "status" });
      put(createSlot, h("div", { class: "card" },
        h("p", {}, `Key "${created.key.name}" (${created.key.role}). Its secret, shown this once:`), secret,
        h("p", {}, h("button", { type: "button", class: "secondary", onclick: async () => {
          try {
            await navigator.clipboard.writeText(created.secret);
            copied.textContent = " Copied.";
          } catch {
            copied.textContent = " Copying is not allowed here: select the secret and copy it.";
          }
        } }, "Copy secret"), copied)));
      name.value = "";
      drawKeys(keys);
    } catch (err) {
      createSlot.error(err);
    }
  });

  const file = h("input", { id: "import-file", type: "file", accept: "application/json,.json" });
  const importSlot = h("div", { id: "import-result", "aria-live": "polite" });
  const importForm = h("form", { class: "inline", "aria-label": "Import a study file" },
    h("label", { for: "import-file" }, "Study JSON file", file), h("button", { type: "submit" }, "Import"));
  importForm.addEventListener("submit", async (event) => {
    event.preventDefault();
    if (!file.files.length) return put(importSlot, errorBox("Choose a file first."));
    const chosen = file.files[0];
    try {
      showImport(importSlot, chosen.name, await importInParts(await chosen.text(), (done, total) =>
        put(importSlot, h("label", { for: "import-bar" }, `Importing ${chosen.name}: ${done} of ${total} CPs`,
          h("progress", { id: "import-bar", max: total, value: done })))));
    } catch (err) {
      put(importSlot, errorBox(err));
    }
  });

  const health = h("div", { id: "health" });
  put(view, h("h1", {}, "Admin"),
    h("section", { "aria-labelledby": "service-title" }, h("h2", { id: "service-title" }, "Service"), health),
    h("section", { "aria-labelledby": "keys-title" }, h("h2", { id: "keys-title" }, "API keys"), form, createSlot, keys),
    h("section", { "aria-labelledby": "import-title" }, h("h2", { id: "import-title" }, "Import"), importForm, importSlot));
  await Promise.all([drawKeys(keys), drawHealth(health)]);
}

/** CPs per request: the progress moves in steps this size, and each body stays far under
 * the API's body limit however large the file. */
const IMPORT_PART = 25;

/**
 * Sends a study file to POST /v1/import in parts of IMPORT_PART CPs, telling `progress`
 * after each, and adds the answers up (skipped indexes counted from the file's start).
 * A file that is not a JSON list goes as it is, so the API's own error names the problem.
 */
async function importInParts(text, progress) {
  let list;
  try {
    list = JSON.parse(text);
  } catch {
    list = null;
  }
  if (!Array.isArray(list)) return api("POST", "/v1/import", { body: text });
  const total = { read: 0, created: 0, already_present: 0, skipped: [] };
  progress(0, list.length);
  for (let at = 0; at < list.length; at += IMPORT_PART) {
    let part;
    try {
      part = await api("POST", "/v1/import", { body: JSON.stringify(list.slice(at, at + IMPORT_PART)) });
    } catch (err) {
      // The parts before are stored; importing the file again finds them already present.
      if (at > 0) err.message = `Stopped after ${at} of ${list.length} CPs (those are stored): ${err.message}`;
      throw err;
    }
    total.read += part.read;
    total.created += part.created;
    total.already_present += part.already_present;
    total.skipped.push(...part.skipped.map((sk) => ({ ...sk, index: sk.index + at })));
    progress(Math.min(at + IMPORT_PART, list.length), list.length);
  }
  return total;
}

function showImport(el, name, summary) {
  put(el,
    h("p", { class: "ok", role: "status" },
      `${name}: read ${summary.read}, created ${summary.created}, already present ${summary.already_present}, `,
      `skipped ${summary.skipped.length}.`),
    summary.skipped.length ? table("Skipped CPs", ["index", "cp_num", "field", "reason"],
      summary.skipped.map((sk) => [String(sk.index), sk.cp_num ?? "—", sk.field, sk.reason])) : null);
}

async function drawHealth(el) {
  const [ready, version] = await Promise.all([
    fetch("/ready", { cache: "no-store" }).then((r) => r.json()).catch((e) => ({ status: "unreachable", reason: e.message })),
    fetch("/console/assets/version.json").then((r) => r.json()).catch(() => ({ version: "unknown" })),
  ]);
  put(el, h("dl", { class: "facts" },
    h("dt", {}, "readiness"), h("dd", { id: "readiness" }, ready.status, ready.reason ? ` — ${ready.reason}` : ""),
    h("dt", {}, "store"), h("dd", {}, ready.store || "—"),
    h("dt", {}, "version"), h("dd", { id: "version" }, version.version)));
}

async function drawKeys(el) {
  const revokeSlot = slot();
  try {
    const keys = await api("GET", "/v1/keys");
    put(el, table(null, ["name", "role", "prefix", "created", "revoked", ""], keys.map((k) => [
      k.name, k.role, h("code", {}, k.prefix), when(k.created_at), k.revoked_at ? when(k.revoked_at) : "—",
      k.revoked_at ? "" : h("button", { type: "button", class: "danger", "aria-label": `Revoke key ${k.name}`,
        onclick: async () => {
          try {
            await api("DELETE", `/v1/keys/${k.id}`);
            drawKeys(el);
          } catch (err) {
            revokeSlot.error(err);
          }
        } }, "Revoke")])), revokeSlot);
  } catch (err) {
    put(el, errorBox(err));
  }
}
