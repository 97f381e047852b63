// drivelog review: browse runs, correct their sections, save meta/overrides.json.
// Plain JS, no build step. The server's API is documented in drivelog/review/api.py.
"use strict";

const COLOURS = { straight: "#9aa5b1", left: "#2b7bd6", right: "#e08a1e" };
const LETTER = { straight: "S", left: "L", right: "R" };

const state = {
  dataset: null,
  saved: null, // the overrides document as saved on disk
  drafts: {}, // "course/run" -> {sections, sectionsChanged, excluded, reason, edits}
  history: [], // undo stack: {key, before}
  run: null, // the run's description from the API
  frame: 0,
  selected: 0,
  playing: false,
  consistency: {},
  eval: null, // the eval result shown (--eval)
  evalFrame: null, // the frame under the eval cursor (its image shown), or null
  started: false, // main() is done: the first run, an eval result and their scrolling shown
  pairs: null, // the selected section's pairs (drivelog pairs build)
  pairsKey: "",
};
const KIND_COLOURS = { positive: "#2e7d32", negative: "#c62828", "near-negative": "#bc4c00" };

const $ = (id) => document.getElementById(id);
const keyOf = (course, run) => `${course}/${run}`;

function setStatus(text, kind = "") {
  const el = $("status");
  el.textContent = text;
  el.className = kind;
}

async function api(method, path, body) {
  const options = { method, headers: {} };
  if (body !== undefined) {
    options.body = JSON.stringify(body);
    options.headers["Content-Type"] = "application/json";
  }
  const response = await fetch(path, options);
  const data = await response.json();
  if (!response.ok) throw new Error(data.error || `${response.status} ${response.statusText}`);
  return data;
}

// -- the run's current sections and corrections ---------------------------------------------
function savedCorrection(course, run) {
  return (state.saved.runs || []).find((r) => r.course_id === course && r.run_id === run) || null;
}

function current() {
  const run = state.run;
  const key = keyOf(run.course_id, run.run_id);
  if (state.drafts[key]) return state.drafts[key];
  const saved = savedCorrection(run.course_id, run.run_id);
  return {
    sections: (saved && saved.sections) || run.sections,
    sectionsChanged: Boolean(saved && saved.sections),
    excluded: Boolean(saved && saved.excluded),
    reason: (saved && saved.reason) || "",
    edits: (saved && saved.edits) || [],
  };
}

function edit(change, record) {
  const run = state.run;
  const key = keyOf(run.course_id, run.run_id);
  const before = current();
  const after = JSON.parse(JSON.stringify(before));
  try {
    change(after);
  } catch (err) {
    setStatus(err.message, "error");
    return;
  }
  after.edits.push(record);
  state.history.push({ key, before: state.drafts[key] ? before : null });
  state.drafts[key] = after;
  setStatus(`${describeEdit(record)}: unsaved (save writes ${state.dataset.overrides_path})`, "dirty");
  render();
  refreshConsistency();
}

function describeEdit(e) {
  const at = e.frame === null ? "" : ` at frame ${e.frame}`;
  const dir = e.direction ? ` to ${e.direction}` : "";
  return `${e.op.replace("_", " ")} section ${e.section}${at}${dir}`;
}

function moveBoundary(sections, index, frame) {
  if (index < 0 || index >= sections.length - 1) {
    throw new Error(`section ${index} has no boundary after it (the run's end is fixed)`);
  }
  const low = sections[index].start_frame + 1;
  const high = sections[index + 1].stop_frame - 1;
  if (frame < low || frame > high) {
    throw new Error(`frame ${frame} is outside ${low}..${high}, where both sections keep a frame`);
  }
  sections[index].stop_frame = frame;
  sections[index + 1].start_frame = frame;
}

