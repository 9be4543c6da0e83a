// Plots of one result (plotly.js, served by the service): angles, velocities, accelerations in
// degrees, F1–F3 and the joint moments with their ±1.96 sd bands (a choice of the uncertainty's
// parts), the moments against strength (with the 100 % line), the parts of each F (with the base's
// part when the base moves),
// the force at the base and the base's trajectory. Edge frames and interpolated frames are
// shaded; zooming the time axis of one plot zooms them all; a cursor line marks the frame the
// stick figure shows, and hovering any plot tells which time is under the pointer.

import { h } from "./dom.js";

const DEG = 180 / Math.PI;
const SEGMENTS = ["θ1 trunk", "θ2 neck", "θ3 head"];
const COLOURS = ["#1f5fa8", "#c0392b", "#1e8449"];
const PART_COLOURS = { inertial: "#1f5fa8", coriolis: "#8e44ad", gravity: "#c0392b", spring: "#1e8449", base: "#d35400" };
const BASE_COLOURS = ["#6c3483", "#117a65"];
export const SHADES = { edge: "rgba(90, 100, 115, 0.16)", interpolated: "rgba(230, 145, 0, 0.30)" };

/** Above this many frames a trace is drawn from the minimum and maximum of each of
 *  MAX_POINTS / 2 time buckets: every peak and trough stays, the browser stays responsive. */
export const MAX_POINTS = 4000;

/** x and y thinned to the extremes of each bucket, in time order (unchanged when short). */
export function thin(x, y) {
  const n = y.length;
  if (n <= MAX_POINTS) return { x, y };
  const buckets = MAX_POINTS / 2;
  const xs = [];
  const ys = [];
  for (let b = 0; b < buckets; b++) {
    const start = Math.floor((b * n) / buckets);
    const stop = Math.floor(((b + 1) * n) / buckets);
    let lo = -1;
    let hi = -1;
    for (let i = start; i < stop; i++) {
      const v = y[i];
      if (v === null || Number.isNaN(v)) continue;
      if (lo < 0 || v < y[lo]) lo = i;
      if (hi < 0 || v > y[hi]) hi = i;
    }
    if (lo < 0) { // a bucket with no value (null CG forces): keep the gap in the line
      xs.push(x[start]);
      ys.push(null);
      continue;
    }
    for (const i of lo === hi ? [lo] : [Math.min(lo, hi), Math.max(lo, hi)]) {
      xs.push(x[i]);
      ys.push(y[i]);
    }
  }
  return { x: xs, y: ys };
}

/** The uncertainty's parts a band may show, and the choices offered (the default first). */
export const BAND_CHOICES = [
  ["noise,smoothing,subject", "all parts (noise, smoothing, subject)"],
  ["noise,smoothing", "noise and smoothing (what the recording shows)"],
  ["noise", "noise only"],
  ["smoothing", "smoothing only"],
  ["subject", "subject only"],
  ["", "no band"],
];
export const BAND_SENTENCE = "Shaded: ±1.96 standard uncertainties of the parts chosen. If those parts are " +
  "right, the true value lies inside the band in about 95 % of frames; the model's own error (a rigid trunk, " +
  "a planar chain) is not in it.";

/** 1.96 × the root-sum-square of the chosen parts' sds per frame, or null when the answer has none. */
export function bandHalfWidth(r, key, parts) {
  const u = r.uncertainty;
  if (!u || !parts.length) return null;
  const series = parts.map((p) => (key.joint ? u[p]?.joint_moments?.[key.joint] : u[p]?.[key.force]));
  if (series.some((s) => !Array.isArray(s))) return null;
  return series[0].map((_, i) => 1.96 * Math.sqrt(series.reduce((a, s) => a + s[i] * s[i], 0)));
}

