// Webhooks (admin keys): the receivers the service notifies, their deliveries by status, a form to subscribe one
// (its signing secret shown once), and each webhook's dead letters with a button to deliver them again.

import { h, replace, utc, section, message, setTitle } from "../dom.js";
import { api, ApiError } from "../api.js";
import { field } from "./upload.js";

const TYPES = [
  ["asset.state_changed", "An asset's condition changed state"],
  ["record.quality_bad", "A record of bad quality"],
  ["asset.silent", "An asset went silent"],
  ["diagnosis.failed", "A diagnosis failed"],
  ["job.failed", "A job failed"],
];

/** One webhook's dead letters, each with a button that redelivers it (POST …/redeliver). */
async function deadLetters(hook, holder) {
  const { items } = await api(`/v1/webhooks/${hook.id}/deliveries?status=dead&limit=50`);
  if (!items.length) {
    replace(holder, h("p", { class: "muted" }, "No dead letters."));
    return;
  }
  const rows = items.map((d) => {
    const again = h("button", { type: "button", class: "btn btn-small", dataset: { delivery: d.id } }, "Deliver again");
    again.addEventListener("click", async () => {
      again.disabled = true;
      try {
        await api(`/v1/webhooks/${hook.id}/deliveries/${d.id}/redeliver`, { method: "POST" });
        replace(again.parentElement, "queued again");
      } catch (err) {
        again.disabled = false;
        again.parentElement.appendChild(h("span", { class: "field-error" }, ` ${err.message}`));
      }
    });
    return h("tr", null,
      h("th", { scope: "row" }, utc(d.notification.timestamp)),
      h("td", null, d.notification.type),
      h("td", null, d.notification.asset_id || "—"),
      h("td", null, `${d.attempts} (${d.last_error || d.last_status_code || "?"})`),
      h("td", null, again));
  });
  replace(holder, h("div", { class: "table-holder" }, h("table", { class: "data" },
    h("caption", { class: "visually-hidden" }, `Dead letters of ${hook.url}`),
    h("thead", null, h("tr", null, ...["Notified", "Type", "Asset", "Attempts (last error)", ""].map(
      (t) => h("th", { scope: "col" }, t)))),
    h("tbody", null, ...rows))));
}

function hooksTable(hooks, redraw) {
  if (!hooks.length) return h("p", { class: "muted", id: "webhooks-empty" }, "No webhooks: nobody is notified.");
  const rows = hooks.map((hook) => {
    const counts = hook.deliveries || {};
    const remove = h("button", { type: "button", class: "btn btn-small btn-quiet" }, "Remove");
    remove.addEventListener("click", async () => {
      if (!window.confirm(`Remove the webhook to ${hook.url} and its deliveries?`)) return;
      await api(`/v1/webhooks/${hook.id}`, { method: "DELETE" });
      await redraw();
    });
    const dead = h("td", null, String(counts.dead || 0));
    if (counts.dead) {
      const show = h("button", { type: "button", class: "btn btn-small" }, `${counts.dead} dead`);
      const holder = h("div", { class: "dead-letters" });
      show.addEventListener("click", () => deadLetters(hook, holder));
      replace(dead, show, holder);
    }
    return h("tr", { dataset: { webhook: hook.id } },
      h("th", { scope: "row", class: "webhook-url" }, hook.url),
      h("td", null, hook.events.join(", ")),
      h("td", null, hook.asset_ids ? hook.asset_ids.join(", ") : "all"),
      h("td", null, hook.min_state || "any"),
      h("td", null, String(counts.pending || 0)),
      h("td", null, String(counts.delivered || 0)),
      dead,
      h("td", null, remove));
  });
  return h("div", { class: "table-holder" }, h("table", { class: "data", id: "webhooks-table" },
    h("caption", { class: "visually-hidden" }, "Webhooks"),
    h("thead", null, h("tr", null, ...["URL", "Notifications", "Assets", "Least state", "Pending", "Delivered",
      "Dead", ""].map((t) => h("th", { scope: "col" }, t)))),
    h("tbody", null, ...rows)));
}

function subscribeForm(redraw, secretHolder) {
  const checks = TYPES.map(([value, label]) => h("label", { class: "check" },
    h("input", { type: "checkbox", name: "events", value, checked: value === "asset.state_changed" }), ` ${label}`));
  const f = {
    url: field("webhook-url", "URL", h("input", { type: "url", name: "url", required: true, autocomplete: "off",
      maxLength: 2048, placeholder: "the receiver's https URL" }),
    "public addresses only, unless the operator allows the network"),
    events: field("webhook-events", "Notifications", h("fieldset", { class: "checks" }, ...checks)),
    asset_ids: field("webhook-assets", "Assets", h("input", { type: "text", name: "assets", autocomplete: "off",
      placeholder: "all" }), "comma-separated ids, or prefixes ending in * (FARM2-*)"),
    min_state: field("webhook-min-state", "Least state", h("select", { name: "min_state" },
      h("option", { value: "" }, "any change"), h("option", { value: "watch" }, "watch or alarm, entered or left"),
      h("option", { value: "alarm" }, "alarm, entered or left"))),
  };
  const formError = h("div", { class: "form-error", role: "alert" });
  const submit = h("button", { type: "submit", class: "btn btn-primary", id: "webhook-submit" }, "Subscribe");
  const form = h("form", { id: "webhook-form", noValidate: true }, ...Object.values(f).map((x) => x.element),
    submit, formError);
  form.addEventListener("submit", async (event) => {
    event.preventDefault();
    Object.values(f).forEach((x) => { x.error.textContent = ""; });
    replace(formError);
    const payload = {
      url: f.url.control.value.trim(),
      events: checks.map((c) => c.querySelector("input")).filter((i) => i.checked).map((i) => i.value),
    };
    const assets = f.asset_ids.control.value.split(",").map((s) => s.trim()).filter(Boolean);
    if (assets.length) payload.asset_ids = assets;
    if (f.min_state.control.value) payload.min_state = f.min_state.control.value;
    submit.disabled = true;
    try {
      const made = await api("/v1/webhooks", { method: "POST", body: payload });
      replace(secretHolder, message("info",
        h("p", null, `Subscribed ${made.url}. Its signing secret, shown this once (verify each delivery with it):`),
        h("code", { id: "webhook-secret" }, made.secret)));
      f.url.control.value = "";
      await redraw();
    } catch (err) {
      if (!(err instanceof ApiError)) throw err;
      const placed = err.errors.filter((x) => {
        const target = f[String((x.loc || [])[1] || "")];
        if (!target) return false;
        target.error.textContent = x.msg;
        return true;
      });
      if (!placed.length) formError.appendChild(h("p", null, `${err.problem.title || "Refused"}: ${err.message}`));
    } finally {
      submit.disabled = false;
    }
  });
  return form;
}

export async function renderWebhooks(root) {
  setTitle("Webhooks");
  const list = h("div", { id: "webhooks" });
  const secret = h("div", { id: "webhook-secret-holder", "aria-live": "polite" });
  const redraw = async () => {
    const { items } = await api("/v1/webhooks");
    replace(list, hooksTable(items, redraw));
  };
  await redraw();
  replace(root,
    h("h1", null, "Webhooks"),
    h("p", { class: "muted" }, "Who is told when an asset's state changes, a record is bad, an asset goes silent, "
      + "or a diagnosis or job fails. Deliveries are signed (Standard Webhooks), retried for a day, then kept as "
      + "dead letters."),
    section("Receivers", { id: "receivers" }, list),
    section("Subscribe a receiver", { id: "subscribe" }, secret, subscribeForm(redraw, secret)));
}
