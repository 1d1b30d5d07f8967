// Charts on uPlot (vendor/uplot): spectra with kinematic lines, trends with interval bands, line ratios,
// and SVG sparklines. Line labels are DOM text laid out so that no two overlap (layoutLabels).

import { h, svg, num, fixed } from "./dom.js";

const uPlot = window.uPlot;
const FONT = "12px 'IBM Plex Sans', system-ui, sans-serif";
const LABEL_ROWS = 3;
const LABEL_ROW_PX = 17;
const LABEL_GAP_PX = 6;

export function cssVar(name, fallback = "#333") {
  const value = getComputedStyle(document.documentElement).getPropertyValue(name).trim();
  return value || fallback;
}

export const LINE_KINDS = {
  carrier_harmonic: { colour: "--c-carrier", dash: [6, 3], legend: "carrier harmonics k f_c" },
  planet_pass: { colour: "--c-pass", dash: [2, 3], legend: "planet-pass harmonics m N f_c" },
  mesh: { colour: "--c-mesh", dash: [], legend: "mesh frequency f_m" },
  mesh_sideband: { colour: "--c-sideband", dash: [4, 2], legend: "mesh sidebands f_m ± k f_c" },
};

/**
 * Lines that fall on the same frequency (3 f_c and 1 N f_c of a three-planet gearbox) become one marker
 * with a joint label, so the chart never prints two labels at one place.
 */
export function mergeLines(lines, relTol = 2e-3) {
  const hasMesh = (lines || []).some((l) => l.kind === "mesh");
  const sorted = [...(lines || [])]
    .filter((l) => Number.isFinite(l.hz) && !(hasMesh && l.kind === "mesh_sideband" && l.order === 0))
    .sort((a, b) => a.hz - b.hz);
  const markers = [];
  for (const line of sorted) {
    const last = markers[markers.length - 1];
    if (last && Math.abs(line.hz - last.hz) <= relTol * Math.max(Math.abs(last.hz), 1e-9)) {
      last.lines.push(line);
      last.label = `${last.label} = ${line.label}`;
    } else {
      markers.push({ hz: line.hz, kind: line.kind, label: line.label, lines: [line] });
    }
  }
  return markers;
}

/**
 * Place labels of the given widths centred on their x (px), clamped to [0, width], in at most ``rows``
 * rows: each goes to the first row where it clears the previous label by ``gap`` px, or is dropped
 * (its line is still drawn; zooming in brings the label back). Returns [{left, row}] or null per item.
 */
export function layoutLabels(items, width, { rows = LABEL_ROWS, gap = LABEL_GAP_PX } = {}) {
  const rightEdge = new Array(rows).fill(-Infinity);
  return items.map(({ x, w }) => {
    if (!(x >= 0 && x <= width)) return null;
    const left = Math.min(Math.max(x - w / 2, 0), Math.max(width - w, 0));
    for (let row = 0; row < rows; row++) {
      if (left >= rightEdge[row] + gap) {
        rightEdge[row] = left + w;
        return { left, row };
      }
    }
    return null;
  });
}

function logTick(v) {
  if (v === null || v === undefined) return null;
  if (v >= 1e-3 && v < 1e4) return num(v, 3);
  return `1e${Math.round(Math.log10(v))}`;
}

/** Only the decades of a log axis get grid lines and labels (the 2..9 lines make a dense comb). */
function decades(self, splits) {
  return splits.map((v) => (v > 0 && Math.abs(Math.log10(v) - Math.round(Math.log10(v))) < 1e-6 ? v : null));
}

function valueAxis(label, log, extra = {}) {
  const axis = { label, font: FONT, labelFont: FONT, stroke: cssVar("--c-text"), size: 64,
    grid: { stroke: cssVar("--c-grid") }, ...extra };
  if (log) {
    axis.values = (self, ticks) => ticks.map(logTick);
    axis.filter = decades;
    axis.grid = { ...axis.grid, filter: decades };
    axis.ticks = { filter: decades };
  }
  return axis;
}

