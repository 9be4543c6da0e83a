// Reading numbers typed by people: a decimal comma is accepted, anything else unparseable is refused.

/** The number in `text`, undefined when blank, NaN when it is not a number. */
export function parseNumber(text) {
  const trimmed = text.trim();
  if (!trimmed) return undefined;
  const normalised = trimmed.replace(",", ".");
  return /^[+-]?(\d+\.?\d*|\.\d+)(e[+-]?\d+)?$/i.test(normalised) ? Number(normalised) : NaN;
}

/** Mark `control` invalid (or valid again) for assistive technology and the eye. */
export function flag(control, invalid) {
  if (invalid) control.setAttribute("aria-invalid", "true");
  else control.removeAttribute("aria-invalid");
}
