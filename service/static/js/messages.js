// Problems (RFC 9457) in plain words: what went wrong, and where (file, line, column, setting).

import { h } from "./dom.js";

function quoted(column) {
  return typeof column === "number" ? `column ${column}` : `column “${column}”`;
}

/** Where one error entry points, in words: "broken.csv, line 5, column 3", "setting processing › cutoff_hz". */
function where(error) {
  const parts = [];
  if (error.file) parts.push(error.file);
  if (error.line !== undefined && error.line !== null) parts.push(`line ${error.line}`);
  if (error.column !== undefined && error.column !== null) parts.push(quoted(error.column));
  if (error.pointer) parts.push(`setting ${error.pointer.split("/").filter(Boolean).join(" › ")}`);
  if (error.parameter) parts.push(`${error.in === "header" ? "header" : "field"} ${error.parameter}`);
  return parts.join(", ");
}

function lead(problem) {
  if (problem.status === 0) return problem.title;
  if (problem.status >= 500) return `The service ran into an error (HTTP ${problem.status})`;
  return problem.title || `The request was refused (HTTP ${problem.status})`;
}

/** A block describing `problem`; one line per located error, with what was expected. */
export function problemBlock(problem, { role = "alert" } = {}) {
  const errors = Array.isArray(problem.errors) && problem.errors.length ? problem.errors : null;
  const items = errors
    ? errors.map((e) => {
        const place = where(e);
        return h("li", {},
          place ? h("span", { class: "where" }, `${place}: `) : null,
          e.detail,
          e.expected && !String(e.detail).includes(e.expected)
            ? h("span", { class: "expected" }, ` Expected: ${e.expected}.`) : null);
      })
    : [h("li", {}, problem.detail)];
  const available = Array.isArray(problem.available) && problem.available.length
    ? h("p", { class: "available" }, "The file has: ", problem.available.join(", "))
    : null;
  return h("div", { class: "problem", role },
    h("p", { class: "problem-title" }, lead(problem)),
    h("ul", {}, items),
    available);
}

/** Show `content` (text or a node) in the status area `node`; `kind` ("info", "error", "problem") styles it. */
export function say(node, content, kind = "info") {
  node.replaceChildren(content);
  node.dataset.kind = kind;
}

export function sayProblem(node, problem) {
  say(node, problemBlock(problem), "problem");
}
