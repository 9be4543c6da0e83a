// Building DOM nodes without HTML parsing: every string becomes a text node or an attribute
// value, so nothing the server or a file name says can turn into markup.

const PROPERTIES = new Set(["value", "checked", "disabled", "hidden", "open"]);

export function h(tag, props = {}, ...children) {
  const node = document.createElement(tag);
  for (const [key, value] of Object.entries(props)) {
    if (value === undefined || value === null || value === false) continue;
    if (key === "class") node.className = value;
    else if (key.startsWith("on")) node.addEventListener(key.slice(2), value);
    else if (PROPERTIES.has(key)) node[key] = value;
    else node.setAttribute(key, value === true ? "" : String(value));
  }
  append(node, children);
  return node;
}

function append(node, children) {
  for (const child of children.flat(Infinity)) {
    if (child === null || child === undefined || child === false) continue;
    node.append(child instanceof Node ? child : document.createTextNode(String(child)));
  }
  return node;
}

export function replace(node, ...children) {
  node.replaceChildren();
  return append(node, children);
}

/** Schema descriptions are Markdown: drop the code marks for display. */
export const plain = (text) => (text ?? "").replaceAll("`", "");

/** A number with `digits` significant digits, or a dash for null. */
export function fmt(x, digits = 4) {
  if (x === null || x === undefined || Number.isNaN(x)) return "—";
  if (x !== 0 && (Math.abs(x) >= 1e6 || Math.abs(x) < 1e-3)) return x.toExponential(digits - 1);
  return String(Number(x.toPrecision(digits)));
}

let counter = 0;
/** A document-unique id for label/description links. */
function uid(prefix) {
  counter += 1;
  return `${prefix}-${counter}`;
}

/** A labelled control: the label, the control, and (unless `hint` is undefined) a hint describing it. */
export function field(label, control, hint) {
  control.id ||= uid("c");
  const hintNode = hint === undefined ? null : h("small", { class: "hint", id: uid("hint") }, hint);
  if (hintNode) control.setAttribute("aria-describedby", hintNode.id);
  return h("div", { class: "field" }, h("label", { for: control.id }, label), control, hintNode);
}

/** A <select> of [value, text] pairs; the first is chosen unless `value` says otherwise. */
export function select(options, { value, ...props } = {}) {
  const node = h("select", props, options.map(([v, text]) => h("option", { value: v }, text)));
  if (value !== undefined) node.value = value;
  return node;
}

/** Offer bytes as a download under `filename`. */
export function saveBlob(blob, filename) {
  const url = URL.createObjectURL(blob);
  const link = h("a", { href: url, download: filename, hidden: true });
  document.body.append(link);
  link.click();
  link.remove();
  setTimeout(() => URL.revokeObjectURL(url), 60_000);
}
