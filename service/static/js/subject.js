// The subject form (body, springs, per-segment overrides) and the live model of the subject:
// the values the API resolves, with where each came from, shown next to every input.

import * as api from "./api.js";
import { fmt, field, h, plain, replace } from "./dom.js";
import { problemBlock } from "./messages.js";
import { renderModel } from "./modelview.js";
import { flag, parseNumber } from "./numbers.js";

const BODY = [["height", "Body height", "m"], ["mass", "Body mass", "kg"], ["gravity", "Gravity", "m/s²"]];
const SPRINGS = ["k1 trunk", "k2 neck", "k3 head"];
const SEGMENTS = [["trunk", "Trunk (base to C7)"], ["neck", "Neck (C7 to head–neck joint)"],
  ["head", "Head (head–neck joint to vertex)"]];
const SEGMENT_FIELDS = [["length", "Length", "m"], ["mass", "Mass", "kg"], ["com", "CG from proximal joint", "m"],
  ["inertia", "Inertia about CG", "kg·m²"]];

function numberInput(pointer) {
  return h("input", { type: "text", inputmode: "decimal", autocomplete: "off", "data-pointer": pointer });
}

/**
 * Build the subject form in `form` and the model panel in `panel`.
 * Returns { read() -> {subject, errors}, controlFor(pointer) }.
 */
export async function createSubject(form, panel, schema) {
  const inputs = new Map(); // pointer -> { input, hint }

  const add = (pointer, label, unit) => {
    const input = numberInput(pointer);
    const node = field(`${label} (${unit})`, input, "");
    inputs.set(pointer, { input, hint: node.querySelector(".hint") });
    return node;
  };

  const body = h("fieldset", { class: "grid compact" }, h("legend", {}, "Body"),
    BODY.map(([name, label, unit]) => add(`/subject/${name}`, label, unit)));
  const springs = h("fieldset", { class: "grid compact" }, h("legend", {}, "Springs"),
    h("p", { class: "note" }, plain(schema.SubjectIn.properties.stiffness.description), " A blank spring is 0."),
    SPRINGS.map((label, i) => add(`/subject/stiffness/${i}`, label, "N/m")));
  const segments = h("details", { class: "disclosure" },
    h("summary", {}, "Segment overrides (length, mass, CG, inertia)"),
    h("p", { class: "note" }, plain(schema.SegmentIn.description)),
    SEGMENTS.map(([segment, title]) => h("fieldset", { class: "grid" }, h("legend", {}, title),
      SEGMENT_FIELDS.map(([name, label, unit]) => add(`/subject/${segment}/${name}`, label, unit)))));
  replace(form, body, springs, segments);

  const defaults = (await api.model({})).subject;
  for (const [name, , unit] of BODY) hintDefault(inputs.get(`/subject/${name}`), defaults[name], unit);
  SPRINGS.forEach((_, i) => hintDefault(inputs.get(`/subject/stiffness/${i}`), defaults.stiffness[i], "N/m"));

  function read() {
    const subject = {};
    const errors = [];
    for (const [pointer, { input }] of inputs) {
      const value = parseNumber(input.value);
      flag(input, Number.isNaN(value));
      if (Number.isNaN(value)) errors.push({ control: input, message: `“${input.value}” is not a number` });
      else if (value !== undefined) setAt(subject, pointer, value);
    }
    if (subject.stiffness) subject.stiffness = [0, 1, 2].map((i) => subject.stiffness[i] ?? 0);
    return { subject, errors };
  }

  let pending = 0;
  async function refresh() {
    const { subject, errors } = read();
    if (errors.length) return;
    const ticket = ++pending;
    try {
      const answer = await api.model(subject);
      if (ticket !== pending) return;
      showResolved(answer.subject);
      renderModel(panel, answer);
    } catch (error) {
      if (ticket !== pending) return;
      const problem = api.problemOf(error);
      for (const e of problem.errors || []) {
        const entry = e.pointer && inputs.get(e.pointer);
        if (entry) flag(entry.input, true);
      }
      replace(panel, h("h3", {}, "Model of this subject"), problemBlock(problem, { role: "status" }));
    }
  }

  function showResolved(resolved) {
    for (const [segment] of SEGMENTS) {
      for (const [name, , unit] of SEGMENT_FIELDS) {
        const entry = inputs.get(`/subject/${segment}/${name}`);
        const value = fmt(resolved[segment][name]);
        entry.input.placeholder = value;
        entry.hint.textContent = `${value} ${unit} · ${resolved.sources[`${segment}.${name}`]}`;
      }
    }
  }

  let timer;
  form.addEventListener("input", () => {
    clearTimeout(timer);
    timer = setTimeout(refresh, 350);
  });
  await refresh();
  return { read };
}

function hintDefault(entry, value, unit) {
  entry.input.placeholder = fmt(value);
  entry.hint.textContent = `Default: ${fmt(value)} ${unit}`;
}

function setAt(target, pointer, value) {
  const keys = pointer.split("/").slice(2);
  const last = keys.pop();
  let node = target;
  for (const key of keys) node = node[key] ??= (key === "stiffness" ? [] : {});
  node[last] = value;
}
