// Reference spectra: two gearbox configurations side by side (preset and overrides, speed, power, fault), each
// simulated by the joint model (POST /v1/simulations) into its spectrum and envelope, with the kinematics table
// (POST /v1/kinematics) and the simulated signal to download. The two columns zoom and pan together.

import { h, replace, message, fixed, num, setTitle } from "../dom.js";
import { api, download, followJob, hasScope, ApiError } from "../api.js";
import { spectrumChart, chartGroup } from "../charts.js";

const KINEMATIC_NAMES = {
  carrier: "carrier f_c", mesh: "mesh f_m", sun: "sun", sun_relative: "sun, relative to the carrier",
  planet_spin: "planet spin (in the carrier)", planet_spin_absolute: "planet spin (absolute)", planet_pass: "planet pass N f_c",
  cage: "bearing cage", roller_pass_outer: "roller pass, outer race", roller_pass_inner: "roller pass, inner race",
  roller_spin: "roller spin",
};

/** The lines a ring sensor should show, from the kinematics table. */
export function kinematicLines(kin) {
  const fc = kin.frequencies_hz.carrier;
  const fm = kin.frequencies_hz.mesh;
  const fp = kin.frequencies_hz.planet_pass;
  const envelope = [];
  for (let k = 1; k <= 10; k++) envelope.push({ kind: "carrier_harmonic", order: k, hz: k * fc, label: `${k} f_c` });
  for (let m = 1; m <= 5; m++) envelope.push({ kind: "planet_pass", order: m, hz: m * fp, label: `${m} N f_c` });
  const spectrum = [{ kind: "mesh", order: 1, hz: fm, label: "f_m" }];
  for (let k = -6; k <= 6; k++) {
    if (k) spectrum.push({ kind: "mesh_sideband", order: k, hz: fm + k * fc, label: `f_m${k > 0 ? "+" : "-"}${Math.abs(k)}f_c` });
  }
  return { envelope, spectrum, fc, fm };
}

