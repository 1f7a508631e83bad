// The console's shell: the key (in this variable only), API calls, sign-in, the page
// router and the navigation bar.

import { h, put, errorBox } from "./ui.js";

/** The signed-in key and what the API says its role is; gone on reload or sign-out. */
let session = null;

export class ApiError extends Error {
  constructor(status, body) {
    const detail = (body && body.error) || {};
    super(detail.message || `HTTP ${status}`);
    this.status = status;
    this.code = detail.code;
    this.field = detail.field;
  }
}

/** Calls the API with the session's key; answers the parsed body (or the Response when `raw`). */
export async function api(method, path, { body, headers = {}, raw = false, key } = {}) {
  const init = { method, headers: { ...headers }, cache: "no-store" };
  const secret = key || (session && session.key);
  if (secret) init.headers.Authorization = `Bearer ${secret}`;
  if (body !== undefined) {
    init.headers["Content-Type"] = init.headers["Content-Type"] || "application/json";
    init.body = typeof body === "string" ? body : JSON.stringify(body);
  }
  const response = await fetch(path, init);
  if (!response.ok) {
    let parsed = null;
    try { parsed = await response.json(); } catch { /* not JSON: the status speaks */ }
    const err = new ApiError(response.status, parsed);
    if (response.status === 401 && session && !key) signOut(err.message);
    throw err;
  }
  if (raw) return response;
  if (response.status === 204) return null;
  return response.json();
}

export function role() {
  return session ? session.role : null;
}

export function isAdmin() {
  return role() === "admin";
}

const PAGES = [
  { path: /^\/console\/?$/, nav: "CPs", load: () => import("./cps.js") },
  { path: /^\/console\/cps\/?$/, nav: "CPs", load: () => import("./cps.js") },
  { path: /^\/console\/cps\/([^/]+)$/, nav: "CPs", load: () => import("./cp.js") },
  { path: /^\/console\/match$/, nav: "Match", load: () => import("./match.js") },
  { path: /^\/console\/training$/, nav: "Training", load: () => import("./training.js") },
  { path: /^\/console\/training\/([^/]+)$/, nav: "Training", load: () => import("./training.js") },
  { path: /^\/console\/study$/, nav: "Study", load: () => import("./study.js") },
  { path: /^\/console\/audit$/, nav: "Audit log", load: () => import("./audit.js") },
  { path: /^\/console\/admin$/, nav: "Admin", load: () => import("./admin.js"), admin: true },
];

const NAV = [
  ["CPs", "/console/cps"],
  ["Match", "/console/match"],
  ["Training", "/console/training"],
  ["Study", "/console/study"],
  ["Audit log", "/console/audit"],
  ["Admin", "/console/admin", true],
];

const main = () => document.getElementById("main");

/** Goes to a console address without reloading (a reload would forget the key). */
export function go(path) {
  if (path !== location.pathname + location.search) history.pushState(null, "", path);
  render();
}

/** A link inside the console. */
export function link(path, ...text) {
  return h("a", { href: path }, ...text);
}

document.addEventListener("click", (event) => {
  const a = event.target.closest && event.target.closest("a[href]");
  if (!a || event.defaultPrevented || event.button !== 0 || event.metaKey || event.ctrlKey
      || event.shiftKey || a.target) return;
  const url = new URL(a.href, location.href);
  if (url.origin !== location.origin || !url.pathname.startsWith("/console")) return;
  event.preventDefault();
  go(url.pathname + url.search);
});
window.addEventListener("popstate", () => render());

let rendering = 0;

async function render() {
  const ticket = ++rendering;
  drawChrome();
  if (!session) return showSignIn();
  const page = PAGES.find((p) => p.path.test(location.pathname));
  const el = main();
  if (!page) return put(el, h("h1", {}, "Not found"), h("p", {}, "No console page has this address."));
  if (page.admin && !isAdmin()) {
    return put(el, h("h1", {}, "Not for this key"),
      h("p", {}, "This page needs an admin key; you are signed in as ", role(), "."));
  }
  document.title = `${page.nav} · cpmem console`;
  const params = page.path.exec(location.pathname).slice(1).map(decodeURIComponent);
  try {
    const module = await page.load();
    if (ticket !== rendering) return;
    const view = h("div", {});
    put(el, view);
    await module.show(view, params, new URLSearchParams(location.search));
  } catch (err) {
    if (ticket === rendering) put(el, errorBox(err));
  }
  drawChrome();
}

function drawChrome() {
  const nav = document.getElementById("nav");
  const who = document.getElementById("who");
  if (!session) {
    nav.hidden = true;
    put(nav);
    put(who);
    return;
  }
  const current = (PAGES.find((p) => p.path.test(location.pathname)) || {}).nav;
  put(nav, NAV.filter(([, , admin]) => !admin || isAdmin()).map(([name, path]) =>
    h("a", { href: path, "aria-current": name === current ? "page" : null }, name)));
  nav.hidden = false;
  put(who,
    h("span", {}, "Signed in as ", h("strong", {}, session.role)),
    h("button", { type: "button", class: "secondary", onclick: () => signOut() }, "Sign out"));
}

function signOut(message) {
  session = null;
  render().then(() => {
    if (message) document.getElementById("signin-status").replaceChildren(errorBox(message));
  });
}

function showSignIn() {
  document.title = "Sign in · cpmem console";
  const input = h("input", { id: "api-key", type: "password", autocomplete: "off", spellcheck: "false",
    required: true, placeholder: "cpmem_…" });
  const status = h("div", { id: "signin-status", "aria-live": "polite" });
  const form = h("form", { class: "signin card", "aria-labelledby": "signin-title" },
    h("h1", { id: "signin-title" }, "Sign in"),
    h("p", { class: "note" }, "Paste an operator or admin API key. It is kept in this page's memory only: ",
      "a reload or Sign out forgets it."),
    h("label", { for: "api-key" }, "API key", input),
    h("p", {}, h("button", { type: "submit" }, "Sign in")),
    status);
  form.addEventListener("submit", async (event) => {
    event.preventDefault();
    const key = input.value.trim();
    status.replaceChildren(h("p", { class: "note" }, "Checking the key…"));
    try {
      session = await identify(key);
      input.value = "";
      await render();
      main().focus();
    } catch (err) {
      status.replaceChildren(errorBox(err));
    }
  });
  put(main(), form);
  input.focus();
}

/** Asks the API what the key may do: the console shows only what its role allows. */
async function identify(key) {
  if (!key) throw new Error("Paste a key first.");
  try {
    await api("GET", "/v1/cps?limit=1", { key });
  } catch (err) {
    if (err.status === 403) {
      throw new Error(`This key cannot use the console: it needs an operator or admin key. The API says: ${err.message}`);
    }
    throw err;
  }
  try {
    await api("GET", "/v1/keys", { key });
    return { key, role: "admin" };
  } catch (err) {
    if (err.status === 403) return { key, role: "operator" };
    throw err;
  }
}

render();