function clampRange(lo, hi, min, max, minSpan) {
  let span = Math.max(hi - lo, minSpan);
  span = Math.min(span, max - min);
  lo = Math.max(min, Math.min(lo, max - span));
  return [lo, lo + span];
}

function describeRange(lo, hi, unit = "Hz") {
  const digits = hi - lo < 2 ? 3 : hi - lo < 50 ? 2 : 1;
  return `${fixed(lo, digits)}–${fixed(hi, digits)} ${unit}`;
}

/** A group of charts whose x ranges follow each other (side-by-side comparisons). */
export function chartGroup() {
  return { members: new Set(), syncing: false };
}

/**
 * An interactive spectrum: drag to zoom, shift-drag to pan, wheel to zoom (once the chart has focus),
 * arrow keys / + / − / 0 on the focused chart, and toolbar buttons for the same and for named views.
 *
 * opts: {title, freq, amp, lines, views: [{label, range: [lo, hi]}], view (index), yLabel, log, height, group}
 */
export function spectrumChart(opts) {
  const { title, freq, yLabel = "amplitude [m/s²]", height = 320, group = null } = opts;
  const markers = mergeLines(opts.lines);
  const xmin = freq.length ? freq[0] : 0;
  const xmax = freq.length ? freq[freq.length - 1] : 1;
  const minSpan = freq.length > 1 ? 8 * (freq[1] - freq[0]) : 1e-3;
  let log = opts.log !== false;
  let u = null;
  const views = opts.views && opts.views.length ? opts.views : [{ label: "Full range", range: [xmin, xmax] }];
  let current = clampRange(...views[opts.view || 0].range, xmin, xmax, minSpan);

  const status = h("p", { class: "chart-status", "aria-live": "polite" });
  const plot = h("div", { class: "chart-plot", tabIndex: 0, role: "img",
    "aria-label": `${title}. Arrow keys pan, plus and minus zoom, 0 returns to the first view.` });
  const labelLayer = h("div", { class: "chart-labels", "aria-hidden": "true" });
  const viewButtons = views.map((v, i) => h("button", { type: "button", class: "btn btn-small",
    onclick: () => setRange(clampRange(...v.range, xmin, xmax, minSpan)) }, v.label));
  const logBox = h("input", { type: "checkbox", checked: log, id: `${opts.id || "chart"}-log`,
    onchange: () => { log = logBox.checked; build(); } });
  const toolbar = h("div", { class: "chart-toolbar", role: "toolbar", "aria-label": `${title}: view` },
    ...viewButtons,
    h("button", { type: "button", class: "btn btn-small", onclick: () => zoom(0.5) }, "Zoom in"),
    h("button", { type: "button", class: "btn btn-small", onclick: () => zoom(2) }, "Zoom out"),
    h("button", { type: "button", class: "btn btn-small", onclick: () => pan(-0.25) }, "◀ Pan left"),
    h("button", { type: "button", class: "btn btn-small", onclick: () => pan(0.25) }, "Pan right ▶"),
    h("span", { class: "check" }, logBox, h("label", { htmlFor: logBox.id }, "log amplitude")));
  const legend = h("ul", { class: "chart-legend" },
    h("li", null, h("span", { class: "swatch swatch-spectrum" }), opts.seriesLabel || "spectrum"),
    ...[...new Set(markers.flatMap((m) => m.lines.map((l) => l.kind)))].map((kind) =>
      h("li", null, h("span", { class: `swatch swatch-${kind}` }), (LINE_KINDS[kind] || {}).legend || kind)));
  const figure = h("figure", { class: "chart", id: opts.id },
    h("figcaption", null, title), toolbar, plot, legend, status);

  function floorAmp() {
    if (!log) return opts.amp;
    let max = 0;
    for (const a of opts.amp) if (a > max) max = a;
    const floor = max > 0 ? max * 1e-7 : 1e-12;
    return opts.amp.map((a) => (a > floor ? a : floor));
  }

  function setRange([lo, hi], fromGroup = false) {
    current = clampRange(lo, hi, xmin, xmax, minSpan);
    if (u) u.setScale("x", { min: current[0], max: current[1] });
    if (!fromGroup) syncGroup();
  }

  function syncGroup() {
    if (!group || group.syncing) return;
    group.syncing = true;
    for (const other of group.members) if (other !== api) other.setRange(current, true);
    group.syncing = false;
  }

  function zoom(factor, centre) {
    const [lo, hi] = current;
    const c = centre === undefined ? (lo + hi) / 2 : centre;
    setRange([c - (c - lo) * factor, c + (hi - c) * factor]);
  }

  function pan(fraction) {
    const [lo, hi] = current;
    const d = (hi - lo) * fraction;
    setRange([lo + d, hi + d]);
  }

  function drawLines(self) {
    const ctx = self.ctx;
    const { left, top, width, height: hgt } = self.bbox;
    ctx.save();
    ctx.beginPath();
    ctx.rect(left, top, width, hgt);
    ctx.clip();
    ctx.lineWidth = Math.max(1, window.devicePixelRatio || 1);
    for (const m of markers) {
      if (m.hz < current[0] || m.hz > current[1]) continue;
      const x = Math.round(self.valToPos(m.hz, "x", true)) + 0.5;
      const style = LINE_KINDS[m.kind] || { colour: "--c-neutral", dash: [3, 3] };
      ctx.strokeStyle = cssVar(style.colour);
      ctx.setLineDash(style.dash.map((d) => d * (window.devicePixelRatio || 1)));
      ctx.beginPath();
      ctx.moveTo(x, top);
      ctx.lineTo(x, top + hgt);
      ctx.stroke();
    }
    ctx.restore();
    placeLabels(self);
  }

  function placeLabels(self) {
    const over = self.over;
    labelLayer.style.left = over.style.left;
    labelLayer.style.width = over.style.width;
    const plotWidth = over.clientWidth;
    const visible = markers.filter((m) => m.hz >= current[0] && m.hz <= current[1]);
    for (const m of markers) {
      if (!m.el) {
        m.el = h("span", { class: ["chart-label", `chart-label-${m.kind}`], dataset: { hz: String(m.hz), kind: m.kind } },
          m.label);
        labelLayer.appendChild(m.el);
      }
      m.el.hidden = true;
    }
    const items = visible.map((m) => {
      m.el.hidden = false;
      return { x: self.valToPos(m.hz, "x"), m };
    });
    items.forEach((it) => { it.w = it.m.el.offsetWidth; });
    const placed = layoutLabels(items, plotWidth);
    items.forEach((it, i) => {
      const p = placed[i];
      if (!p) {
        it.m.el.hidden = true;
        return;
      }
      it.m.el.style.left = `${p.left}px`;
      it.m.el.style.top = `${p.row * LABEL_ROW_PX}px`;
    });
    const shown = placed.filter(Boolean).length;
    status.textContent = `Showing ${describeRange(current[0], current[1])}; ${visible.length} marked line${
      visible.length === 1 ? "" : "s"} in view${shown < visible.length ? `, ${visible.length - shown} unlabelled (zoom in)` : ""}.`;
  }

  function build() {
    if (u) u.destroy();
    const width = Math.max(plot.clientWidth, 320);
    u = new uPlot({
      width, height,
      padding: [LABEL_ROWS * LABEL_ROW_PX + 6, 16, 0, 4],
      legend: { show: false },
      cursor: {
        drag: { x: true, y: false, setScale: true },
        bind: {
          mousedown: (self, targ, handler) => (e) => {
            if (e.button !== 0) return;
            if (e.shiftKey) startPan(e);
            else handler(e);
          },
        },
      },
      scales: { x: { time: false, range: (self, mn, mx) => [mn, mx] }, y: { distr: log ? 3 : 1 } },
      axes: [
        { label: "frequency [Hz]", font: FONT, labelFont: FONT, stroke: cssVar("--c-text"), grid: { stroke: cssVar("--c-grid") } },
        valueAxis(yLabel, log),
      ],
      series: [{}, { label: opts.seriesLabel || "spectrum", stroke: cssVar("--c-spectrum"), width: 1, points: { show: false } }],
      hooks: {
        draw: [drawLines],
        setScale: [(self, key) => {
          if (key !== "x") return;
          const { min, max } = self.scales.x;
          if (min !== current[0] || max !== current[1]) {
            current = [min, max];
            syncGroup();
          }
        }],
      },
    }, [freq, floorAmp()], plot);
    u.over.parentNode.appendChild(labelLayer);
    u.setScale("x", { min: current[0], max: current[1] });
    u.over.addEventListener("dblclick", () => setRange(clampRange(...views[opts.view || 0].range, xmin, xmax, minSpan)));
    u.over.addEventListener("wheel", (e) => {
      if (!figure.contains(document.activeElement)) return;   // the page scrolls until the chart is chosen
      e.preventDefault();
      const x = u.posToVal(e.offsetX, "x");
      zoom(e.deltaY < 0 ? 0.8 : 1.25, x);
    }, { passive: false });
    u.over.addEventListener("mousedown", () => plot.focus({ preventScroll: true }));
  }

  function startPan(e) {
    const startX = e.clientX;
    const [lo, hi] = current;
    const perPx = (hi - lo) / u.over.clientWidth;
    const move = (ev) => setRange([lo - (ev.clientX - startX) * perPx, hi - (ev.clientX - startX) * perPx]);
    const up = () => {
      window.removeEventListener("mousemove", move);
      window.removeEventListener("mouseup", up);
    };
    window.addEventListener("mousemove", move);
    window.addEventListener("mouseup", up);
  }

  plot.addEventListener("keydown", (e) => {
    const keys = { ArrowLeft: () => pan(-0.1), ArrowRight: () => pan(0.1), "+": () => zoom(0.5), "=": () => zoom(0.5),
      "-": () => zoom(2), "0": () => setRange(clampRange(...views[opts.view || 0].range, xmin, xmax, minSpan)) };
    if (keys[e.key]) {
      e.preventDefault();
      keys[e.key]();
    }
  });

  const api = {
    element: figure,
    markers,
    get range() { return current; },
    setRange,
    mount() {
      build();
      new ResizeObserver(() => {
        const w = Math.max(plot.clientWidth, 320);
        if (u && Math.abs(u.width - w) > 2) u.setSize({ width: w, height });
      }).observe(plot);
      return api;
    },
    destroy() { if (u) u.destroy(); if (group) group.members.delete(api); },
  };
  if (group) group.members.add(api);
  return api;
}

