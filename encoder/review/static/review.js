// cuecast review page: cues, keys, flags, timeline, cuer preview and the pronunciation editor.
// Everything comes from the local server (no network, no library).
"use strict";

const REASONS = {
  "not-in-lexicon": "not in lexicon", "language-switch": "language switch", "liaison": "liaison",
  "expanded-number": "number expanded", "abbreviation": "abbreviation", "symbol": "symbol read out",
  "digits-in-word": "digits in word", "foreign-script": "other script", "no-context": "no context",
};
const PLACEMENT_COLOURS = ["#888", "#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#ff7f0e"];

const $ = (id) => document.getElementById(id);
const state = { data: null, score: null, peaks: null, chart: null, selected: null, preview: null,
                stopAt: null, editing: null };

async function getJSON(url, opts) {
  const r = await fetch(url, opts);
  let body = null;
  try { body = await r.json(); } catch (e) { body = null; }
  if (!r.ok) throw new Error((body && body.error) || `${url}: HTTP ${r.status}`);
  return body;
}

function clock(ms) {
  const s = Math.max(0, ms) / 1000, m = Math.floor(s / 60);
  return `${m}:${(s - 60 * m).toFixed(3).padStart(6, "0")}`;
}

function el(tag, attrs, ...kids) {
  const e = document.createElement(tag);
  for (const [k, v] of Object.entries(attrs || {})) {
    if (k === "class") e.className = v; else if (k === "text") e.textContent = v;
    else if (k.startsWith("data-")) e.setAttribute(k, v); else e.setAttribute(k, v);
  }
  for (const k of kids) if (k != null) e.append(k);
  return e;
}

function keyLabel(k) { return k.kind === "rest" ? "rest" : `${k.shape}·${k.placement}`; }

function keyFigure(k) {
  const pname = (state.chart && state.chart.placement_names[String(k.placement)]) || "";
  const alt = k.kind === "rest" ? "rest position" :
    `shape ${k.shape} at the ${pname} for ${k.phonemes.join(" ")}`;
  const img = el("img", { src: `/api/key/${k.shape}-${k.placement}.png`, alt, width: "60", height: "60",
                          loading: "lazy" });
  return el("li", { class: "key" + (k.kind === "rest" ? " rest" : ""), "data-shape": String(k.shape),
                    "data-placement": String(k.placement), title: `${k.word} ${k.phonemes.join("")}` },
            img, el("span", { class: "kp", text: keyLabel(k) }),
            el("span", { text: k.kind === "rest" ? "" : k.phonemes.join("") }));
}