const actions = {
  moveEnd() {
    const i = state.selected;
    const f = state.frame + 1; // the section ends with the frame at the cursor
    edit((d) => { moveBoundary(d.sections, i, f); d.sectionsChanged = true; },
      { op: "move_end", section: i, frame: f, direction: null });
  },
  moveStart() {
    const i = state.selected;
    const f = state.frame;
    edit((d) => {
      if (i === 0) throw new Error("the first section starts at frame 0, the run's start");
      moveBoundary(d.sections, i - 1, f);
      d.sectionsChanged = true;
    }, { op: "move_start", section: i, frame: f, direction: null });
  },
  split() {
    const i = state.selected;
    const f = state.frame;
    const direction = $("direction").value;
    edit((d) => {
      const s = d.sections[i];
      if (!(s.start_frame < f && f < s.stop_frame)) {
        throw new Error(`split: frame ${f} is not inside section ${i} (${s.start_frame + 1}..${s.stop_frame - 1})`);
      }
      d.sections.splice(i + 1, 0, { direction, start_frame: f, stop_frame: s.stop_frame });
      s.stop_frame = f;
      d.sectionsChanged = true;
    }, { op: "split", section: i, frame: f, direction });
  },
  merge() {
    const i = state.selected;
    edit((d) => {
      if (i >= d.sections.length - 1) throw new Error(`section ${i} is the run's last; nothing follows it`);
      d.sections[i].stop_frame = d.sections[i + 1].stop_frame;
      d.sections.splice(i + 1, 1);
      d.sectionsChanged = true;
    }, { op: "merge", section: i, frame: null, direction: null });
  },
  setDirection() {
    const i = state.selected;
    const direction = $("direction").value;
    edit((d) => { d.sections[i].direction = direction; d.sectionsChanged = true; },
      { op: "set_direction", section: i, frame: null, direction });
  },
  exclude() {
    const excluded = $("exclude").checked;
    const reason = $("exclude-reason").value;
    edit((d) => { d.excluded = excluded; d.reason = excluded ? reason : ""; },
      { op: excluded ? "exclude" : "include", section: 0, frame: null, direction: null });
  },
  undo() {
    const last = state.history.pop();
    if (!last) { setStatus("nothing to undo"); return; }
    if (last.before) state.drafts[last.key] = last.before;
    else delete state.drafts[last.key];
    const [course, run] = last.key.split("/");
    setStatus(Object.keys(state.drafts).length ? "undone: unsaved changes remain" : "undone", "dirty");
    if (state.run.course_id !== course || state.run.run_id !== run) openRun(course, run);
    else { render(); refreshConsistency(); }
  },
  async save() {
    const document = draftDocument();
    try {
      const result = await api("PUT", "/api/overrides", document);
      state.saved = result.overrides;
      state.drafts = {};
      state.history = [];
      state.consistency = result.consistency;
      setStatus(`saved ${result.saved} (${result.runs} corrected runs); ${result.next}`);
      render();
      renderCourses();
    } catch (err) {
      setStatus(`not saved: ${err.message}`, "error");
    }
  },
};

function draftDocument() {
  const runs = new Map();
  for (const r of state.saved.runs || []) runs.set(keyOf(r.course_id, r.run_id), r);
  for (const [key, d] of Object.entries(state.drafts)) {
    const [course_id, run_id] = key.split("/");
    const info = findRun(course_id, run_id);
    if (!d.sectionsChanged && !d.excluded && d.edits.length === 0) { runs.delete(key); continue; }
    runs.set(key, {
      course_id, run_id, n_frames: info.n_frames,
      excluded: d.excluded, reason: d.reason,
      sections: d.sectionsChanged ? d.sections : null,
      edits: d.edits,
    });
  }
  return { format: "drivelog-overrides", format_version: 1, runs: [...runs.values()] };
}

function findRun(course, run) {
  const c = state.dataset.courses.find((x) => x.course_id === course);
  return c && c.runs.find((x) => x.run_id === run);
}

let consistencyTimer = null;
function refreshConsistency() {
  clearTimeout(consistencyTimer);
  consistencyTimer = setTimeout(async () => {
    try {
      state.consistency = await api("POST", "/api/consistency", draftDocument());
      renderCourse();
      renderCourses();
    } catch (err) {
      setStatus(err.message, "error");
    }
  }, 150);
}