function panel(key, presets, defaults, groups) {
  const id = (name) => `${key}-${name}`;
  const errors = {};
  const control = (name, label, el, help) => {
    el.id = id(name);
    errors[name] = h("p", { class: "field-error", id: id(`${name}-error`) });
    el.setAttribute("aria-describedby", [help ? id(`${name}-help`) : null, id(`${name}-error`)].filter(Boolean).join(" "));
    return h("div", { class: "field" }, h("label", { htmlFor: el.id }, label), el,
      help ? h("p", { class: "help", id: id(`${name}-help`) }, help) : null, errors[name]);
  };
  const c = {
    preset: h("select", null, ...presets.map((p) => h("option", { value: p.name }, p.name))),
    overrides: h("textarea", { rows: 2, spellcheck: false, placeholder: "{\"gears\": {\"planets\": 4}}" }),
    speed_rpm: h("input", { type: "number", step: "any", value: String(defaults.speed_rpm), inputMode: "decimal" }),
    power_kw: h("input", { type: "number", step: "any", inputMode: "decimal" }),
    planet: h("input", { type: "number", min: 1, step: 1, value: "1" }),
    degree_percent: h("input", { type: "number", min: 0, max: 99, step: "any", value: String(defaults.degree_percent) }),
    duration_s: h("input", { type: "number", min: 1, step: "any", value: String(defaults.duration_s) }),
    fs_hz: h("input", { type: "number", step: "any", value: "5120" }),
  };
  const formError = h("div", { class: "form-error", role: "alert" });
  const status = h("p", { role: "status", "aria-live": "polite", class: "muted", id: id("status") });
  const results = h("div", { class: "results", id: id("results") });
  const button = h("button", { type: "submit", class: "btn btn-primary", id: id("run") },
    hasScope("simulate") ? `Simulate ${key.toUpperCase()}` : `Kinematics of ${key.toUpperCase()}`);
  const form = h("form", { class: "reference-form", novalidate: true, "aria-labelledby": id("h") },
    h("h2", { id: id("h") }, `Configuration ${key.toUpperCase()}`),
    h("fieldset", null, h("legend", null, "Gearbox"),
      control("preset", "Preset", c.preset),
      control("overrides", "Overrides (JSON)", c.overrides, "optional: preset fields to change")),
    h("fieldset", null, h("legend", null, "Operating point"),
      control("speed_rpm", "Carrier speed [rpm]", c.speed_rpm),
      control("power_kw", "Power [kW]", c.power_kw, "empty: rated")),
    h("fieldset", null, h("legend", null, "Fault"),
      control("planet", "Loose planet", c.planet),
      control("degree_percent", "Looseness degree [%]", c.degree_percent, "0: healthy")),
    h("fieldset", null, h("legend", null, "Record"),
      control("duration_s", "Duration [s]", c.duration_s),
      control("fs_hz", "Sampling rate [Hz]", c.fs_hz)),
    formError, h("div", { class: "actions" }, button), status);

  function clearErrors() {
    formError.textContent = "";
    Object.entries(errors).forEach(([name, el]) => { el.textContent = ""; c[name].removeAttribute("aria-invalid"); });
  }

  function fieldOf(loc) {
    const at = (loc || []).map(String).filter((p) => p !== "body");
    if (at[0] === "gearbox") return "overrides";
    if (at[0] === "fault") return at[1] === "planet" ? "planet" : "degree_percent";
    return c[at[0]] ? at[0] : null;
  }

  function showError(name, msg) {
    if (!name || !errors[name]) {
      formError.appendChild(h("p", null, msg));
      return;
    }
    errors[name].textContent = msg;
    c[name].setAttribute("aria-invalid", "true");
  }

  function request() {
    const body = { gearbox: { preset: c.preset.value }, fault: {} };
    const problems = [];
    const text = c.overrides.value.trim();
    if (text) {
      try {
        const extra = JSON.parse(text);
        if (!extra || typeof extra !== "object" || Array.isArray(extra)) throw new Error("not an object");
        Object.assign(body.gearbox, extra);
      } catch (err) {
        problems.push(["overrides", `not a JSON object: ${err.message}`]);
      }
    }
    for (const name of ["speed_rpm", "power_kw", "duration_s", "fs_hz", "planet", "degree_percent"]) {
      const raw = c[name].value.trim();
      if (raw === "") {
        if (name !== "power_kw") problems.push([name, "enter a number"]);
        continue;
      }
      const value = Number(raw);
      if (!Number.isFinite(value)) problems.push([name, "not a number"]);
      else if (name === "planet" || name === "degree_percent") body.fault[name] = value;
      else body[name] = value;
    }
    return { body, problems };
  }

  function kinematicsTable(kin) {
    return h("table", { class: "data kinematics", id: id("kinematics") },
      h("caption", null, `Kinematics at ${num(kin.speed_rpm, 4)} rpm`),
      h("thead", null, h("tr", null, h("th", { scope: "col" }, "frequency"), h("th", { scope: "col" }, "[Hz]"),
        h("th", { scope: "col" }, "seen in the frame of"))),
      h("tbody", null, ...Object.entries(kin.frequencies_hz).map(([name, hz]) => h("tr", null,
        h("th", { scope: "row" }, KINEMATIC_NAMES[name] || name.replace(/_/g, " ")),
        h("td", { class: "num" }, fixed(hz, 4)), h("td", null, (kin.frames || {})[name] || "")))));
  }

  async function run() {
    clearErrors();
    const { body, problems } = request();
    if (problems.length) {
      problems.forEach(([n, m]) => showError(n, m));
      return;
    }
    button.disabled = true;
    status.textContent = "Computing the kinematics…";
    const charts = [];
    try {
      const kin = await api("/v1/kinematics", { method: "POST", body: { gearbox: body.gearbox, speed_rpm: body.speed_rpm } });
      const lines = kinematicLines(kin);
      const table = kinematicsTable(kin);
      if (!hasScope("simulate")) {
        replace(results, table);
        status.textContent = "Kinematics only: this key lacks the simulate scope.";
        return;
      }
      status.textContent = "Simulating…";
      body.outputs = ["spectrum", "envelope"];
      body.fmax_hz = 2 * lines.fm + 10 * lines.fc;
      let sim = await api("/v1/simulations", { method: "POST", body });
      if (sim._status === 202) {
        await followJob(sim.job_id, (j) => { status.textContent = `Simulating… ${Math.round(j.progress * 100)} %`; });
        sim = await api(`/v1/simulations/${encodeURIComponent(sim.simulation_id)}`);
      }
      if (sim.status !== "done") throw new Error(`the simulation ${sim.status}`);
      const env = spectrumChart({ id: id("envelope-chart"), title: `${key.toUpperCase()}: envelope spectrum`, log: false,
        freq: sim.envelope.frequency_hz, amp: sim.envelope.amplitude, lines: lines.envelope, group: groups.envelope,
        seriesLabel: "envelope spectrum", height: 260,
        views: [{ label: "0–12 f_c", range: [0, 12.5 * lines.fc] }, { label: "0–30 f_c", range: [0, 30.5 * lines.fc] }] });
      const spec = spectrumChart({ id: id("spectrum-chart"), title: `${key.toUpperCase()}: amplitude spectrum around f_m`,
        freq: sim.spectrum.frequency_hz, amp: sim.spectrum.amplitude, lines: lines.spectrum, group: groups.spectrum,
        seriesLabel: "amplitude spectrum", height: 260,
        views: [{ label: "f_m ± 8 f_c", range: [lines.fm - 8.5 * lines.fc, lines.fm + 8.5 * lines.fc] },
          { label: "0–2 f_m", range: [0, body.fmax_hz] }] });
      charts.push(env, spec);
      const downloads = h("p", { class: "downloads" }, "Signal: ",
        ...["csv", "npy", "wav"].map((format) => h("button", { type: "button", class: "btn btn-small",
          onclick: () => download(`${sim.signal_url}?format=${format}`, `${sim.id}.${format}`)
            .catch((err) => { status.textContent = `Download failed: ${err.message}`; }) }, `Download ${format}`)));
      const summary = sim.summary || {};
      replace(results, env.element, spec.element, downloads,
        h("p", { class: "muted" }, `Simulated ${fixed(summary.duration_s, 1)} s at ${num(summary.fs_hz, 5)} Hz: RMS ${num(summary.rms_m_s2, 3)} m/s², `
          + `${num(summary.wall_time_s, 2)} s of computing.`), table);
      charts.forEach((x) => x.mount());
      status.textContent = `Done: ${sim.id}.`;
    } catch (err) {
      charts.forEach((x) => x.destroy());
      status.textContent = "";
      if (err instanceof ApiError && err.errors.length) err.errors.forEach((x) => showError(fieldOf(x.loc), x.msg));
      else showError(null, err.message);
    } finally {
      button.disabled = false;
    }
  }

  form.addEventListener("submit", (e) => {
    e.preventDefault();
    run();
  });
  return { element: h("div", { class: "reference-column" }, form, results), run };
}

