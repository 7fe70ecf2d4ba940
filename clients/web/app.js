// procbake tuning page: builds a job from the controls, bakes a preview through
// POST /v1/preview on every change (debounced; an older request is aborted) — a window of
// the full-resolution output (?region=x,y,w,h), so it shows the real magnification and
// equals the same window of the full bake (tests/clients/preview_region_test.py) — and submits
// the full bake through POST /v1/jobs (docs/api.md). A palette from the texture (k-means
// in CIELAB), an eyedropper, save/load of the job JSON. No build step, no dependencies.
"use strict";

const FUNCTIONS = ["water", "sand", "grass", "rock", "earth", "marble", "wood", "snow", "fbm",
  "turbulence", "ridged_multifractal", "hetero_terrain", "worley_f1"];
const SAMPLE_MATERIALS = [["#3050a0", "water", 0.4], ["#c0a870", "sand", 0.5],
  ["#4a7a30", "grass", 0.45], ["#7a7068", "rock", 0.6]];
// A material's coef when the job leaves it out (docs/job.md "Visible defaults").
const DEFAULT_COEF = 0.8;

const $ = (id) => document.getElementById(id);
const state = { texture: null, textureUrl: null, inflight: null, timer: null, previews: 0, previewUrl: null,
  cx: 0.5, cy: 0.5, drag: null, dragged: false };

function token() {
  return $("token").value.trim();
}

function authHeaders() {
  const t = token();
  return t ? { Authorization: "Bearer " + t } : {};
}

function num(id) {
  return parseFloat($(id).value);
}

// The job document of docs/job.md, from the controls.
function buildJob(forPreview) {
  const rows = [...document.querySelectorAll("#materials tbody tr")];
  const materials = rows.map((tr) => {
    const m = { function: tr.querySelector("select").value, coef: parseFloat(tr.querySelector("input[type=range]").value) };
    if (rows.length > 1) m.match = tr.querySelector("input[type=color]").value;
    return m;
  });
  const job = {
    texture: "texture.png",
    colorspace: "srgb",
    output: { scale: num("outscale") },  // the preview bakes a window of this output
    interpolation: { mode: $("mode").value, r_min: num("r_min"), H: num("H"), lacunarity: num("lacunarity"),
      octaves: num("octaves"), scale: num("rscale") },
    materials,
    blend: { mode: $("blend").value },
    // No period: the engine's default applies (SPEC §5), as in the full bake.
    lut: { size: 256 },
    seed: Math.max(0, Math.floor(num("seed") || 0)),
  };
  const budget = num("maxrmse");
  if (!forPreview && budget > 0) {
    job.quality = { max_rmse: budget };  // picks LUT size and octaves (docs/accuracy.md)
    delete job.lut.size;
  }
  job.outputs = forPreview || !$("maps").checked ? ["refined"] : ["refined", "luts", "height", "normal", "pov"];
  return job;
}

// The preview window: the whole output when it fits the daemon's preview limit
// (--preview-max-side, 512 by default), else the largest window of the texture's aspect
// that does, centred on (cx, cy) (texture fractions) and kept inside the output.
const PREVIEW_MAX_SIDE = 512;
function previewRegion() {
  const mag = num("outscale");
  const W = Math.max(1, Math.round(state.w * mag)), H = Math.max(1, Math.round(state.h * mag));
  const f = Math.min(1, PREVIEW_MAX_SIDE / W, PREVIEW_MAX_SIDE / H);
  const w = Math.max(1, Math.floor(W * f)), h = Math.max(1, Math.floor(H * f));
  const clamp = (v, hi) => Math.min(Math.max(v, 0), hi);
  const x = clamp(Math.round(state.cx * W - w / 2), W - w), y = clamp(Math.round(state.cy * H - h / 2), H - h);
  return { x, y, w, h, W, H, whole: w === W && h === H };
}