/** A table of the marked lines: what a screen reader (and a test) reads instead of the canvas. */
export function linesTable(caption, lines, { reference = null } = {}) {
  const refAmp = reference ? reference.amplitude : null;
  return h("table", { class: "data" },
    h("caption", null, caption),
    h("thead", null, h("tr", null, h("th", { scope: "col" }, "line"), h("th", { scope: "col" }, "frequency [Hz]"),
      h("th", { scope: "col" }, "amplitude [m/s²]"), reference ? h("th", { scope: "col" }, `÷ ${reference.label}`) : null)),
    h("tbody", null, ...lines.map((l) => h("tr", { dataset: { kind: l.kind } },
      h("th", { scope: "row" }, h("span", { class: `swatch swatch-${l.kind}` }), l.label),
      h("td", { class: "num" }, fixed(l.hz, 3)), h("td", { class: "num" }, num(l.amplitude, 3)),
      reference ? h("td", { class: "num" }, refAmp ? num(l.amplitude / refAmp, 3) : "—") : null))));
}

// ------------------------------------------------------------------ trends over time
function utcAxis() {
  return {
    font: FONT, stroke: cssVar("--c-text"), grid: { stroke: cssVar("--c-grid") }, space: 90,
    values: (self, ticks, _axis, _space, incr) => ticks.map((t) => {
      const iso = new Date(t * 1e3).toISOString();
      return incr >= 86400 ? iso.slice(0, 10) : `${iso.slice(5, 10)} ${iso.slice(11, 16)}`;
    }),
  };
}