// -- drawing ----------------------------------------------------------------------------------
function sectionAt(sections, frame) {
  return sections.findIndex((s) => s.start_frame <= frame && frame < s.stop_frame);
}

function roleAt(section, frame) {
  const endStart = Math.max(section.start_frame, section.stop_frame - state.run.end_frames);
  const bufferStart = Math.max(section.start_frame, endStart - state.run.buffer_frames);
  if (frame >= endStart) return "end";
  if (frame >= bufferStart) return "buffer";
  return "body";
}

function drawTrace() {
  const canvas = $("trace");
  const run = state.run;
  const width = canvas.clientWidth;
  canvas.width = width;
  const height = canvas.height;
  const ctx = canvas.getContext("2d");
  const n = Math.max(run.n_frames, 1);
  const x = (f) => (f / n) * width;
  const y = (v) => height / 2 - (v / 110) * (height / 2 - 6);
  ctx.clearRect(0, 0, width, height);
  const { sections } = current();
  sections.forEach((s, k) => {
    const endStart = Math.max(s.start_frame, s.stop_frame - run.end_frames);
    const bufferStart = Math.max(s.start_frame, endStart - run.buffer_frames);
    ctx.globalAlpha = 0.22;
    ctx.fillStyle = COLOURS[s.direction];
    ctx.fillRect(x(s.start_frame), 0, x(s.stop_frame) - x(s.start_frame), height);
    ctx.globalAlpha = 0.55;
    ctx.fillRect(x(endStart), 0, x(s.stop_frame) - x(endStart), height);
    ctx.globalAlpha = 0.35;
    for (let px = x(bufferStart); px < x(endStart); px += 4) {
      ctx.fillRect(px, 0, 1.5, height);
    }
    ctx.globalAlpha = 1;
    ctx.fillStyle = "#1d232a";
    ctx.font = "11px sans-serif";
    ctx.fillText(`${k} ${LETTER[s.direction]}`, x(s.start_frame) + 3, 12);
    if (k === state.selected) {
      ctx.strokeStyle = "#1d232a";
      ctx.lineWidth = 2;
      ctx.strokeRect(x(s.start_frame) + 1, 1, x(s.stop_frame) - x(s.start_frame) - 2, height - 2);
    }
  });
  ctx.lineWidth = 1;
  for (const [value, dash, label] of [[run.thresholds.turn, [6, 4], "turn"], [run.thresholds.peak, [2, 3], "peak"]]) {
    ctx.setLineDash(dash);
    ctx.strokeStyle = "#5f6b76";
    for (const v of [value, -value]) {
      ctx.beginPath(); ctx.moveTo(0, y(v)); ctx.lineTo(width, y(v)); ctx.stroke();
    }
    ctx.fillStyle = "#5f6b76";
    ctx.fillText(`${label} ±${value}`, width - 70, y(value) - 3);
  }
  ctx.setLineDash([]);
  drawPairWindows(ctx, x, height);
  ctx.strokeStyle = "#b0b8c0";
  ctx.beginPath(); ctx.moveTo(0, y(0)); ctx.lineTo(width, y(0)); ctx.stroke();
  ctx.strokeStyle = "#1d232a";
  ctx.lineWidth = 1.5;
  ctx.beginPath();
  run.steering_norm.forEach((v, f) => (f ? ctx.lineTo(x(f + 0.5), y(v)) : ctx.moveTo(x(0.5), y(v))));
  ctx.stroke();
  ctx.strokeStyle = "#c62828";
  ctx.lineWidth = 2;
  ctx.beginPath(); ctx.moveTo(x(state.frame + 0.5), 0); ctx.lineTo(x(state.frame + 0.5), height); ctx.stroke();
}