// The window as a rectangle over the original (object-fit: contain letterboxes it).
function imageBox() {
  const img = $("before"), s = Math.min(img.clientWidth / state.w, img.clientHeight / state.h);
  return { s, left: img.offsetLeft + (img.clientWidth - state.w * s) / 2, top: img.offsetTop + (img.clientHeight - state.h * s) / 2 };
}
function drawRegion() {
  if (!state.w) return;
  const r = previewRegion(), b = imageBox(), box = $("window");
  const sx = b.s * state.w / r.W, sy = b.s * state.h / r.H;
  Object.assign(box.style, { left: `${b.left + r.x * sx}px`, top: `${b.top + r.y * sy}px`, width: `${r.w * sx}px`, height: `${r.h * sy}px` });
  box.hidden = r.whole;
  $("outsize").textContent = `full output ${r.W}×${r.H} px`;
  $("pnote").textContent = r.whole ? `preview: the whole ${r.W}×${r.H} output` :
    `preview: window ${r.w}×${r.h} at (${r.x}, ${r.y}) of the ${r.W}×${r.H} output, at its real magnification — drag on the original to move it, scroll to zoom`;
  return r;
}
function panTo(ev) {
  const img = $("before").getBoundingClientRect(), b = imageBox();
  const ox = img.left + b.left - $("before").offsetLeft, oy = img.top + b.top - $("before").offsetTop;
  state.cx = Math.min(1, Math.max(0, (ev.clientX - ox) / (b.s * state.w)));
  state.cy = Math.min(1, Math.max(0, (ev.clientY - oy) / (b.s * state.h)));
  drawRegion();
  schedulePreview();
}
function initPan() {
  const img = $("before");
  img.addEventListener("pointerdown", (ev) => { state.drag = { x: ev.clientX, y: ev.clientY }; state.dragged = false; ev.preventDefault(); });
  window.addEventListener("pointermove", (ev) => {
    if (!state.drag) return;
    if (Math.hypot(ev.clientX - state.drag.x, ev.clientY - state.drag.y) > 4) state.dragged = true;
    if (state.dragged) panTo(ev);
  });
  window.addEventListener("pointerup", () => { state.drag = null; });
  img.addEventListener("wheel", (ev) => {
    ev.preventDefault();
    const el = $("outscale"), step = parseFloat(el.step);
    el.value = String(Math.min(parseFloat(el.max), Math.max(parseFloat(el.min), num("outscale") + (ev.deltaY < 0 ? step : -step))));
    el.dispatchEvent(new Event("input"));
  }, { passive: false });
  window.addEventListener("resize", drawRegion);
}

function form(job) {
  const fd = new FormData();
  fd.append("job", new Blob([JSON.stringify(job)], { type: "application/json" }), "job.json");
  fd.append("texture", state.texture, "texture.png");
  return fd;
}

async function problemText(res) {
  try {
    const j = await res.json();
    return `HTTP ${res.status}: ${j.detail || j.title}`;
  } catch (e) {
    return `HTTP ${res.status}`;
  }
}

function showError(msg) {
  $("error").textContent = msg || "";
}

// A preview that no longer matches the controls stays visible, greyed and labelled.
function markStale(stale) {
  $("afterfig").classList.toggle("stale", stale);
  $("stale").hidden = !stale;
  $("after").dataset.stale = stale ? "1" : "0";
}

// Debounced: a burst of slider events makes one request, and a newer one aborts the older.
function schedulePreview() {
  clearTimeout(state.timer);
  state.timer = setTimeout(preview, 120);
}

async function preview() {
  if (!state.texture || !state.w) return;
  if (state.inflight) state.inflight.abort();
  const ctl = new AbortController();
  state.inflight = ctl;
  const t0 = performance.now();
  try {
    const r = drawRegion();
    const query = r.whole ? "" : `?region=${r.x},${r.y},${r.w},${r.h}`;
    const res = await fetch("/v1/preview" + query, { method: "POST", body: form(buildJob(true)), headers: authHeaders(), signal: ctl.signal });
    if (!res.ok) {
      showError("preview: " + await problemText(res));
      markStale(true);
      return;
    }
    const blob = await res.blob();
    if (state.previewUrl) URL.revokeObjectURL(state.previewUrl);
    state.previewUrl = URL.createObjectURL(blob);
    state.shown = r;
    showView();  // the A/B choice stays as the user set it
    $("after").dataset.region = r.whole ? "" : `${r.x},${r.y},${r.w},${r.h}`;
    state.previews += 1;
    $("after").dataset.previews = String(state.previews);
    $("ptime").textContent = `(${Math.round(performance.now() - t0)} ms)`;
    showError("");
    markStale(false);
  } catch (e) {
    if (e.name !== "AbortError") { showError("preview: " + String(e)); markStale(true); }
  } finally {
    if (state.inflight === ctl) state.inflight = null;
  }
}