/** Two traces: the band's lower edge (no fill) and its upper edge filled down to it. */
function band(name, x, y, half, colour) {
  if (!half) return [];
  const lo = thin(x, y.map((v, i) => v - half[i]));
  const hi = thin(x, y.map((v, i) => v + half[i]));
  const common = { type: "scatter", mode: "lines", line: { width: 0, color: colour }, hoverinfo: "skip",
    showlegend: false, legendgroup: name };
  return [{ ...common, name: `${name} −1.96 sd`, ...lo },
    { ...common, name: `${name} ±1.96 sd`, ...hi, fill: "tonexty", fillcolor: translucent(colour, 0.2) }];
}

/** "#rrggbb" as an rgba() colour of the given opacity. */
function translucent(hex, alpha) {
  const v = Number.parseInt(hex.slice(1), 16);
  return `rgba(${(v >> 16) & 255}, ${(v >> 8) & 255}, ${v & 255}, ${alpha})`;
}

const line = (name, x, y, colour, extra = {}) =>
  ({ type: "scatter", mode: "lines", name, ...thin(x, y), line: { color: colour, width: 2, ...extra.line }, ...extra.trace });
const degrees = (values) => values.map((v) => v * DEG);

const hz = (v) => (v === null || v === undefined ? "above Nyquist" : `${Number(v.toPrecision(3))} Hz`);

/** Per angle, the smoothing's cutoff in words ("6 Hz, given", "≈ 0.985 Hz (λ 1.9e+9)"), or null without smoothing. */
export function cutoffTexts(filter) {
  if (!filter || filter.type === "none") return null;
  if (Array.isArray(filter.cutoff_hz)) {
    return filter.cutoff_hz.map((c) => `${hz(c)}${filter.cutoff_source ? `, ${filter.cutoff_source}` : ""}`);
  }
  if (Array.isArray(filter.equivalent_cutoff_hz)) {
    return filter.equivalent_cutoff_hz.map((c, i) => `≈ ${hz(c)}` +
      (Array.isArray(filter.lambda) ? ` (λ ${Number(filter.lambda[i].toPrecision(2)).toExponential()})` : ""));
  }
  return [0, 1, 2].map(() => filter.type);
}