function stateColour(state) {
  return cssVar(`--c-${["normal", "watch", "alarm"].includes(state) ? state : "neutral"}`);
}

/** Degree [%] over time with its 90 % interval as a band, state-coloured points and the two thresholds. */
export function trendChart({ title, points, watch = 20, alarm = 50, height = 280 }) {
  const rows = points.filter((p) => Number.isFinite(p.degree_percent));
  const t = rows.map((p) => Date.parse(p.measured_at) / 1e3);
  const deg = rows.map((p) => p.degree_percent);
  const lo = rows.map((p) => (p.interval_percent ? p.interval_percent[0] : p.degree_percent));
  const hi = rows.map((p) => (p.interval_percent ? p.interval_percent[1] : p.degree_percent));
  const plot = h("div", { class: "chart-plot", tabIndex: 0, role: "img",
    "aria-label": `${title}: ${rows.length} diagnoses, latest ${rows.length ? fixed(deg[deg.length - 1]) : "—"} %` });
  const figure = h("figure", { class: "chart" }, h("figcaption", null, title), plot,
    h("ul", { class: "chart-legend" },
      h("li", null, h("span", { class: "swatch swatch-degree" }), "degree (posterior median)"),
      h("li", null, h("span", { class: "swatch swatch-band" }), "90 % interval"),
      h("li", null, h("span", { class: "swatch swatch-watch" }), `watch from ${watch} %`),
      h("li", null, h("span", { class: "swatch swatch-alarm" }), `alarm from ${alarm} %`)));
  let u = null;
  function draw(self) {
    const ctx = self.ctx;
    const { left, top, width, height: hgt } = self.bbox;
    ctx.save();
    ctx.beginPath();
    ctx.rect(left, top, width, hgt);
    ctx.clip();
    for (const [level, name] of [[watch, "watch"], [alarm, "alarm"]]) {
      const y = Math.round(self.valToPos(level, "y", true)) + 0.5;
      ctx.strokeStyle = stateColour(name);
      ctx.setLineDash([6, 4]);
      ctx.lineWidth = 1;
      ctx.beginPath();
      ctx.moveTo(left, y);
      ctx.lineTo(left + width, y);
      ctx.stroke();
    }
    ctx.setLineDash([]);
    const r = 4.5 * (window.devicePixelRatio || 1);
    rows.forEach((p, i) => {
      ctx.fillStyle = stateColour(p.state);
      ctx.strokeStyle = cssVar("--c-text");
      ctx.beginPath();
      ctx.arc(self.valToPos(t[i], "x", true), self.valToPos(deg[i], "y", true), r, 0, 2 * Math.PI);
      ctx.fill();
      ctx.stroke();
    });
    ctx.restore();
  }
  return {
    element: figure,
    mount() {
      const span = t.length > 1 ? t[t.length - 1] - t[0] : 86400;
      const pad = Math.max(span * 0.04, 3600);
      u = new uPlot({
        width: Math.max(plot.clientWidth, 320), height, legend: { show: false },
        cursor: { drag: { x: false, y: false } },
        scales: { x: { time: true, range: () => [t[0] - pad, t[t.length - 1] + pad] }, y: { range: [0, 100] } },
        axes: [utcAxis(), { label: "looseness degree [%]", font: FONT, labelFont: FONT, stroke: cssVar("--c-text"),
          grid: { stroke: cssVar("--c-grid") } }],
        series: [{}, { label: "degree", stroke: cssVar("--c-degree"), width: 1.5, points: { show: false } },
          { label: "lo", stroke: "transparent", points: { show: false } },
          { label: "hi", stroke: "transparent", points: { show: false } }],
        bands: [{ series: [3, 2], fill: cssVar("--c-band") }],
        hooks: { draw: [draw] },
      }, [t, deg, lo, hi], plot);
      new ResizeObserver(() => u.setSize({ width: Math.max(plot.clientWidth, 320), height })).observe(plot);
      return this;
    },
  };
}