function cueItem(c) {
  const li = el("li", { class: "cue" + (c.n_flags ? " flagged" : ""), tabindex: "0", "data-index": String(c.index),
                        "aria-label": `Cue ${c.index}, ${clock(c.start_ms)}: ${c.text}` +
                          (c.n_flags ? `, ${c.n_flags} word${c.n_flags > 1 ? "s" : ""} to check` : "") });
  const head = el("div", { class: "cue-head" },
    el("span", { class: "num", text: `#${c.index}` }),
    el("span", { text: `${clock(c.start_ms)} → ${clock(c.end_ms)}` }),
    el("span", { text: c.alignment === "audio" ? "timed on the audio" : "timed by the duration model" }),
    c.n_flags ? el("span", { class: "note", text: `${c.n_flags} to check` }) : null);
  li.append(head);
  const words = el("div", { class: "words" });
  for (const g of c.groups) {
    for (const w of g.words) {
      const b = el("button", { type: "button", class: "word", "data-word": w.text,
                               "data-phonemes": w.phonemes.join("") });
      b.append(document.createTextNode(w.text));
      b.append(el("span", { class: "ph", text: "/" + w.phonemes.join("") + "/" }));
      if (w.in_user_lexicon) {
        b.classList.add("user");
        b.append(el("span", { class: "why", text: "your lexicon" }));
      } else if (w.flags.length) {
        b.classList.add("flag");
        const why = [...new Set(w.flags.map((f) => REASONS[f.reason] || f.reason))].join(", ");
        b.append(el("span", { class: "why", text: why }));
        b.title = w.flags.map((f) => f.note || (f.as ? `${f.word} → ${f.as}` : REASONS[f.reason] || f.reason)).join("; ");
      }
      b.setAttribute("aria-label", `${w.text}, pronounced ${w.phonemes.join(" ")}` +
        (w.flags.length && !w.in_user_lexicon ? `, to check: ${b.querySelector(".why").textContent}` : "") +
        ". Press Enter to correct.");
      b.addEventListener("click", (ev) => { ev.stopPropagation(); select(c.index, false); openEditor(w); });
      words.append(b);
    }
    for (const f of g.flags) {
      words.append(el("span", { class: "note", text: `${f.word}: ${REASONS[f.reason] || f.reason}` +
        (f.as ? ` (said “${f.as}”)` : "") }));
    }
  }
  li.append(words);
  if (c.note && c.alignment !== "audio") li.append(el("p", { class: "hint", text: c.note }));
  const keys = el("ul", { class: "keys", "aria-label": `Keys of cue ${c.index}` });
  for (const k of c.keys) keys.append(keyFigure(k));
  li.append(keys);
  li.addEventListener("click", () => select(c.index, false));
  li.addEventListener("focus", (ev) => { if (ev.target === li) select(c.index, false); });
  return li;
}

function renderCues(changed) {
  const list = $("cues");
  list.replaceChildren();
  const only = $("only-flagged").checked;
  for (const c of state.data.cues) {
    if (only && !c.n_flags && !(changed || []).includes(c.index)) continue;
    const li = cueItem(c);
    if (c.index === state.selected) li.classList.add("selected");
    if ((changed || []).includes(c.index)) li.classList.add("changed");
    list.append(li);
  }
  const nflag = state.data.cues.reduce((a, c) => a + c.n_flags, 0);
  $("summary").title = `lexicon: ${state.data.lexicon}`;
  $("summary").textContent = `${state.data.cues.length} cues · ${nflag} words to check · lexicon: ${state.data.lexicon.split("/").pop()}` +
    (state.data.timing ? ` · ${state.data.timing.aligned_to_audio} of ${state.data.timing.cues} cues timed on the audio` : "");
}

function cueOf(index) { return state.data.cues.find((c) => c.index === index); }

function select(index, focus) {
  if (state.selected === index && !focus) return;
  state.selected = index;
  for (const li of document.querySelectorAll(".cue")) {
    li.classList.toggle("selected", Number(li.dataset.index) === index);
    if (focus && Number(li.dataset.index) === index) { li.focus(); li.scrollIntoView({ block: "nearest" }); }
  }
  loadPreview(index);
  drawTimeline();
}

function moveSelection(step) {
  const items = [...document.querySelectorAll(".cue")];
  if (!items.length) return;
  let i = items.findIndex((li) => Number(li.dataset.index) === state.selected);
  i = i < 0 ? 0 : Math.max(0, Math.min(items.length - 1, i + step));
  select(Number(items[i].dataset.index), true);
}

function nextFlag() {
  const words = [...document.querySelectorAll(".word.flag")];
  if (!words.length) { $("summary").textContent = "No word left to check."; return; }
  const cur = words.indexOf(document.activeElement);
  const w = words[(cur + 1) % words.length];
  select(Number(w.closest(".cue").dataset.index), false);
  w.focus();
  w.scrollIntoView({ block: "nearest" });
}

// ---------------------------------------------------------------- the editor

function openEditor(w) {
  state.editing = w.text;
  $("edit-word").value = w.text;
  $("edit-phonemes").value = w.phonemes.join("");
  $("edit-status").textContent = "";
  $("edit-status").className = "status";
  checkPhonemes();
  $("edit-phonemes").focus();
  $("edit-phonemes").select();
}

