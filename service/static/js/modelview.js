// The model of a subject as tables (POST /v1/model): resolved segments, M0, K = K_g + K_s and the
// stability of upright standing.

import { fmt, h, replace } from "./dom.js";

const AXES = ["θ1", "θ2", "θ3"];

function matrixTable(name, caption, unit, matrix) {
  return h("table", { class: "matrix" },
    h("caption", {}, name, h("span", { class: "unit" }, `${caption}, ${unit}`)),
    h("thead", {}, h("tr", {}, h("td"), AXES.map((a) => h("th", { scope: "col" }, a)))),
    h("tbody", {}, matrix.map((row, i) => h("tr", {}, h("th", { scope: "row" }, AXES[i]),
      row.map((x) => h("td", {}, fmt(x)))))));
}

function segmentsTable(subject) {
  const columns = [["length", "length, m"], ["mass", "mass, kg"], ["com", "CG, m"], ["inertia", "inertia, kg·m²"]];
  return h("table", {},
    h("caption", {}, "Segments used"),
    h("thead", {}, h("tr", {}, h("td"), columns.map(([, title]) => h("th", { scope: "col" }, title)))),
    h("tbody", {}, ["trunk", "neck", "head"].map((segment) => h("tr", {}, h("th", { scope: "row" }, segment),
      columns.map(([key]) => h("td", {}, fmt(subject[segment][key])))))));
}

function modesTable(modes) {
  return h("table", {},
    h("caption", {}, "Modes of upright (K v = λ M0 v)"),
    h("thead", {}, h("tr", {}, ["mode", "λ, 1/s²", "f, Hz", "growth, 1/s", "shape θ1, θ2, θ3"]
      .map((title) => h("th", { scope: "col" }, title)))),
    h("tbody", {}, modes.map((m, i) => h("tr", {},
      h("th", { scope: "row" }, `${i + 1} ${m.kind}`), h("td", {}, fmt(m.eigenvalue)),
      h("td", {}, fmt(m.frequency_hz)), h("td", {}, fmt(m.growth_rate)),
      h("td", {}, m.shape.map((x) => fmt(x, 2)).join(", "))))));
}

function stabilityFacts(st) {
  const facts = [
    ["Upright", st.stable ? "passively stable (K positive definite)" : "not passively stable: K is not positive definite"],
    ["Eigenvalues of K, N·m/rad", st.stiffness_eigenvalues.map((x) => fmt(x)).join(", ")],
    ["Stable for k1 = k2 = k3 above", st.critical_common_stiffness === null ? "—" : `${fmt(st.critical_common_stiffness)} N/m`],
    ["Stable when the given k are scaled by more than",
      st.critical_scale === null ? "— (some k is zero)" : fmt(st.critical_scale)],
  ];
  return h("dl", { class: "facts" }, facts.map(([term, value]) => [h("dt", {}, term), h("dd", {}, value)]));
}

export function renderModel(panel, model) {
  const st = model.stability;
  replace(panel,
    h("h3", {}, "Model of this subject ", h("span", { class: `badge ${st.stable ? "ok" : "warn"}` },
      st.stable ? "stable upright" : "unstable upright")),
    stabilityFacts(st),
    h("div", { class: "table-scroll" }, modesTable(st.modes)),
    h("div", { class: "matrices" },
      [["M0", "mass matrix at upright", model.units.M0], ["K", "stiffness K = K_g + K_s", model.units.K],
        ["K_g", "gravity part", model.units.K_g], ["K_s", "spring part", model.units.K_s]]
        .map(([key, caption, unit]) => h("div", { class: "table-scroll" }, matrixTable(key, caption, unit, model[key])))),
    h("div", { class: "table-scroll" }, segmentsTable(model.subject)));
}
