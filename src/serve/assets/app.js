// homer prompt: the page. Plain JavaScript, no build step, nothing loaded from elsewhere.
//
// Coordinates follow the prompt file's convention exactly: continuous pixel coordinates of the
// full-resolution view (x right, y down, the top-left pixel's centre at (0.5, 0.5)). The canvas
// holds the view at its full resolution and is only scaled by CSS, so a pointer position maps
// to image coordinates by one scale factor per axis.
"use strict";

const COLOURS = [[255, 64, 64], [64, 160, 255], [70, 220, 110], [255, 200, 0], [200, 90, 255], [0, 220, 220]];
const DRAG_PX = 4; // a press that moves less than this (CSS px) is a click, not a box

const S = {
  scene: null,
  view: null, // source view name
  image: null, // its HTMLImageElement
  objects: [emptyObject()],
  keep: [],
  current: 0,
  history: [],
  overlay: null, // offscreen canvas with the masks
  drag: null, // {x0, y0, x1, y1, moved, shift}
  change: 0, // increases with every edit
  shown: 0, // the edit whose masks are on screen
  inflight: false,
  changedAt: 0,
  lastJob: 0,
  propagated: null, // the prompt file the shown propagation was made from (JSON text)
  compareViews: new Map(), // view → inpainted path under /out/
};

const $ = (id) => document.getElementById(id);
const canvas = $("canvas");
const ctx = canvas.getContext("2d");

function emptyObject() { return { box: null, points: [], polygon: [] }; }
function isEmpty(o) { return !o.box && o.points.length === 0 && o.polygon.length === 0; }

// Every status line shown, newest last (the page's history, and what tests read).
window.homerStatusLog = [];

function status(text, error) {
  window.homerStatusLog.push(text);
  if (window.homerStatusLog.length > 100) window.homerStatusLog.shift();
  const el = $("status");
  el.textContent = text;
  el.classList.toggle("error", !!error);
}

async function api(path, body) {
  const opts = body === undefined ? {} : {
    method: "POST", headers: { "Content-Type": "application/json" },
    body: typeof body === "string" ? body : JSON.stringify(body),
  };
  const res = await fetch(path, opts);
  const text = await res.text();
  let data = null;
  try { data = text ? JSON.parse(text) : null; } catch (_) { data = null; }
  if (!res.ok) {
    const err = new Error((data && data.error) || `${res.status} ${res.statusText}`);
    err.status = res.status;
    throw err;
  }
  return data;
}

const q = (name) => encodeURIComponent(name);

// ---- the prompt file -------------------------------------------------------------------

// The marks as the prompt file's JSON; `indices[i]` is the page's object number of objects[i].
function promptFile() {
  const objects = [], indices = [];
  S.objects.forEach((o, i) => {
    if (isEmpty(o)) return;
    const out = {};
    if (o.box) out.box = o.box;
    if (o.polygon.length) out.polygon = o.polygon;
    if (o.points.length) out.points = o.points;
    objects.push(out);
    indices.push(i);
  });
  return { file: { view: S.view, objects, keep_points: S.keep }, indices };
}

function applyPromptFile(p) {
  S.objects = p.objects.map((o) => ({ box: o.box || null, points: o.points || [], polygon: o.polygon || [] }));
  if (S.objects.length === 0) S.objects = [emptyObject()];
  S.keep = p.keep_points || [];
  S.current = 0;
}

// ---- edits and history -----------------------------------------------------------------

function snapshot() {
  return JSON.stringify({ view: S.view, objects: S.objects, keep: S.keep, current: S.current });
}

function edit(fn) {
  S.history.push(snapshot());
  if (S.history.length > 200) S.history.shift();
  fn();
  changed();
}

function undo() {
  const prev = S.history.pop();
  if (!prev) return status("nothing to undo");
  const s = JSON.parse(prev);
  S.objects = s.objects; S.keep = s.keep; S.current = s.current;
  if (s.view !== S.view) selectView(s.view, true);
  changed();
}

function changed() {
  S.change += 1;
  S.changedAt = performance.now();
  document.body.dataset.change = String(S.change);
  renderObjects();
  draw();
  requestMasks();
  markStale();
}

// Says when the propagated masks on show no longer match the marks.
function markStale() {
  const stale = S.propagated !== null && S.propagated !== JSON.stringify(promptFile().file);
  $("results").classList.toggle("stale", stale);
  $("stale").hidden = !stale;
}

// ---- masks from the server ---------------------------------------------------------------

