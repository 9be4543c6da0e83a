// Processing and model options, built from the API's own schema (/openapi.json): every field
// shows its default and description; only the fields a user changes are sent; a method's own
// options only beside it (x-applies-when).

import { field, h, plain, replace, select } from "./dom.js";
import { flag, parseNumber } from "./numbers.js";

const MAIN = ["filter", "cutoff_hz", "whittaker_lambda", "derivative", "max_gap_s"];

const LABELS = {
  filter: "Smoothing filter", cutoff_hz: "Butterworth cutoff (Hz)", whittaker_lambda: "Whittaker smoothing λ",
  derivative: "Differentiation", max_gap_s: "Longest gap filled (s)", sample_rate_hz: "Output sample rate (Hz)",
  snap_tolerance_s: "Snap tolerance (s)", resample: "Resampling", interpolation: "Interpolation",
  filter_order: "Butterworth order per pass", winter_correction: "Winter correction", pad_s: "Butterworth padding (s)",
  whittaker_order: "Whittaker difference order", central_accuracy: "Central-difference accuracy",
  savgol_window_s: "Savitzky–Golay window (s)", savgol_polyorder: "Savitzky–Golay order",
  cv_block_s: "Cross-validation block (± s)",
  spline_lambda: "Spline smoothing λ (s³)", edge_s: "Edge frames within (s)",
  auto_max_frames: "Frames used by automatic choices", model: "Equations", cg_margin_deg: "CG-force margin (deg)",
  include_mass_matrix: "Mass matrix per frame (in the CSV)", normalise: "Normalise to body size",
};

const shown = (value) => (value === true ? "on" : value === false ? "off" : String(value));

/** One control for one schema property, with `read()` giving the value to send or undefined. */
function schemaControl(name, prop, pointer) {
  const label = LABELS[name] ?? prop.title;
  const hint = [plain(prop.description), " ", h("span", { class: "default" }, `Default: ${shown(prop.default)}.`)];
  let control;
  let read;
  // A choice: an enum, or an enum of numbers beside words ("auto"), as pydantic writes Literal[2, 3, 4] | "auto".
  const listed = prop.enum ?? (prop.anyOf?.some((alt) => alt.enum) && prop.anyOf.every((alt) => alt.enum || "const" in alt)
    ? prop.anyOf.flatMap((alt) => alt.enum ?? [alt.const]) : null);
  if (listed) {
    control = select(listed.map((v) => [String(v), v === prop.default ? `${v} (default)` : String(v)]),
      { value: String(prop.default) });
    read = () => {
      if (control.value === String(prop.default)) return undefined;
      return listed.find((v) => String(v) === control.value);
    };
  } else if (prop.type === "boolean") {
    control = h("input", { type: "checkbox", checked: prop.default });
    read = () => (control.checked === prop.default ? undefined : control.checked);
  } else {
    const words = (prop.anyOf || []).filter((alt) => "const" in alt).map((alt) => alt.const);
    const integer = prop.type === "integer" || (prop.anyOf || []).some((alt) => alt.type === "integer");
    control = h("input", { type: "text", inputmode: "decimal", autocomplete: "off", placeholder: shown(prop.default) });
    read = () => {
      const text = control.value.trim();
      const word = words.find((w) => w === text.toLowerCase());
      if (word !== undefined) return word;
      const value = parseNumber(text);
      const bad = Number.isNaN(value) || (integer && value !== undefined && !Number.isInteger(value));
      flag(control, bad);
      if (bad) throw new Error(`${label}: “${text}” is not ${integer ? "a whole number" : "a number"}${words.map((w) => ` or “${w}”`).join("")}`);
      return value;
    };
  }
  control.dataset.pointer = pointer;
  const node = field(label, control, hint);
  node.classList.toggle("check", prop.type === "boolean");
  return { name, prop, control, node, read };
}

/** Build the form in `form`; returns { read() -> {options, errors} } with options = {processing, model, …}. */
export function createProcessing(form, schema) {
  const processing = Object.entries(schema.ProcessingIn.properties)
    .map(([name, prop]) => schemaControl(name, prop, `/processing/${name}`));
  const request = schema.InverseDynamicsRequest.properties;
  const modelling = ["model", "cg_margin_deg", "include_mass_matrix", "normalise"]
    .map((name) => schemaControl(name, request[name], `/${name}`));
  const byName = Object.fromEntries(processing.map((c) => [c.name, c]));

  const main = MAIN.map((name) => byName[name]).filter(Boolean);
  const advanced = processing.filter((c) => !MAIN.includes(c.name));
  replace(form,
    h("p", { class: "note" }, plain(schema.ProcessingIn.description)),
    h("fieldset", { class: "grid" }, h("legend", {}, "Filtering and differentiation"), main.map((c) => c.node)),
    h("details", { class: "disclosure" }, h("summary", {}, "Advanced processing"),
      h("div", { class: "grid" }, advanced.map((c) => c.node))),
    h("fieldset", { class: "grid" }, h("legend", {}, "Model"), modelling.map((c) => c.node)));

  // An option only one method reads (the schema's x-applies-when, from the core's registries of filters and
  // derivative methods) is shown, and sent, only while that method is chosen.
  const relevant = (c) => Object.entries(c.prop["x-applies-when"] ?? {})
    .every(([option, method]) => byName[option].control.value === method);
  const update = () => processing.forEach((c) => { c.node.hidden = !relevant(c); });
  form.addEventListener("change", update);
  update();

  function read() {
    const options = { processing: {} };
    const errors = [];
    const collect = (c, target) => {
      try {
        const value = c.read();
        if (value !== undefined) target[c.name] = value;
      } catch (error) {
        errors.push({ control: c.control, message: error.message });
      }
    };
    processing.filter(relevant).forEach((c) => collect(c, options.processing));
    modelling.forEach((c) => collect(c, options));
    if (!Object.keys(options.processing).length) delete options.processing;
    return { options, errors };
  }
  return { read };
}
