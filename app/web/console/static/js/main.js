// The console's entry: who is asking (GET /v1/session), the sign-in form when a key is needed, the page chrome,
// and the page for this path.

import { h, replace, message, setTitle } from "./dom.js";
import { api, ApiError, session, storedKey, storeKey, forgetKey, hasScope } from "./api.js";
import { renderFleet } from "./pages/fleet.js";
import { renderAsset } from "./pages/asset.js";
import { renderDiagnosis } from "./pages/diagnosis.js";
import { renderUpload } from "./pages/upload.js";
import { renderReference } from "./pages/reference.js";
import { renderWebhooks } from "./pages/webhooks.js";

const ROUTES = [
  { pattern: /^\/console\/?$/, render: renderFleet, nav: "fleet" },
  { pattern: /^\/console\/assets\/([^/]+)\/?$/, render: renderAsset, nav: "fleet" },
  { pattern: /^\/console\/diagnoses\/([^/]+)\/?$/, render: renderDiagnosis, nav: "fleet" },
  { pattern: /^\/console\/upload\/?$/, render: renderUpload, nav: "upload" },
  { pattern: /^\/console\/reference\/?$/, render: renderReference, nav: "reference" },
  { pattern: /^\/console\/webhooks\/?$/, render: renderWebhooks, nav: "webhooks" },
];

const main = () => document.getElementById("main");

/** The page for a failed answer: 403 (not this key's), 404, or any other problem. */
function showProblem(err) {
  if (!(err instanceof ApiError)) {
    console.error(err);
    err = new ApiError(0, { title: "Error", detail: String(err && err.message ? err.message : err) });
  }
  if (err.status === 401) {
    forgetKey();
    showLogin("The key is no longer valid (revoked?). Sign in again.");
    return;
  }
  const titles = { 403: "Not permitted", 404: "Not found" };
  const title = titles[err.status] || "Something went wrong";
  setTitle(title);
  replace(main(),
    h("div", { class: ["problem-page", `problem-${err.status}`] },
      h("h1", null, title),
      h("p", { class: "problem-status" }, err.status ? `HTTP ${err.status}` : "no answer"),
      h("p", null, err.problem.detail || err.message),
      err.status === 403 ? h("p", null, session.info
        ? `This key (${session.info.name}) may see: ${(session.info.assets || []).join(", ")}.` : null) : null,
      h("p", null, h("a", { href: "/console/" }, "Back to the fleet"))));
}

function renderChrome(active) {
  const nav = document.getElementById("nav");
  const links = [["fleet", "/console/", "Fleet"]];
  if (hasScope("ingest")) links.push(["upload", "/console/upload", "Upload"]);
  if (hasScope("read")) links.push(["reference", "/console/reference", "Reference spectra"]);
  if (hasScope("admin")) links.push(["webhooks", "/console/webhooks", "Webhooks"]);
  replace(nav, h("ul", null, ...links.map(([id, href, text]) =>
    h("li", null, h("a", { href, "aria-current": id === active ? "page" : null }, text)))));
  const who = document.getElementById("who");
  const info = session.info;
  if (!info) {
    replace(who);
    return;
  }
  if (info.open) {
    replace(who, h("span", { class: "who-name" }, "open service (loopback, no keys)"));
    return;
  }
  replace(who,
    h("span", { class: "who-name", title: `scopes: ${info.scopes.join(", ")}; assets: ${info.assets.join(", ")}` },
      `Key ${info.name} · ${info.scopes.join(", ")}`),
    h("button", { type: "button", class: "btn btn-small btn-quiet", onclick: () => { forgetKey(); showLogin(); } },
      "Sign out"));
}

function showLogin(notice) {
  session.info = null;
  renderChrome(null);
  setTitle("Sign in");
  const input = h("input", { type: "password", id: "api-key", name: "api-key", autocomplete: "off", required: true,
    spellcheck: false, "aria-describedby": "api-key-help api-key-error" });
  const error = h("p", { class: "field-error", id: "api-key-error", "aria-live": "assertive" });
  const form = h("form", { class: "login", novalidate: true },
    h("h1", null, "Sign in"),
    notice ? message("info", notice) : null,
    h("div", { class: "field" },
      h("label", { htmlFor: "api-key" }, "API key"),
      input,
      h("p", { class: "help", id: "api-key-help" },
        "From planetscope keys create. It stays in this browser tab only (sessionStorage) and is sent as an "
        + "Authorization header; closing the tab forgets it."),
      error),
    h("button", { type: "submit", class: "btn btn-primary" }, "Sign in"));
  form.addEventListener("submit", async (e) => {
    e.preventDefault();
    const key = input.value.trim();
    error.textContent = "";
    input.removeAttribute("aria-invalid");
    if (!key) {
      error.textContent = "Enter an API key.";
      input.setAttribute("aria-invalid", "true");
      input.focus();
      return;
    }
    storeKey(key);
    try {
      session.info = await api("/v1/session");
    } catch (err) {
      forgetKey();
      error.textContent = err.status === 401 ? "This key is not valid (unknown or revoked)." : err.message;
      input.setAttribute("aria-invalid", "true");
      input.focus();
      return;
    }
    start();
  });
  replace(main(), form);
  input.focus();
}

async function start() {
  const path = window.location.pathname;
  const route = ROUTES.find((r) => r.pattern.test(path));
  renderChrome(route ? route.nav : null);
  const root = main();
  if (!route) {
    showProblem(new ApiError(404, { detail: `The console has no page ${path}.` }));
    return;
  }
  const params = path.match(route.pattern).slice(1).map(decodeURIComponent);
  replace(root, h("p", { class: "loading", role: "status" }, "Loading…"));
  try {
    await route.render(root, params, new URLSearchParams(window.location.search));
  } catch (err) {
    showProblem(err);
  }
}

async function boot() {
  // the charts measure their labels: wait for the console's font (at most a second)
  await Promise.race([document.fonts ? document.fonts.ready : Promise.resolve(), new Promise((r) => setTimeout(r, 1000))]);
  try {
    session.info = await api("/v1/session");
  } catch (err) {
    if (err.status === 401) {
      if (storedKey()) forgetKey();
      showLogin();
      return;
    }
    replace(main(), message("error", `The service did not say who you are: ${err.message}`));
    return;
  }
  start();
}

boot();