function splitPhonemes(text) {
  const out = [];
  for (const ch of text.normalize("NFD")) {
    if (" \t.|ˈˌː-".includes(ch)) continue;
    if (ch === "\u0303" && out.length) { out[out.length - 1] += ch; continue; }
    out.push(ch);
  }
  return out.map((s) => s.normalize("NFC"));
}

// the symbols outside the chart, as the server would find them (its inventory and aliases)
function outsideChart(text) {
  const inv = new Set(state.chart.phonemes), al = state.chart.aliases || {};
  return splitPhonemes(text).filter((s) => !inv.has(al[s] || s));
}

function checkPhonemes() {
  const input = $("edit-phonemes");
  if (!state.chart) return true;
  const al = state.chart.aliases || {};
  const syms = splitPhonemes(input.value).map((s) => al[s] || s);
  const bad = outsideChart(input.value);
  input.setAttribute("aria-invalid", bad.length ? "true" : "false");
  const sh = state.chart.shapes, pl = state.chart.placements;
  $("edit-keys").textContent = bad.length ? `Not in the chart: ${[...new Set(bad)].join(" ")}` :
    syms.map((s) => s in sh ? `${s} shape ${sh[s]}` : s in pl ? `${s} ${state.chart.placement_names[pl[s]]}` : s).join(" · ");
  return !bad.length;
}

async function saveEdit(ev) {
  ev.preventDefault();
  const word = $("edit-word").value.trim(), phonemes = $("edit-phonemes").value.trim();
  const st = $("edit-status");
  if (!word) { st.textContent = "Give the word to correct."; st.className = "status error"; return; }
  // known to be refused: said here, not sent (the server would answer 400)
  const bad = state.chart ? outsideChart(phonemes) : [];
  if (bad.length) {
    checkPhonemes();
    st.textContent = `Not saved: ${[...new Set(bad)].join(" ")} ${bad.length > 1 ? "are" : "is"} not in the chart. ` +
      "Use the chart's symbols (listed below).";
    st.className = "status error";
    $("edit-phonemes").focus();
    return;
  }
  st.textContent = "Saving and re-cueing…"; st.className = "status";
  $("edit-save").disabled = true;
  try {
    const r = await getJSON("/api/lexicon", { method: "POST", headers: { "Content-Type": "application/json" },
                                              body: JSON.stringify({ word, phonemes }) });
    await reload(r.changed);
    st.textContent = (r.phonemes.length ? `Saved ${r.word} /${r.phonemes.join("")}/` : `Removed ${r.word}`) +
      ` in the lexicon. ${r.cues_using.length} cue${r.cues_using.length === 1 ? "" : "s"} use it; ` +
      (r.changed.length ? `keys changed in cue ${r.changed.join(", ")}.` : "no key changed.");
    st.className = "status ok";
  } catch (e) {
    st.textContent = e.message; st.className = "status error";
  } finally {
    $("edit-save").disabled = false;
  }
}

// ---------------------------------------------------------------- preview and audio

async function loadPreview(index) {
  const c = cueOf(index);
  $("preview-cue").textContent = c ? `(cue ${index})` : "";
  const st = $("preview-status");
  st.textContent = "Drawing the cuer…";
  const want = `${index}@${state.data.version}`;
  try {
    const p = await getJSON(`/api/preview/${index}`);
    if (`${state.selected}@${state.data.version}` !== want) return;
    const frames = [];
    for (let i = 0; i < p.frames; i++) {
      const im = new Image();
      im.src = `/api/preview/${index}/${i}.png?v=${p.version}`;
      frames.push(im);
    }
    state.preview = { ...p, images: frames };
    // still picture: the first key's target
    const first = state.score.keys.find((k) => k.kind !== "rest" && k.placement_target_ms >= p.start_ms);
    const t = first ? first.placement_target_ms : p.start_ms;
    showFrameAt(t);
    document.body.dataset.preview = want;
    st.textContent = `${p.frames} frames at ${p.fps} frames/s, ${clock(p.start_ms)} → ${clock(p.start_ms + p.duration_ms)}`;
  } catch (e) {
    st.textContent = e.message;
  }
}

