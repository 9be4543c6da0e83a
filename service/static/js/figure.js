// The stick figure of the mapped chain: base → C7 → head–neck joint → vertex, in the sagittal
// plane (x forward, y up), at one frame, drawn from the result's angles. Segment j goes from its
// lower end by L_j (sin θ_j, cos θ_j). The lengths are those measured in the file (tracked points,
// 3-D markers), else the subject's; the base sits at its trajectory when it moves, else at 0.
// Play/pause, a frame slider, a speed and raw/smoothed choice; every change of frame is passed on
// (to the plots' cursor). Each joint's SVG coordinates are its position: cx = x, cy = −y, in the
// unit the figure names, and its data-x/data-y attributes say the same.

import { field, fmt, h, replace, select } from "./dom.js";

const SVG = "http://www.w3.org/2000/svg";
const DEG = 180 / Math.PI;
const JOINTS = [["base", "base"], ["c7", "C7"], ["head_joint", "head–neck"], ["vertex", "vertex"]];
const SEGMENTS = [["trunk", "trunk"], ["neck", "neck"], ["head", "head"]];
const COLOURS = ["#1f5fa8", "#c0392b", "#1e8449"];
const TO_METRES = { m: 1, cm: 0.01, mm: 0.001, in: 0.0254, ft: 0.3048, yd: 0.9144 };
const MAX_PATH = 2000;

function svg(tag, attrs = {}) {
  const node = document.createElementNS(SVG, tag);
  for (const [k, v] of Object.entries(attrs)) node.setAttribute(k, String(v));
  return node;
}

/** The index of the frame at time `t` or the last one before it (times ascending). */
export function frameAt(time, t) {
  let lo = 0;
  let hi = time.length - 1;
  if (!(t > time[0])) return 0;
  if (t >= time[hi]) return hi;
  while (hi - lo > 1) {
    const mid = (lo + hi) >> 1;
    if (time[mid] <= t) lo = mid;
    else hi = mid;
  }
  // the nearer of the two
  return t - time[lo] <= time[hi] - t ? lo : hi;
}

/** Seconds with as many decimals as the time step needs (and no −0 or 1e-16 from resampling). */
export function timeText(t, step) {
  const decimals = Math.min(6, Math.max(2, Math.ceil(-Math.log10(step || 0.001)) + 1));
  const text = t.toFixed(decimals);
  return Number(text) === 0 ? (0).toFixed(decimals) : text;
}

/** The file's length unit for its segment lengths, or null when unstated, in pixels or mixed. */
function lengthUnit(source) {
  const unit = source.segment_lengths_unit ?? null;  // the unit of segment_lengths, as the service states it
  return unit in TO_METRES ? unit : null;
}

/**
 * How to draw the chain of `result`: segment lengths with their unit and origin, and the base.
 * {lengths: [L1, L2, L3], unit, lengthsFrom, moving, scale}
 */
export function chainGeometry(result) {
  const source = result.input?.source ?? null;
  const k = result.kinematics;
  const moving = Array.isArray(k.base_x) && Array.isArray(k.base_y);
  const measured = source?.segment_lengths ?? null;
  const subject = result.subject;
  const fromSubject = {
    lengths: [subject.trunk.length, subject.neck.length, subject.head.length], unit: "m",
    lengthsFrom: "the subject's segment lengths (the model's)",
  };
  let chain = fromSubject;
  if (measured) {
    const lengths = ["trunk", "neck", "head"].map((segment) => measured[segment]);
    const unit = lengthUnit(source);
    if (lengths.every(Number.isFinite)) {
      if (unit) {
        chain = { lengths: lengths.map((L) => L * TO_METRES[unit]), unit: "m",
          lengthsFrom: `measured in the file (median over the recording, ${unit} converted to m)` };
      } else if (!moving) {
        const stated = [...new Set(source.length_units ?? [])].join(", ") || "unstated";
        chain = { lengths, unit: stated === "px" ? "px" : "file units",
          lengthsFrom: `measured in the file (median over the recording), in its own unit (${stated === "px" ? "image pixels" : stated})` };
      }
    }
  }
  return { ...chain, moving };
}

