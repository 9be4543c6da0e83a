// Files: the drop zone (also a button that opens the picker), and one card per file showing what
// POST /v1/inspect detected, with the mapping to θ1–θ3 or to the four landmarks.

import { field, fmt, h, select } from "./dom.js";
import { problemBlock } from "./messages.js";
import { flag } from "./numbers.js";

const THETAS = [["theta1", "θ1 trunk"], ["theta2", "θ2 neck"], ["theta3", "θ3 head"]];
const LANDMARKS = [
  ["base", "Base of the trunk", "hip or lumbosacral level"],
  ["c7", "C7", "seventh cervical vertebra"],
  ["head_joint", "Head–neck joint", "tragus or C1"],
  ["vertex", "Vertex", "top of the head"],
];
const KINDS = { angles: "angle columns", positions: "tracked points", mixed: "angle columns and tracked points",
  empty: "nothing usable" };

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

function facts(info) {
  const figures = [
    ["Format", `${info.format_name} · ${info.version}`],
    ["Holds", KINDS[info.kind] ?? info.kind],
    ["Samples", String(info.samples)],
    ["Duration", info.duration_s === null ? "—" : `${fmt(info.duration_s)} s`],
    ["Sample rate (estimated)", info.sample_rate_hz === null ? "—" : `${fmt(info.sample_rate_hz)} Hz`],
    ["Frame rate (stated)", info.frame_rate_hz === null ? "not stated" : `${fmt(info.frame_rate_hz)} fps`],
  ];
  return [
    h("dl", { class: "figures" }, figures.map(([term, value]) => h("div", {}, h("dt", {}, term), h("dd", {}, value)))),
    info.time_source ? h("p", { class: "note" }, `Time: ${info.time_source}`) : null,
  ];
}

function columnLabel(c) {
  return `${c.name} · column ${c.column} · ${c.unit ?? "no unit"}`;
}

/**
 * A mapping: `node` holds the choices of θ1–θ3 or of the landmarks, `extras` the fields that go
 * with them (unit and convention, or facing), `read(errors)` the options they make.
 */
function anglesMapping(info) {
  const suggested = info.suggested?.columns ?? {};
  const columnOf = (wanted) => info.angles.find((c) => c.column === wanted || c.name === wanted)?.column;
  const pickers = THETAS.map(([key, label]) => {
    const control = select([["", "Choose a column…"], ...info.angles.map((c) => [String(c.column), columnLabel(c)])],
      { value: String(columnOf(suggested[key]) ?? ""), "aria-label": `${label} column` });
    return { key, label, control };
  });
  const unstated = info.angles.some((c) => !c.unit);
  const unit = select([["", unstated ? "Choose a unit…" : "as stated by the file"], ["deg", "degrees"], ["rad", "radians"]]);
  const convention = select([["absolute", "absolute (default)"], ["relative", "relative (joint angles)"]]);
  const node = h("fieldset", {}, h("legend", {}, "Angle columns to θ1–θ3"),
    h("div", { class: "grid" }, pickers.map((p) => field(p.label, p.control))));
  const extras = [
    field("Angle unit", unit, unstated ? "The file does not state it: choose one; it is never guessed." : "Stated by the file."),
    field("Convention", convention, "Absolute: each segment from the upward vertical, positive forward. " +
      "Relative: φ2 = θ2 − θ1, φ3 = θ3 − θ2."),
  ];

  function read(errors) {
    const columns = {};
    for (const p of pickers) {
      flag(p.control, !p.control.value);
      if (p.control.value) columns[p.key] = Number(p.control.value);
      else errors.push({ control: p.control, message: `choose the column for ${p.label}` });
    }
    flag(unit, unstated && !unit.value);
    if (unstated && !unit.value) errors.push({ control: unit, message: "choose the angle unit" });
    return { columns, ...(unit.value ? { angle_unit: unit.value } : {}), convention: convention.value };
  }
  return { node, extras, read };
}

function landmarksMapping(info, id) {
  const suggested = info.suggested?.landmarks ?? {};
  const pickers = LANDMARKS.map(([key, name, where]) => {
    const control = select([["", "Choose a point…"], ...info.points.map((p) => [p.label, p.label])],
      { value: suggested[key] ?? "", "aria-label": `${name} (${where})` });
    return { key, name, where, control };
  });
  const radios = ["left", "right"].map((side) => h("input", { type: "radio", name: `facing-${id}`, value: side,
    checked: info.suggested?.facing === side }));
  const node = h("fieldset", {}, h("legend", {}, "Tracked points to landmarks"),
    h("div", { class: "grid" }, pickers.map((p) => field(p.name, p.control, p.where))));
  const extras = [h("fieldset", { class: "radios" }, h("legend", {}, "The subject faces, in the image"),
    radios.map((r) => h("label", {}, r, ` ${r.value}`)))];

  function read(errors) {
    const landmarks = {};
    for (const p of pickers) {
      flag(p.control, !p.control.value);
      if (p.control.value) landmarks[p.key] = p.control.value;
      else errors.push({ control: p.control, message: `choose the point for ${p.name}` });
    }
    const chosen = radios.find((r) => r.checked);
    radios.forEach((r) => flag(r, !chosen));
    if (!chosen) errors.push({ control: radios[0], message: "choose the direction the subject faces" });
    return { landmarks, facing: chosen?.value };
  }
  return { node, extras, read };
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

  const usesPoints = info.status === "ok" && info.points.length > 0;
  const usesAngles = info.status === "ok" && info.angles.length > 0;
  if (!usesPoints && !usesAngles) {
    node.classList.add("failed");
    node.append(...(info.status === "ok" ? facts(info) : [problemBlock(info.problem)]),
      h("p", { class: "note" }, "This file cannot be used and will be skipped; the others are not affected."));
    return { node, read: () => null };
  }

  const mappings = {
    ...(usesAngles ? { angles: anglesMapping(info) } : {}),
    ...(usesPoints ? { positions: landmarksMapping(info, id) } : {}),
  };
  const choice = usesPoints && usesAngles
    ? select([["positions", "tracked points"], ["angles", "angle columns"]],
      { value: info.suggested?.columns ? "angles" : "positions" })
    : null;
  const kind = () => (choice ? choice.value : Object.keys(mappings)[0]);
  const timeUnit = h("input", { type: "text", autocomplete: "off", placeholder: "as detected",
    pattern: "s|ms|us|min/100|hour/10000|frames@[0-9]+(\\.[0-9]+)?" });

  node.append(...facts(info));
  if (choice) node.append(h("div", { class: "grid" }, field("Compute the angles from", choice)));
  Object.values(mappings).forEach((m) => node.append(m.node));
  node.append(h("div", { class: "grid options" }, Object.values(mappings).flatMap((m) => m.extras),
    field("Time unit", timeUnit, "Only to correct the detected one: s, ms, us, min/100, hour/10000, or frames@30.")));
  if (info.notes.length) {
    node.append(h("details", { class: "disclosure" }, h("summary", {}, `How the file was read (${info.notes.length} notes)`),
      h("ul", { class: "notes" }, info.notes.map((n) => h("li", {}, n)))));
  }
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
