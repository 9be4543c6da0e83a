// The requests that produced a run, as a JSON document and as curl commands, so it can be repeated
// through the API without the page.

import { FILES_ENDPOINT } from "./api.js";

const shellQuote = (text) => `'${text.replaceAll("'", "'\\''")}'`;
// curl's -F reads `name=@"file"`; inside the double quotes, \ and " are escaped.
const curlFile = (name) => shellQuote(`files=@"${name.replaceAll("\\", "\\\\").replaceAll('"', '\\"')}"`);

export function curlCommand(files, options, accept) {
  return [
    `curl -sS -X POST ${shellQuote(location.origin + FILES_ENDPOINT)}`,
    `  -H ${shellQuote(`Accept: ${accept}`)}`,
    ...files.map((name) => `  -F ${curlFile(name)}`),
    `  --form-string ${shellQuote(`options=${JSON.stringify(options)}`)}`,
    "  --remote-name --remote-header-name",
  ].join(" \\\n");
}

/** The Accept header for a request of `count` files: one CSV, or a ZIP of them. */
export const acceptFor = (count) => (count === 1 ? "text/csv" : "application/zip");

/**
 * The repeatable description of a run: one request for the whole batch, its options shared, with
 * each file's own mapping in `per_file` when the files differ.
 */
export function repeatDocument(batch) {
  const requests = [{ files: batch.files.map((f) => f.name), options: batch.shared, accept: acceptFor(batch.files.length) }];
  return {
    service: location.origin,
    endpoint: `POST ${FILES_ENDPOINT}`,
    form: "multipart/form-data: each file in the field `files`, the options as JSON in the field `options`",
    requests: requests.map((r) => ({ ...r, curl: curlCommand(r.files, r.options, r.accept) })),
  };
}
