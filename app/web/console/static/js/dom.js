// DOM building without HTML strings: every value goes in as a text node or a property, never as markup.

const SVG_NS = "http://www.w3.org/2000/svg";
// read-only (or reflecting oddly) as properties: always set as attributes
const ATTRIBUTES = new Set(["list", "form", "role"]);

function append(el, child) {
  if (child === null || child === undefined || child === false) return;
  if (Array.isArray(child)) {
    child.forEach((c) => append(el, c));
  } else if (child instanceof Node) {
    el.appendChild(child);
  } else {
    el.appendChild(document.createTextNode(String(child)));
  }
}

function setProps(el, props) {
  for (const [name, value] of Object.entries(props || {})) {
    if (value === null || value === undefined || value === false) continue;
    if (name === "class") {
      el.className = Array.isArray(value) ? value.filter(Boolean).join(" ") : value;
    } else if (name === "dataset") {
      Object.assign(el.dataset, value);
    } else if (name.startsWith("on") && typeof value === "function") {
      el.addEventListener(name.slice(2).toLowerCase(), value);
    } else if (name === "style") {
      throw new Error("no inline styles: use a class (the Content-Security-Policy forbids them)");
    } else if (name in el && !name.includes("-") && !ATTRIBUTES.has(name) && el.namespaceURI !== SVG_NS) {
      el[name] = value;
    } else {
      el.setAttribute(name, value === true ? "" : String(value));
    }
  }
}

/** h("a", {href: "/x", class: "link"}, "text", child...) */
export function h(tag, props, ...children) {
  const el = document.createElement(tag);
  setProps(el, props);
  append(el, children);
  return el;
}

export function svg(tag, attrs, ...children) {
  const el = document.createElementNS(SVG_NS, tag);
  for (const [name, value] of Object.entries(attrs || {})) {
    if (value !== null && value !== undefined) el.setAttribute(name, String(value));
  }
  append(el, children);
  return el;
}

export function clear(el) {
  while (el.firstChild) el.removeChild(el.firstChild);
  return el;
}

export function replace(el, ...children) {
  clear(el);
  append(el, children);
  return el;
}

// ------------------------------------------------------------------ formatting
export function num(value, digits = 3) {
  if (value === null || value === undefined || !Number.isFinite(Number(value))) return "—";
  const v = Number(value);
  if (v !== 0 && (Math.abs(v) >= 1e5 || Math.abs(v) < 1e-3)) return v.toExponential(digits - 1);
  const text = v.toPrecision(digits);
  if (text.includes("e") || !text.includes(".")) return text;
  return text.replace(/0+$/, "").replace(/\.$/, "");
}

export function fixed(value, decimals = 1) {
  if (value === null || value === undefined || !Number.isFinite(Number(value))) return "—";
  return Number(value).toFixed(decimals);
}

export function percent(value, decimals = 1) {
  const text = fixed(value, decimals);
  return text === "—" ? text : `${text} %`;
}

export function interval(values, decimals = 1) {
  if (!Array.isArray(values) || values.length !== 2) return "—";
  return `${fixed(values[0], decimals)}–${fixed(values[1], decimals)} %`;
}

/** "2026-12-01 10:00:00 UTC" (the service stores UTC; engineers compare records across sites) */
export function utc(value) {
  if (!value) return "—";
  const d = new Date(value);
  if (Number.isNaN(d.getTime())) return String(value);
  return d.toISOString().replace("T", " ").replace(/\.\d+Z$/, " UTC").replace(/Z$/, " UTC");
}

export function timeOfDay(d = new Date()) {
  return d.toISOString().slice(11, 19) + " UTC";
}

export function stateBadge(state) {
  const known = ["normal", "watch", "alarm", "pending", "failed"];
  const name = known.includes(state) ? state : "unknown";
  return h("span", { class: ["badge", `badge-${name}`] }, state || "no state");
}

export function mostLikelyCause(severity) {
  const causes = severity && Array.isArray(severity.causes) ? severity.causes : null;
  if (!causes || !causes.length) return null;
  return causes.reduce((best, c) => (Number(c.probability) > Number(best.probability) ? c : best), causes[0]);
}

export function causeName(cause) {
  return String(cause || "").replace(/_/g, " ");
}

/** A definition list from [term, value] pairs (values may be nodes). */
export function facts(pairs, props) {
  const dl = h("dl", { class: "facts", ...(props || {}) });
  for (const [term, value] of pairs) {
    if (value === undefined) continue;
    dl.append(h("dt", null, term), h("dd", null, value === null ? "—" : value));
  }
  return dl;
}

export function section(title, props, ...children) {
  const id = (props && props.id) || `s-${title.toLowerCase().replace(/[^a-z0-9]+/g, "-")}`;
  return h("section", { class: "panel", "aria-labelledby": `${id}-h`, ...(props || {}), id },
    h("h2", { id: `${id}-h` }, title), ...children);
}

export function message(kind, ...children) {
  return h("p", { class: ["message", `message-${kind}`], role: kind === "error" ? "alert" : "status" }, ...children);
}

export function setTitle(text) {
  document.title = text ? `${text} — planetscope console` : "planetscope console";
}