// A/B: the refined preview, or the same window of the original enlarged by the browser's
// bilinear filter (canvas imageSmoothingEnabled, quality "low" = bilinear in Chromium), so
// the detail the refinement adds can be seen in place.
function originalWindow(r) {
  const c = document.createElement("canvas");
  c.width = r.w;
  c.height = r.h;
  const g = c.getContext("2d");
  g.imageSmoothingEnabled = true;
  g.imageSmoothingQuality = "low";
  const fx = state.w / r.W, fy = state.h / r.H;
  g.drawImage($("before"), r.x * fx, r.y * fy, r.w * fx, r.h * fy, 0, 0, r.w, r.h);
  return c.toDataURL("image/png");
}
function showView() {
  const a = $("after"), original = $("compare").checked && state.shown;
  a.src = original ? originalWindow(state.shown) : state.previewUrl;
  a.dataset.view = original ? "original" : "refined";
}

function setTexture(blob, label) {
  state.texture = blob;
  if (state.textureUrl) URL.revokeObjectURL(state.textureUrl);
  state.textureUrl = URL.createObjectURL(blob);
  $("before").src = state.textureUrl;
  state.w = state.h = 0;
  $("before").onload = () => {
    state.w = $("before").naturalWidth;
    state.h = $("before").naturalHeight;
    $("texinfo").textContent = `${label}: ${state.w}×${state.h}`;
    state.cx = state.cy = 0.5;
    schedulePreview();
  };
}