function showFrameAt(tMs) {
  const p = state.preview;
  if (!p || p.cue !== state.selected) return;
  const i = Math.max(0, Math.min(p.frames - 1, Math.floor((tMs - p.start_ms) * p.fps / 1000)));
  const src = p.images[i] && p.images[i].src;
  if (src && $("preview").src !== src) $("preview").src = src;
}

function playCue() {
  const a = $("audio");
  if (!a.paused) { a.pause(); return; }
  const c = cueOf(state.selected);
  if (!c) return;
  const span = c.speech_ms || [c.start_ms, c.end_ms];
  a.currentTime = Math.max(0, span[0] - 300) / 1000;
  state.stopAt = span[1] + 300;
  a.play().catch((e) => { $("preview-status").textContent = `Cannot play: ${e.message}`; });
}

function tick() {
  const a = $("audio");
  const t = Math.round(a.currentTime * 1000);
  $("clock").textContent = clock(t);
  if (!a.paused) {
    if (state.stopAt != null && t >= state.stopAt) { a.pause(); state.stopAt = null; }
    showFrameAt(t);
    drawTimeline();
  }
  requestAnimationFrame(tick);
}

// ---------------------------------------------------------------- timeline

function fit(canvas) {
  const w = canvas.clientWidth, h = canvas.clientHeight, r = window.devicePixelRatio || 1;
  if (canvas.width !== Math.round(w * r) || canvas.height !== Math.round(h * r)) {
    canvas.width = Math.round(w * r); canvas.height = Math.round(h * r);
  }
  const g = canvas.getContext("2d");
  g.setTransform(r, 0, 0, r, 0, 0);
  return [g, w, h];
}

function drawWave(g, t0, t1, w, y0, h) {
  const pk = state.peaks;
  if (!pk) return;
  const per = pk.duration_ms / pk.n;
  g.fillStyle = "#9aa7b8";
  for (let x = 0; x < w; x++) {
    const a = Math.floor((t0 + (t1 - t0) * x / w) / per), b = Math.max(a + 1, Math.floor((t0 + (t1 - t0) * (x + 1) / w) / per));
    let lo = 0, hi = 0;
    for (let i = Math.max(0, a); i < Math.min(pk.n, b); i++) { lo = Math.min(lo, pk.min[i]); hi = Math.max(hi, pk.max[i]); }
    const m = y0 + h / 2;
    g.fillRect(x, m - hi / 1000 * h / 2, 1, Math.max(1, (hi - lo) / 1000 * h / 2));
  }
}

