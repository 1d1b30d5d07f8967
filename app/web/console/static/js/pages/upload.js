// Upload: a record file and its metadata -> POST /v1/diagnoses; the job's progress while its templates are built;
// every error next to the field it names (problem documents carry errors: [{loc, msg}]).

import { h, replace, message, setTitle } from "../dom.js";
import { api, followJob, session, ApiError } from "../api.js";

const FORMATS = ["csv", "npy", "wav", "f32le", "json", "uff", "tdms", "hdf5", "mat", "mdf"];

/** A labelled form control with its help and its error line (the error names what to fix). */
export function field(id, label, control, help) {
  const error = h("p", { class: "field-error", id: `${id}-error` });
  const describedBy = [help ? `${id}-help` : null, `${id}-error`].filter(Boolean).join(" ");
  control.id = id;
  control.setAttribute("aria-describedby", describedBy);
  return {
    control, error,
    element: h("div", { class: "field", dataset: { field: id } },
      h("label", { htmlFor: id }, label), control,
      help ? h("p", { class: "help", id: `${id}-help` }, help) : null, error),
  };
}

/** The form field a problem's loc names: ["body", "metadata", "fs_hz"] -> "fs_hz", ["body", "record", ...] -> record. */
export function fieldOfLoc(loc) {
  const parts = (loc || []).map(String);
  const at = parts[0] === "body" ? parts.slice(1) : parts;
  if (at[0] === "record") return "record";
  if (at[0] === "metadata") {
    const name = at[1];
    if (name === "gearbox") return "overrides";
    return name || "metadata";
  }
  if (at[0] === "format" || at[0] === "channel") return at[0];
  return null;
}

function nowUtcLocalValue() {
  return new Date().toISOString().slice(0, 19);
}