function drawPairWindows(ctx, x, height) {
  // the windows of the listed pairs that lie in this run: test windows filled, reference outlined
  const p = state.pairs;
  if (!p || !p.built || p.course_id !== state.run.course_id) return;
  const runId = state.run.run_id;
  p.pairs.forEach((pair, k) => {
    const row = height - 8 - (k % 4) * 5;
    ctx.fillStyle = ctx.strokeStyle = KIND_COLOURS[pair.kind] || "#444";
    if (pair.test_run === runId) {
      ctx.fillRect(x(pair.test_start), row, x(pair.test_start + p.window_frames) - x(pair.test_start), 4);
    }
    if (pair.ref_run === runId) {
      ctx.lineWidth = 1;
      ctx.strokeRect(x(pair.ref_start), row, x(pair.ref_start + p.window_frames) - x(pair.ref_start), 4);
    }
  });
}

// -- the pairs built from the labels ----------------------------------------------------------
async function loadPairs() {
  const run = state.run;
  const key = `${run.course_id}/${run.run_id}/${state.selected}`;
  if (key === state.pairsKey || state.selected >= run.sections.length) return;
  state.pairsKey = key;
  $("pairs-section").textContent = String(state.selected);
  try {
    const path = `/api/runs/${encodeURIComponent(run.course_id)}/${encodeURIComponent(run.run_id)}/pairs?section=${state.selected}`;
    const data = await api("GET", path);
    if (state.pairsKey !== key) return; // another section was picked meanwhile
    state.pairs = data;
  } catch (err) {
    state.pairs = null;
    $("pairs-summary").textContent = `pairs: ${err.message}`;
    $("pairs-list").innerHTML = "";
    return;
  }
  renderPairs();
  drawTrace();
}

function renderPairs() {
  const p = state.pairs;
  const summary = $("pairs-summary");
  const list = $("pairs-list");
  list.innerHTML = "";
  summary.className = "";
  if (!p.built) { summary.textContent = p.hint; return; }
  const counts = Object.entries(p.counts)
    .map(([kind, n]) => `${n.train + n.val} ${kind} (${n.train} train, ${n.val} val)`).join(", ");
  const augmented = Object.entries(p.augmented).map(([c, n]) => `${n} in ${c}`).join(", ");
  summary.textContent = `${p.total} pairs: ${counts}; ${p.involving_run} involve run ${state.run.run_id}` +
    (augmented ? `; augmented courses: ${augmented}` : "") + `. Shown: ${p.pairs.length}, this run's first.`;
  for (const pair of p.pairs) {
    const card = document.createElement("div");
    card.className = `pair ${pair.kind}`;
    const caption = document.createElement("div");
    caption.className = "caption";
    const last = (start) => start + p.window_frames - 1;
    caption.innerHTML = `<b>${pair.kind}</b> #${pair.pair_id} · ${pair.split} · ` +
      `ref ${pair.ref_run} @${pair.ref_start}..${last(pair.ref_start)} · ` +
      `test ${pair.test_run} @${pair.test_start}..${last(pair.test_start)}`;
    caption.title = "open the test window's run at the window";
    caption.onclick = () => {
      const frame = pair.test_start + p.window_frames - 1;
      if (pair.test_run === state.run.run_id) { setFrame(frame); return; }
      openRun(state.run.course_id, pair.test_run).then(() => setFrame(frame));
    };
    const img = document.createElement("img");
    img.alt = `${pair.kind} pair ${pair.pair_id}: reference window above test window`;
    img.loading = "lazy";
    img.src = pair.image;
    card.append(caption, img);
    list.appendChild(card);
  }
}

// -- rendering --------------------------------------------------------------------------------
function renderCourses() {
  const nav = $("courses");
  nav.innerHTML = "";
  for (const course of state.dataset.courses) {
    const h = document.createElement("h3");
    h.textContent = `course ${course.course_id}`;
    nav.appendChild(h);
    const check = state.consistency[course.course_id];
    for (const run of course.runs) {
      const b = document.createElement("button");
      b.type = "button";
      b.dataset.run = keyOf(course.course_id, run.run_id);
      b.textContent = run.run_id;
      const verdict = check && check.runs.find((r) => r.run_id === run.run_id);
      const badges = [run.status];
      if (verdict && verdict.usable && !verdict.agrees) badges.push("disagrees");
      if (verdict && verdict.excluded && run.status !== "excluded") badges.push("excluded");
      if (savedCorrection(course.course_id, run.run_id)) badges.push("corrected");
      for (const name of badges) {
        const s = document.createElement("span");
        s.className = `badge ${name}`;
        s.textContent = name;
        b.appendChild(s);
      }
      if (state.run && state.run.course_id === course.course_id && state.run.run_id === run.run_id) {
        b.classList.add("current");
      }
      b.onclick = () => openRun(course.course_id, run.run_id);
      nav.appendChild(b);
    }
  }
}