/** RMS [m/s²] and the ISO 10816-21 headline value over time, with that evaluation's zone boundaries. */
export function rmsChart({ title, points, height = 240 }) {
  const t = points.map((p) => Date.parse(p.measured_at) / 1e3);
  const rms = points.map((p) => (Number.isFinite(p.rms) ? p.rms : null));
  const iso = points.map((p) => (p.iso && Number.isFinite(p.iso.value) ? p.iso.value : null));
  const latestIso = [...points].reverse().find((p) => p.iso && p.iso.boundaries);
  const isoUnit = latestIso ? latestIso.iso.unit : "";
  const boundaries = latestIso ? Object.entries(latestIso.iso.boundaries) : [];
  const plot = h("div", { class: "chart-plot", tabIndex: 0, role: "img", "aria-label": `${title}: ${points.length} records` });
  const figure = h("figure", { class: "chart" }, h("figcaption", null, title), plot,
    h("ul", { class: "chart-legend" },
      h("li", null, h("span", { class: "swatch swatch-rms" }), "RMS acceleration [m/s²]"),
      latestIso ? h("li", null, h("span", { class: "swatch swatch-iso" }),
        `ISO 10816-21 ${latestIso.iso.band || ""} [${isoUnit}], zone boundaries ${boundaries.map(([k, v]) => `${k} ${num(v)}`).join(", ")}`) : null));
  return {
    element: figure,
    mount() {
      const span = t.length > 1 ? t[t.length - 1] - t[0] : 86400;
      const pad = Math.max(span * 0.04, 3600);
      const u = new uPlot({
        width: Math.max(plot.clientWidth, 320), height, legend: { show: false },
        scales: { x: { time: true, range: () => [t[0] - pad, t[t.length - 1] + pad] },
          rms: { range: (self, mn, mx) => [0, Math.max(mx || 1, 1e-9) * 1.15] },
          iso: { range: (self, mn, mx) => [0, Math.max(mx || 0, ...boundaries.map(([, v]) => v)) * 1.15 || 1] } },
        axes: [utcAxis(),
          { scale: "rms", label: "RMS [m/s²]", font: FONT, labelFont: FONT, stroke: cssVar("--c-text"), grid: { stroke: cssVar("--c-grid") } },
          { scale: "iso", side: 1, label: `ISO value [${isoUnit}]`, font: FONT, labelFont: FONT, stroke: cssVar("--c-text"), grid: { show: false } }],
        series: [{}, { label: "RMS", scale: "rms", stroke: cssVar("--c-rms"), width: 1.5, points: { show: true, size: 6 } },
          { label: "ISO", scale: "iso", stroke: cssVar("--c-iso"), width: 1.5, dash: [4, 3], points: { show: true, size: 6 } }],
        hooks: { draw: [(self) => {
          const ctx = self.ctx;
          const { left, width } = self.bbox;
          ctx.save();
          ctx.font = `${11 * (window.devicePixelRatio || 1)}px 'IBM Plex Sans', sans-serif`;
          for (const [name, value] of boundaries) {
            const y = Math.round(self.valToPos(value, "iso", true)) + 0.5;
            ctx.strokeStyle = cssVar("--c-iso");
            ctx.setLineDash([2, 3]);
            ctx.beginPath();
            ctx.moveTo(left, y);
            ctx.lineTo(left + width, y);
            ctx.stroke();
            ctx.fillStyle = cssVar("--c-text");
            ctx.fillText(`${name} boundary`, left + 4, y - 3);
          }
          ctx.restore();
        }] },
      }, [t, rms, iso], plot);
      new ResizeObserver(() => u.setSize({ width: Math.max(plot.clientWidth, 320), height })).observe(plot);
      return this;
    },
  };
}