export async function renderUpload(root) {
  setTitle("Upload a record");
  let presets = [{ name: "paper-2mw" }];
  try {
    presets = (await api("/v1/gearboxes/presets")).items;
  } catch (_) { /* the default preset still works */ }
  const assets = (session.info && session.info.assets) || [];
  const assetList = h("datalist", { id: "asset-options" }, ...assets.filter((a) => a !== "*").map((a) => h("option", { value: a })));

  const f = {
    record: field("record", "Record file", h("input", { type: "file", name: "record", required: true }),
      "csv, npy, wav, f32le, json, uff, tdms, hdf5, mat or mdf"),
    asset_id: field("asset_id", "Asset", h("input", { type: "text", name: "asset_id", required: true, autocomplete: "off",
      list: "asset-options", pattern: "[A-Za-z0-9][A-Za-z0-9._\\-]{0,63}" }), "the turbine, e.g. WTG-01"),
    measured_at: field("measured_at", "Measured at (UTC)", h("input", { type: "datetime-local", name: "measured_at",
      step: 1, required: true, value: nowUtcLocalValue() }), "start of the record"),
    fs_hz: field("fs_hz", "Sampling rate [Hz]", h("input", { type: "number", name: "fs_hz", step: "any", min: 0,
      inputMode: "decimal", value: "5120" }), "leave empty when the file carries it (wav, uff, tdms)"),
    speed_rpm: field("speed_rpm", "Carrier speed [rpm]", h("input", { type: "number", name: "speed_rpm", step: "any",
      inputMode: "decimal" }), "optional: estimated from the record when empty"),
    power_kw: field("power_kw", "Power [kW]", h("input", { type: "number", name: "power_kw", step: "any",
      inputMode: "decimal" }), "optional: without it the verdict is averaged over 25–100 % of rated power (slower the first time)"),
    power_uncertainty_kw: field("power_uncertainty_kw", "Power uncertainty [kW]", h("input", { type: "number",
      name: "power_uncertainty_kw", step: "any", min: 0, inputMode: "decimal" }),
      "optional: the power's standard uncertainty (default 5 % of rated: a SCADA ten-minute mean; 0: exact)"),
    units: field("units", "Units of the samples", h("select", { name: "units" },
      h("option", { value: "m/s2" }, "m/s²"), h("option", { value: "g" }, "g"))),
    format: field("format", "Format", h("select", { name: "format" }, h("option", { value: "" }, "from the file name"),
      ...FORMATS.map((x) => h("option", { value: x }, x)))),
    channel: field("channel", "Channel", h("input", { type: "text", name: "channel", autocomplete: "off" }),
      "optional: csv column or TDMS group/channel"),
    preset: field("preset", "Gearbox preset", h("select", { name: "preset" },
      ...presets.map((p) => h("option", { value: p.name }, p.name)))),
    overrides: field("overrides", "Gearbox overrides (JSON)", h("textarea", { name: "overrides", rows: 3, spellcheck: false,
      placeholder: "{\"planet_mass\": 2600}" }), "optional: fields of the preset to change"),
  };
  const formError = h("div", { class: "form-error", role: "alert" });
  const progress = h("progress", { id: "upload-progress", max: 1, value: 0 });
  const progressText = h("p", { id: "upload-status", role: "status", "aria-live": "polite" });
  const progressBox = h("div", { class: "progress-box", hidden: true },
    h("label", { htmlFor: "upload-progress" }, "Progress of the diagnosis"), progress, progressText);
  const submit = h("button", { type: "submit", class: "btn btn-primary", id: "upload-submit" }, "Diagnose");
  const form = h("form", { class: "upload", novalidate: true },
    h("fieldset", null, h("legend", null, "Record"), f.record.element, f.format.element, f.channel.element,
      f.units.element, f.fs_hz.element),
    h("fieldset", null, h("legend", null, "Where and when"), f.asset_id.element, assetList, f.measured_at.element),
    h("fieldset", null, h("legend", null, "Operating point and gearbox"), f.speed_rpm.element, f.power_kw.element,
      f.power_uncertainty_kw.element, f.preset.element, f.overrides.element),
    formError, h("div", { class: "actions" }, submit), progressBox);

  function clearErrors() {
    formError.textContent = "";
    Object.values(f).forEach((x) => {
      x.error.textContent = "";
      x.control.removeAttribute("aria-invalid");
    });
  }

  function showError(name, msg) {
    const target = f[name];
    if (!target) {
      formError.appendChild(h("p", null, msg));
      return;
    }
    target.error.textContent = target.error.textContent ? `${target.error.textContent}; ${msg}` : msg;
    target.control.setAttribute("aria-invalid", "true");
  }

  function focusFirstError() {
    const first = Object.values(f).find((x) => x.control.getAttribute("aria-invalid") === "true");
    (first ? first.control : formError).focus();
  }

  function metadata() {
    const meta = {};
    const errors = [];
    const asset = f.asset_id.control.value.trim();
    if (!asset) errors.push(["asset_id", "enter the asset"]);
    meta.asset_id = asset;
    const at = f.measured_at.control.value;
    if (!at) errors.push(["measured_at", "enter when the record was measured"]);
    else meta.measured_at = `${at.length === 16 ? `${at}:00` : at}Z`;
    for (const name of ["fs_hz", "speed_rpm", "power_kw", "power_uncertainty_kw"]) {
      const raw = f[name].control.value.trim();
      if (raw === "") continue;
      const value = Number(raw);
      if (!Number.isFinite(value)) errors.push([name, "not a number"]);
      else meta[name] = value;
    }
    meta.units = f.units.control.value;
    if (f.format.control.value) meta.format = f.format.control.value;
    if (f.channel.control.value.trim()) meta.channel = f.channel.control.value.trim();
    let overrides = {};
    const text = f.overrides.control.value.trim();
    if (text) {
      try {
        overrides = JSON.parse(text);
        if (!overrides || typeof overrides !== "object" || Array.isArray(overrides)) throw new Error("not an object");
      } catch (err) {
        errors.push(["overrides", `not a JSON object: ${err.message}`]);
      }
    }
    meta.gearbox = { preset: f.preset.control.value, ...overrides };
    if (!f.record.control.files.length) errors.push(["record", "choose the record file"]);
    return { meta, errors };
  }

  async function follow(accepted) {
    progressBox.hidden = false;
    const job = await followJob(accepted.job_id, (j) => {
      progress.value = j.progress;
      progressText.textContent = `${j.status}${j.waiting_for ? ": building the templates of this operating point" : ""} — ${Math.round(j.progress * 100)} %`;
    });
    if (job.status !== "done") {
      const why = job.error ? job.error.detail || job.error.title : job.status;
      if (job.error && job.error.field) showError(fieldOfLoc(["record", job.error.field]) || "record", why);
      else formError.appendChild(h("p", null, `The diagnosis ${job.status}: ${why}`));
      throw new Error(why);
    }
    return accepted.diagnosis_id;
  }

  form.addEventListener("submit", async (e) => {
    e.preventDefault();
    clearErrors();
    const { meta, errors } = metadata();
    if (errors.length) {
      errors.forEach(([name, msg]) => showError(name, msg));
      focusFirstError();
      return;
    }
    const body = new FormData();
    body.append("record", f.record.control.files[0]);
    body.append("metadata", JSON.stringify(meta));
    submit.disabled = true;
    progressBox.hidden = false;
    progress.removeAttribute("value");                 // indeterminate while the upload is read
    progressText.textContent = "Uploading and reading the record…";
    try {
      const answer = await api("/v1/diagnoses", { method: "POST", form: body });
      let id = answer.id;
      if (answer._status === 202) id = await follow(answer);
      else {
        progress.value = 1;
        progressText.textContent = answer._status === 200 ? "This record was posted before: its diagnosis." : "Done.";
      }
      window.location.assign(`/console/diagnoses/${encodeURIComponent(id)}`);
    } catch (err) {
      progressBox.hidden = true;
      if (err instanceof ApiError) {
        const placed = err.errors.filter((x) => {
          const name = fieldOfLoc(x.loc);
          if (name && f[name]) {
            showError(name, x.msg);
            return true;
          }
          return false;
        });
        if (!placed.length) formError.appendChild(h("p", null, `${err.problem.title || "Refused"}: ${err.message}`));
        focusFirstError();
      }
    } finally {
      submit.disabled = false;
    }
  });

  replace(root, h("h1", null, "Upload a record"),
    h("p", { class: "lede" }, "The service stores the record, then diagnoses it against templates of its operating point. "
      + "The first record of an operating point builds those templates (about 20 s)."),
    form);
}
