// Files: the drop zone (also a button that opens the picker), and one card per file showing what
// POST /v1/inspect detected (format, rate, units, up axis, what the file can supply), with the
// mapping to θ1–θ3, to four tracked points (2-D) or to four landmarks of 3-D markers.

import { field, fmt, h, select } from "./dom.js";
import { problemBlock } from "./messages.js";
import { flag, parseNumber } from "./numbers.js";

const THETAS = [["theta1", "θ1 trunk"], ["theta2", "θ2 neck"], ["theta3", "θ3 head"]];
const LANDMARKS = [
  ["base", "Base of the trunk", "hip or lumbosacral level"],
  ["c7", "C7", "seventh cervical vertebra"],
  ["head_joint", "Head–neck joint", "tragus or C1"],
  ["vertex", "Vertex", "top of the head"],
];
const KINDS = { angles: "angle columns", positions: "tracked points", mixed: "angle columns and tracked points",
  segments: "segment poses (markerless)",
  empty: "nothing usable" };
const ANGLE_UNITS = { deg: "degrees (°)", rad: "radians (rad)" };
const LENGTH_UNITS = ["m", "cm", "mm", "in", "ft", "yd"];
const AXES = ["+x", "-x", "+y", "-y", "+z", "-z"];

/** Wire the drop zone button and the hidden file input; `onFiles(File[])` receives what was picked or dropped. */
export function setupDropZone(zone, input, onFiles) {
  zone.addEventListener("click", () => input.click());
  input.addEventListener("change", () => {
    if (input.files.length) onFiles([...input.files]);
    input.value = "";
  });
  for (const type of ["dragenter", "dragover"]) {
    zone.addEventListener(type, (event) => {
      event.preventDefault();
      zone.classList.add("over");
    });
  }
  zone.addEventListener("dragleave", () => zone.classList.remove("over"));
  zone.addEventListener("drop", (event) => {
    event.preventDefault();
    zone.classList.remove("over");
    if (event.dataTransfer.files.length) onFiles([...event.dataTransfer.files]);
  });
}

const unique = (values) => [...new Set(values)];
const is3d = (info) => info.points.some((p) => p.z);

/** The units the file's data are in, in words. */
function unitsText(info) {
  const parts = [];
  if (info.angles.length) {
    const units = unique(info.angles.map((c) => (c.unit ? ANGLE_UNITS[c.unit] ?? c.unit : "not stated")));
    parts.push(`angles: ${units.join(", ")}`);
  }
  if (info.points.length) {
    const units = unique(info.points.map((p) => (p.length_unit === "px" ? "image pixels (px)" : p.length_unit ?? "not stated")));
    parts.push(`${is3d(info) ? "markers" : "points"}: ${units.join(", ")}`);
  }
  if (info.segments?.length) {
    parts.push(`segment origins: ${unique(info.segments.map((sg) => sg.length_unit ?? "not stated")).join(", ")}`);
  }
  return parts.join("; ") || "—";
}

function facts(info) {
  const figures = [
    ["Format", `${info.format_name} · ${info.version}`],
    ["Holds", `${KINDS[info.kind] ?? info.kind}${is3d(info) ? " (3-D markers)" : ""}`],
    ["Samples", String(info.samples)],
    ["Duration", info.duration_s === null ? "—" : `${fmt(info.duration_s)} s`],
    ["Sample rate (used for the forces)", info.sample_rate_hz === null ? "—" : `${fmt(info.sample_rate_hz)} Hz`],
    ["Frame rate (stated)", info.frame_rate_hz === null ? "not stated" : `${fmt(info.frame_rate_hz)} Hz`],
    ["Units", unitsText(info)],
    info.up_axis ? ["Up axis (the format's)", info.up_axis] : null,
  ].filter(Boolean);
  return [
    h("dl", { class: "figures" }, figures.map(([term, value]) => h("div", {}, h("dt", {}, term), h("dd", {}, value)))),
    info.time_source ? h("p", { class: "note" }, `Time: ${info.time_source}`) : null,
    info.sample_rate_source ? h("p", { class: "note" }, `Rate: ${info.sample_rate_source}`) : null,
  ];
}

