// Diagnosis: the state and degree, causes, evidence; the envelope spectrum opening on the evidence (0 to 12 f_c)
// and the amplitude spectrum around the mesh frequency, both with their kinematic lines; the record's
// carrier-harmonic line ratios beside the templates'; the operating point and the record, with its download.

import { h, replace, stateBadge, percent, interval, utc, num, fixed, mostLikelyCause, causeName, facts, section,
  message, setTitle } from "../dom.js";
import { api, download, followJob, ApiError } from "../api.js";
import { spectrumChart, linesTable, ratioChart } from "../charts.js";
import { isoHeadline } from "./asset.js";

const EVIDENCE_ORDERS = 12;          // the envelope opens on 0 .. 12 f_c
const ENVELOPE_FETCH_ORDERS = 60;    // and can be zoomed out to 60 f_c at full resolution
const SIDEBAND_ORDERS = 8;           // the spectrum opens on f_m ± 8 f_c

function amplitudeByOrder(lines) {
  const out = {};
  (lines || []).forEach((l) => { out[l.order] = l.amplitude; });
  return out;
}

/** k f_c / N f_c for k = 1..10 from a features object (record or template). */
export function lineRatios(features, orders) {
  const carrier = amplitudeByOrder(features.carrier_harmonics);
  const path = amplitudeByOrder(features.planet_pass_harmonics)[1];
  return orders.map((k) => (Number.isFinite(carrier[k]) && path > 0 ? carrier[k] / path : null));
}

/** Template features at ``degree``: line amplitudes interpolated linearly between the bank's two nearest degrees
 *  (as the estimator does), or the nearest degree outside the bank. */
export function templateAt(features, degree) {
  const bank = [...features].sort((a, b) => a.degree_percent - b.degree_percent);
  if (!bank.length) return null;
  if (degree <= bank[0].degree_percent) return { features: bank[0], label: `${fixed(bank[0].degree_percent, 0)} %` };
  const last = bank[bank.length - 1];
  if (degree >= last.degree_percent) return { features: last, label: `${fixed(last.degree_percent, 0)} %` };
  const i = bank.findIndex((f) => f.degree_percent >= degree);
  const [a, b] = [bank[i - 1], bank[i]];
  const w = (degree - a.degree_percent) / (b.degree_percent - a.degree_percent);
  const mix = (la, lb) => {
    const bo = amplitudeByOrder(lb);
    return (la || []).map((l) => ({ ...l, amplitude: (1 - w) * l.amplitude + w * (bo[l.order] ?? l.amplitude) }));
  };
  return {
    features: { degree_percent: degree, carrier_harmonics: mix(a.carrier_harmonics, b.carrier_harmonics),
      planet_pass_harmonics: mix(a.planet_pass_harmonics, b.planet_pass_harmonics) },
    label: `${fixed(degree, 1)} % (between ${fixed(a.degree_percent, 0)} and ${fixed(b.degree_percent, 0)} %)`,
  };
}

// ------------------------------------------------------------------ the causes, as a drivetrain engineer reads them
// Each cause's ``parameter`` (docs/api.md, severity.causes) becomes short facts in words and rounded numbers: the
// keys a cause is known to carry are read by name, any other key (a future cause's) as "key: value". Never JSON.

const CAUSE_PHRASE = {
  healthy: "the planets pass the sensor alike",
  unexplained: "none of the modelled causes fits the lines",
};
const FAMILY_WORDS = {
  healthy: "healthy", load_sharing: "load sharing", torque_ripple: "torque ripple",
  looseness: "looseness", looseness_1: "one planet loose", looseness_2: "two planets loose",
  looseness_all: "every planet loose", unexplained: "unexplained",
};
const LOOSE_COUNT = { 1: "one planet", 2: "two planets", all: "every planet" };
// a key's unit suffix, read off its name (degree_percent, eccentric_distance_mm, ...)
const UNITS = [["_percent", "%"], ["_mm", "mm"], ["_um", "µm"], ["_hz", "Hz"], ["_rpm", "rpm"], ["_kw", "kW"],
  ["_nm", "N·m"], ["_s", "s"]];

const isNumber = (v) => typeof v === "number" && Number.isFinite(v);
const isPair = (v) => Array.isArray(v) && v.length === 2 && v.every(isNumber);