/** The plots of a result: [{id, title, yTitle, traces, note?}]; `bandParts` the uncertainty's parts shaded. */
function plotSpecs(r, bandParts = BAND_CHOICES[0][0].split(",")) {
  const t = r.time;
  const k = r.kinematics;
  // the answer's own units: N·m and N, or what `normalise` made of them (N·m/kg, BW·h; N/kg, BW)
  const momentUnit = r.units?.F1 ?? "N·m";
  const forceUnit = r.units?.base_force_x ?? "N";
  const perSegment = (suffix, convert) => [1, 2, 3].map((i) => line(SEGMENTS[i - 1], t, convert(k[`theta${i}${suffix}`]), COLOURS[i - 1]));
  const angles = [1, 2, 3].flatMap((i) => [
    line(`${SEGMENTS[i - 1]} filtered`, t, degrees(k[`theta${i}`]), COLOURS[i - 1]),
    line(`${SEGMENTS[i - 1]} raw`, t, degrees(k[`theta${i}_raw`]), COLOURS[i - 1],
      { line: { dash: "dot", width: 1.5 }, trace: { opacity: 0.75 } }),
  ]);
  // what smoothing did: measured − smoothed θ per angle, named with the cutoff chosen for that angle
  const cutoffs = cutoffTexts(r.processing?.filter);
  const residuals = [1, 2, 3].map((i) => line(`${SEGMENTS[i - 1]} measured − smoothed${cutoffs ? ` (${cutoffs[i - 1]})` : ""}`,
    t, k[`theta${i}_raw`].map((v, n) => (v === null || k[`theta${i}`][n] === null ? null : (v - k[`theta${i}`][n]) * DEG)),
    COLOURS[i - 1]));
  const forceName = (f, i) => `${f} (${SEGMENTS[i].split(" ")[1]})`;
  // the lines first (their order is the plots' contract), then each line's band
  const forces = [
    ...["F1", "F2", "F3"].map((f, i) => line(forceName(f, i), t, r[f], COLOURS[i], { trace: { legendgroup: forceName(f, i) } })),
    ...["F1", "F2", "F3"].flatMap((f, i) => band(forceName(f, i), t, r[f], bandHalfWidth(r, { force: f }, bandParts), COLOURS[i])),
  ];
  const joints = [["lumbosacral", "lumbosacral (τ1)"], ["cervicothoracic", "cervicothoracic (τ2)"], ["craniocervical", "craniocervical (τ3)"]];
  const moments = [
    ...joints.map(([key, name], i) => line(name, t, r.joint_moments[key], COLOURS[i], { trace: { legendgroup: name } })),
    ...joints.flatMap(([key, name], i) => band(name, t, r.joint_moments[key], bandHalfWidth(r, { joint: key }, bandParts), COLOURS[i])),
  ];
  // the base's part only when the base moves (for a fixed base it is zero throughout)
  const partNames = Object.keys(PART_COLOURS).filter((part) => r.components[part] && (part !== "base" || r.input?.base));
  const parts = (f) => [
    ...partNames.map((part) => line(part, t, r.components[part][f], PART_COLOURS[part])),
    line(`${f} total`, t, r[f], "#222", { line: { dash: "dash", width: 1.5 } }),
  ];
  const baseForce = Array.isArray(r.base_force_x) ? [{
    id: "base-force", title: r.input?.base ? "Force at the base of the trunk" : "Force at the base of the trunk (support, fixed base)",
    yTitle: `force (${forceUnit})`,
    traces: [line("horizontal, forward (x)", t, r.base_force_x, BASE_COLOURS[0]),
      line("vertical, up (y)", t, r.base_force_y, BASE_COLOURS[1])],
  }] : [];
  const baseMotion = Array.isArray(k.base_x) ? [{
    id: "base-motion", title: "Trajectory of the base, raw (dotted) and smoothed", yTitle: "position (m)",
    traces: [["x", "forward"], ["y", "up"]].flatMap(([axis, word], i) => [
      line(`base ${axis} (${word}) smoothed`, t, k[`base_${axis}`], BASE_COLOURS[i]),
      line(`base ${axis} (${word}) raw`, t, k[`base_${axis}_raw`], BASE_COLOURS[i],
        { line: { dash: "dot", width: 1.5 }, trace: { opacity: 0.75 } }),
    ]),
  }] : [];
  // load against strength: each joint moment as % of the maximal voluntary moment in its direction,
  // with the 100 % line (the joints whose strength is known; the notes say why one is absent)
  const strengthJoints = [["cervicothoracic", "cervicothoracic (C7/T1)", COLOURS[1]], ["lumbosacral", "lumbosacral (L5/S1)", COLOURS[0]]]
    .filter(([key]) => Array.isArray(r.strength_pct?.[key]));
  const strength = strengthJoints.length ? [{
    id: "strength", title: "Load against strength: joint moment as % of the maximal voluntary moment in its direction",
    yTitle: "% of maximal voluntary moment",
    traces: [...strengthJoints.map(([key, name, colour]) => line(name, t, r.strength_pct[key], colour)),
      line("100 % (maximal voluntary moment)", t, t.map(() => 100), "#222", { line: { dash: "dash", width: 1.5 } })],
  }] : [];
  return [
    { id: "angles", title: "Segment angles, measured (dotted) and smoothed", yTitle: "angle (deg)", traces: angles },
    { id: "smoothing", title: "What smoothing did: measured − smoothed angle, per angle with its cutoff",
      yTitle: "residual (deg)", traces: residuals, note: cutoffs ? `Cutoff chosen per angle: ${
        cutoffs.map((c, i) => `${SEGMENTS[i]} ${c}`).join(" · ")}.` : "No smoothing: the angles are used as measured." },
    { id: "velocity", title: "Angular velocities", yTitle: "angular velocity (deg/s)", traces: perSegment("_dot", degrees) },
    { id: "acceleration", title: "Angular accelerations", yTitle: "angular acceleration (deg/s²)", traces: perSegment("_ddot", degrees) },
    { id: "forces", title: "Generalized forces F1–F3", yTitle: `F (${momentUnit})`, traces: forces },
    { id: "moments", title: "Joint moments", yTitle: `moment (${momentUnit})`, traces: moments },
    ...strength,
    ...["F1", "F2", "F3"].map((f, i) => ({ id: `parts-${f}`, title: `Parts of ${f} (${SEGMENTS[i].split(" ")[1]})`,
      yTitle: `${f} (${momentUnit})`, traces: parts(f) })),
    ...baseForce,
    ...baseMotion,
  ];
}