// --- palette: k-means in CIELAB (Lloyd's algorithm; sRGB → linear → XYZ (D65) → L*a*b*,
// CIE 15 formulas), reimplemented here; deterministic farthest-point initialisation.
function srgbToLinear(c) {
  c /= 255;
  return c <= 0.04045 ? c / 12.92 : ((c + 0.055) / 1.055) ** 2.4;
}
function linearToSrgb(c) {
  c = Math.min(1, Math.max(0, c));
  return Math.round(255 * (c <= 0.0031308 ? 12.92 * c : 1.055 * c ** (1 / 2.4) - 0.055));
}
const D65 = [0.95047, 1.0, 1.08883];
function rgbToLab(r, g, b) {
  const R = srgbToLinear(r), G = srgbToLinear(g), B = srgbToLinear(b);
  const xyz = [0.4124564 * R + 0.3575761 * G + 0.1804375 * B, 0.2126729 * R + 0.7151522 * G + 0.072175 * B,
    0.0193339 * R + 0.119192 * G + 0.9503041 * B];
  const f = (t) => (t > 216 / 24389 ? Math.cbrt(t) : (24389 / 27 * t + 16) / 116);
  const [fx, fy, fz] = xyz.map((v, i) => f(v / D65[i]));
  return [116 * fy - 16, 500 * (fx - fy), 200 * (fy - fz)];
}
function labToHex([L, a, b]) {
  const fy = (L + 16) / 116, fx = fy + a / 500, fz = fy - b / 200;
  const inv = (t) => (t ** 3 > 216 / 24389 ? t ** 3 : (116 * t - 16) / (24389 / 27));
  const [X, Y, Z] = [inv(fx) * D65[0], inv(fy) * D65[1], inv(fz) * D65[2]];
  const rgb = [3.2404542 * X - 1.5371385 * Y - 0.4985314 * Z, -0.969266 * X + 1.8760108 * Y + 0.041556 * Z,
    0.0556434 * X - 0.2040259 * Y + 1.0572252 * Z];
  return "#" + rgb.map((c) => linearToSrgb(c).toString(16).padStart(2, "0")).join("");
}
function dist2(p, q) {
  return (p[0] - q[0]) ** 2 + (p[1] - q[1]) ** 2 + (p[2] - q[2]) ** 2;
}
function kmeans(points, k, iterations = 30) {
  const mean = [0, 1, 2].map((i) => points.reduce((s, p) => s + p[i], 0) / points.length);
  let first = points[0];
  for (const p of points) if (dist2(p, mean) < dist2(first, mean)) first = p;
  const centres = [first.slice()];
  while (centres.length < k) {
    let far = null, farD = -1;
    for (const p of points) {
      const d = Math.min(...centres.map((c) => dist2(p, c)));
      if (d > farD) { farD = d; far = p; }
    }
    if (farD <= 1e-9) break;  // fewer distinct colours than k
    centres.push(far.slice());
  }
  const count = new Array(centres.length).fill(0);
  for (let it = 0; it < iterations; it++) {
    const sum = centres.map(() => [0, 0, 0]);
    count.fill(0);
    for (const p of points) {
      let best = 0;
      for (let c = 1; c < centres.length; c++) if (dist2(p, centres[c]) < dist2(p, centres[best])) best = c;
      for (let i = 0; i < 3; i++) sum[best][i] += p[i];
      count[best]++;
    }
    let moved = 0;
    centres.forEach((c, j) => {
      if (!count[j]) return;
      const n = sum[j].map((v) => v / count[j]);
      moved += dist2(n, c);
      centres[j] = n;
    });
    if (moved < 1e-10) break;
  }
  return centres.map((c, j) => ({ lab: c, count: count[j] })).filter((c) => c.count > 0).sort((a, b) => b.count - a.count);
}
// A first guess of the material for a colour; the user changes it in the table.
function guessFunction([L, a, b]) {
  const chroma = Math.hypot(a, b);
  if (L > 85 && chroma < 12) return "snow";
  if (b < -12 && b < a) return "water";
  if (a < -8) return "grass";
  if (b > 12 && L > 55) return "sand";
  if (chroma < 12) return "rock";
  return "earth";
}
function texturePixels() {
  const img = $("before");
  const c = document.createElement("canvas");
  c.width = img.naturalWidth;
  c.height = img.naturalHeight;
  const ctx = c.getContext("2d", { willReadFrequently: true });
  ctx.drawImage(img, 0, 0);
  return ctx.getImageData(0, 0, c.width, c.height);
}
function paletteFromImage() {
  if (!state.w) return showError("pick a texture first");
  const data = texturePixels().data;
  // At most ~16384 texels: a regular subsample keeps the palette quick on big textures.
  const n = state.w * state.h, step = Math.max(1, Math.floor(n / 16384));
  const pts = [];
  for (let i = 0; i < n; i += step) pts.push(rgbToLab(data[4 * i], data[4 * i + 1], data[4 * i + 2]));
  const k = Math.min(8, Math.max(1, Math.floor(num("kcolours") || 4)));
  const clusters = kmeans(pts, k);
  $("materials").querySelector("tbody").innerHTML = "";
  for (const c of clusters) addMaterial(labToHex(c.lab), guessFunction(c.lab), DEFAULT_COEF);
  schedulePreview();
}
// Eyedropper: the texel under the click becomes the selected material's colour.
function pickColour(ev) {
  const img = $("before");
  if (!state.w || state.dragged) return;  // a drag moved the preview window
  const r = img.getBoundingClientRect();
  // object-fit: contain letterboxes the image inside its box.
  const s = Math.min(r.width / state.w, r.height / state.h);
  const ox = (r.width - state.w * s) / 2, oy = (r.height - state.h * s) / 2;
  const x = Math.floor((ev.clientX - r.left - ox) / s), y = Math.floor((ev.clientY - r.top - oy) / s);
  if (x < 0 || y < 0 || x >= state.w || y >= state.h) return;
  const d = texturePixels().data, i = 4 * (y * state.w + x);
  const hex = "#" + [d[i], d[i + 1], d[i + 2]].map((v) => v.toString(16).padStart(2, "0")).join("");
  let row = document.querySelector("#materials tr.selected");
  if (!row) row = document.querySelector("#materials tbody tr:last-child");
  if (!row) { addMaterial(hex, "rock", DEFAULT_COEF); } else { row.querySelector("input[type=color]").value = hex; }
  $("before").dataset.picked = hex;
  schedulePreview();
}

