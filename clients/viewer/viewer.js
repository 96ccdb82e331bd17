// speechmesh's browser viewer: live (frames from the gateway's WebSocket) or offline (a .glb from
// `speechmesh synth`, dropped or given as ?glb=URL, with ?audio=URL or a dropped .wav).
//
// URL parameters: stream=NAME (live: subscribe to it at once), glb=URL, audio=URL, upper=IDX&lower=IDX
// (offline: the lip vertices for the mouth plot, when the glb does not name them: speechmesh's exporter
// writes them in the mesh's extras).
//
// window.speechmeshViewer is kept up to date for tests and scripts (see the state object below).

import { BlendshapeFace, FaceView, LiveFace } from "./face.js";
import { MouthPlot } from "./plot.js";
import { LiveConnection, STREAM_ID } from "./live.js";
import { OfflineFace } from "./offline.js";

const $ = id => document.getElementById(id);
const params = new URLSearchParams(location.search);

const state = window.speechmeshViewer = {
  mode: "live",          // "live" | "offline"
  stream: null,          // the selected stream
  frames: 0,             // frames received for it since it was selected
  gaps: 0,               // seq jumps > 1 within a stream run
  restarts: 0,           // seq going back (a stream that started again)
  lastSeq: null,
  degraded: 0,           // frames flagged degraded
  fps: 0,                // frames received over the last second
  latencyMs: null,       // t_publish of the frame shown to its rendering, ms (null before a "gateway" message)
  modelSha256: null,
  rendered: 0,           // frames rendered (live: at most one per animation frame, the latest)
  mouthOpening: null,    // of the latest frame received (live) or shown (offline), in `units`
  units: "cm",           // of mouthOpening: cm (a mesh), IOD (a landmark model), weight (a blendshape model)
  duration: null,        // offline: the clip's length in seconds (null before one is loaded)
  morphTargets: null,    // offline: the clip's morph targets (the model's D)
  offlineLips: null,     // offline: {upper, lower} lip vertices, from the glb's extras or ?upper=&lower=
  closure: 0,            // the latest frame's bilabial closure weight (1: held shut at a p/b/m; 0 without labels)
  bilabialFrames: 0,     // frames received with closure > 0 (marked on the plot)
  connected: false,
  subscribed: null,      // the streams the gateway says this page is subscribed to (its "subscribed" answer)
  gatewayDropped: 0,     // the gateway's count of frames it dropped for this page
  streams: [],           // the latest "streams" list
  messages: {},          // what the page shows as errors/notes, by topic
  renderCoeffs,          // (coeffs) => renders them now (live: PCA coefficients; offline: morph weights)
  mouthRect: () => view.mouthRect(),
};

const view = new FaceView($("stage"));
const plot = new MouthPlot($("plot"));
let live = null;          // LiveConnection
let face = null;          // LiveFace, or BlendshapeFace for a blendshape model
let offline = null;       // OfflineFace
let pending = null;       // the latest frame not rendered yet
let curveNext = 0;        // offline: the next key of the opening curve to plot
let offsetNs = null;      // page clock (performance.now() in ns) minus the daemon host's CLOCK_MONOTONIC
const arrivals = [];      // performance.now() of the frames of the last second

// ---- messages shown in the page ----

function say(topic, text, isError = false) {
  if (text) state.messages[topic] = { text, isError }; else delete state.messages[topic];
  const box = $("messages");
  box.replaceChildren(...Object.values(state.messages).map(m => {
    const p = document.createElement("div");
    p.className = m.isError ? "error" : "note";
    p.textContent = m.text;
    return p;
  }));
}

// ---- live mode ----

function startLive() {
  state.mode = "live";
  document.body.dataset.mode = "live";
  live = new LiveConnection(onMessage, (connected, text, isError) => {
    state.connected = connected;
    if (!connected) { offsetNs = null; state.subscribed = null; }  // the next gateway may be another
    say("connection", text, isError);
    if (connected && !face) say("model", "no model yet (waiting for the daemon's model)", true);
  });
  const wanted = params.get("stream");
  if (wanted !== null && !STREAM_ID.test(wanted))
    say("url", `?stream=${wanted} is not a stream name (1-64 of A-Z a-z 0-9 _ . -)`, true);
  if (wanted !== null && STREAM_ID.test(wanted)) selectStream(wanted);
  else say("stream", "waiting for the list of streams");
}