/** Carrier-harmonic line ratios k f_c / N f_c of several sources, on a log axis, by order k. */
export function ratioChart({ title, orders, sources, pathOrders = [], height = 280 }) {
  const floor = 1e-5;
  const plot = h("div", { class: "chart-plot", tabIndex: 0, role: "img",
    "aria-label": `${title}; the table below gives the numbers` });
  const figure = h("figure", { class: "chart" }, h("figcaption", null, title), plot,
    h("ul", { class: "chart-legend" }, ...sources.map((s, i) =>
      h("li", null, h("span", { class: `swatch swatch-src${i}` }), s.label)),
      pathOrders.length ? h("li", null, `orders ${pathOrders.join(", ")} are planet-pass lines (m N f_c), shaded`) : null));
  return {
    element: figure,
    mount() {
      const u = new uPlot({
        width: Math.max(plot.clientWidth, 320), height, legend: { show: false },
        cursor: { drag: { x: false, y: false } },
        scales: { x: { time: false, range: [orders[0] - 0.5, orders[orders.length - 1] + 0.5] }, y: { distr: 3 } },
        axes: [{ label: "order k (line at k f_c)", font: FONT, labelFont: FONT, stroke: cssVar("--c-text"),
          incrs: [1], values: (self, ticks) => ticks.map((k) => `${k}`), grid: { show: false } },
        valueAxis("k f_c ÷ N f_c", true)],
        series: [{}, ...sources.map((s, i) => ({ label: s.label, stroke: cssVar(`--c-src${i}`), width: 1.5,
          dash: i === 0 ? [] : [5, 3], points: { show: true, size: i === 0 ? 9 : 7, fill: cssVar(`--c-src${i}`) } }))],
        hooks: { drawClear: [(self) => {
          const ctx = self.ctx;
          const { top, height: hgt } = self.bbox;
          ctx.save();
          ctx.fillStyle = cssVar("--c-shade");
          for (const k of pathOrders) {
            const x0 = self.valToPos(k - 0.5, "x", true);
            const x1 = self.valToPos(k + 0.5, "x", true);
            ctx.fillRect(x0, top, x1 - x0, hgt);
          }
          ctx.restore();
        }] },
      }, [orders, ...sources.map((s) => s.values.map((v) => (Number.isFinite(v) ? Math.max(v, floor) : null)))], plot);
      new ResizeObserver(() => u.setSize({ width: Math.max(plot.clientWidth, 320), height })).observe(plot);
      return this;
    },
  };
}

