// The live view: the loaded file replayed through /v1/stream at real speed (binary frames, as a
// capture system would send them), its forces plotted as they arrive, with the lag they trail the
// newest frame by (the stream's lag_s, and what the round trip adds) and the offline answer beside
// them. The same public WebSocket any client uses (docs/streaming.md).

import { schemas } from "./api.js";
import { field, fmt, h, select } from "./dom.js";
import { say } from "./messages.js";

const COLOURS = ["#1f5fa8", "#c0392b", "#1e8449"];
const NAMES = ["F1 (trunk)", "F2 (neck)", "F3 (head)"];
// the processing fields a stream honours, as the API's schema lists them (StreamStart's x-honoured-processing,
// from hns_core.streaming.HONOURED_PROCESSING): fetched once, when the first live view is built
let honouredList = null;
const honoured = () => (honouredList ??= schemas().then((s) => s.StreamStart["x-honoured-processing"]));

/** The start message for a result: its subject, model and the processing a stream can honour (`keys`). */
export function startMessage(result, options, lagS, keys) {
  const processing = {};
  for (const key of keys) {
    if (options?.processing && key in options.processing) processing[key] = options.processing[key];
  }
  return {
    type: "start", sample_rate_hz: result.processing.time.sample_rate_hz, lag_s: lagS, angle_unit: "rad",
    convention: "absolute", model: result.model, ...(options?.subject ? { subject: options.subject } : {}),
    ...(Object.keys(processing).length ? { processing } : {}), include_mass_matrix: false,
    ...(Array.isArray(result.kinematics?.base_x_raw) ? { base_motion: "channels" } : {}),
  };
}

function url() {
  return `${location.protocol === "https:" ? "wss" : "ws"}://${location.host}/v1/stream`;
}

/** The live panel for one result (its file's options: the subject and processing the page sent). */
export function liveView(result, options) {
  const status = h("div", { class: "status", role: "status", "aria-live": "polite" });
  const lag = select([["0.05", "0.05 s"], ["0.1", "0.1 s"], ["0.2", "0.2 s"]], { value: "0.1" });
  const speed = select([["1", "real time"], ["2", "2× real time"], ["4", "4× real time"]], { value: "1" });
  const start = h("button", { type: "button" }, "Stream it live");
  const stop = h("button", { type: "button", class: "ghost", disabled: true }, "Stop streaming");
  const plot = h("div", { class: "live-plot", "data-plot": "live", role: "img",
    "aria-label": "F1–F3 as the stream answers them, with the offline answer dashed" });
  const k = result.kinematics;
  const usable = k && Array.isArray(k.theta1_raw);
  let session = null;

  start.addEventListener("click", () => {
    session?.close();
    session = run(result, options, Number(lag.value), Number(speed.value), plot, status, () => {
      start.disabled = false;
      stop.disabled = true;
    });
    start.disabled = true;
    stop.disabled = false;
  });
  stop.addEventListener("click", () => session?.stop());
  if (!usable) {
    start.disabled = true;
    say(status, "The live replay needs the answer's kinematics: compute without omitting them.", "error");
  }
  return h("section", { class: "live", "aria-labelledby": "live-h" },
    h("h3", { id: "live-h" }, "Live: forces while the recording runs"),
    h("p", { class: "note" }, "Replays this file through the streaming endpoint at its own rate, as a capture ",
      "system would send it, and plots the forces as they arrive. Each answer is final once the frame ",
      "lag_s after it has arrived; the offline answer (dashed) shows what the lag costs."),
    h("div", { class: "grid" }, field("Lag", lag, "How far the answers trail the newest frame."),
      field("Speed", speed, "Faster than real time is a test of the service, not of a capture system.")),
    h("div", { class: "buttons" }, start, stop), status, plot);
}