function selectStream(name) {
  state.stream = name;
  resetCounts();
  live.subscribe([name]);
  updatePicker();
  const url = new URL(location.href);
  url.searchParams.set("stream", name);
  history.replaceState(null, "", url);
  say("stream", null);
}

function resetCounts() {
  Object.assign(state, { frames: 0, gaps: 0, restarts: 0, lastSeq: null, degraded: 0, fps: 0, latencyMs: null,
    rendered: 0, mouthOpening: null, closure: 0, bilabialFrames: 0 });
  arrivals.length = 0;
  pending = null;
  plot.clear();
}

function onMessage(m) {
  switch (m.type) {
    case "model": return onModel(m);
    case "frame": return onFrame(m);
    case "streams": return onStreams(m);
    case "gateway": return onGateway(m);
    case "subscribed": state.subscribed = Array.isArray(m.streams) ? m.streams : []; return;
  }
}

function onModel(m) {
  if (face && m.sha256 === state.modelSha256 && m.vertices === face.N && m.D === face.D) return;  // same model
  let next;
  try { next = Array.isArray(m.channels) && m.channels.length ? new BlendshapeFace(m) : new LiveFace(m); }
  catch (e) { say("model", `bad model from the daemon: ${e.message}`, true); return; }
  const first = !face;
  face?.dispose();
  face = next;
  state.modelSha256 = typeof m.sha256 === "string" ? m.sha256 : null;
  view.setMesh(face.mesh, face.mouthCentre(), face.mouthWidth, first);
  state.units = face.units;
  plot.setUnits(face.units);
  view.setPipLabel("mouth");
  say("model", null);
  say("frame", null);
}

function onFrame(m) {
  if (m.stream !== state.stream) return;
  const { seq, coeffs } = m;
  if (!Number.isInteger(seq) || !Array.isArray(coeffs)) { say("frame", "a frame without seq or coeffs", true); return; }
  ++state.frames;
  const now = performance.now();
  arrivals.push(now);
  noteClock(now, m.t_publish_ns);
  // Frames missed while the socket was down count as gaps (the page lost them) unless the stream restarted.
  if (state.lastSeq !== null) {
    if (seq <= state.lastSeq) ++state.restarts;     // back to 0: the stream started again
    else if (seq > state.lastSeq + 1) ++state.gaps;
  }
  state.lastSeq = seq;
  if (m.degraded === true) ++state.degraded;
  state.closure = typeof m.closure === "number" ? m.closure : 0;
  if (state.closure > 0) ++state.bilabialFrames;
  if (!face) { say("model", "no model yet: frames are counted but cannot be shown", true); return; }
  if (coeffs.length !== face.D) { say("frame", `a frame with ${coeffs.length} coefficients; the model has D=${face.D}`, true); return; }
  state.mouthOpening = face.mouthOpening(coeffs);
  plot.push(typeof m.t_media === "number" ? m.t_media : seq * 0.02, state.mouthOpening, state.closure);
  pending = m;
}

function onStreams(m) {
  if (!Array.isArray(m.streams)) return;
  state.streams = m.streams.filter(s => s && typeof s.stream === "string");
  if (!state.stream && state.streams.length) {
    const pick = state.streams.find(s => s.active) ?? state.streams[0];
    selectStream(pick.stream);
  } else if (!state.stream) {
    say("stream", "the daemon has no streams yet");
  }
  updatePicker();
}

// The offset between this page's clock and the daemon host's CLOCK_MONOTONIC: the minimum over messages of
// (arrival here - the host clock they carry: a "gateway" message's clock_ns, a frame's t_publish_ns). Each is
// the true offset plus that message's delay, so the minimum is the offset plus the fastest delivery seen
// (on loopback well under a millisecond); latencies are measured against it, and are that much too low.
function noteClock(nowMs, hostNs) {
  if (typeof hostNs !== "number" || !(hostNs > 0)) return;
  const o = nowMs * 1e6 - hostNs;
  offsetNs = offsetNs === null ? o : Math.min(offsetNs, o);
}

function onGateway(m) {
  noteClock(performance.now(), m.clock_ns);
  if (Number.isInteger(m.dropped)) state.gatewayDropped = m.dropped;
}