async function requestMasks() {
  if (S.inflight) return; // the answer's handler asks again for the newest edit
  const { file, indices } = promptFile();
  const change = S.change;
  if (!S.view || file.objects.length === 0) {
    S.overlay = null; S.shown = change;
    document.body.dataset.shown = String(change);
    draw();
    return;
  }
  S.inflight = true;
  const started = S.changedAt;
  try {
    const res = await api("/api/segment", file);
    if (res.view === S.view) {
      S.overlay = overlayCanvas(res, indices);
      S.shown = change;
      const ms = performance.now() - started;
      const t = res.timing;
      window.homerLastOverlay = { change, ms, timing: t };
      document.body.dataset.shown = String(change);
      const fb = res.objects.some((o) => o.fallback) ? " · segmenter gave nothing for an object: its box stands in" : "";
      status(`mask in ${ms.toFixed(0)} ms (prepare ${t.prepare_ms.toFixed(0)} ms${t.cached ? ", cached" : ""}, ` +
        `segment ${t.segment_ms.toFixed(0)} ms)` + fb);
      draw();
    }
  } catch (e) {
    status(`segmenting: ${e.message}`, true);
    S.shown = change;
    document.body.dataset.shown = String(change);
  } finally {
    S.inflight = false;
  }
  if (S.change !== change) requestMasks();
}

// Run lengths (unset, set, unset, …) to an RGBA overlay: each object's colour, edges opaque.
function overlayCanvas(res, indices) {
  const w = res.width, h = res.height;
  const label = new Uint8Array(w * h);
  res.objects.forEach((o, k) => {
    let pos = 0, set = false;
    for (const run of o.rle) {
      if (set) label.fill(indices[k] + 1, pos, pos + run);
      pos += run; set = !set;
    }
  });
  const off = document.createElement("canvas");
  off.width = w; off.height = h;
  const octx = off.getContext("2d");
  const img = octx.createImageData(w, h);
  const d = img.data;
  for (let y = 0; y < h; y++) {
    for (let x = 0; x < w; x++) {
      const i = y * w + x, l = label[i];
      if (!l) continue;
      const c = COLOURS[(l - 1) % COLOURS.length];
      const edge = x === 0 || y === 0 || x === w - 1 || y === h - 1 ||
        label[i - 1] !== l || label[i + 1] !== l || label[i - w] !== l || label[i + w] !== l;
      d[4 * i] = c[0]; d[4 * i + 1] = c[1]; d[4 * i + 2] = c[2]; d[4 * i + 3] = edge ? 255 : 110;
    }
  }
  octx.putImageData(img, 0, 0);
  return off;
}

// ---- drawing ---------------------------------------------------------------------------

function draw() {
  ctx.clearRect(0, 0, canvas.width, canvas.height);
  if (S.image) ctx.drawImage(S.image, 0, 0);
  if (S.overlay && S.shown > 0) ctx.drawImage(S.overlay, 0, 0);
  const px = canvas.width / Math.max(1, canvas.getBoundingClientRect().width); // canvas px per CSS px
  ctx.lineWidth = 2 * px;
  S.objects.forEach((o, i) => {
    const c = `rgb(${COLOURS[i % COLOURS.length].join(",")})`;
    ctx.strokeStyle = c; ctx.fillStyle = c;
    if (o.box) {
      ctx.setLineDash([6 * px, 4 * px]);
      ctx.strokeRect(o.box[0], o.box[1], o.box[2] - o.box[0], o.box[3] - o.box[1]);
      ctx.setLineDash([]);
      ctx.font = `${13 * px}px sans-serif`;
      ctx.fillText(String(i + 1), o.box[0] + 3 * px, o.box[1] + 14 * px);
    }
    if (o.polygon.length) {
      ctx.beginPath();
      o.polygon.forEach((p, j) => (j ? ctx.lineTo(p[0], p[1]) : ctx.moveTo(p[0], p[1])));
      ctx.closePath(); ctx.stroke();
    }
    for (const p of o.points) dot(p, c, px);
  });
  for (const p of S.keep) keepDot(p, px);
  if (S.drag && S.drag.moved) {
    const d = S.drag;
    ctx.strokeStyle = "#fff"; ctx.setLineDash([4 * px, 3 * px]);
    ctx.strokeRect(Math.min(d.x0, d.x1), Math.min(d.y0, d.y1), Math.abs(d.x1 - d.x0), Math.abs(d.y1 - d.y0));
    ctx.setLineDash([]);
  }
}