/** The stretches of true in `flags`, as [first, last] index pairs. */
export function spans(flags) {
  const out = [];
  flags.forEach((on, i) => {
    if (on && (i === 0 || !flags[i - 1])) out.push([i, i]);
    else if (on) out[out.length - 1][1] = i;
  });
  return out;
}

function shadeShapes(r) {
  const t = r.time;
  const half = t.length > 1 ? (t[1] - t[0]) / 2 : 0;
  const band = (kind) => ([a, b]) => ({
    type: "rect", xref: "x", yref: "paper", x0: t[a] - half, x1: t[b] + half, y0: 0, y1: 1,
    fillcolor: SHADES[kind], line: { width: 0 }, layer: "below", name: kind,
  });
  return [...spans(r.kinematics.edge).map(band("edge")), ...spans(r.kinematics.interpolated).map(band("interpolated"))];
}

function layout(spec, shapes, narrow) {
  return {
    margin: { l: 60, r: 12, t: 8, b: 44 },
    height: narrow ? 360 : 320,
    font: { family: "system-ui, -apple-system, 'Segoe UI', Roboto, sans-serif", size: 12, color: "#1d2733" },
    xaxis: { title: { text: "time (s)" }, zeroline: false, gridcolor: "#e6e9ee" },
    yaxis: { title: { text: spec.yTitle }, zerolinecolor: "#c9ced6", gridcolor: "#e6e9ee", automargin: true },
    legend: { orientation: "h", x: 0, y: 1.02, yanchor: "bottom", font: { size: 11 } },
    hovermode: "x unified",
    shapes,
    paper_bgcolor: "#fff",
    plot_bgcolor: "#fff",
  };
}

/** The x-axis part of a relayout event, to pass on to the other plots. */
function xUpdate(event) {
  if ("xaxis.range[0]" in event) return { "xaxis.range": [event["xaxis.range[0]"], event["xaxis.range[1]"]] };
  if (event["xaxis.range"]) return { "xaxis.range": event["xaxis.range"] };
  if (event["xaxis.autorange"]) return { "xaxis.autorange": true };
  return null;
}

function link(divs) {
  let syncing = false;
  for (const div of divs) {
    div.on("plotly_relayout", (event) => {
      const update = xUpdate(event);
      if (syncing || !update) return;
      syncing = true;
      Promise.all(divs.filter((d) => d !== div).map((d) => window.Plotly.relayout(d, update)))
        .finally(() => { syncing = false; });
    });
  }
}

/**
 * The cursor of one plot: a vertical line over its plotting area at time `t`, an element laid
 * over the plot rather than a plotly shape (relayouting a shape redraws the plot, ~30 ms a plot,
 * too slow to follow playback). It is placed from the plot's x axis after every redraw (zoom,
 * resize), hidden outside the shown time range, and tells its time in data-time.
 */
function cursorOverlay(div, wrap) {
  const line = h("div", { class: "plot-cursor", "aria-hidden": "true", hidden: true });
  wrap.append(line);
  let t = null;
  const place = () => {
    const full = div._fullLayout; // plotly's resolved layout: axis offsets and the data-to-pixel map
    if (!full?.xaxis || t === null) return;
    const ax = full.xaxis;
    const x = ax._offset + ax.l2p(t);
    line.hidden = !(x >= ax._offset - 0.5 && x <= ax._offset + ax._length + 0.5);
    line.style.left = `${x}px`;
    line.style.top = `${full._size.t}px`;
    line.style.height = `${full._size.h}px`;
    line.dataset.time = String(t);
    line.dataset.x = String(x);
  };
  div.on("plotly_afterplot", place);
  div.on("plotly_relayout", place);
  return (time) => {
    t = time;
    place();
  };
}

