// Fleet: the assets the key may see, a page at a time, with state, degree and interval, most likely cause, last
// record time and a sparkline of the degree. The service sorts, filters (state, cause, degree, asset prefix),
// pages and counts the whole fleet (GET /v1/assets); the page's sparklines come in one request
// (GET /v1/assets/trends). A load is two requests, whatever the fleet's size, and so is each refresh (every
// refresh_s seconds, default 30), so the page stays far inside the key's rate.

import { h, replace, stateBadge, percent, interval, utc, timeOfDay, causeName, num, message, setTitle } from "../dom.js";
import { api, hasScope } from "../api.js";
import { sparkline } from "../charts.js";

const PAGE_SIZE = 100;
const SPARK_POINTS = 30;
const TYPING_MS = 250;
// the states in the order of their severity, as the service counts them (no_verdict: done without a state)
const STATES = ["alarm", "watch", "normal", "no_verdict", "pending", "failed"];
const STATE_LABELS = { no_verdict: "no verdict" };
const CAUSES = ["looseness", "load_sharing", "torque_ripple", "healthy", "unexplained"];
// a column's sort on the service, and the direction a first click gives it (-1: descending)
const SORTS = {
  asset: { key: "asset_id", dir: 1 },
  state: { key: "state", dir: -1 },
  degree: { key: "degree", dir: -1 },
  cause: { key: "cause", dir: 1 },
  time: { key: "latest_measured_at", dir: -1 },
  count: { key: "diagnoses", dir: -1 },
  condition: { key: "condition", dir: -1 },
};

const stateLabel = (state) => STATE_LABELS[state] || state;

/** The asset's condition fused over its records: its state, and its degree once it has one. */
function conditionCell(c) {
  if (!c) return h("span", { class: "muted" }, "—");
  return [stateBadge(c.state), c.degree_percent !== null && c.degree_percent !== undefined
    ? h("span", { class: "muted" }, ` ${percent(c.degree_percent)}`) : null];
}

/** The sort of ``?sort=``: the service's own (``-degree``: descending, ``asset_id``: ascending), or a column's
 * name (``asset``, ``time``, ``count``) in that column's first direction. */
function initialSort(value) {
  const text = String(value || "");
  const name = text.replace(/^-/, "");
  const byKey = Object.keys(SORTS).find((c) => SORTS[c].key === name);
  if (byKey) return { column: byKey, dir: text.startsWith("-") ? -1 : 1 };
  if (SORTS[name]) return { column: name, dir: text.startsWith("-") ? -1 : SORTS[name].dir };
  return { column: "state", dir: -1 };
}