function run(result, options, lagS, speed, plot, status, onEnd) {
  const t = result.time;
  const k = result.kinematics;
  const bx = k.base_x_raw;
  const by = k.base_y_raw;
  const base = Array.isArray(bx) && Array.isArray(by);
  const width = base ? 6 : 4;
  const n = t.length;
  const sent = new Float64Array(n).fill(NaN);
  const delays = [];
  let names = null;
  let lagFrames = 0;
  let next = 0;
  let answered = 0;
  let timer = null;
  let began = 0;
  let closed = false;
  let summary = null;
  const fs = result.processing.time.sample_rate_hz;
  const buffers = [[], [], []];
  // a stream answers in N·m (it does not normalise): an offline answer normalised to body size is drawn
  // back in N·m beside it, times the divisor it echoes
  const toNm = result.normalisation && result.normalisation.by !== "none" ? result.normalisation.moment_divisor : 1;
  const times = [];
  const ws = new WebSocket(url());
  ws.binaryType = "arraybuffer";

  const traces = [
    ...NAMES.map((name, i) => ({ type: "scatter", mode: "lines", name: `${name}, live`, x: [], y: [],
      line: { color: COLOURS[i], width: 2 } })),
    ...NAMES.map((name, i) => ({ type: "scatter", mode: "lines", name: `${name}, offline`, x: t,
      y: result[`F${i + 1}`].map((v) => v * toNm), line: { color: COLOURS[i], width: 1, dash: "dash" }, opacity: 0.6 })),
  ];
  const layout = { margin: { t: 28, r: 10, b: 40, l: 60 }, height: 320, title: { text: "F1–F3 as they arrive", font: { size: 14 } },
    xaxis: { title: { text: "time (s)" }, range: [t[0], t[n - 1]] }, yaxis: { title: { text: "N·m" } },
    legend: { orientation: "h", y: -0.25 } };
  window.Plotly.newPlot(plot, traces, layout, { displaylogo: false, responsive: true });

  const flush = () => {
    if (!times.length) return;
    window.Plotly.extendTraces(plot, { x: [times.slice(), times.slice(), times.slice()], y: buffers.map((b) => b.slice()) },
      [0, 1, 2]);
    times.length = 0;
    buffers.forEach((b) => { b.length = 0; });
  };
  const tell = () => {
    const recent = delays.slice(-200).sort((a, b) => a - b);
    const median = recent.length ? recent[Math.floor(recent.length / 2)] : NaN;
    say(status, `Sent ${next} of ${n} frames, ${answered} answered. Answers trail the newest frame by the lag ` +
      `(${fmt(lagS)} s) plus ${Number.isFinite(median) ? fmt(median * 1000, 2) : "–"} ms of round trip (median of the last ` +
      `${recent.length}).` + (summary ? ` Done: ${summary.frames_out} of ${summary.frames_in} frames answered.` : ""));
  };
  const finish = (text, kind = "info") => {
    if (closed) return;
    closed = true;
    clearInterval(timer);
    flush();
    onEnd();
    if (text) say(status, text, kind); else tell();
  };
  const pace = () => {
    const due = Math.min(n, Math.floor(((performance.now() - began) / 1000) * fs * speed) + 1);
    if (due > next) {
      const buf = new Float64Array((due - next) * width);
      for (let i = next; i < due; i++) {
        const row = [t[i], k.theta1_raw[i], k.theta2_raw[i], k.theta3_raw[i]];
        if (base) row.push(bx[i], by[i]);
        buf.set(row, (i - next) * width);
        sent[i] = performance.now();
      }
      ws.send(buf.buffer);
      next = due;
    }
    flush();
    tell();
    if (next >= n) {
      clearInterval(timer);
      ws.send(JSON.stringify({ type: "stop" }));
    }
  };
  ws.addEventListener("open", () => honoured().then(
    (keys) => ws.send(JSON.stringify(startMessage(result, options, lagS, keys))),
    () => finish("The stream could not be started: the API's schema did not load.", "error")));
  ws.addEventListener("message", (event) => {
    if (typeof event.data !== "string") {
      const rec = new Float64Array(event.data);
      const w = names.length;
      const now = performance.now();
      for (let r = 0; r < rec.length / w; r++) {
        const row = rec.subarray(r * w, (r + 1) * w);
        const i = Math.round((row[0] - t[0]) * fs);
        const trigger = i + lagFrames;
        if (trigger < n && Number.isFinite(sent[trigger])) delays.push((now - sent[trigger]) / 1000);
        times.push(row[0]);
        for (let j = 0; j < 3; j++) buffers[j].push(row[names.F + j]);
        answered += 1;
      }
      return;
    }
    const msg = JSON.parse(event.data);
    if (msg.type === "started") {
      names = { length: msg.record.length, F: msg.record.indexOf("F1_Nm") };
      lagFrames = msg.lag_frames;
      began = performance.now();
      timer = setInterval(pace, 10);
    } else if (msg.type === "summary") {
      summary = msg;
    } else if (msg.type === "error") {
      say(status, `The stream refused something: ${msg.detail}${msg.field ? ` (${msg.field})` : ""}`, "error");
    }
  });
  ws.addEventListener("close", (event) => {
    if (event.code === 1000) finish(null);
    else finish(`The stream closed (${event.code}${event.reason ? `: ${event.reason}` : ""}).`, "error");
  });
  ws.addEventListener("error", () => finish("The stream could not be opened: is hns still running?", "error"));
  return {
    stop: () => {
      if (!closed && ws.readyState === WebSocket.OPEN) {
        clearInterval(timer);
        ws.send(JSON.stringify({ type: "stop" }));
      }
    },
    close: () => { clearInterval(timer); ws.close(); },
  };
}