function renderCourse() {
  const run = state.run;
  const check = state.consistency[run.course_id];
  $("course-title").textContent = run.course_id;
  const grid = $("course-grid");
  grid.innerHTML = "";
  if (!check) return;
  $("course-summary").textContent = check.expected
    ? `expected ${check.expected_text} (${check.majority_runs} of ${check.usable_runs} usable runs agree)`
    : `no majority among ${check.usable_runs} usable runs: no run of this course is paired`;
  const columns = Math.max(1, ...check.runs.map((r) => r.sequence.length));
  grid.style.gridTemplateColumns = `8em repeat(${columns}, minmax(2.2em, 1fr))`;
  for (const r of check.runs) {
    const name = document.createElement("div");
    name.className = "name";
    if (r.run_id === run.run_id) name.classList.add("current");
    if (r.excluded) name.classList.add("excluded");
    else if (r.usable && !r.agrees) name.classList.add("disagrees");
    name.textContent = r.run_id + (r.usable && !r.agrees && !r.excluded ? " ✗ disagrees" : "");
    name.onclick = () => openRun(run.course_id, r.run_id);
    grid.appendChild(name);
    for (let k = 0; k < columns; k += 1) {
      const cell = document.createElement("div");
      const direction = r.sequence[k];
      cell.className = `cell ${direction || ""}`;
      cell.textContent = direction ? `${k} ${LETTER[direction]}` : "";
      if (direction && check.expected && check.expected[k] !== direction) cell.classList.add("mismatch");
      grid.appendChild(cell);
    }
  }
}

function renderFrame() {
  const run = state.run;
  const camera = $("camera").value || "0";
  const size = $("model-size").checked ? "&size=model" : "";
  $("frame-image").src = `/api/runs/${encodeURIComponent(run.course_id)}/${encodeURIComponent(run.run_id)}/frames/${state.frame}.jpg?camera=${camera}${size}`;
  $("scrubber").value = state.frame;
  const { sections } = current();
  const k = sectionAt(sections, state.frame);
  const s = sections[k];
  const steering = run.steering_norm[state.frame];
  $("frame-info").textContent =
    `frame ${state.frame} of 0..${run.n_frames - 1}   t ${(state.frame / run.fps).toFixed(2)} s\n` +
    `steering ${steering === undefined ? "?" : steering.toFixed(1)}\n` +
    (s ? `section ${k}: ${s.direction}, ${roleAt(s, state.frame)}` : "");
  drawTrace();
}

function render() {
  const run = state.run;
  const d = current();
  state.selected = Math.min(state.selected, d.sections.length - 1);
  $("run-title").textContent = `course ${run.course_id} · run ${run.run_id} · ${run.n_frames} frames at ${run.fps} fps · ${run.status}` +
    (d.excluded ? " · excluded" : "");
  $("run-reason").textContent = run.reason;
  $("exclude").checked = d.excluded;
  $("exclude-reason").value = d.reason;
  const s = d.sections[state.selected];
  $("selected-section").textContent = s
    ? `section ${state.selected}: ${s.direction}, frames ${s.start_frame}..${s.stop_frame - 1}`
    : "no section";
  if (s) $("direction").value = s.direction;
  const body = $("sections-table").querySelector("tbody");
  body.innerHTML = "";
  d.sections.forEach((sec, k) => {
    const endStart = Math.max(sec.start_frame, sec.stop_frame - run.end_frames);
    const bufferStart = Math.max(sec.start_frame, endStart - run.buffer_frames);
    const tr = document.createElement("tr");
    if (k === state.selected) tr.className = "selected";
    for (const text of [k, sec.direction, `${sec.start_frame}..${sec.stop_frame - 1}`,
      sec.stop_frame - sec.start_frame, `${endStart}..${sec.stop_frame - 1}`,
      `${bufferStart}..${endStart - 1}`]) {
      const td = document.createElement("td");
      td.textContent = text;
      tr.appendChild(td);
    }
    tr.onclick = () => { state.selected = k; setFrame(Math.max(sec.stop_frame - 1, sec.start_frame)); render(); };
    body.appendChild(tr);
  });
  renderFrame();
  renderCourse();
  $("pairs-note").textContent = d.sectionsChanged
    ? "These are the pairs of the labelled sections; they follow your edits after save, drivelog label and drivelog pairs build."
    : "";
  loadPairs();
}