function updatePicker() {
  const sel = $("stream");
  const names = state.streams.map(s => s.stream);
  if (state.stream && !names.includes(state.stream)) names.unshift(state.stream);
  const label = name => {
    const s = state.streams.find(x => x.stream === name);
    if (!s) return `${name} (not seen yet)`;
    return `${name} (${[s.source, s.labels && `labels: ${s.labels}`, s.active ? null : "ended"].filter(Boolean).join(", ")})`;
  };
  const want = names.map(label);
  if (want.join("\n") !== [...sel.options].map(o => o.textContent).join("\n"))
    sel.replaceChildren(...names.map((n, i) => new Option(want[i], n)));
  if (state.stream) sel.value = state.stream;
}

// ---- offline mode ----

function enterOffline() {
  live?.close(); live = null; state.connected = false;
  for (const k of ["connection", "model", "stream", "frame"]) say(k, null);
  state.mode = "offline";
  document.body.dataset.mode = "offline";
}

async function startOffline(data, audioUrl, name) {
  enterOffline();
  say("offline", `loading ${name}…`);
  const upper = params.get("upper"), lower = params.get("lower");
  const lips = upper !== null && lower !== null ? { upper: parseInt(upper, 10), lower: parseInt(lower, 10) } : null;
  let next;
  try { next = await OfflineFace.load(data, lips); }
  catch (e) { say("offline", `${name}: ${e.message}`, true); return; }
  offline?.dispose();
  face?.dispose(); face = null;
  offline = next;
  state.modelSha256 = null; state.stream = null;
  state.duration = offline.duration;
  state.morphTargets = offline.mesh.morphTargetInfluences?.length ?? 0;
  state.offlineLips = offline.lips;
  resetCounts();
  curveNext = 0;
  const mouth = offline.mouth();
  view.setMesh(offline.mesh, mouth.centre, mouth.width, true);
  view.setPipLabel(mouth.approx ? "mouth (a guess: no landmarks offline)" : "mouth");
  state.units = "cm";  // a synthesised .glb: the model's mesh
  plot.setUnits("cm");
  plot.clear(offline.lips ? "" : "no mouth plot: the glb names no lips; give ?upper=IDX&lower=IDX (the lip vertices)");
  say("offline", [`${name}: ${offline.clip ? `${offline.duration.toFixed(2)} s` : "no animation"}`,
    audioUrl ? "with audio" : "no audio (drop a .wav too)", offline.lipError].filter(Boolean).join("; "),
    !!offline.lipError);
  await attachAudio(audioUrl);
}

// Gives the offline face its audio (or none) and starts playing.
async function attachAudio(url) {
  offline.setAudio(url);
  for (const ev of ["play", "pause", "ended"]) offline.audio?.addEventListener(ev, updatePlayButton);
  say("audio", await offline.play(), true);
  updatePlayButton();
}

function updatePlayButton() { $("play").textContent = offline?.playing ? "pause" : "play"; }

async function loadUrl(url, audioUrl) {
  enterOffline();
  try {
    const r = await fetch(url);
    if (!r.ok) throw new Error(`HTTP ${r.status}`);
    await startOffline(await r.arrayBuffer(), audioUrl, url);
  } catch (e) { say("offline", `cannot load ${url}: ${e.message}`, true); }
}

async function onDrop(files) {
  const glb = files.find(f => /\.glb$/i.test(f.name));
  const wav = files.find(f => /\.(wav|ogg|mp3|flac)$/i.test(f.name) || f.type.startsWith("audio/"));
  const audioUrl = wav ? URL.createObjectURL(wav) : null;
  if (glb) return startOffline(await glb.arrayBuffer(), audioUrl, glb.name);
  if (wav && offline) return attachAudio(audioUrl);
  say("offline", "drop a .glb (from speechmesh synth), with its .wav if you like", true);
}

// ---- rendering ----

// Renders coefficients now (live: the model's D PCA coefficients; offline: the glb's morph weights).
function renderCoeffs(coeffs) {
  if (state.mode === "offline" && offline) {
    offline.setWeights(coeffs);
    state.mouthOpening = offline.mouthOpening();
    updatePlayButton();
  } else if (face) {
    if (coeffs.length !== face.D) throw new Error(`expected ${face.D} coefficients, got ${coeffs.length}`);
    face.apply(coeffs);
    state.mouthOpening = face.mouthOpening(coeffs);
  } else throw new Error("no model yet");
  view.render();  // not counted in state.rendered: that counts stream frames
  return state.mouthOpening;
}

