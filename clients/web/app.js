// procbake tuning page: builds a job from the controls, bakes a preview through
// POST /v1/preview on every change (debounced; an older request is aborted), and submits
// the full bake through POST /v1/jobs (docs/api.md). No build step, no dependencies.
"use strict";

const FUNCTIONS = ["water", "sand", "grass", "rock", "earth", "marble", "wood", "snow", "fbm",
  "turbulence", "ridged_multifractal", "hetero_terrain", "worley_f1"];
const SAMPLE_MATERIALS = [["#3050a0", "water", 0.4], ["#c0a870", "sand", 0.5],
  ["#4a7a30", "grass", 0.45], ["#7a7068", "rock", 0.6]];

const $ = (id) => document.getElementById(id);
const state = { texture: null, textureUrl: null, inflight: null, timer: null, previews: 0, previewUrl: null };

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
    output: { scale: num("outscale") },
    interpolation: { mode: $("mode").value, r_min: num("r_min"), H: num("H"), lacunarity: num("lacunarity"),
      octaves: num("octaves"), scale: num("rscale") },
    materials,
    blend: { mode: $("blend").value },
    lut: { size: 256, period: 4 },
    seed: Math.max(0, Math.floor(num("seed") || 0)),
  };
  job.outputs = forPreview ? ["refined"] : ["refined", "luts", "height", "normal", "pov"];
  return job;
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

// Debounced: a burst of slider events makes one request, and a newer one aborts the older.
function schedulePreview() {
  clearTimeout(state.timer);
  state.timer = setTimeout(preview, 120);
}

async function preview() {
  if (!state.texture) return;
  if (state.inflight) state.inflight.abort();
  const ctl = new AbortController();
  state.inflight = ctl;
  const t0 = performance.now();
  try {
    const res = await fetch("/v1/preview", { method: "POST", body: form(buildJob(true)), headers: authHeaders(), signal: ctl.signal });
    if (!res.ok) {
      showError(await problemText(res));
      return;
    }
    const blob = await res.blob();
    if (state.previewUrl) URL.revokeObjectURL(state.previewUrl);
    state.previewUrl = URL.createObjectURL(blob);
    $("after").src = state.previewUrl;
    state.previews += 1;
    $("after").dataset.previews = String(state.previews);
    $("ptime").textContent = `(${Math.round(performance.now() - t0)} ms)`;
    showError("");
  } catch (e) {
    if (e.name !== "AbortError") showError(String(e));
  } finally {
    if (state.inflight === ctl) state.inflight = null;
  }
}

function setTexture(blob, label) {
  state.texture = blob;
  if (state.textureUrl) URL.revokeObjectURL(state.textureUrl);
  state.textureUrl = URL.createObjectURL(blob);
  $("before").src = state.textureUrl;
  $("before").onload = () => {
    $("texinfo").textContent = `${label}: ${$("before").naturalWidth}×${$("before").naturalHeight}`;
  };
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
  for (const art of list) {
    const li = document.createElement("li");
    const link = document.createElement("a");
    link.href = art.url;
    link.textContent = `${art.name} (${art.bytes} bytes)`;
    link.dataset.sha256 = art.sha256;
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
  $("addmat").onclick = () => { addMaterial("#808080", "rock", 0.5); schedulePreview(); };
  $("bake").onclick = () => submitBake().catch((e) => showError(String(e)));
  loadSample().catch((e) => showError(String(e)));
}

init();