/** A percentage's number: one decimal, or two significant digits below 1 (a small ripple is not 0.0 %). */
function pctNumber(value) {
  if (!isNumber(value)) return "—";
  return Math.abs(value) >= 1 || value === 0 ? fixed(value, 1) : num(value, 2);
}

/** "planet 2", "planets 1 and 3", "planets 1, 2 and 4" (1-based, as the API numbers them). */
export function planetsText(planets) {
  const list = (Array.isArray(planets) ? planets : [planets])
    .filter((p) => isNumber(p) || (typeof p === "string" && p)).map(String);
  if (!list.length) return null;
  if (list.length === 1) return `planet ${list[0]}`;
  return `planets ${list.slice(0, -1).join(", ")} and ${list[list.length - 1]}`;
}

/** A key in words and the unit its name ends with: "eccentric_distance_mm" → ["eccentric distance", "mm"]. */
function keyWords(key) {
  const unit = UNITS.find(([suffix]) => key.toLowerCase().endsWith(suffix) && key.length > suffix.length);
  const stem = unit ? key.slice(0, -unit[0].length) : key;
  return [stem.replace(/_/g, " "), unit ? unit[1] : null];
}

/** Any value, readably: numbers to 3 significant digits, pairs as a range, lists and objects as "key: value". */
export function readable(value, unit = null) {
  const withUnit = (text) => (unit ? `${text}\u00a0${unit}` : text);   // no line break before the unit
  if (value === null || value === undefined) return "—";
  if (typeof value === "boolean") return value ? "yes" : "no";
  if (isNumber(value)) return withUnit(num(value, 3));
  if (typeof value !== "object") return String(value);
  if (isPair(value)) return withUnit(`${num(value[0], 3)}–${num(value[1], 3)}`);
  if (Array.isArray(value)) return value.length ? value.map((v) => readable(v, unit)).join(", ") : "none";
  const entries = Object.entries(value);
  return entries.length ? entries.map(([k, v]) => keyValue(k, v)).join(", ") : "none";
}

/** "eccentric distance: 5.75 mm", "best fit (family: looseness_1, chi2: 3.2)". */
function keyValue(key, value) {
  const [words, unit] = keyWords(key);
  const nested = value !== null && typeof value === "object" && !Array.isArray(value) && Object.keys(value).length;
  return nested ? `${words} (${readable(value, unit)})` : `${words}: ${readable(value, unit)}`;
}

function looseFacts(par) {
  const out = [];
  if (isNumber(par.degree_percent)) {
    let text = `degree ${percent(par.degree_percent)}`;
    if (isPair(par.interval_percent)) text += ` (90 % interval ${interval(par.interval_percent)})`;
    out.push(text);
  }
  if (par.beyond_loss_of_contact === true) out.push("beyond loss of contact");
  if (isNumber(par.eccentric_distance_mm)) out.push(`eccentric distance ${fixed(par.eccentric_distance_mm, 2)}\u00a0mm`);
  if (par.loose_planets !== null && par.loose_planets !== undefined) {
    const count = LOOSE_COUNT[par.loose_planets] || `${par.loose_planets} planets`;
    const probs = par.loose_planets_probability && typeof par.loose_planets_probability === "object"
      ? par.loose_planets_probability : {};
    const p = probs[par.loose_planets];
    const others = Object.entries(probs).filter(([k, v]) => k !== String(par.loose_planets) && isNumber(v))
      .map(([k, v]) => `${LOOSE_COUNT[k] || `${k} planets`} ${fixed(v, 2)}`);
    let text = `${count} loose`;
    if (isNumber(p)) text += ` (probability ${fixed(p, 2)}${others.length ? `; ${others.join(", ")}` : ""})`;
    out.push(text);
  }
  return [out, ["degree_percent", "interval_percent", "beyond_loss_of_contact", "eccentric_distance_mm",
    "loose_planets", "loose_planets_probability"]];
}