function drawTimeline() {
  if (!state.data) return;
  const a = $("audio"), now = a.currentTime * 1000;
  const total = Math.max(1, state.data.duration_ms, state.peaks ? state.peaks.duration_ms : 0);
  // overview: the whole programme
  let [g, w, h] = fit($("overview"));
  g.clearRect(0, 0, w, h);
  for (const c of state.data.cues) {
    const x0 = c.start_ms / total * w, x1 = c.end_ms / total * w;
    g.fillStyle = c.index === state.selected ? "#bcd6f7" : c.n_flags ? "#fbd9c2" : "#e8ecf1";
    g.fillRect(x0, 0, Math.max(1, x1 - x0), h);
  }
  drawWave(g, 0, total, w, 0, h);
  g.fillStyle = "#c0142b"; g.fillRect(now / total * w, 0, 2, h);
  // detail: the selected cue
  [g, w, h] = fit($("detail"));
  g.clearRect(0, 0, w, h);
  const c = cueOf(state.selected);
  if (!c) { g.fillStyle = "#4d5a6b"; g.font = "14px sans-serif"; g.fillText("Select a cue", 10, 20); return; }
  const span = c.speech_ms || [c.start_ms, c.end_ms];
  const t0 = Math.max(0, Math.min(span[0], c.start_ms) - 500), t1 = Math.max(span[1], c.end_ms) + 500;
  const X = (t) => (t - t0) / (t1 - t0) * w;
  g.fillStyle = "#eef3f9"; g.fillRect(X(c.start_ms), 0, X(c.end_ms) - X(c.start_ms), h);
  drawWave(g, t0, t1, w, 0, 60);
  g.font = "12px DejaVu Sans, sans-serif"; g.textBaseline = "middle";
  let lastEnd = -1;   // a phoneme's label only where it does not run into the previous one
  for (const p of state.score.phonemes) {
    if (p.end_ms < t0 || p.start_ms > t1) continue;
    g.strokeStyle = "#c9d1dc"; g.beginPath(); g.moveTo(X(p.start_ms), 60); g.lineTo(X(p.start_ms), 84); g.stroke();
    const x = X(p.start_ms) + 2;
    if (x > lastEnd) { g.fillStyle = "#1b2330"; g.fillText(p.symbol, x, 72); lastEnd = x + g.measureText(p.symbol).width + 2; }
  }
  // the hand: shape row (transition light, held dark) and placement row (coloured by placement)
  const ks = state.score.keys;
  for (let i = 0; i < ks.length; i++) {
    const k = ks[i], nx = ks[i + 1];
    if (k.placement_offset_ms < t0 || k.shape_onset_ms > t1) continue;
    const sEnd = nx ? Math.min(k.shape_offset_ms, nx.shape_onset_ms) : k.shape_offset_ms;
    const pEnd = nx ? Math.min(k.placement_offset_ms, nx.placement_onset_ms) : k.placement_offset_ms;
    g.fillStyle = "#e1e6ec"; g.fillRect(X(k.shape_onset_ms), 90, Math.max(1, X(k.shape_target_ms) - X(k.shape_onset_ms)), 22);
    g.fillStyle = "#b8c2ce"; g.fillRect(X(k.shape_target_ms), 90, Math.max(1, X(sEnd) - X(k.shape_target_ms)), 22);
    const col = PLACEMENT_COLOURS[k.placement] || "#888";
    g.fillStyle = col; g.globalAlpha = 0.25;
    g.fillRect(X(k.placement_onset_ms), 116, Math.max(1, X(k.placement_target_ms) - X(k.placement_onset_ms)), 24);
    g.globalAlpha = 0.6; g.fillRect(X(k.placement_target_ms), 116, Math.max(1, X(pEnd) - X(k.placement_target_ms)), 24);
    g.globalAlpha = 1; g.fillStyle = "#1b2330"; g.fillRect(X(k.placement_target_ms), 116, 2, 24);
    const label = k.kind === "rest" ? "rest" : `${k.shape}·${k.placement}`;
    const room = (nx ? X(nx.placement_target_ms) : w) - X(k.placement_target_ms);
    if (room > g.measureText(label).width + 6) g.fillText(label, X(k.placement_target_ms) + 4, 128);
    const sl = k.kind === "rest" ? "" : String(k.shape);
    const sroom = (nx ? X(nx.shape_target_ms) : w) - X(k.shape_target_ms);
    if (sl && sroom > g.measureText(sl).width + 6) g.fillText(sl, X(k.shape_target_ms) + 4, 101);
  }
  g.fillStyle = "rgba(255,255,255,0.85)"; g.fillRect(0, 92, 40, 18); g.fillRect(0, 119, 40, 18);
  g.fillStyle = "#1b2330"; g.fillText("shape", 3, 101); g.fillText("place", 3, 128);
  g.fillStyle = "#c0142b"; if (now >= t0 && now <= t1) g.fillRect(X(now), 0, 2, h);
  state.detailSpan = [t0, t1];
}