/** Move every plot's cursor to time `t`, at most once per animation frame. */
function cursorMover(movers) {
  let wanted = null;
  let scheduled = false;
  return (t) => {
    wanted = t;
    if (scheduled) return;
    scheduled = true;
    requestAnimationFrame(() => {
      scheduled = false;
      movers.forEach((move) => move(wanted));
    });
  };
}

/**
 * Draw every plot of `result` into `container` (emptied first); `name` names image downloads.
 * `onHover(t)` hears the time under the pointer on any plot. Returns { setCursor(t) }.
 */
export async function renderPlots(container, result, name, { onHover = () => {} } = {}) {
  container.querySelectorAll(".plot").forEach((div) => window.Plotly.purge(div));
  container.replaceChildren();
  const shapes = shadeShapes(result);
  const config = { responsive: true, displaylogo: false, modeBarButtonsToRemove: ["lasso2d", "select2d"],
    toImageButtonOptions: { filename: name } };
  const narrow = container.clientWidth < 560;
  const divs = [];
  const movers = [];
  const banded = {};
  const hasBands = Boolean(result.uncertainty);
  const bandSelect = hasBands ? h("select", { class: "band-parts", "aria-label": "Parts of the uncertainty shaded" },
    ...BAND_CHOICES.map(([value, label]) => h("option", { value }, label))) : null;
  for (const spec of plotSpecs(result)) {
    const div = h("div", { class: "plot", "data-plot": spec.id, role: "img",
      "aria-label": `${spec.title}: ${spec.yTitle} against time, ${result.time.length} frames` +
        (result.time.length > MAX_POINTS ? ` (drawn from the extremes of ${MAX_POINTS / 2} time buckets)` : "") });
    const wrap = h("div", { class: "plot-wrap" }, div);
    const isBanded = hasBands && (spec.id === "forces" || spec.id === "moments");
    const caption = isBanded
      ? h("figcaption", {}, spec.title, h("p", { class: "note band-note" }, BAND_SENTENCE, " ",
        spec.id === "forces" ? h("label", {}, "Band: ", bandSelect) : null))
      : h("figcaption", {}, spec.title, spec.note ? h("p", { class: "note", "data-note": spec.id }, spec.note) : null);
    container.append(h("figure", { class: "plot-card" }, caption, wrap));
    divs.push(div);
    if (isBanded) banded[spec.id] = { div, spec };
    await window.Plotly.newPlot(div, spec.traces, layout(spec, shapes, narrow), config);
    movers.push(cursorOverlay(div, wrap));
  }
  bandSelect?.addEventListener("change", async () => {
    const parts = bandSelect.value ? bandSelect.value.split(",") : [];
    const specs = Object.fromEntries(plotSpecs(result, parts).map((s) => [s.id, s]));
    for (const [id, { div }] of Object.entries(banded)) {
      const layoutNow = { ...div.layout };
      await window.Plotly.react(div, specs[id].traces, layoutNow, config);
      div.dataset.band = bandSelect.value;
    }
  });
  link(divs);
  for (const div of divs) {
    div.on("plotly_hover", (event) => {
      const x = event?.points?.[0]?.x;
      if (typeof x === "number") onHover(x);
    });
  }
  const setCursor = cursorMover(movers);
  if (result.time.length > MAX_POINTS) {
    container.prepend(h("p", { class: "note thinned" }, `${result.time.length} frames: each line is drawn from the `,
      `lowest and highest value in each of ${MAX_POINTS / 2} time buckets, so every peak is shown. `,
      "The CSV and ZIP downloads have every frame."));
  }
  return { setCursor };
}