function loadSharingFacts(par) {
  const out = [];
  if (isNumber(par.k_gamma)) {
    let text = `K_γ ${fixed(par.k_gamma, 3)}`;
    if (isPair(par.k_gamma_interval)) {
      text += ` (90 % interval ${fixed(par.k_gamma_interval[0], 3)}–${fixed(par.k_gamma_interval[1], 3)})`;
    }
    if (isNumber(par.torque_ratio)) text += ` at ${fixed(100 * par.torque_ratio, 0)} % of rated torque`;
    out.push(text);
  }
  // as the evidence does: the rated-torque value where the record's torque is more than 5 % from rated
  if (isNumber(par.k_gamma_at_rated_torque) && isNumber(par.torque_ratio) && Math.abs(par.torque_ratio - 1) > 0.05) {
    let text = `K_γ ${fixed(par.k_gamma_at_rated_torque, 3)} at rated torque`;
    const pair = par.k_gamma_at_rated_torque_interval;
    if (isPair(pair)) text += ` (${fixed(pair[0], 3)}–${fixed(pair[1], 3)})`;
    out.push(text);
  }
  if (isNumber(par.load_asymmetry)) {
    let text = `load asymmetry S ${fixed(par.load_asymmetry, 2)}`;
    if (isPair(par.load_asymmetry_interval)) {
      text += ` (${fixed(par.load_asymmetry_interval[0], 2)}–${fixed(par.load_asymmetry_interval[1], 2)})`;
    }
    out.push(text);
  }
  return [out, ["k_gamma", "k_gamma_interval", "load_asymmetry", "load_asymmetry_interval", "torque_ratio",
    "k_gamma_at_rated_torque", "k_gamma_at_rated_torque_interval", "load_asymmetry_at_rated_torque",
    "load_asymmetry_at_rated_torque_interval"]];
}

function torqueRippleFacts(par) {
  // ripple_1p_percent (and a ripple_3p_percent, ripple_3p_interval_percent, should the model add one)
  const out = [];
  const used = [];
  const orders = Object.keys(par).map((k) => k.match(/^ripple_(\d+p)_percent$/i)).filter(Boolean);
  orders.forEach((m, i) => {
    const order = m[1].toUpperCase();
    let text = `${order} ripple ${pctNumber(par[m[0]])} % of the mean torque`;
    const own = `ripple_${m[1]}_interval_percent`;
    const iv = isPair(par[own]) ? par[own] : i === 0 && isPair(par.interval_percent) ? par.interval_percent : null;
    if (iv) text += ` (90 % interval ${pctNumber(iv[0])}–${pctNumber(iv[1])} %)`;
    out.push(text);
    used.push(m[0], own);
  });
  if (orders.length) used.push("interval_percent");
  return [out, used];
}

function unexplainedFacts(par) {
  const fit = par.best_fit && typeof par.best_fit === "object" && !Array.isArray(par.best_fit) ? par.best_fit : null;
  if (!fit || !Object.keys(fit).length) return [[CAUSE_PHRASE.unexplained], ["best_fit"]];
  // how well the nearest modelled cause fits the lines
  const parts = [`best fit ${fit.family ? FAMILY_WORDS[fit.family] || causeName(fit.family) : "—"}`];
  if (isNumber(fit.chi2)) {
    parts.push(`χ² = ${num(fit.chi2, 3)}${isNumber(fit.dof) ? ` over ${fit.dof} reads` : ""}`
      + `${isNumber(fit.p_value) ? ` (p = ${num(fit.p_value, 2)})` : ""}`);
  }
  if (isNumber(fit.worst_line)) parts.push(`worst line ${fit.worst_line} f_c`);
  if (isNumber(fit.gain)) parts.push(`path gain ${num(fit.gain, 3)}`);
  const rest = Object.fromEntries(Object.entries(fit).filter(([k]) =>
    !["family", "chi2", "dof", "p_value", "worst_line", "gain"].includes(k)));
  if (Object.keys(rest).length) parts.push(readable(rest));
  return [[parts.length > 1 ? `${parts[0]}: ${parts.slice(1).join(", ")}` : parts[0]], ["best_fit"]];
}

const CAUSE_FACTS = { looseness: looseFacts, load_sharing: loadSharingFacts, torque_ripple: torqueRippleFacts,
  unexplained: unexplainedFacts };

/** The facts of one cause's estimate, in words: a list of short strings (empty when there is nothing to say).
 *  ``located``: the planets the diagnosis locates (``severity.planet.planets``, with a keyphasor), for looseness. */