function seekFrom(canvas, ev, span) {
  const r = canvas.getBoundingClientRect();
  const t = span[0] + (span[1] - span[0]) * (ev.clientX - r.left) / r.width;
  const a = $("audio");
  a.currentTime = Math.max(0, t) / 1000;
  state.stopAt = null;
  a.play().catch(() => {});
  if (canvas.id === "overview") {
    const c = state.data.cues.find((c) => t >= c.start_ms && t <= c.end_ms);
    if (c) select(c.index, false);
  }
}

// ---------------------------------------------------------------- loading

async function reload(changed) {
  const [data, score] = await Promise.all([getJSON("/api/cues"), getJSON("/api/score")]);
  state.data = data; state.score = score;
  renderCues(changed);
  if (state.selected != null) { const s = state.selected; state.selected = null; select(s, false); }
  drawTimeline();
}

async function start() {
  try {
    state.chart = await getJSON("/api/chart");
    $("inventory").textContent = state.chart.phonemes.join(" ");
    await reload([]);
    $("programme").textContent = `· ${state.data.programme} · ${state.data.subtitles}`;
    document.title = `cuecast review · ${state.data.programme}`;
    const first = state.data.cues.find((c) => c.n_flags) || state.data.cues[0];
    if (first) select(first.index, false);
  } catch (e) {
    $("summary").textContent = `Cannot load the review: ${e.message}`;
    return;
  }
  const total = Math.max(1, state.data.duration_ms);
  getJSON(`/api/peaks?n=${Math.min(200000, Math.max(1000, Math.round(total / 10)))}`)
    .then((p) => { state.peaks = p; drawTimeline(); document.body.dataset.peaks = "1"; })
    .catch(() => { $("timeline-title").append(" (no audio)"); });
  requestAnimationFrame(tick);
}

$("edit-form").addEventListener("submit", saveEdit);
$("edit-phonemes").addEventListener("input", checkPhonemes);
$("edit-cancel").addEventListener("click", () => { $("edit-status").textContent = ""; backToCue(); });
$("only-flagged").addEventListener("change", () => renderCues([]));
$("next-flag").addEventListener("click", nextFlag);
$("play").addEventListener("click", playCue);
$("help-toggle").addEventListener("click", () => {
  const h = $("help"); h.hidden = !h.hidden; $("help-toggle").setAttribute("aria-expanded", String(!h.hidden));
});
$("overview").addEventListener("click", (ev) => seekFrom($("overview"), ev,
  [0, Math.max(1, state.data.duration_ms, state.peaks ? state.peaks.duration_ms : 0)]));
$("detail").addEventListener("click", (ev) => state.detailSpan && seekFrom($("detail"), ev, state.detailSpan));
window.addEventListener("resize", drawTimeline);

function backToCue() {
  const li = document.querySelector(`.cue[data-index="${state.selected}"]`);
  if (li) li.focus();
}

document.addEventListener("keydown", (ev) => {
  const inField = ["INPUT", "TEXTAREA", "SELECT"].includes(ev.target.tagName);
  if (ev.key === "Escape") { if (inField) backToCue(); return; }
  if (inField || ev.ctrlKey || ev.metaKey || ev.altKey) return;
  const k = ev.key;
  if (k === "j" || k === "ArrowDown") { moveSelection(1); ev.preventDefault(); }
  else if (k === "k" || k === "ArrowUp") { moveSelection(-1); ev.preventDefault(); }
  else if (k === "n") { nextFlag(); ev.preventDefault(); }
  else if (k === "p") { playCue(); ev.preventDefault(); }
  else if (k === "?") { $("help-toggle").click(); }
  else if (k === "e") {
    const li = document.querySelector(`.cue[data-index="${state.selected}"]`);
    const w = li && (li.querySelector(".word.flag") || li.querySelector(".word"));
    if (w) { w.click(); ev.preventDefault(); }
  }
});

start();
