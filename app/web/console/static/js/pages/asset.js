// Asset: its condition fused over its records, the degree trend with its interval band, RMS and the ISO 10816-21 value over time, the baseline when
// the service has one for the asset, the list of its diagnoses, and its events (with a form to record one).

import { h, replace, stateBadge, percent, interval, utc, num, mostLikelyCause, causeName, facts, section, message,
  setTitle } from "../dom.js";
import { api, listAll, hasScope, mayAsset, ApiError } from "../api.js";
import { trendChart, rmsChart } from "../charts.js";
import { field } from "./upload.js";

const MAX_DIAGNOSES = 1000;

/** The ISO 10816-21 headline evaluation (the one the zone was taken from), with its zone boundaries. */
export function isoHeadline(iso) {
  if (!iso || !Number.isFinite(iso.value)) return null;
  const evaluations = Array.isArray(iso.evaluations) ? iso.evaluations : [];
  const match = evaluations.find((e) => e.value === iso.value && e.zone === iso.zone) || null;
  return { value: iso.value, unit: iso.unit || (match && match.unit) || "", band: iso.band, zone: iso.zone,
    boundaries: match ? match.boundaries : null };
}

function baselineSection(baseline) {
  const scalar = Object.entries(baseline).filter(([, v]) => v === null || ["string", "number", "boolean"].includes(typeof v));
  const ids = baseline.diagnosis_ids || (Array.isArray(baseline.records) ? baseline.records.map((r) => r.diagnosis_id || r.id) : []);
  return section("Baseline", { id: "baseline" },
    h("p", null, "The asset's own healthy reference; new diagnoses report the change since it."),
    facts(scalar.map(([k, v]) => [k.replace(/_/g, " "), typeof v === "number" ? num(v, 4) : String(v)])),
    ids && ids.length ? h("p", null, `Rests on ${ids.length} diagnos${ids.length === 1 ? "is" : "es"}: `,
      ...ids.filter(Boolean).flatMap((id, i) => [i ? ", " : "",
        h("a", { href: `/console/diagnoses/${encodeURIComponent(id)}` }, String(id))])) : null);
}

/** The asset's condition fused over its records (GET /v1/assets/{id}/condition), in an engineer's words. */
export function conditionSection(c) {
  if (!c) return null;
  if (c.state === "learning") {
    const l = (c.quality || {}).learning || {};
    return section("Condition", { id: "condition" },
      h("p", null, stateBadge("learning"), l.baseline
        ? ` No record judged against baseline ${l.baseline} yet (classes ${(l.classes || []).join(", ") || "none"}).`
        : ` No baseline yet: set one from ${l.records_needed_per_class || 5} healthy records per operating class.`),
      h("p", { class: "muted" }, c.rule || ""));
  }
  const rows = [
    ["state", c.state],
    ["degree now", `${percent(c.degree_percent)} (90 %: ${interval(c.interval_percent)})`],
    ["P(looseness)", num(c.looseness_probability, 3)],
    ["P(unexplained change)", c.unexplained_change_probability !== null && c.unexplained_change_probability !== undefined
      ? `${num(c.unexplained_change_probability, 3)}${c.unexplained_change_probability >= 0.5
        ? ": the records changed in a way no modelled cause describes; inspect" : ""}` : "—"],
    ["since", c.since ? utc(c.since) : "—"],
    ["growth", c.growth_percent_per_30d !== null && c.growth_percent_per_30d !== undefined
      ? `${num(c.growth_percent_per_30d, 2)} % per 30 days (90 %: ${interval(c.growth_interval_percent_per_30d)})` : "—"],
    ["alarm projected", c.projected_alarm_at ? `${utc(c.projected_alarm_at)} (90 %: ${
      (c.projected_alarm_interval || []).map(utc).join(" – ")})` : "—"],
    ["rests on", `${c.records} records, ${utc(c.first_at)} – ${utc(c.last_at)}`],
    ["evidence", `${(c.quality || {}).level || "—"}${((c.quality || {}).reasons || []).length
      ? ` (${c.quality.reasons.join(", ").replace(/_/g, " ")})` : ""}`],
  ];
  return section("Condition", { id: "condition" },
    h("p", null, stateBadge(c.state), " fused over the asset's records since its baseline",
      c.episode_start ? ` and its last maintenance (${utc(c.episode_start)})` : "", "."),
    facts(rows),
    h("p", { class: "muted" }, c.rule || ""));
}