function setFrame(frame) {
  state.frame = Math.max(0, Math.min(state.run.n_frames - 1, frame));
  renderFrame();
}

async function openRun(course, run) {
  state.playing = false;
  try {
    state.run = await api("GET", `/api/runs/${encodeURIComponent(course)}/${encodeURIComponent(run)}`);
  } catch (err) {
    setStatus(err.message, "error");
    return;
  }
  history.replaceState(null, "", `#${course}/${run}`);
  $("run").hidden = false;
  $("scrubber").max = state.run.n_frames - 1;
  const camera = $("camera");
  camera.innerHTML = "";
  state.run.cameras.forEach((name, k) => camera.add(new Option(name, String(k))));
  state.frame = 0;
  state.selected = 0;
  render();
  renderCourses();
  if (!state.run.sections.length) setStatus(`run ${run} has no sections (${state.run.status}): ${state.run.reason}`, "error");
}

// -- playback at the recording's rate ---------------------------------------------------------
function play() {
  if (state.playing) { state.playing = false; $("play").textContent = "▶ play"; return; }
  state.playing = true;
  $("play").textContent = "❚❚ pause";
  const period = 1000 / state.run.fps;
  const step = () => {
    if (!state.playing) return;
    if (state.frame >= state.run.n_frames - 1) { play(); return; }
    const started = performance.now();
    const img = $("frame-image");
    img.onload = () => {
      img.onload = null;
      setTimeout(step, Math.max(0, period - (performance.now() - started)));
    };
    setFrame(state.frame + 1);
  };
  step();
}

function selectAtFrame() {
  const k = sectionAt(current().sections, state.frame);
  if (k >= 0 && k !== state.selected) { state.selected = k; render(); }
}

function bind() {
  $("scrubber").oninput = (e) => { setFrame(Number(e.target.value)); selectAtFrame(); };
  $("trace").onclick = (e) => {
    const rect = e.target.getBoundingClientRect();
    setFrame(Math.floor(((e.clientX - rect.left) / rect.width) * state.run.n_frames));
    selectAtFrame();
  };
  $("camera").onchange = renderFrame;
  $("model-size").onchange = renderFrame;
  $("play").onclick = play;
  $("move-end").onclick = actions.moveEnd;
  $("move-start").onclick = actions.moveStart;
  $("split").onclick = actions.split;
  $("merge").onclick = actions.merge;
  $("set-direction").onclick = actions.setDirection;
  $("exclude").onchange = actions.exclude;
  $("undo").onclick = actions.undo;
  $("save").onclick = actions.save;
  window.addEventListener("resize", () => {
    if (state.run) drawTrace();
    if (state.eval) drawEval();
  });
  document.addEventListener("keydown", (e) => {
    if (!state.run || e.target.tagName === "INPUT" && e.target.type !== "range") return;
    const step = e.shiftKey ? 10 : 1;
    if (e.key === "ArrowRight") { setFrame(state.frame + step); selectAtFrame(); e.preventDefault(); }
    else if (e.key === "ArrowLeft") { setFrame(state.frame - step); selectAtFrame(); e.preventDefault(); }
    else if (e.key === " ") { play(); e.preventDefault(); }
    else if (e.key === "z" && (e.ctrlKey || e.metaKey)) { actions.undo(); e.preventDefault(); }
    else if (e.key === "e") actions.moveEnd();
    else if (e.key === "s") actions.moveStart();
  });
  window.addEventListener("beforeunload", (e) => {
    if (Object.keys(state.drafts).length) e.preventDefault();
  });
}