/** What the file can supply (three angles, four landmarks), said before any mapping is attempted. */
function suppliesList(info) {
  if (!info.supplies) return null;
  const rows = [["angles", "Three angles (θ1–θ3)"], ["landmarks", "Four landmarks"],
    ...(info.supplies.segments && info.segments?.length ? [["segments", "Segment poses (θ1–θ3 and the base)"]] : [])];
  return h("ul", { class: "supplies", "aria-label": "What this file can supply" }, rows.map(([key, what]) => {
    const s = info.supplies[key];
    return h("li", { class: s.possible ? "ok" : "failed", "data-supplies": key },
      h("strong", {}, `${what}: ${s.possible ? "yes" : "no"}`), ` — ${s.detail}`);
  }));
}

function columnLabel(c) {
  return `${c.name} · column ${c.column} · ${c.unit ? ANGLE_UNITS[c.unit] ?? c.unit : "no unit"}`;
}

/**
 * Keep one choice per role: an option already chosen by another picker is disabled there, with
 * the role that holds it named, so the same column or point cannot be picked twice.
 */
function exclusive(pickers, labelOf) {
  const sync = () => {
    for (const p of pickers) {
      for (const option of p.control.options) {
        if (!option.value) continue;
        const holder = pickers.find((q) => q !== p && q.control.value === option.value);
        option.disabled = Boolean(holder);
        option.textContent = labelOf(option.value) + (holder ? ` (used for ${holder.short})` : "");
      }
    }
  };
  pickers.forEach((p) => p.control.addEventListener("change", sync));
  sync();
}

/** A check of duplicates at read time (prefills may clash): one error per repeated choice. */
function duplicates(pickers, value, errors) {
  pickers.forEach((p, i) => {
    const v = value(p);
    const first = pickers.findIndex((q) => value(q) === v);
    if (v && first < i) {
      flag(p.control, true);
      errors.push({ control: p.control, message: `${p.label} uses the same ${p.what} as ${pickers[first].label}` });
    }
  });
}

/**
 * The pickers' choices by role, for a mapping's read(): a picker left empty is flagged and said in `errors`
 * ("choose the column for θ1 …"), and one choice made for two roles among `among` (all, unless given) too.
 * `value(p)` is a picker's choice, null when none is made; `same(p)` what makes two choices the same.
 */
function chosen(pickers, errors, { what, value = (p) => p.control.value || null, among = pickers,
  same = (p) => p.control.value }) {
  const out = {};
  for (const p of pickers) {
    const v = value(p);
    flag(p.control, v === null);
    if (v !== null) out[p.key] = v;
    else errors.push({ control: p.control, message: `choose ${what} for ${p.label}` });
  }
  duplicates(among, same, errors);
  return out;
}

/** Forward and up into `options` (forward's "auto" and the format's up, the defaults, left out); returns both. */
function directionsInto(options, forward, up, errors) {
  const f = forward.read(errors);
  const u = up.read(errors);
  if (f && f !== "auto") options.forward = f;
  if (u) options.up = u;
  return { f, u };
}

/**
 * A mapping: `node` holds the choices of θ1–θ3 or of the landmarks, `extras` the fields that go
 * with them (unit and convention, or facing), `read(errors)` the options they make.
 */