function tick() {
  requestAnimationFrame(tick);
  if (state.mode === "live" && pending && face) {
    face.apply(pending.coeffs);
    view.render();
    ++state.rendered;
    state.latencyMs = offsetNs === null || typeof pending.t_publish_ns !== "number" ? null
      : (performance.now() * 1e6 - offsetNs - pending.t_publish_ns) / 1e6;
    pending = null;
  } else if (state.mode === "offline" && offline && offline.update()) {
    view.render();
    ++state.rendered;
    state.mouthOpening = offline.mouthOpening();
    plotCurve(offline.curve, offline.time);
    $("time").textContent = `${offline.time.toFixed(2)} / ${offline.duration.toFixed(2)} s`;
  } else if (view.dirty) {
    view.render();
  }
  if (plot.dirty) plot.draw();
}

// Plots the clip's opening curve up to time t (every key, however few animation frames were drawn).
function plotCurve(curve, t) {
  if (!curve) return;
  if (curveNext > 0 && t < curve.t[curveNext - 1]) { curveNext = 0; plot.clear(); }  // looped or rewound
  for (; curveNext < curve.t.length && curve.t[curveNext] <= t + 1e-4; ++curveNext) plot.push(curve.t[curveNext], curve.v[curveNext]);
}

function updateOverlay() {
  const now = performance.now();
  while (arrivals.length && arrivals[0] < now - 1000) arrivals.shift();
  state.fps = arrivals.length;
  const f = (v, d = 1) => v === null || v === undefined ? "–" : v.toFixed(d);
  const rows = state.mode === "live" ? [
    ["stream", state.stream ?? "–"],
    ["fps", String(state.fps)],
    ["frames", String(state.frames)],
    ["seq", state.lastSeq ?? "–"],
    ["gaps", String(state.gaps)],
    ["restarts", String(state.restarts)],
    ["degraded", String(state.degraded)],
    ["latency", state.latencyMs === null ? "–" : `${f(state.latencyMs)} ms`],
    ["dropped", `${state.gatewayDropped} (gateway)`],
    ["p/b/m", state.closure > 0 ? `closing (${f(state.closure, 2)})` : "–"],
    ["opening", state.mouthOpening === null ? "–" : `${f(state.mouthOpening, 2)} ${state.units}`],
    ["model", state.modelSha256 ? state.modelSha256.slice(0, 12) : "–"],
  ] : [
    ["time", offline ? `${f(offline.time < 0 ? 0 : offline.time, 2)} s` : "–"],
    ["rendered", String(state.rendered)],
    ["opening", state.mouthOpening === null ? "–" : `${f(state.mouthOpening, 2)} cm`],
  ];
  $("overlay").replaceChildren(...rows.map(([k, v]) => {
    const row = document.createElement("div");
    const a = document.createElement("span"), b = document.createElement("span");
    a.textContent = k; b.textContent = v; row.append(a, b);
    return row;
  }));
}

// ---- wiring ----

$("stream").addEventListener("change", e => selectStream(e.target.value));
$("pip").addEventListener("change", e => view.setPip(e.target.checked));
$("play").addEventListener("click", async () => {
  if (!offline) return;
  if (offline.playing) offline.pause(); else say("audio", await offline.play(), true);
  updatePlayButton();
});
$("live").addEventListener("click", () => {
  const url = new URL(location.href);
  for (const k of ["glb", "audio"]) url.searchParams.delete(k);
  location.href = url;
});
addEventListener("dragover", e => { e.preventDefault(); document.body.classList.add("dragging"); });
addEventListener("dragleave", e => { if (!e.relatedTarget) document.body.classList.remove("dragging"); });
addEventListener("drop", e => {
  e.preventDefault();
  document.body.classList.remove("dragging");
  onDrop([...e.dataTransfer.files]);
});

setInterval(updateOverlay, 250);
updateOverlay();
requestAnimationFrame(tick);
if (params.get("glb")) loadUrl(params.get("glb"), params.get("audio"));
else startLive();