export async function renderFleet(root, _params, query) {
  setTitle("Fleet");
  const refreshS = Math.min(Math.max(Number(query.get("refresh_s")) || 30, 1), 3600);
  let { column: sortKey, dir: sortDir } = initialSort(query.get("sort"));
  let cursors = [null];              // the cursor of each page up to the one shown (null: the first)
  let shown = { items: [], next_cursor: null, total: 0, counts: {} };
  let trends = new Map();            // asset_id -> recent points
  let generation = 0;                // the newest load: an older answer that arrives late is dropped
  let typing = null;

  const filter = h("select", { id: "state-filter", onchange: () => restart() },
    h("option", { value: "" }, "every state"), ...STATES.map((s) => h("option", { value: s }, stateLabel(s))));
  filter.value = STATES.includes(query.get("state")) ? query.get("state") : "";
  const causeFilter = h("select", { id: "cause-filter", onchange: () => restart() },
    h("option", { value: "" }, "every cause"), ...CAUSES.map((c) => h("option", { value: c }, causeName(c))));
  causeFilter.value = CAUSES.includes(query.get("cause")) ? query.get("cause") : "";
  const degreeFilter = h("input", { type: "number", id: "degree-filter", min: "0", max: "100", step: "1",
    inputMode: "numeric", class: "narrow", oninput: () => later(), "aria-describedby": "degree-filter-unit" });
  degreeFilter.value = query.get("min_degree_percent") || "";
  const search = h("input", { type: "search", id: "asset-search", placeholder: "e.g. WTG-0", maxLength: 64,
    oninput: () => later() });
  search.value = query.get("asset_prefix") || "";
  const updated = h("p", { class: "updated", role: "status", "aria-live": "polite" });
  const summary = h("p", { class: "summary" });
  const tableHolder = h("div", { class: "table-holder" });
  const position = h("span", { class: "pager-position" });
  const previous = h("button", { type: "button", class: "btn btn-small", id: "page-previous", onclick: () => turn(-1) },
    "Previous page");
  const next = h("button", { type: "button", class: "btn btn-small", id: "page-next", onclick: () => turn(1) },
    "Next page");
  const pager = h("nav", { class: "pager", "aria-label": "Fleet pages" }, previous, position, next);

  replace(root,
    h("div", { class: "page-head" },
      h("h1", null, "Fleet"),
      h("div", { class: "filters" },
        h("div", { class: "field field-inline" }, h("label", { htmlFor: "state-filter" }, "State"), filter),
        h("div", { class: "field field-inline" }, h("label", { htmlFor: "cause-filter" }, "Cause"), causeFilter),
        h("div", { class: "field field-inline" }, h("label", { htmlFor: "degree-filter" }, "Degree at least"),
          degreeFilter, h("span", { id: "degree-filter-unit" }, "%")),
        h("div", { class: "field field-inline" }, h("label", { htmlFor: "asset-search" }, "Asset"), search))),
    summary, tableHolder, pager, updated);

  const columns = [
    { key: "asset", label: "Asset" },
    { key: "condition", label: "Condition" },
    { key: "state", label: "State" },
    { key: "degree", label: "Degree (90 % interval)" },
    { key: "cause", label: "Most likely cause" },
    { key: "time", label: "Last record" },
    { key: "trend", label: "Trend", sortable: false },
    { key: "count", label: "Records" },
  ];

  /** The query of GET /v1/assets for the filters, the sort and a cursor. */
  function params(cursor) {
    const p = new URLSearchParams();
    p.set("limit", String(PAGE_SIZE));
    p.set("sort", `${sortDir < 0 ? "-" : ""}${SORTS[sortKey].key}`);
    if (filter.value) p.set("state", filter.value);
    if (causeFilter.value) p.set("cause", causeFilter.value);
    const degree = degreeFilter.value.trim() === "" ? NaN : Number(degreeFilter.value);
    if (Number.isFinite(degree) && degree >= 0 && degree <= 100) p.set("min_degree_percent", String(degree));
    const prefix = search.value.trim();
    const usable = /^[A-Za-z0-9._-]{1,64}$/.test(prefix);
    if (usable) p.set("asset_prefix", prefix);
    if (prefix && !usable) search.setAttribute("aria-invalid", "true");   // an asset id has no such character
    else search.removeAttribute("aria-invalid");
    if (cursor) p.set("cursor", cursor);
    return p;
  }

  /** The filters and the sort in the page's own address, so that a reload or a bookmark shows the same. */
  function remember() {
    const p = params(null);
    p.delete("limit");
    if (p.get("sort") === "-state") p.delete("sort");
    if (query.get("refresh_s")) p.set("refresh_s", query.get("refresh_s"));
    const text = p.toString();
    window.history.replaceState(null, "", `${window.location.pathname}${text ? `?${text}` : ""}`);
  }

  function setSort(key) {
    if (sortKey === key) sortDir = -sortDir;
    else {
      sortKey = key;
      sortDir = SORTS[key].dir;
    }
    drawTable();                     // the header says the new order at once; the rows follow from the service
    const button = tableHolder.querySelector(`button[data-sort="${key}"]`);
    if (button) button.focus();
    restart(key);
  }

  function row(s) {
    const href = `/console/assets/${encodeURIComponent(s.asset_id)}`;
    return h("tr", { dataset: { asset: s.asset_id, state: s.state || "" } },
      h("th", { scope: "row" }, h("a", { href }, s.asset_id)),
      h("td", { class: "condition" }, conditionCell(s.condition)),
      h("td", null, stateBadge(s.state)),
      h("td", { class: "num" }, percent(s.degree_percent),
        Array.isArray(s.interval_percent) ? h("span", { class: "muted" }, ` (${interval(s.interval_percent)})`) : null),
      h("td", null, s.cause ? [causeName(s.cause), h("span", { class: "muted" }, ` p = ${num(s.cause_probability, 2)}`)]
        : h("span", { class: "muted", title: "this diagnosis does not rank causes" }, "—")),
      h("td", null, s.latest_diagnosis_id
        ? h("a", { href: `/console/diagnoses/${encodeURIComponent(s.latest_diagnosis_id)}` }, utc(s.latest_measured_at))
        : utc(s.latest_measured_at)),
      h("td", null, sparkline(trends.get(s.asset_id) || [])),
      h("td", { class: "num" }, String(s.diagnoses)));
  }

  function filtered() {
    return Boolean(filter.value || causeFilter.value || params(null).has("min_degree_percent")
      || params(null).has("asset_prefix"));
  }

  function drawSummary() {
    const counts = shown.counts || {};
    const all = STATES.reduce((sum, s) => sum + (counts[s] || 0), 0);
    const parts = STATES.filter((s) => counts[s]).map((s) => `${counts[s].toLocaleString("en")} ${stateLabel(s)}`);
    summary.textContent = `${all.toLocaleString("en")} asset${all === 1 ? "" : "s"}`
      + (parts.length ? `: ${parts.join(", ")}` : "")
      + (shown.total !== all ? ` (${shown.total.toLocaleString("en")} shown)` : "");
    const page = cursors.length - 1;
    const first = shown.items.length ? page * PAGE_SIZE + 1 : 0;
    position.textContent = shown.total
      ? `${first.toLocaleString("en")}–${(page * PAGE_SIZE + shown.items.length).toLocaleString("en")} of ${shown.total.toLocaleString("en")}`
      : "";
    previous.disabled = page === 0;
    next.disabled = !shown.next_cursor;
    pager.hidden = !shown.total || (page === 0 && !shown.next_cursor);
  }

  function drawTable() {
    if (!shown.items.length) {
      replace(tableHolder, filtered() || cursors.length > 1
        ? message("info", "No asset matches these filters.")
        : message("info", "No diagnoses yet. ",
          hasScope("ingest") ? h("a", { href: "/console/upload" }, "Upload a record") : "Records arrive through the API."));
      return;
    }
    const head = h("tr", null, ...columns.map((c) => {
      if (c.sortable === false) return h("th", { scope: "col" }, c.label);
      const sorted = c.key === sortKey;
      return h("th", { scope: "col", "aria-sort": sorted ? (sortDir > 0 ? "ascending" : "descending") : "none" },
        h("button", { type: "button", class: "sort", dataset: { sort: c.key }, onclick: () => setSort(c.key) },
          c.label, h("span", { class: "sort-mark", "aria-hidden": "true" }, sorted ? (sortDir > 0 ? " ▲" : " ▼") : "")));
    }));
    replace(tableHolder, h("table", { class: "data fleet", id: "fleet-table" },
      h("caption", { class: "visually-hidden" }, "Assets, their latest state and degree of outer-ring looseness"),
      h("thead", null, head), h("tbody", null, ...shown.items.map(row))));
  }

  /** The page at the last cursor, and its sparklines: two requests. */
  async function load() {
    const mine = ++generation;
    const page = await api(`/v1/assets?${params(cursors[cursors.length - 1])}`);
    const ids = page.items.map((s) => s.asset_id);
    let points = new Map();
    if (ids.length) {
      const p = new URLSearchParams(ids.map((id) => ["asset_id", id]));
      p.set("limit", String(SPARK_POINTS));
      try {
        const answer = await api(`/v1/assets/trends?${p}`);
        points = new Map(answer.items.map((t) => [t.asset_id, t.points]));
      } catch (_) { /* the table without its sparklines rather than no table */ }
    }
    if (mine !== generation) return false;
    shown = page;
    trends = points;
    drawSummary();
    drawTable();
    updated.textContent = `Updated ${timeOfDay()}; refreshes every ${refreshS} s.`;
    updated.dataset.refreshes = String(Number(updated.dataset.refreshes || 0) + 1);
    return true;
  }

  function failed(err) {
    updated.textContent = `Loading failed at ${timeOfDay()}: ${err.message}`;
  }

  /** From the first page again (a filter or the sort changed); ``focusSort`` keeps the focus on its button. */
  function restart(focusSort) {
    clearTimeout(typing);
    cursors = [null];
    remember();
    load().then((drawn) => {
      if (!drawn || !focusSort) return;
      const button = tableHolder.querySelector(`button[data-sort="${focusSort}"]`);
      if (button) button.focus();
    }).catch(failed);
  }

  function later() {
    clearTimeout(typing);
    typing = setTimeout(() => restart(), TYPING_MS);
  }

  function turn(step) {
    const before = cursors.slice();
    if (step > 0 && shown.next_cursor) cursors.push(shown.next_cursor);
    else if (step < 0 && cursors.length > 1) cursors.pop();
    else return;
    load().then((drawn) => { if (drawn) (step > 0 ? next : previous).focus(); })
      .catch((err) => { cursors = before; failed(err); });
  }

  await load();
  const timer = setInterval(() => {
    if (document.hidden) return;
    load().catch((err) => { updated.textContent = `Refresh failed at ${timeOfDay()}: ${err.message}`; });
  }, refreshS * 1000);
  window.addEventListener("pagehide", () => clearInterval(timer), { once: true });
}