export async function renderReference(root) {
  setTitle("Reference spectra");
  let presets = [{ name: "paper-2mw" }];
  try {
    presets = (await api("/v1/gearboxes/presets")).items;
  } catch (err) {
    if (err instanceof ApiError && err.status === 403) throw err;
  }
  const groups = { envelope: chartGroup(), spectrum: chartGroup() };
  const a = panel("a", presets, { speed_rpm: 12, degree_percent: 0, duration_s: 30 }, groups);
  const b = panel("b", presets, { speed_rpm: 12, degree_percent: 40, duration_s: 30 }, groups);
  const both = h("button", { type: "button", class: "btn", id: "run-both", onclick: async () => {
    both.disabled = true;
    await Promise.all([a.run(), b.run()]);
    both.disabled = false;
  } }, hasScope("simulate") ? "Simulate both" : "Kinematics of both");
  replace(root,
    h("div", { class: "page-head" }, h("h1", null, "Reference spectra"), both),
    h("p", { class: "lede" }, "What the joint model predicts a ring-gear sensor sees for a configuration: its amplitude and "
      + "envelope spectra with the kinematic lines, and the frequency table. The two columns zoom and pan together."),
    hasScope("simulate") ? null : message("info", "This key lacks the simulate scope: the pages show the kinematics only."),
    h("div", { class: "side-by-side" }, a.element, b.element));
}
