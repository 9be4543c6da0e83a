// Every note of a result (reader, mapping, time base, processing, dynamics), in order, with the
// ones that ask for a check marked. The API gives notes as plain sentences without a severity, so
// the marking is by the words the service uses when something may be wrong ("check", "downward",
// "leans out of", …); every note is shown either way.

import { h } from "./dom.js";

const CHECK = /\bcheck\b|downward|leans out of|turns by|\btilts?\b|undistorted|not in increasing order|suspicious|longer than/i;

/** Whether a note asks the user to check something. */
export const isWarning = (note) => CHECK.test(note);

/** The notes of `result` for `filename`, all of them, warnings first marked and counted. */
export function notesPanel(filename, notes) {
  const warnings = notes.filter(isWarning).length;
  return h("section", { class: "result-notes", "aria-labelledby": "result-notes-h" },
    h("h3", { id: "result-notes-h" }, `Notes and warnings · ${filename}`),
    h("p", { class: "note" }, `${notes.length} note${notes.length === 1 ? "" : "s"} from the service`,
      warnings ? `, ${warnings} asking for a check (marked)` : ", none asking for a check", "."),
    h("ol", { class: "notes-list" }, notes.map((note) => h("li", { class: isWarning(note) ? "warning" : null },
      isWarning(note) ? h("span", { class: "badge warn" }, "check") : null, isWarning(note) ? " " : null, note))));
}