function anglesMapping(info) {
  const suggested = info.suggested?.columns ?? {};
  const columnOf = (wanted) => info.angles.find((c) => c.column === wanted || c.name === wanted)?.column;
  const taken = new Set();
  const pickers = THETAS.map(([key, label]) => {
    // the service's suggestion, else the first column whose name fits the role and is not taken
    let initial = columnOf(suggested[key]);
    let from = initial ? "suggested" : null;
    if (!initial) {
      initial = (info.candidates?.[key] ?? []).map(columnOf).find((c) => c && !taken.has(c));
      if (initial) from = "candidate";
    }
    if (initial) taken.add(initial);
    const control = select([["", "Choose a column…"], ...info.angles.map((c) => [String(c.column), columnLabel(c)])],
      { value: String(initial ?? ""), "aria-label": `${label} column` });
    return { key, label, short: label.split(" ")[0], what: "column", control, from };
  });
  const byColumn = new Map(info.angles.map((c) => [String(c.column), columnLabel(c)]));
  exclusive(pickers, (v) => byColumn.get(v));
  const unstated = info.angles.some((c) => !c.unit);
  const unit = select([["", unstated ? "Choose a unit…" : "as stated by the file"], ["deg", "degrees (°)"], ["rad", "radians (rad)"]]);
  const convention = select([["absolute", "absolute (default)"], ["relative", "relative (joint angles)"]]);
  const hintOf = (p) => (p.from === "candidate" ? "Preselected because its name fits: check it." : undefined);
  const node = h("fieldset", {}, h("legend", {}, "Angle columns to θ1–θ3"),
    h("div", { class: "grid" }, pickers.map((p) => field(p.label, p.control, hintOf(p)))));
  const extras = [
    field("Angle unit", unit, unstated ? "The file does not state it: choose one; it is never guessed." : "Stated by the file."),
    field("Convention", convention, "Absolute: each segment from the upward vertical, positive forward. " +
      "Relative: φ2 = θ2 − θ1, φ3 = θ3 − θ2."),
  ];

  function read(errors) {
    const columns = chosen(pickers, errors, { what: "the column",
      value: (p) => (p.control.value ? Number(p.control.value) : null) });
    flag(unit, unstated && !unit.value);
    if (unstated && !unit.value) errors.push({ control: unit, message: "choose the angle unit" });
    return { columns, ...(unit.value ? { angle_unit: unit.value } : {}), convention: convention.value };
  }
  return { node, extras, read };
}

/** The base's motion, and for points without a stated unit the unit they are in. */
function baseFields(info) {
  const motion = select([["landmarks", "moves (default)"], ["fixed", "held fixed"]]);
  const unstated = info.points.some((p) => p.length_unit === null);
  const unit = unstated
    ? select([["", "not stated (base fixed)"], ...LENGTH_UNITS.map((u) => [u, u])]) : null;
  const nodes = [
    field("Motion of the base", motion, "Moves: with its landmark, when the points are lengths, and its " +
      "acceleration enters the forces; in image pixels it is held fixed."),
    unit ? field("Length unit of the points", unit, "The file does not state it. Needed only for a moving base: " +
      "without it the base is held fixed.") : null,
  ].filter(Boolean);
  const read = (options) => {
    if (motion.value !== "landmarks") options.base_motion = motion.value;
    if (unit?.value) options.length_unit = unit.value;
    return options;
  };
  return { nodes, read };
}

function landmarksMapping(info, id) {
  const suggested = info.suggested?.landmarks ?? {};
  const taken = new Set();
  const pickers = LANDMARKS.map(([key, name, where]) => {
    let initial = typeof suggested[key] === "string" ? suggested[key] : "";
    let from = initial ? "suggested" : null;
    if (!initial) {
      initial = (info.candidates?.[key] ?? []).find((label) => !taken.has(label)) ?? "";
      if (initial) from = "candidate";
    }
    if (initial) taken.add(initial);
    const control = select([["", "Choose a point…"], ...info.points.map((p) => [p.label, p.label])],
      { value: initial, "aria-label": `${name} (${where})` });
    return { key, label: name, short: name, what: "point", where, control, from };
  });
  exclusive(pickers, (v) => v);
  const radios = ["left", "right"].map((side) => h("input", { type: "radio", name: `facing-${id}`, value: side,
    checked: info.suggested?.facing === side }));
  const base = baseFields(info);
  const hintOf = (p) => (p.from === "candidate" ? `${p.where}; preselected because its name fits: check it` : p.where);
  const node = h("fieldset", {}, h("legend", {}, "Tracked points to landmarks"),
    h("div", { class: "grid" }, pickers.map((p) => field(p.label, p.control, hintOf(p)))));
  const extras = [h("fieldset", { class: "radios" }, h("legend", {}, "The subject faces, in the image"),
    radios.map((r) => h("label", {}, r, ` ${r.value}`))), ...base.nodes];

  function read(errors) {
    const landmarks = chosen(pickers, errors, { what: "the point" });
    const facing = radios.find((r) => r.checked);
    radios.forEach((r) => flag(r, !facing));
    if (!facing) errors.push({ control: radios[0], message: "choose the direction the subject faces" });
    return base.read({ landmarks, facing: facing?.value });
  }
  return { node, extras, read };
}