// -- an eval folder: p over time against the sections -----------------------------------------
async function loadEval(wanted) {
  let listing;
  try {
    listing = await api("GET", "/api/eval");
  } catch (err) {
    if (wanted) setStatus(err.message, "error");
    return;
  }
  if (!listing.results.length) {
    if (wanted) setStatus(`no eval results: start drivelog review with --eval EVAL_DIR to see ${JSON.stringify(wanted)}`, "error");
    return;
  }
  $("eval").hidden = false;
  const select = $("eval-result");
  for (const r of listing.results) {
    const verdict = r.passed ? "passed" : "failed";
    select.add(new Option(`${r.set} · ${r.detector} · ${r.pair} · score ${Number(r.score).toFixed(3)} (${verdict})`, r.id));
  }
  select.onchange = showEval;
  $("eval-open").onclick = () => {
    const run = state.eval && state.eval.repeat_run;
    const frame = state.evalFrame;
    if (run) openRun(run.course_id, run.run_id).then(() => { if (frame !== null) setFrame(frame); });
  };
  $("eval-trace").onclick = (e) => {
    if (!state.eval) return;
    const rect = e.target.getBoundingClientRect();
    const n = state.eval.predictions.length;
    showEvalFrame(Math.max(0, Math.min(n - 1, Math.floor(((e.clientX - rect.left) / rect.width) * n))));
  };
  if (wanted) {
    if (listing.results.some((r) => r.id === wanted)) select.value = wanted;
    else setStatus(`no eval result ${JSON.stringify(wanted)} in ${listing.eval_dir}`, "error");
  }
  await showEval();
  if (wanted && select.value === wanted) {
    const run = state.eval.repeat_run;
    if (run) await openRun(run.course_id, run.run_id);
    $("eval").scrollIntoView();
  }
}

async function showEval() {
  try {
    state.eval = await api("GET", `/api/eval/${$("eval-result").value}`);
  } catch (err) {
    setStatus(err.message, "error");
    return;
  }
  const r = state.eval;
  const misses = r.sections.filter((s) => s.missed).length;
  const alarms = r.sections.reduce((n, s) => n + s.false_alarm_frames.length, 0);
  $("eval-summary").textContent = `score ${Number(r.score).toFixed(3)}, ${misses} missed sections, ${alarms} false-alarm stretches` +
    (r.repeat_run ? "" : " (the repeat run is not in this dataset)");
  $("eval-open").disabled = !r.repeat_run;
  state.evalFrame = null;
  $("eval-view").hidden = true;
  drawEval();
}

// the repeat run's frame at an eval cursor, from the drive log the result names
function showEvalFrame(frame) {
  const r = state.eval;
  state.evalFrame = frame;
  const p = r.predictions[frame];
  const section = r.sections.find((s) => s.start <= frame && frame < s.stop);
  let where = "outside the sections";
  if (section) {
    const part = frame >= section.end_start ? "its end" : frame >= section.buffer_start ? "its buffer" : "its body";
    where = `section ${r.sections.indexOf(section)} (${section.direction}), in ${part}`;
    if (section.missed) where += "; this section never triggered (a miss)";
    if (section.false_alarm_frames.some(([a, b]) => a <= frame && frame < b)) where += "; a false alarm here";
  }
  $("eval-caption").textContent = `frame ${frame} of the repeat run: p ${p === null ? "-" : p.toFixed(3)}, ${where}`;
  $("eval-frame").src = `/api/eval/${r.id}/frames/${frame}.jpg`;
  $("eval-view").hidden = false;
  drawEval();
}