function dot(p, colour, px) {
  ctx.beginPath(); ctx.arc(p[0], p[1], 5 * px, 0, 2 * Math.PI);
  ctx.fillStyle = colour; ctx.fill();
  ctx.strokeStyle = "#fff"; ctx.lineWidth = 1.5 * px; ctx.stroke(); ctx.lineWidth = 2 * px;
}

function keepDot(p, px) {
  const r = 5 * px;
  ctx.beginPath(); ctx.arc(p[0], p[1], r, 0, 2 * Math.PI);
  ctx.fillStyle = "#111"; ctx.fill();
  ctx.strokeStyle = "#fff"; ctx.lineWidth = 1.5 * px; ctx.stroke();
  ctx.beginPath(); ctx.moveTo(p[0] - r * 0.6, p[1]); ctx.lineTo(p[0] + r * 0.6, p[1]); ctx.stroke();
  ctx.lineWidth = 2 * px;
}

// ---- pointer -----------------------------------------------------------------------------

// Image coordinates of a pointer event: continuous, clamped to [0, width] × [0, height].
function imagePoint(e) {
  const r = canvas.getBoundingClientRect();
  const x = ((e.clientX - r.left) * canvas.width) / r.width;
  const y = ((e.clientY - r.top) * canvas.height) / r.height;
  const round = (v) => Math.round(v * 100) / 100;
  return [round(Math.min(Math.max(x, 0), canvas.width)), round(Math.min(Math.max(y, 0), canvas.height))];
}

canvas.addEventListener("contextmenu", (e) => {
  e.preventDefault();
  if (!S.image) return;
  const p = imagePoint(e);
  edit(() => S.keep.push(p));
});

canvas.addEventListener("pointerdown", (e) => {
  if (e.button !== 0 || !S.image) return;
  const [x, y] = imagePoint(e);
  S.drag = { x0: x, y0: y, x1: x, y1: y, cx: e.clientX, cy: e.clientY, moved: false, shift: e.shiftKey };
  canvas.setPointerCapture(e.pointerId);
});

canvas.addEventListener("pointermove", (e) => {
  if (!S.drag) return;
  const [x, y] = imagePoint(e);
  S.drag.x1 = x; S.drag.y1 = y;
  if (Math.hypot(e.clientX - S.drag.cx, e.clientY - S.drag.cy) >= DRAG_PX) S.drag.moved = true;
  draw();
});

canvas.addEventListener("pointerup", (e) => {
  const d = S.drag;
  if (!d) return;
  S.drag = null;
  const o = S.objects[S.current];
  if (d.moved) {
    const box = [Math.min(d.x0, d.x1), Math.min(d.y0, d.y1), Math.max(d.x0, d.x1), Math.max(d.y0, d.y1)];
    if (box[2] - box[0] < 1 || box[3] - box[1] < 1) { draw(); return; }
    edit(() => { o.box = box; });
  } else if (d.shift || e.shiftKey) {
    edit(() => S.keep.push([d.x0, d.y0]));
  } else {
    edit(() => o.points.push([d.x0, d.y0]));
  }
});

document.addEventListener("keydown", (e) => {
  if ((e.ctrlKey || e.metaKey) && e.key.toLowerCase() === "z") { e.preventDefault(); undo(); }
});

// ---- objects toolbar -------------------------------------------------------------------

function renderObjects() {
  const box = $("objects");
  box.textContent = "";
  S.objects.forEach((o, i) => {
    const b = document.createElement("button");
    const c = `rgb(${COLOURS[i % COLOURS.length].join(",")})`;
    b.className = "obj" + (i === S.current ? " active" : "");
    b.textContent = String(i + 1);
    b.style.borderColor = c;
    if (i === S.current) b.style.background = c;
    b.title = `object ${i + 1}` + (isEmpty(o) ? " (no marks yet)" : "");
    b.onclick = () => { S.current = i; renderObjects(); };
    box.appendChild(b);
  });
}

$("add-object").onclick = () => {
  const last = S.objects[S.objects.length - 1];
  if (isEmpty(last)) { S.current = S.objects.length - 1; renderObjects(); return; }
  edit(() => { S.objects.push(emptyObject()); S.current = S.objects.length - 1; });
};
$("undo").onclick = undo;
$("clear-object").onclick = () => edit(() => { S.objects[S.current] = emptyObject(); });
$("clear").onclick = () => edit(() => { S.objects = [emptyObject()]; S.keep = []; S.current = 0; });

// ---- views -------------------------------------------------------------------------------