export function causeFacts(cause, located = null) {
  const raw = cause.parameter ?? {};
  if (typeof raw !== "object" || Array.isArray(raw)) return [readable(raw)];
  const reader = CAUSE_FACTS[cause.cause];
  const [facts, used] = reader ? reader(raw) : [[], []];
  if (!facts.length && CAUSE_PHRASE[cause.cause]) facts.push(CAUSE_PHRASE[cause.cause]);
  // the planets a cause names, whichever the cause
  for (const key of ["planets", "planet"]) {
    const where = planetsText(raw[key]);
    if (where) { facts.push(`at ${where}`); used.push(key); break; }
  }
  const where = located && !used.includes("planets") && !used.includes("planet") ? planetsText(located) : null;
  if (where) facts.push(`at ${where}`);
  for (const [key, value] of Object.entries(raw)) {
    if (!used.includes(key)) facts.push(keyValue(key, value));
  }
  return facts;
}

function causesSection(causes, located) {
  const sorted = [...causes].sort((a, b) => b.probability - a.probability);
  return section("Causes", { id: "causes" },
    h("ul", { class: "causes" }, ...sorted.map((c, i) => {
      const id = `cause-${i}`;
      const facts = causeFacts(c, c.cause === "looseness" ? located : null);
      return h("li", { dataset: { cause: c.cause } },
        h("label", { htmlFor: id }, causeName(c.cause)),
        h("meter", { id, min: 0, max: 1, value: Number(c.probability) || 0 }),
        h("span", { class: "num" }, num(c.probability, 2)),
        facts.length ? h("span", { class: "cause-facts" }, facts.join("; ")) : null);
    })));
}

function baselineChange(baseline) {
  const change = baseline.change || {};
  return section("Change since the baseline", { id: "baseline-change" },
    facts([["baseline", String(baseline.baseline_id ?? "—")],
      ["change of degree", percent(change.degree_percent)],
      ["its interval", interval(change.interval_percent)],
      ["significant", baseline.significant === undefined ? "—" : baseline.significant ? "yes" : "no"]]));
}

async function pendingView(root, doc) {
  const bar = h("progress", { id: "job-progress", max: 1, value: 0 });
  const text = h("p", { role: "status", "aria-live": "polite" }, "Queued.");
  replace(root, h("h1", null, `Diagnosis of ${doc.asset_id}`),
    h("div", { class: "field" }, h("label", { htmlFor: "job-progress" }, "Progress"), bar), text);
  const job = await followJob(doc.job_id, (j) => {
    bar.value = j.progress;
    text.textContent = `${j.status}${j.waiting_for ? ", building the templates of its operating point" : ""} (${Math.round(j.progress * 100)} %)`;
  });
  return job;
}