/**
 * The four joints at frame `i`: [[x, y] × 4] for base, C7, head–neck joint, vertex, with
 * `raw` choosing the measured (θ_raw, base_raw) or the smoothed values.
 */
export function chainAt(result, geometry, i, raw) {
  const k = result.kinematics;
  const suffix = raw ? "_raw" : "";
  let x = geometry.moving ? k[`base_x${suffix}`][i] : 0;
  let y = geometry.moving ? k[`base_y${suffix}`][i] : 0;
  const joints = [[x, y]];
  for (let j = 0; j < 3; j++) {
    const theta = k[`theta${j + 1}${suffix}`][i];
    x += geometry.lengths[j] * Math.sin(theta);
    y += geometry.lengths[j] * Math.cos(theta);
    joints.push([x, y]);
  }
  return joints;
}

const finite = (p) => Number.isFinite(p[0]) && Number.isFinite(p[1]);

/** The extent of every joint over the recording: {x0, x1, y0, y1}. */
function extent(result, geometry, raw) {
  const box = { x0: Infinity, x1: -Infinity, y0: Infinity, y1: -Infinity };
  const n = result.time.length;
  for (let i = 0; i < n; i++) {
    for (const [x, y] of chainAt(result, geometry, i, raw)) {
      if (!Number.isFinite(x) || !Number.isFinite(y)) continue;
      if (x < box.x0) box.x0 = x;
      if (x > box.x1) box.x1 = x;
      if (y < box.y0) box.y0 = y;
      if (y > box.y1) box.y1 = y;
    }
  }
  if (!Number.isFinite(box.x0)) return { x0: -1, x1: 1, y0: -1, y1: 1 };
  return box;
}

/** Page-side checks of the mapping that the drawing makes visible. */
function checks(geometry) {
  const [trunk, neck, head] = geometry.lengths;
  const out = [];
  if (neck > trunk) out.push(`the neck (${fmt(neck, 3)} ${geometry.unit}) is longer than the trunk (${fmt(trunk, 3)} ${geometry.unit}): check the landmarks`);
  if (head > trunk) out.push(`the head (${fmt(head, 3)} ${geometry.unit}) is longer than the trunk (${fmt(trunk, 3)} ${geometry.unit}): check the landmarks`);
  return out;
}

/**
 * Draw the figure of `result` into `container`; `onFrame(i, origin)` hears every change of frame
 * (origin "slider", "play", "hover", "set"). Returns { setFrame(i, origin), frame(), stop() }.
 */