function drawEval() {
  const r = state.eval;
  const canvas = $("eval-trace");
  const width = canvas.clientWidth;
  canvas.width = width;
  const height = canvas.height;
  const ctx = canvas.getContext("2d");
  const n = Math.max(r.predictions.length, 1);
  const x = (f) => (f / n) * width;
  const y = (p) => height - 14 - p * (height - 30);
  ctx.clearRect(0, 0, width, height);
  for (const s of r.sections) {
    ctx.globalAlpha = 0.2;
    ctx.fillStyle = COLOURS[s.direction] || "#9aa5b1";
    ctx.fillRect(x(s.start), 0, x(s.stop) - x(s.start), height - 12);
    ctx.globalAlpha = 0.5;
    ctx.fillRect(x(s.end_start), 0, x(s.stop) - x(s.end_start), height - 12);
    ctx.globalAlpha = 0.3;
    for (let px = x(s.buffer_start); px < x(s.end_start); px += 4) ctx.fillRect(px, 0, 1.5, height - 12);
    ctx.globalAlpha = 1;
    ctx.fillStyle = "#c62828";
    for (const [a, b] of s.false_alarm_frames) ctx.fillRect(x(a), height - 10, Math.max(2, x(b) - x(a)), 8);
    if (s.missed) { ctx.font = "bold 12px sans-serif"; ctx.fillText("miss", x(s.end_start) + 2, 14); }
    if (s.first_trigger_frame !== null && s.first_trigger_frame !== undefined) {
      ctx.strokeStyle = "#2e7d32"; ctx.lineWidth = 2;
      ctx.beginPath(); ctx.moveTo(x(s.first_trigger_frame), 0); ctx.lineTo(x(s.first_trigger_frame), height - 12); ctx.stroke();
    }
  }
  ctx.setLineDash([6, 4]);
  ctx.strokeStyle = "#5f6b76"; ctx.lineWidth = 1;
  ctx.beginPath(); ctx.moveTo(0, y(r.threshold)); ctx.lineTo(width, y(r.threshold)); ctx.stroke();
  ctx.setLineDash([]);
  ctx.fillStyle = "#5f6b76"; ctx.font = "11px sans-serif";
  ctx.fillText(`threshold ${r.threshold}`, width - 90, y(r.threshold) - 3);
  ctx.strokeStyle = "#1d232a"; ctx.lineWidth = 1.5;
  ctx.beginPath();
  let drawing = false;
  r.predictions.forEach((p, f) => {
    if (p === null) { drawing = false; return; }
    if (drawing) ctx.lineTo(x(f + 0.5), y(p)); else ctx.moveTo(x(f + 0.5), y(p));
    drawing = true;
  });
  ctx.stroke();
  if (state.evalFrame !== null && state.evalFrame !== undefined) {
    ctx.strokeStyle = "#1565c0"; ctx.lineWidth = 1;
    ctx.beginPath(); ctx.moveTo(x(state.evalFrame + 0.5), 0); ctx.lineTo(x(state.evalFrame + 0.5), height); ctx.stroke();
  }
}

async function main() {
  bind();
  try {
    state.dataset = await api("GET", "/api/dataset");
    state.saved = await api("GET", "/api/overrides");
    state.consistency = await api("GET", "/api/consistency");
  } catch (err) {
    setStatus(err.message, "error");
    return;
  }
  $("dataset-name").textContent = state.dataset.root;
  renderCourses();
  setStatus("ready: pick a run; corrections are saved to " + state.dataset.overrides_path);
  const hash = decodeURIComponent(location.hash.slice(1));
  // #COURSE/RUN opens a run; #eval=ID (the report's links) shows that eval result
  const wanted = hash.startsWith("eval=") ? hash.slice("eval=".length) : null;
  const [course, run] = wanted === null ? hash.split("/") : [];
  const first = state.dataset.courses[0];
  if (course && run && findRun(course, run)) await openRun(course, run);
  else if (first && first.runs.length) {
    await openRun(first.course_id, first.runs[0].run_id);
    if (course) setStatus(`no run ${JSON.stringify(run || "")} of course ${JSON.stringify(course)} in this dataset; showing ${first.course_id}/${first.runs[0].run_id}`, "error");
  }
  await loadEval(wanted);
  state.started = true;
}

main();