// --- save and load the job as JSON (docs/job.md) ------------------------------------------
function saveJob() {
  const url = URL.createObjectURL(new Blob([JSON.stringify(buildJob(false), null, 2) + "\n"], { type: "application/json" }));
  const a = document.createElement("a");
  a.href = url;
  a.download = "job.json";
  a.click();
  setTimeout(() => URL.revokeObjectURL(url), 10000);
}
function setControl(id, v) {
  if (v === undefined || v === null) return;
  const el = $(id);
  el.value = String(v);
  const out = el.parentElement.querySelector("output");
  if (out) out.textContent = el.value;
}
async function loadJob(file) {
  let job;
  try {
    job = JSON.parse(await file.text());
  } catch (e) {
    return showError(`${file.name}: not JSON: ${e.message}`);
  }
  if (typeof job !== "object" || !job) return showError(`${file.name}: not a job object`);
  const ip = job.interpolation || {};
  setControl("mode", ip.mode);
  setControl("H", ip.H);
  setControl("lacunarity", ip.lacunarity);
  setControl("octaves", ip.octaves);
  setControl("r_min", ip.r_min);
  setControl("rscale", ip.scale);
  setControl("blend", (job.blend || {}).mode);
  setControl("seed", job.seed);
  if (job.output && job.output.scale) setControl("outscale", job.output.scale);
  setControl("maxrmse", job.quality ? job.quality.max_rmse : 0);
  if (Array.isArray(job.materials) && job.materials.length) {
    $("materials").querySelector("tbody").innerHTML = "";
    for (const m of job.materials) addMaterial(m.match || "#808080", m.function || "rock", m.coef ?? DEFAULT_COEF);
  }
  $("loadjob").dataset.loaded = file.name;
  schedulePreview();
}

function addMaterial(match, fn, coef) {
  const tr = document.createElement("tr");
  const opts = FUNCTIONS.map((f) => `<option${f === fn ? " selected" : ""}>${f}</option>`).join("");
  tr.innerHTML = `<td><input type="color" value="${match}"></td><td><select>${opts}</select></td>` +
    `<td><input type="range" min="0" max="1" step="0.05" value="${coef}"><output>${coef}</output></td>` +
    `<td><button type="button" title="remove">×</button></td>`;
  tr.querySelector("button").onclick = () => { tr.remove(); schedulePreview(); };
  const range = tr.querySelector("input[type=range]");
  range.oninput = () => { tr.querySelector("output").textContent = range.value; schedulePreview(); };
  tr.querySelector("select").onchange = schedulePreview;
  tr.querySelector("input[type=color]").onchange = schedulePreview;
  tr.onclick = () => {
    document.querySelectorAll("#materials tr.selected").forEach((x) => x.classList.remove("selected"));
    tr.classList.add("selected");
  };
  $("materials").querySelector("tbody").appendChild(tr);
}

async function loadSample() {
  const res = await fetch("sample/texture.png");
  if (!res.ok) return showError("the sample texture is not served: " + res.status);
  $("materials").querySelector("tbody").innerHTML = "";
  for (const [c, f, k] of SAMPLE_MATERIALS) addMaterial(c, f, k);
  setTexture(await res.blob(), "sample");
}

