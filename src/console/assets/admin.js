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
    const bar = h("progress", { "aria-label": "Import progress" });
    put(importSlot, h("p", {}, `Uploading and importing ${file.files[0].name}… `), bar);
    try {
      const summary = await api("POST", "/v1/import", { body: await file.files[0].text() });
      put(importSlot,
        h("p", { class: "ok", role: "status" },
          `Read ${summary.read}, created ${summary.created}, already present ${summary.already_present}, `,
          `skipped ${summary.skipped.length}.`),
        summary.skipped.length ? table("Skipped CPs", ["index", "cp_num", "field", "reason"],
          summary.skipped.map((sk) => [String(sk.index), sk.cp_num ?? "—", sk.field, sk.reason])) : null);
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