function renderStrip() {
  const strip = $("strip");
  strip.textContent = "";
  for (const v of S.scene.views) {
    const b = document.createElement("button");
    b.className = "thumb";
    b.dataset.view = v.name;
    b.title = `${v.name} (${v.width}×${v.height})`;
    const img = document.createElement("img");
    img.loading = "lazy"; img.alt = v.name; img.src = `/api/thumb?view=${q(v.name)}`;
    const span = document.createElement("span");
    span.textContent = v.name;
    b.append(img, span);
    b.onclick = () => {
      if (v.name === S.view) return;
      const marks = S.objects.some((o) => !isEmpty(o)) || S.keep.length;
      if (marks) {
        // The marks belong to the old view; Undo brings them (and that view) back.
        edit(() => { S.objects = [emptyObject()]; S.keep = []; S.current = 0; selectView(v.name); });
      } else {
        selectView(v.name);
      }
    };
    strip.appendChild(b);
  }
}

function selectView(name, keepMarks) {
  S.view = name;
  S.overlay = null;
  for (const b of document.querySelectorAll(".thumb")) b.classList.toggle("active", b.dataset.view === name);
  const img = new Image();
  img.onload = () => {
    S.image = img;
    canvas.width = img.naturalWidth; canvas.height = img.naturalHeight;
    document.body.dataset.view = name;
    draw();
    requestMasks();
  };
  img.onerror = () => status(`could not load view ${name}`, true);
  img.src = `/api/image?view=${q(name)}`;
  // Warm the segmenter's cache while the person looks at the view.
  status(`preparing ${name} for the segmenter…`);
  api("/api/prepare", { view: name })
    .then((r) => { if (S.view === name && !S.inflight) status(`${name} ready (${r.cached ? "cached" : `prepared in ${r.prepare_ms.toFixed(0)} ms`})`); })
    .catch((e) => status(`preparing ${name}: ${e.message}`, true));
  if (!keepMarks) draw();
}

// ---- jobs ----------------------------------------------------------------------------------

async function startJob(kind) {
  const { file } = promptFile();
  if (file.objects.length === 0) return status("mark at least one object first", true);
  try {
    const r = await api(`/api/${kind}`, file);
    status(`${kind} started (job ${r.job})`);
    pollJob();
  } catch (e) {
    status(`${kind}: ${e.message}`, true);
  }
}

let polling = false;
async function pollJob() {
  if (polling) return;
  polling = true;
  try {
    for (;;) {
      const j = await api("/api/job");
      document.body.dataset.job = `${j.id}:${j.state}`;
      if (j.state === "running") {
        $("progress").hidden = false;
        const bar = $("bar");
        if (j.total > 0) { bar.max = j.total; bar.value = j.done; } else { bar.removeAttribute("value"); }
        $("phase").textContent = `${j.kind}: ${j.phase} — ${j.elapsed_s.toFixed(0)} s` + (j.total ? ` (${j.done}/${j.total})` : "");
        await new Promise((r) => setTimeout(r, 400));
        continue;
      }
      $("progress").hidden = true;
      if (j.id !== S.lastJob) {
        S.lastJob = j.id;
        if (j.state === "failed") status(`${j.kind} failed: ${j.error}`, true);
        if (j.state === "done") await jobDone(j);
      }
      break;
    }
  } catch (e) {
    status(`job status: ${e.message}`, true);
  } finally {
    polling = false;
  }
}

async function jobDone(j) {
  if (j.kind === "propagate") {
    status(`propagated in ${j.elapsed_s.toFixed(1)} s: ${j.result.flagged} of ${j.result.views.length} views flagged`);
    await showPropagation();
  } else if (j.kind === "remove") {
    status(`removal done in ${j.elapsed_s.toFixed(1)} s. ${j.result.message || ""}`);
    showRemoval(j.result);
    await showPropagation().catch(() => {});
  }
}

async function showPropagation() {
  let p;
  try { p = await api("/api/propagation"); } catch (e) { return; }
  const box = $("masks");
  box.textContent = "";
  for (const v of p.views) {
    const f = document.createElement("figure");
    f.className = "mask" + (v.flagged ? " flagged" : "") + (v.view === p.source ? " source" : "");
    f.dataset.view = v.view;
    const img = document.createElement("img");
    img.alt = v.view; img.src = `/api/mask?view=${q(v.view)}&job=${p.job}`;
    const cap = document.createElement("figcaption");
    cap.textContent = (v.flagged ? "⚑ " : "") + v.view + (v.view === p.source ? " (source)" : "");
    f.title = v.flagged ? `flagged: ${flagReason(v.status)}` : `${v.pixels} pixels`;
    f.onclick = () => { if (S.compareViews.has(v.view)) { $("compare-view").value = v.view; showCompare(); } };
    f.append(img, cap);
    box.appendChild(f);
  }
  $("results-info").textContent = `${p.views.length} views, ${p.flagged} flagged, ${p.seconds.toFixed(1)} s (job ${p.job})`;
  S.propagated = JSON.stringify({ view: p.prompts.view, objects: p.prompts.objects, keep_points: p.prompts.keep_points || [] });
  markStale();
  $("results").hidden = false;
  document.body.dataset.propagation = String(p.job);
}