/** Three numbers typed as "0.87 0.5 0", "0.87; 0.5; 0" or "0.87, 0.5, 0" (a decimal comma is read too). */
export function parseVector(text) {
  let parts = text.trim().split(/[\s;]+/).filter(Boolean);
  if (parts.length !== 3) parts = text.split(",").map((s) => s.trim()).filter(Boolean);
  if (parts.length !== 3) return null;
  const values = parts.map(parseNumber);
  return values.every((v) => Number.isFinite(v)) ? values : null;
}

/** A direction: one of the six axes, or three numbers. `fixed` are the options before the axes. */
function directionControl(label, fixed, hint) {
  const choice = select([...fixed, ...AXES.map((a) => [a, a]), ["vector", "three numbers…"]]);
  const vector = h("input", { type: "text", autocomplete: "off", inputmode: "decimal", placeholder: "e.g. 0.87 0.5 0" });
  const vectorField = field(`${label.split(" (")[0]} as three numbers`, vector,
    "x y z in the file's axes, separated by spaces or semicolons.");
  // a class, not `hidden`: the card shows and hides its mapping's fields with `hidden`
  const sync = () => vectorField.classList.toggle("off", choice.value !== "vector");
  choice.addEventListener("change", sync);
  sync();
  const read = (errors) => {
    if (choice.value !== "vector") return choice.value || undefined;
    const v = parseVector(vector.value);
    flag(vector, !v || v.every((x) => x === 0));
    if (!v || v.every((x) => x === 0)) {
      errors.push({ control: vector, message: `${label}: give three numbers, not all zero` });
      return undefined;
    }
    return v;
  };
  return { nodes: [field(label, choice, hint), vectorField], choice, read };
}

/** The unit vector along an axis name or three numbers, for comparing forward with up. */
function direction(value) {
  if (Array.isArray(value)) return value;
  const v = [0, 0, 0];
  v["xyz".indexOf(value[1])] = value[0] === "-" ? -1 : 1;
  return v;
}