export function createFigure(container, result, { onFrame = () => {} } = {}) {
  const time = result.time;
  const n = time.length;
  const geometry = chainGeometry(result);
  const total = geometry.lengths.reduce((a, b) => a + b, 0) || 1;
  let raw = true;
  let box = extent(result, geometry, raw);
  let current = 0;
  const step = n > 1 ? (time[n - 1] - time[0]) / (n - 1) : 0;
  const seconds = (i) => `${timeText(time[i], step)} s`;

  const drawing = svg("svg", { class: "figure-svg", role: "img", preserveAspectRatio: "xMidYMid meet" });
  const title = svg("title");
  drawing.append(title);
  const world = svg("g", { class: "world" });
  const path = svg("polyline", { class: "base-path", fill: "none", stroke: "#9aa4b1", "stroke-width": 1.5,
    "stroke-dasharray": "4 3", "vector-effect": "non-scaling-stroke" });
  const vertical = svg("line", { class: "vertical", stroke: "#c9ced6", "stroke-width": 1, "stroke-dasharray": "2 3",
    "vector-effect": "non-scaling-stroke" });
  const ground = svg("line", { class: "ground", stroke: "#c9ced6", "stroke-width": 1, "vector-effect": "non-scaling-stroke" });
  const lines = SEGMENTS.map(([key], j) => svg("line", { "data-segment": key, stroke: COLOURS[j], "stroke-width": 5,
    "stroke-linecap": "round", "vector-effect": "non-scaling-stroke" }));
  const dots = JOINTS.map(([key]) => svg("circle", { "data-joint": key, r: total * 0.022, fill: "#fff", stroke: "#1d2733",
    "stroke-width": 2, "vector-effect": "non-scaling-stroke" }));
  const labels = JOINTS.map(([key, name]) => {
    const text = svg("text", { "data-label": key, "font-size": total * 0.055, fill: "#5b6675" });
    text.textContent = name;
    return text;
  });
  world.append(ground, vertical, path, ...lines, ...dots, ...labels);
  drawing.append(world);

  if (geometry.moving) {
    const k = result.kinematics;
    const step = Math.max(1, Math.ceil(n / MAX_PATH));
    const pts = [];
    for (let i = 0; i < n; i += step) {
      if (Number.isFinite(k.base_x[i]) && Number.isFinite(k.base_y[i])) pts.push(`${k.base_x[i]},${-k.base_y[i]}`);
    }
    path.setAttribute("points", pts.join(" "));
  }

  // follow the base when it travels further than the chain is long (a walk), else show the whole extent
  const follow = () => box.x1 - box.x0 > 2.5 * total;
  const pad = total * 0.12;
  const viewBox = (base) => {
    const height = box.y1 - box.y0 + 2 * pad;
    const width = follow() ? 2 * total : box.x1 - box.x0 + 2 * pad + total * 0.3; // room for the labels
    const left = follow() ? base[0] - total : box.x0 - pad;
    return [left, -(box.y1 + pad), width, height];
  };

  const readout = h("p", { class: "figure-readout", "aria-live": "off" });
  const warning = h("p", { class: "figure-missing", hidden: true });
  const slider = h("input", { type: "range", min: 0, max: Math.max(0, n - 1), step: 1, value: 0, class: "frame-slider" });
  const play = h("button", { type: "button", class: "play", "aria-pressed": "false" }, "Play");
  const speed = select([["0.25", "0.25×"], ["0.5", "0.5×"], ["1", "1× (real time)"], ["2", "2×"], ["4", "4×"]], { value: "1" });
  const which = select([["raw", "raw (as measured)"], ["smoothed", "smoothed (as used for the forces)"]]);

  function draw(i) {
    const joints = chainAt(result, geometry, i, raw);
    const vb = viewBox(joints[0]);
    drawing.setAttribute("viewBox", vb.join(" "));
    ground.setAttribute("x1", vb[0]);
    ground.setAttribute("x2", vb[0] + vb[2]);
    const groundY = geometry.moving ? -box.y0 : 0;
    ground.setAttribute("y1", groundY);
    ground.setAttribute("y2", groundY);
    joints.forEach(([x, y], j) => {
      const ok = Number.isFinite(x) && Number.isFinite(y);
      dots[j].setAttribute("visibility", ok ? "visible" : "hidden");
      labels[j].setAttribute("visibility", ok ? "visible" : "hidden");
      if (!ok) return;
      dots[j].setAttribute("cx", x);
      dots[j].setAttribute("cy", -y);
      dots[j].dataset.x = String(x);
      dots[j].dataset.y = String(y);
      labels[j].setAttribute("x", x + total * 0.04);
      labels[j].setAttribute("y", -y + total * 0.02);
    });
    lines.forEach((line, j) => {
      const [a, b] = [joints[j], joints[j + 1]];
      const ok = finite(a) && finite(b);
      line.setAttribute("visibility", ok ? "visible" : "hidden");
      if (!ok) return;
      line.setAttribute("x1", a[0]);
      line.setAttribute("y1", -a[1]);
      line.setAttribute("x2", b[0]);
      line.setAttribute("y2", -b[1]);
    });
    const [bx, by] = joints[0];
    vertical.setAttribute("x1", bx);
    vertical.setAttribute("x2", bx);
    vertical.setAttribute("y1", -by);
    vertical.setAttribute("y2", -(by + total));
    const missing = !joints.every(finite);
    warning.hidden = !missing;
    warning.textContent = missing ? "Some joints are not known at this frame (missing samples): they are not drawn." : "";
    const k = result.kinematics;
    const suffix = raw ? "_raw" : "";
    const angles = [1, 2, 3].map((j) => `θ${j} ${fmt(k[`theta${j}${suffix}`][i] * DEG, 3)}°`).join(", ");
    const base = geometry.moving ? `; base at (${fmt(bx, 4)}, ${fmt(by, 4)}) m` : "; base fixed";
    readout.textContent = `t = ${seconds(i)} · frame ${i} of 0–${n - 1} · ${angles}${base}`;
    drawing.dataset.frame = String(i);
    drawing.dataset.time = String(time[i]);
    drawing.dataset.angles = raw ? "raw" : "smoothed";
    title.textContent = `The chain at t = ${seconds(i)} (frame ${i}): ${angles}`;
    slider.setAttribute("aria-valuetext", `frame ${i}, t = ${seconds(i)}`);
  }

  function setFrame(i, origin = "set") {
    current = Math.max(0, Math.min(n - 1, Math.round(i)));
    if (origin !== "slider") slider.value = String(current);
    draw(current);
    onFrame(current, origin);
  }

  // play: the frame at the time that has passed since pressing play, at the chosen speed
  let playing = false;
  let request = 0;
  let wall0 = 0;
  let t0 = 0;
  const tick = (now) => {
    if (!playing) return;
    const t = t0 + ((now - wall0) / 1000) * Number(speed.value);
    const i = frameAt(time, t);
    if (i !== current) setFrame(i, "play");
    if (i >= n - 1) stop();
    else request = requestAnimationFrame(tick);
  };
  function start() {
    if (n < 2) return;
    if (current >= n - 1) setFrame(0, "play");
    playing = true;
    wall0 = performance.now();
    t0 = time[current];
    play.textContent = "Pause";
    play.setAttribute("aria-pressed", "true");
    request = requestAnimationFrame(tick);
  }
  function stop() {
    playing = false;
    cancelAnimationFrame(request);
    play.textContent = "Play";
    play.setAttribute("aria-pressed", "false");
  }
  play.addEventListener("click", () => (playing ? stop() : start()));
  speed.addEventListener("change", () => {
    if (!playing) return;
    wall0 = performance.now();
    t0 = time[current];
  });
  slider.addEventListener("input", () => setFrame(Number(slider.value), "slider"));
  which.addEventListener("change", () => {
    raw = which.value === "raw";
    box = extent(result, geometry, raw);
    draw(current);
  });

  const lengthsText = `${SEGMENTS.map(([, name], j) => `${name} ${fmt(geometry.lengths[j], 4)}`).join(", ")} ${geometry.unit}`;
  const problems = checks(geometry);
  const sagittal = result.input?.source?.sagittal;
  const plane = sagittal
    ? h("p", { class: "note" }, "3-D markers projected into the sagittal plane: forward (",
      sagittal.forward.map((v) => fmt(v, 3)).join(", "), `) ${sagittal.forward_from}; up (`,
      sagittal.up.map((v) => fmt(v, 3)).join(", "), `) ${sagittal.up_from}. Out-of-plane share: `,
      SEGMENTS.map(([key]) => `${key} ${fmt(sagittal.out_of_plane[key], 2)}`).join(", "),
      ` (a note above ${fmt(sagittal.out_of_plane_limit, 2)}).`)
    : null;

  replace(container,
    h("div", { class: "figure-frame" }, drawing),
    readout, warning,
    h("div", { class: "figure-controls" }, play,
      field(`Frame (0–${n - 1})`, slider),
      field("Speed", speed), field("Angles drawn", which)),
    h("p", { class: "note" }, `x forward, y up, in ${geometry.unit}. Segment lengths: ${lengthsText} — `,
      `${geometry.lengthsFrom}. ${geometry.moving ? "The base follows its trajectory (dashed)." : "The base is fixed."}`),
    plane,
    problems.length ? h("ul", { class: "figure-checks" }, problems.map((p) => h("li", {}, p))) : null);
  drawing.setAttribute("aria-label", `Stick figure of the mapped chain (base, C7, head–neck joint, vertex), x forward, y up, in ${geometry.unit}`);
  draw(0);
  return { setFrame, frame: () => current, stop, geometry };
}