/** A small SVG trend of degrees (0–100 %), the last point in its state's colour. */
export function sparkline(points, { width = 120, height = 28 } = {}) {
  const rows = points.filter((p) => Number.isFinite(p.degree_percent));
  const label = rows.length ? `degree trend of ${rows.length} diagnoses: ${rows.map((p) => fixed(p.degree_percent, 0)).join(", ")} %`
    : "no degree yet";
  const el = svg("svg", { class: "sparkline", width, height, viewBox: `0 0 ${width} ${height}`, role: "img", "aria-label": label },
    svg("title", null, label));
  if (!rows.length) return el;
  const x = (i) => (rows.length === 1 ? width / 2 : 3 + (i * (width - 6)) / (rows.length - 1));
  const y = (d) => height - 3 - (Math.min(Math.max(d, 0), 100) / 100) * (height - 6);
  for (const level of [20, 50]) {
    el.appendChild(svg("line", { x1: 0, x2: width, y1: y(level), y2: y(level), class: `spark-threshold spark-${level === 20 ? "watch" : "alarm"}` }));
  }
  el.appendChild(svg("polyline", { class: "spark-line", points: rows.map((p, i) => `${x(i).toFixed(1)},${y(p.degree_percent).toFixed(1)}`).join(" ") }));
  const last = rows[rows.length - 1];
  el.appendChild(svg("circle", { cx: x(rows.length - 1), cy: y(last.degree_percent), r: 3, class: `spark-dot spark-${last.state || "none"}` }));
  return el;
}