function markersMapping(info) {
  const suggested = info.suggested?.landmarks ?? {};
  const why = info.suggested?.why ?? {};
  const names = info.points.map((p) => p.label);
  const pickers = LANDMARKS.map(([key, name, where]) => {
    let initial = [].concat(suggested[key] ?? []);
    let from = initial.length ? "suggested" : null;
    if (!initial.length && info.candidates?.[key]?.length) {
      initial = [info.candidates[key][0]];
      from = "candidate";
    }
    const control = h("select", { multiple: true, size: Math.min(6, Math.max(3, names.length)),
      "aria-label": `${name} (${where}): one marker, or several for their mean` },
    names.map((n) => h("option", { value: n, selected: initial.includes(n) }, n)));
    const count = h("span", { class: "chosen" });
    const hint = from === "suggested" ? `${where}. Suggested: ${why[key] ?? "from the marker names"}.`
      : from === "candidate" ? `${where}. Preselected because its name fits: check it.`
        : `${where}. One marker, or several (Ctrl- or Shift-click, Shift+arrows) for their mean.`;
    const node = field(name, control, hint);
    node.querySelector(".hint").append(" ", count);
    const values = () => [...control.selectedOptions].map((o) => o.value);
    const sync = () => {
      const v = values();
      count.textContent = v.length > 1 ? `Chosen: the mean of ${v.join(", ")}.` : v.length ? `Chosen: ${v[0]}.` : "";
    };
    control.addEventListener("change", sync);
    sync();
    return { key, label: name, what: "markers", control, node, values };
  });
  const forward = directionControl("Forward (the way the subject faces)",
    [["auto", "auto (default)"]],
    "In the file's axes. Auto: ASIS in front of PSIS when they are named, else the way the base moves; the notes " +
    "say what was used.");
  const up = directionControl("Up", [["", `${info.up_axis ?? "the format's"} (the format's default)`]],
    "The upward vertical in the file's axes; change it only for a lab calibrated otherwise.");
  const base = baseFields(info);
  const node = h("fieldset", {}, h("legend", {}, "Markers to landmarks (3-D, projected into the sagittal plane)"),
    h("div", { class: "grid" }, pickers.map((p) => p.node)));
  const extras = [...forward.nodes, ...up.nodes, ...base.nodes];

  function read(errors) {
    const landmarks = chosen(pickers, errors, { what: "one or more markers",
      value: (p) => { const v = p.values(); return v.length > 1 ? v : v[0] ?? null; },
      same: (p) => p.values().join("\u0000") });
    const options = { landmarks };
    const { f, u } = directionsInto(options, forward, up, errors);
    if (f && f !== "auto") {
      const a = direction(f);
      const b = direction(u ?? info.up_axis ?? "+z");
      const cross = [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]];
      if (cross.every((x) => Math.abs(x) < 1e-12)) {
        flag(forward.choice, true);
        errors.push({ control: forward.choice, message: "forward is along the vertical: it cannot say which way the subject faces" });
      } else flag(forward.choice, false);
    }
    return base.read(options);
  }
  return { node, extras, read };
}

/** Segment poses (a markerless C3D: Theia3D's ROTATION section) to θ1–θ3 and the base. */
function segmentsMapping(info) {
  const suggested = info.suggested?.segments ?? {};
  const why = info.suggested?.why ?? {};
  const names = (info.segments ?? []).map((s) => s.label);
  const roles = [...THETAS.map(([key, label]) => [key, label, "its long axis (local z) gives the angle"]),
    ["base", "Base of the trunk", "its origin is the base (the pelvis)"]];
  const pickers = roles.map(([key, label, what]) => {
    let initial = suggested[key] ?? "";
    let from = initial ? "suggested" : null;
    if (!initial && info.candidates?.[key]?.length) {
      initial = info.candidates[key][0];
      from = "candidate";
    }
    const control = select([["", "Choose a segment…"], ...names.map((n) => [n, n])],
      { value: initial, "aria-label": `${label} segment` });
    const hint = from === "suggested" ? `${what}. Suggested: ${why[key] ?? "from the segment names"}.`
      : from === "candidate" ? `${what}. Preselected because its name fits: check it.` : `${what}.`;
    return { key, label, what: "segment", control, node: field(label, control, hint) };
  });
  exclusive(pickers.slice(0, 3), (v) => v);
  const forward = directionControl("Forward (the way the subject faces)",
    [["auto", "auto (default)"]],
    "In the file's axes. Auto takes the pelvis segment's local +y, forward in Theia3D's and Visual3D's convention.");
  const up = directionControl("Up", [["", `${info.up_axis ?? "the format's"} (the format's default)`]],
    "The upward vertical in the file's axes; change it only for a lab calibrated otherwise.");
  const motion = select([["landmarks", "moves (default)"], ["fixed", "held fixed"]]);
  const node = h("fieldset", {}, h("legend", {}, "Segment poses to θ1–θ3 and the base (markerless)"),
    h("div", { class: "grid" }, pickers.map((p) => p.node)));
  const extras = [...forward.nodes, ...up.nodes, field("Motion of the base", motion, "Moves: with the base " +
    "segment's origin, when the poses are in a length unit, and its acceleration enters the forces.")];

  function read(errors) {
    const options = { segments: chosen(pickers, errors, { what: "the segment", among: pickers.slice(0, 3) }) };
    directionsInto(options, forward, up, errors);
    if (motion.value !== "landmarks") options.base_motion = motion.value;
    return options;
  }
  return { node, extras, read };
}