async function submitBake() {
  if (!state.texture) return showError("pick a texture first");
  $("artifacts").innerHTML = "";
  const key = "web-" + Date.now() + "-" + Math.random().toString(16).slice(2);
  const res = await fetch("/v1/jobs", { method: "POST", body: form(buildJob(false)),
    headers: Object.assign({ "Idempotency-Key": key }, authHeaders()) });
  if (res.status !== 202) return showError(await problemText(res));
  const { id } = await res.json();
  $("job").textContent = `job ${id}: queued`;
  $("job").dataset.id = id;
  for (;;) {
    await new Promise((r) => setTimeout(r, 300));
    const s = await fetch(`/v1/jobs/${id}`, { headers: authHeaders() });
    if (!s.ok) return showError(await problemText(s));
    const j = await s.json();
    $("job").textContent = `job ${id}: ${j.state} ${Math.round((j.progress || 0) * 100)}%`;
    $("job").dataset.state = j.state;
    if (j.state === "failed") return showError(j.error ? j.error.message : "failed");
    if (j.state === "canceled") return;
    if (j.state === "succeeded") break;
  }
  const a = await fetch(`/v1/jobs/${id}/artifacts`, { headers: authHeaders() });
  if (!a.ok) return showError(await problemText(a));
  const list = (await a.json()).artifacts;
  // One archive of every artifact (GET /v1/jobs/{id}/archive), then the single files.
  const all = { name: `${id}.tar`, url: `/v1/jobs/${id}/archive`, label: `all ${list.length} artifacts (${id}.tar)` };
  // The archive and the top-level results first; the LUT tiles and the POV-Ray folder
  // (names with a '/') folded into one <details>, so the list stays short.
  const more = document.createElement("details"), moreList = document.createElement("ul");
  const nested = list.filter((art) => art.name.includes("/"));
  more.innerHTML = `<summary>${nested.length} more files (luts/, pov/)</summary>`;
  more.appendChild(moreList);
  for (const art of [all, ...list]) {
    const li = document.createElement("li");
    const link = document.createElement("a");
    link.href = art.url;
    link.textContent = art.label || `${art.name} (${art.bytes} bytes)`;
    if (art.sha256) link.dataset.sha256 = art.sha256;
    if (art === all) link.id = "archive";
    // Artifacts need the bearer token: fetch them and hand the browser a blob.
    link.onclick = async (ev) => {
      ev.preventDefault();
      const r = await fetch(art.url, { headers: authHeaders() });
      if (!r.ok) return showError(await problemText(r));
      const url = URL.createObjectURL(await r.blob());
      const dl = document.createElement("a");
      dl.href = url;
      dl.download = art.name.replace(/\//g, "_");
      dl.click();
      setTimeout(() => URL.revokeObjectURL(url), 10000);
    };
    li.appendChild(link);
    (art !== all && art.name.includes("/") ? moreList : $("artifacts")).appendChild(li);
  }
  if (nested.length) {
    const li = document.createElement("li");
    li.appendChild(more);
    $("artifacts").appendChild(li);
  }
  $("artifacts").dataset.count = String(list.length);
}

function init() {
  $("token").value = sessionStorage.getItem("procbake-token") || "";
  $("token").onchange = () => { sessionStorage.setItem("procbake-token", token()); schedulePreview(); };
  for (const id of ["H", "lacunarity", "octaves", "r_min", "rscale", "outscale"]) {
    const input = $(id);
    const out = input.parentElement.querySelector("output");
    out.textContent = input.value;
    input.addEventListener("input", () => { out.textContent = input.value; schedulePreview(); });
  }
  for (const id of ["mode", "blend", "seed"]) $(id).addEventListener("change", schedulePreview);
  $("file").onchange = () => { if ($("file").files[0]) setTexture($("file").files[0], $("file").files[0].name); };
  $("sample").onclick = loadSample;
  $("addmat").onclick = () => { addMaterial("#808080", "rock", DEFAULT_COEF); schedulePreview(); };
  $("bake").onclick = () => submitBake().catch((e) => showError(String(e)));
  $("palette").onclick = paletteFromImage;
  initPan();
  $("compare").addEventListener("change", showView);
  $("before").addEventListener("click", pickColour);
  $("savejob").onclick = saveJob;
  $("loadjob").onchange = () => { if ($("loadjob").files[0]) loadJob($("loadjob").files[0]); };
  loadSample().catch((e) => showError(String(e)));
}

init();