const EVENT_TYPES = [["maintenance", "Maintenance"], ["bearing_replaced", "Bearing replaced"],
  ["sensor_replaced", "Sensor replaced"]];
const EVENT_NAME = Object.fromEntries(EVENT_TYPES);

/** The asset's events (maintenance, a replaced bearing or sensor), newest first, and, for a key that may
 * record them, a form that posts one (POST /v1/assets/{id}/events), each refusal next to the field it names. */
function eventsSection(assetId, events) {
  const body = h("tbody", null);
  const draw = (items) => {
    replace(body, ...items.map((e) => h("tr", { dataset: { event: e.id } },
      h("th", { scope: "row" }, utc(e.at)), h("td", null, EVENT_NAME[e.type] || e.type),
      h("td", null, e.note || "—"), h("td", null, e.created_by))));
  };
  draw(events);
  const table = h("div", { class: "table-holder" }, h("table", { class: "data", id: "events-table" },
    h("caption", { class: "visually-hidden" }, `Events of ${assetId}, newest first`),
    h("thead", null, h("tr", null, ...["At", "Event", "Note", "Recorded by"].map((t) => h("th", { scope: "col" }, t)))),
    body));
  const empty = h("p", { class: "muted", hidden: events.length > 0 }, "No events recorded.");
  if (!(hasScope("ingest") && mayAsset(assetId))) return section("Events", { id: "events" }, empty, table);

  const f = {
    type: field("event-type", "Event", h("select", { name: "type" },
      ...EVENT_TYPES.map(([value, label]) => h("option", { value }, label)))),
    at: field("event-at", "At (UTC)", h("input", { type: "datetime-local", name: "at", step: 1, required: true }),
      "when it was done"),
    note: field("event-note", "Note", h("input", { type: "text", name: "note", maxLength: 500, autocomplete: "off" }),
      "optional, e.g. the work order"),
  };
  const formError = h("div", { class: "form-error", role: "alert" });
  const submit = h("button", { type: "submit", class: "btn btn-primary", id: "event-submit" }, "Record the event");
  const form = h("form", { id: "event-form", noValidate: true }, f.type.element, f.at.element, f.note.element,
    submit, formError);
  form.addEventListener("submit", async (event) => {
    event.preventDefault();
    Object.values(f).forEach((x) => { x.error.textContent = ""; x.control.removeAttribute("aria-invalid"); });
    replace(formError);
    const show = (name, msg) => {
      const target = f[name];
      if (!target) return false;
      target.error.textContent = msg;
      target.control.setAttribute("aria-invalid", "true");
      return true;
    };
    if (!f.at.control.value) { show("at", "enter when it was done"); return; }
    const payload = { type: f.type.control.value, at: `${f.at.control.value}Z` };
    if (f.note.control.value.trim()) payload.note = f.note.control.value.trim();
    submit.disabled = true;
    try {
      await api(`/v1/assets/${encodeURIComponent(assetId)}/events`, { method: "POST", body: payload });
      const fresh = await api(`/v1/assets/${encodeURIComponent(assetId)}/events`);
      draw(fresh.items);
      empty.hidden = fresh.items.length > 0;
      f.note.control.value = "";
    } catch (err) {
      if (!(err instanceof ApiError)) throw err;
      const placed = err.errors.filter((x) => show(String((x.loc || [])[1] || ""), x.msg));
      if (!placed.length) formError.appendChild(h("p", null, `${err.problem.title || "Refused"}: ${err.message}`));
    } finally {
      submit.disabled = false;
    }
  });
  return section("Events", { id: "events" }, empty, table, form);
}