/** The mappings a file allows: by what it can supply when the service says, else by what it holds. */
function possible(info) {
  const points = info.status === "ok" && info.points.length > 0 && (info.supplies?.landmarks.possible ?? true);
  const angles = info.status === "ok" && info.angles.length > 0 && (info.supplies?.angles.possible ?? true);
  const segments = info.status === "ok" && (info.segments?.length ?? 0) > 0 && (info.supplies?.segments?.possible ?? true);
  return { points, angles, segments };
}

/**
 * A card for one inspected file. Returns { node, read() } where read() gives
 * { options, errors } for a usable file, or null when the file cannot be used.
 */
export function fileCard(entry, onRemove) {
  const { info, id, file } = entry;
  const heading = h("h3", { id: `file-${id}-name` }, file.name);
  const remove = h("button", { type: "button", class: "ghost", "aria-label": `Remove ${file.name}`, onclick: onRemove },
    "Remove");
  const node = h("article", { class: "file-card", "aria-labelledby": heading.id },
    h("header", {}, heading, remove));
  const notes = info.notes?.length
    ? h("details", { class: "disclosure" }, h("summary", {}, `How the file was read (${info.notes.length} notes)`),
      h("ul", { class: "notes" }, info.notes.map((n) => h("li", {}, n))))
    : null;

  const { points: usesPoints, angles: usesAngles, segments: usesSegments } = possible(info);
  if (!usesPoints && !usesAngles && !usesSegments) {
    node.classList.add("failed");
    node.dataset.usable = "false";
    const why = info.status === "ok"
      ? "This file cannot supply three angles or four landmarks, so it will be skipped; the others are not affected."
      : "This file cannot be used and will be skipped; the others are not affected.";
    node.append(...(info.status === "ok" ? [...facts(info), suppliesList(info)] : [problemBlock(info.problem)]),
      h("p", { class: "note unusable", role: info.status === "ok" ? "alert" : null }, why), notes);
    return { node, read: () => null };
  }

  const mappings = {
    ...(usesAngles ? { angles: anglesMapping(info) } : {}),
    ...(usesPoints ? { positions: is3d(info) ? markersMapping(info) : landmarksMapping(info, id) } : {}),
    ...(usesSegments && !usesPoints && !usesAngles ? { segments: segmentsMapping(info) } : {}),
  };
  const choice = usesPoints && usesAngles
    ? select([["positions", is3d(info) ? "3-D markers" : "tracked points"], ["angles", "angle columns"]],
      { value: info.suggested?.columns ? "angles" : "positions" })
    : null;
  const kind = () => (choice ? choice.value : Object.keys(mappings)[0]);
  const timeUnit = h("input", { type: "text", autocomplete: "off", placeholder: "as detected",
    pattern: "s|ms|us|min/100|hour/10000|frames@[0-9]+(\\.[0-9]+)?" });

  node.append(...facts(info), suppliesList(info));
  if (choice) node.append(h("div", { class: "grid" }, field("Compute the angles from", choice)));
  Object.values(mappings).forEach((m) => node.append(m.node));
  node.append(h("div", { class: "grid options" }, Object.values(mappings).flatMap((m) => m.extras),
    field("Time unit", timeUnit, "Only to correct the detected one: s, ms, us, min/100, hour/10000, or frames@30.")));
  if (notes) node.append(notes);
  const sync = () => Object.entries(mappings).forEach(([k, m]) => {
    [m.node, ...m.extras].forEach((n) => { n.hidden = k !== kind(); });
  });
  choice?.addEventListener("change", sync);
  sync();

  function read() {
    const errors = [];
    const options = mappings[kind()].read(errors);
    const unit = timeUnit.value.trim();
    flag(timeUnit, unit && !timeUnit.checkValidity());
    if (unit && !timeUnit.checkValidity()) errors.push({ control: timeUnit, message: `“${unit}” is not a time unit` });
    else if (unit) options.time_unit = unit;
    return { options, errors };
  }
  return { node, read };
}