export async function renderDiagnosis(root, [diagnosisId]) {
  const path = `/v1/diagnoses/${encodeURIComponent(diagnosisId)}`;
  let doc = await api(path);
  setTitle(`${doc.asset_id} ${utc(doc.measured_at)}`);
  if (doc.status === "pending" && doc.job_id) {
    await pendingView(root, doc);
    doc = await api(path);
  }
  const assetLink = h("a", { href: `/console/assets/${encodeURIComponent(doc.asset_id)}` }, doc.asset_id);
  if (doc.status !== "done") {
    replace(root, h("h1", null, "Diagnosis of ", assetLink), stateBadge(doc.status),
      message("error", `The diagnosis ${doc.status}: ${(doc.error && (doc.error.detail || doc.error.title)) || "no reason given"}`));
    return;
  }
  const sev = doc.severity || {};
  const op = doc.operating_point || {};
  const features = doc.features || {};
  const quality = doc.quality || sev.quality || null;
  const loose = sev.looseness && sev.looseness.probability !== undefined ? sev.looseness : null;
  const fc = op.carrier_hz;
  const fm = op.mesh_hz;
  const planets = fc > 0 ? Math.round(op.planet_pass_hz / fc) : null;
  const cause = mostLikelyCause(sev);
  const iso = isoHeadline(doc.iso_10816_21);

  const envelopeHolder = h("div", { class: "chart-holder" }, h("p", { class: "loading" }, "Loading the envelope spectrum…"));
  const spectrumHolder = h("div", { class: "chart-holder" }, h("p", { class: "loading" }, "Loading the spectrum…"));
  const ratioHolder = h("div", { class: "chart-holder" }, h("p", { class: "loading" }, "Loading the templates…"));
  const downloadStatus = h("span", { class: "muted", role: "status", "aria-live": "polite" });
  const downloadButton = h("button", { type: "button", class: "btn", id: "download-record", onclick: async () => {
    downloadStatus.textContent = "Downloading…";
    try {
      const name = await download(`${path}/record`, `${doc.id}.${doc.record.format}`);
      downloadStatus.textContent = ` Saved as ${name}.`;
    } catch (err) {
      downloadStatus.textContent = ` Download failed: ${err.message}`;
    }
  } }, "Download the record");

  replace(root,
    h("div", { class: "page-head" },
      h("h1", null, "Diagnosis of ", assetLink, h("span", { class: "muted" }, ` at ${utc(doc.measured_at)}`))),
    h("div", { class: "cards" },
      h("div", { class: "card" }, h("p", { class: "card-label" }, "State"), stateBadge(sev.state),
        h("p", { class: "muted" }, sev.state ? `probability ${num(sev.confidence, 2)}` : "no verdict: the record's quality is bad")),
      quality ? h("div", { class: "card", id: "quality" }, h("p", { class: "card-label" }, "Record quality"),
        h("p", { class: "card-value" }, quality.level),
        h("p", { class: "muted" }, (quality.reasons || []).length
          ? quality.reasons.map((r) => r.code.replaceAll("_", " ")).join(", ") : "no finding")) : null,
      loose ? h("div", { class: "card", id: "looseness" }, h("p", { class: "card-label" }, "If loose"),
        h("p", { class: "card-value" }, loose.degree_percent !== null && loose.degree_percent !== undefined
          ? percent(loose.degree_percent) : "—"),
        h("p", { class: "muted" }, `90 % interval ${interval(loose.interval_percent)}; probability of looseness ${num(loose.probability, 2)}`)) : null,
      h("div", { class: "card" }, h("p", { class: "card-label" }, "Looseness degree"),
        h("p", { class: "card-value", id: "degree" }, percent(sev.degree_percent)),
        h("p", { class: "muted" }, `90 % interval ${interval(sev.interval_percent)}`)),
      h("div", { class: "card" }, h("p", { class: "card-label" }, "Eccentric distance"),
        h("p", { class: "card-value" }, sev.eccentric_distance_mm !== undefined ? `${fixed(sev.eccentric_distance_mm, 2)} mm` : "—")),
      h("div", { class: "card" }, h("p", { class: "card-label" }, "Most likely cause"),
        h("p", { class: "card-value" }, cause ? causeName(cause.cause) : "—"),
        h("p", { class: "muted" }, cause ? `probability ${num(cause.probability, 2)}` : "causes not ranked by this diagnosis")),
      iso ? h("div", { class: "card" }, h("p", { class: "card-label" }, "ISO 10816-21"),
        h("p", { class: "card-value" }, `zone ${iso.zone || "—"}`),
        h("p", { class: "muted" }, `${num(iso.value, 3)} ${iso.unit}, ${iso.band || ""}`)) : null),
    Array.isArray(sev.causes) && sev.causes.length
      ? causesSection(sev.causes, sev.planet && Array.isArray(sev.planet.planets) ? sev.planet.planets : null) : null,
    sev.baseline ? baselineChange(sev.baseline) : null,
    section("Evidence", { id: "evidence" },
      doc.evidence && doc.evidence.length ? h("ol", { class: "evidence" }, ...doc.evidence.map((e) => h("li", null, e)))
        : h("p", { class: "muted" }, "No evidence sentences.")),
    section("Envelope spectrum", { id: "envelope" }, envelopeHolder),
    section("Spectrum around the mesh frequency", { id: "spectrum" }, spectrumHolder),
    section("Carrier-harmonic line ratios", { id: "ratios" }, ratioHolder),
    h("div", { class: "columns" },
      section("Operating point", { id: "operating-point" }, facts([
        ["carrier speed", `${num(op.speed_rpm, 5)} rpm`],
        ["speed from", h("span", { id: "speed-source" }, `${op.speed_source || "—"}${op.speed_source === "estimated"
          ? ` (± ${num(op.speed_uncertainty_rpm, 2)} rpm, from the record's line structure)` : op.speed_source === "metadata"
            ? " (given with the record)" : op.speed_source === "refined"
              ? ` (told ${num(op.speed_told_rpm, 5)} ± ${num(op.speed_told_uncertainty_rpm, 2)} rpm, refined from the record's lines to ± ${num(op.speed_uncertainty_rpm, 2)} rpm)` : ""}`)],
        ["power", h("span", { id: "power-source" }, op.power_kw === undefined || op.power_kw === null ? "—"
          : op.power_source === "marginalised" ? `not given: about ${num(op.power_kw, 4)} kW, the verdict averaged over the plausible powers`
            : `${num(op.power_kw, 4)} kW${op.power_uncertainty_kw ? ` ± ${num(op.power_uncertainty_kw, 2)} kW (told)` : " (told, taken as exact)"}`)],
        ["carrier frequency f_c", `${fixed(fc, 4)} Hz`],
        ["mesh frequency f_m", `${fixed(fm, 3)} Hz`],
        ["planet pass N f_c", `${fixed(op.planet_pass_hz, 4)} Hz${planets ? ` (N = ${planets})` : ""}`],
        ["templates made at", op.template_speed_rpm ? `${num(op.template_speed_rpm, 5)} rpm, ${num(op.template_power_kw, 4)} kW` : "—"],
        ["method", sev.method || "—"],
      ])),
      section("Record", { id: "record" }, facts([
        ["samples", String(doc.record.samples)],
        ["sampling rate", `${num(doc.record.fs_hz, 6)} Hz`],
        ["duration", `${fixed(doc.record.duration_s, 2)} s`],
        ["format", doc.record.format],
        ["channel", doc.record.channel === null || doc.record.channel === undefined ? "—" : h("code", { id: "record-channel" }, doc.record.channel)],
        ["SHA-256", h("code", { class: "hash" }, doc.record.sha256)],
        ["RMS, peak", `${num(features.rms, 3)} m/s², ${num(features.peak, 3)} m/s²`],
        ["crest factor, kurtosis", `${num(features.crest_factor, 3)}, ${num(features.kurtosis, 3)}`],
        ["envelope band", features.envelope_band_hz ? `${num(features.envelope_band_hz[0], 4)}–${num(features.envelope_band_hz[1], 4)} Hz` : "—"],
        ["fault-to-path ratio (V6)", num(features.fault_to_path_ratio, 3)],
        ["received", utc(doc.received_at)],
      ]), h("p", null, downloadButton, downloadStatus))));

  await Promise.all([
    envelopeChart(envelopeHolder, path, fc, planets),
    meshChart(spectrumHolder, path, fc, fm),
    ratios(ratioHolder, doc, fc, planets),
  ]);
}

async function envelopeChart(holder, path, fc, planets) {
  try {
    const fmax = fc > 0 ? ENVELOPE_FETCH_ORDERS * fc : undefined;
    const env = await api(`${path}/envelope${fmax ? `?fmax_hz=${fmax}` : ""}`);
    const top = env.frequency_hz.length ? env.frequency_hz[env.frequency_hz.length - 1] : 1;
    const views = fc > 0 ? [
      { label: `Evidence 0–${EVIDENCE_ORDERS} f_c`, range: [0, (EVIDENCE_ORDERS + 0.5) * fc] },
      { label: "0–30 f_c", range: [0, 30.5 * fc] },
      { label: `0–${ENVELOPE_FETCH_ORDERS} f_c`, range: [0, top] }] : [{ label: "Full range", range: [0, top] }];
    const chart = spectrumChart({ id: "envelope-chart", title: "Envelope spectrum with the carrier (k f_c) and planet-pass (m N f_c) lines",
      freq: env.frequency_hz, amp: env.amplitude, lines: env.lines, views, seriesLabel: "envelope spectrum", log: false });
    const path1 = env.lines.find((l) => l.kind === "planet_pass" && l.order === 1);
    replace(holder, chart.element,
      h("p", { class: "hint" }, "Drag across the chart to zoom, shift-drag to pan; click it, then use the wheel or the arrow, + and − keys. Double-click returns to the evidence."),
      h("details", { class: "lines" }, h("summary", null, `The ${env.lines.length} marked lines`),
        linesTable("Envelope lines read by the analysis", env.lines,
          { reference: path1 ? { amplitude: path1.amplitude, label: "N f_c" } : null })));
    chart.mount();
  } catch (err) {
    replace(holder, message("error", `The envelope spectrum is not available: ${err.message}`));
  }
}

async function meshChart(holder, path, fc, fm) {
  try {
    const fmax = fm > 0 && fc > 0 ? 2 * fm + 10 * fc : undefined;
    const spec = await api(`${path}/spectrum${fmax ? `?fmax_hz=${fmax}` : ""}`);
    const top = spec.frequency_hz.length ? spec.frequency_hz[spec.frequency_hz.length - 1] : 1;
    const views = fm > 0 && fc > 0 ? [
      { label: `f_m ± ${SIDEBAND_ORDERS} f_c`, range: [fm - (SIDEBAND_ORDERS + 0.5) * fc, fm + (SIDEBAND_ORDERS + 0.5) * fc] },
      { label: "0–2 f_m", range: [0, top] }] : [{ label: "Full range", range: [0, top] }];
    const chart = spectrumChart({ id: "spectrum-chart", title: "Amplitude spectrum around the mesh frequency f_m with its sidebands f_m ± k f_c",
      freq: spec.frequency_hz, amp: spec.amplitude, lines: spec.lines, views, seriesLabel: "amplitude spectrum" });
    const mesh = spec.lines.find((l) => l.kind === "mesh_sideband" && l.order === 0);
    replace(holder, chart.element,
      h("details", { class: "lines" }, h("summary", null, `The ${spec.lines.length} marked lines`),
        linesTable("Mesh line and sidebands read by the analysis", spec.lines,
          { reference: mesh ? { amplitude: mesh.amplitude, label: "f_m" } : null })));
    chart.mount();
  } catch (err) {
    replace(holder, message("error", `The spectrum is not available: ${err.message}`));
  }
}

async function ratios(holder, doc, fc, planets) {
  const sev = doc.severity || {};
  const orders = Array.from({ length: 10 }, (_, i) => i + 1);
  const pathOrders = planets ? orders.filter((k) => k % planets === 0) : [];
  const sources = [{ label: "this record", values: lineRatios(doc.features || {}, orders) }];
  let note = null;
  if (sev.template_set_id) {
    try {
      const set = await api(`/v1/templates/${encodeURIComponent(sev.template_set_id)}`);
      const bank = set.features || [];
      const healthy = bank.find((f) => f.degree_percent === 0);
      if (healthy) sources.push({ label: "healthy template (0 %)", values: lineRatios(healthy, orders) });
      const fit = templateAt(bank, sev.degree_percent);
      if (fit) sources.push({ label: `best-fitting template, ${fit.label}`, values: lineRatios(fit.features, orders) });
      note = `Template set ${sev.template_set_id.slice(0, 12)}… at ${num(set.speed_rpm, 4)} rpm, ${num(set.power_kw, 4)} kW.`;
    } catch (err) {
      note = err instanceof ApiError && err.status === 404 ? "The template set is no longer stored."
        : `The templates are not available: ${err.message}`;
    }
  }
  // competing causes, when the estimator reports their line ratios (causes[].line_ratios: by order k = 1..10)
  for (const c of sev.causes || []) {
    if (["looseness", "healthy"].includes(c.cause) || !Array.isArray(c.line_ratios)) continue;
    const values = orders.map((k) => {
      const entry = c.line_ratios.find((r) => r && r.order === k);
      return entry ? entry.ratio : c.line_ratios[k - 1] ?? null;
    });
    sources.push({ label: `${causeName(c.cause)} (p = ${num(c.probability, 2)})`, values: values.map(Number) });
  }
  const chart = ratioChart({ title: "Line ratios k f_c ÷ N f_c: the record beside the templates", orders, sources, pathOrders });
  const table = h("table", { class: "data", id: "ratio-table" },
    h("caption", null, "k f_c ÷ N f_c (lines below 1e-5 of N f_c are drawn at 1e-5)"),
    h("thead", null, h("tr", null, h("th", { scope: "col" }, "k"), ...sources.map((s) => h("th", { scope: "col" }, s.label)))),
    h("tbody", null, ...orders.map((k, i) => h("tr", { class: pathOrders.includes(k) ? "path-order" : null },
      h("th", { scope: "row" }, `${k} f_c${pathOrders.includes(k) ? ` = ${k / planets} N f_c` : ""}`),
      ...sources.map((s) => h("td", { class: "num" }, num(s.values[i], 3)))))));
  replace(holder, chart.element, note ? h("p", { class: "muted" }, note) : null,
    h("details", { class: "lines" }, h("summary", null, "The ratios as numbers"), table));
  chart.mount();
}