export async function renderAsset(root, [assetId]) {
  setTitle(assetId);
  const enc = encodeURIComponent(assetId);
  const [items, baseline, events, condition] = await Promise.all([
    listAll(`/v1/diagnoses?asset_id=${enc}&limit=100`, { max: MAX_DIAGNOSES }),
    api(`/v1/assets/${enc}/baseline`).catch(() => null),     // no baseline (404) or no such route yet: nothing shown
    api(`/v1/assets/${enc}/events`).then((r) => r.items).catch(() => []),
    api(`/v1/assets/${enc}/condition`).catch(() => null),
  ]);
  const latest = items[0];
  const head = h("div", { class: "page-head" },
    h("h1", null, "Asset ", h("span", { class: "id" }, assetId)),
    latest ? h("p", { class: "head-facts" }, stateBadge(latest.status === "done" ? (latest.severity || {}).state : latest.status),
      ` latest ${utc(latest.measured_at)}`,
      latest.severity ? ` · degree ${percent(latest.severity.degree_percent)} (${interval(latest.severity.interval_percent)})` : "")
      : null);
  if (!items.length) {
    replace(root, head, message("info", `No diagnoses of ${assetId} yet.`), eventsSection(assetId, events));
    return;
  }
  const done = items.filter((d) => d.status === "done" && d.severity).reverse();
  const points = done.map((d) => ({ measured_at: d.measured_at, state: d.severity.state,
    degree_percent: d.severity.degree_percent, interval_percent: d.severity.interval_percent,
    rms: d.features ? d.features.rms : null, iso: isoHeadline(d.iso_10816_21) }));

  const trend = trendChart({ title: `${assetId}: outer-ring looseness degree over time`, points });
  const rms = rmsChart({ title: `${assetId}: RMS acceleration and ISO 10816-21 value`, points });

  const rows = items.map((d) => {
    const sev = d.severity || {};
    const cause = mostLikelyCause(sev);
    const op = d.operating_point || {};
    const iso = d.iso_10816_21 || {};
    return h("tr", { dataset: { diagnosis: d.id } },
      h("th", { scope: "row" }, h("a", { href: `/console/diagnoses/${encodeURIComponent(d.id)}` }, utc(d.measured_at))),
      h("td", null, stateBadge(d.status === "done" ? sev.state : d.status)),
      h("td", { class: "num" }, percent(sev.degree_percent)),
      h("td", { class: "num" }, interval(sev.interval_percent)),
      h("td", null, cause ? `${causeName(cause.cause)} (${num(cause.probability, 2)})` : "—"),
      h("td", { class: "num" }, d.features ? num(d.features.rms, 3) : "—"),
      h("td", null, iso.zone || "—"),
      h("td", { class: "num" }, op.speed_rpm !== undefined ? `${num(op.speed_rpm, 4)} rpm` : "—"),
      h("td", null, op.speed_source || "—"));
  });

  replace(root, head,
    conditionSection(condition),
    baseline ? baselineSection(baseline) : null,
    section("Trend", { id: "trend" },
      done.length ? [trend.element, rms.element] : message("info", "No finished diagnosis yet to draw.")),
    section("Diagnoses", { id: "diagnoses" },
      h("div", { class: "table-holder" }, h("table", { class: "data", id: "diagnoses-table" },
        h("caption", { class: "visually-hidden" }, `Diagnoses of ${assetId}, newest first`),
        h("thead", null, h("tr", null, ...["Measured at", "State", "Degree", "90 % interval", "Most likely cause",
          "RMS [m/s²]", "ISO zone", "Speed", "Speed from"].map((t) => h("th", { scope: "col" }, t)))),
        h("tbody", null, ...rows))),
      items.length >= MAX_DIAGNOSES ? h("p", { class: "muted" }, `The newest ${MAX_DIAGNOSES} are shown.`) : null),
    eventsSection(assetId, events));
  if (done.length) {
    trend.mount();
    rms.mount();
  }
}