function flagReason(s) {
  const why = [];
  if (s.homography && s.homography.kind === "fallback") why.push(`homography: ${s.homography.reason}`);
  for (const o of s.objects || []) {
    if (o.kind === "coarse_fallback") why.push(`refined mask disagreed (IoU ${o.iou_coarse.toFixed(2)})`);
    if (o.kind === "source" && o.fallback) why.push("segmenter gave nothing: box used");
  }
  return why.join("; ") || "see summary";
}

function showRemoval(result) {
  S.compareViews = new Map(result.inpainted.map((e) => [e.view, e.path]));
  const sel = $("compare-view");
  sel.textContent = "";
  for (const v of S.compareViews.keys()) {
    const o = document.createElement("option");
    o.value = v; o.textContent = v; sel.appendChild(o);
  }
  if (S.view && S.compareViews.has(S.view)) sel.value = S.view;
  const link = $("report-link");
  if (result.report) { link.href = `/out/${result.report}`; link.hidden = false; } else { link.hidden = true; }
  // The empty scene in 3D: `homer view` on the trained model, or the training that makes one.
  const next = result.view_command || result.train_command;
  $("next-3d").hidden = !next;
  if (next) {
    $("next-3d-what").textContent = result.view_command
      ? "See the trained result in 3D (before/after against the photographs):"
      : "To see the empty scene in 3D, Save, then train on the removal and open the viewer:";
    $("next-3d-command").textContent = next;
  }
  $("compare").hidden = false;
  showCompare();
}

function showCompare() {
  const v = $("compare-view").value;
  if (!v) return;
  const stamp = S.lastJob;
  $("before").src = `/api/image?view=${q(v)}`;
  $("after").src = `/out/${S.compareViews.get(v).split("/").map(q).join("/")}?job=${stamp}`;
}
$("compare-view").onchange = showCompare;

$("propagate").onclick = () => startJob("propagate");
$("remove").onclick = () => startJob("remove");

// ---- save and load -------------------------------------------------------------------------

$("save").onclick = async () => {
  const { file } = promptFile();
  if (file.objects.length === 0) return status("nothing to save: mark at least one object", true);
  try {
    const r = await api("/api/prompts", file);
    status(`saved ${r.path}`);
    document.body.dataset.saved = String(S.change);
  } catch (e) {
    status(`save: ${e.message}`, true);
  }
};

function loadPrompts(p, origin) {
  edit(() => {
    applyPromptFile(p);
    if (p.view !== S.view) selectView(p.view, true);
  });
  status(`loaded ${origin}: ${p.objects.length} object(s) on ${p.view}`);
}

$("load").onclick = async () => {
  try { loadPrompts(await api("/api/prompts"), "the saved prompt file"); } catch (e) { status(`load: ${e.message}`, true); }
};

$("file").onchange = async (e) => {
  const f = e.target.files[0];
  if (!f) return;
  try {
    const checked = await api("/api/prompts/check", await f.text());
    loadPrompts(checked, f.name);
  } catch (err) {
    status(`${f.name}: ${err.message}`, true);
  }
  e.target.value = "";
};

// ---- start -----------------------------------------------------------------------------------

window.addEventListener("resize", draw);

(async function start() {
  try {
    S.scene = await api("/api/scene");
  } catch (e) {
    status(`loading the scene: ${e.message}`, true);
    return;
  }
  const sc = S.scene;
  $("scene-info").textContent = `${sc.scene} · ${sc.views.length} views · segmenter ${sc.segmenter} · matcher ${sc.matcher} · output ${sc.out}`;
  renderStrip();
  renderObjects();
  if (sc.prompts) {
    applyPromptFile(sc.prompts);
    selectView(sc.prompts.view, true);
    renderObjects();
    S.change += 1;
    document.body.dataset.change = String(S.change);
  } else {
    selectView(sc.views[0].name);
  }
  if (sc.propagation) showPropagation();
  if (sc.job && sc.job.state === "running") pollJob();
  else if (sc.job) S.lastJob = sc.job.id;
  document.body.dataset.ready = "1";
})();
