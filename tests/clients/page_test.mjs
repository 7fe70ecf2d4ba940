// The tuning page in a real headless Chromium (Debian's), driven by playwright-core:
// load the page from procbaked, check the first preview, move a slider and check that the
// preview changed (and how fast), submit the full bake, wait, fetch an artifact through the
// page's own link. Talks only to 127.0.0.1. usage: node page_test.mjs URL TOKEN
import { chromium } from "playwright-core";
import { createHash } from "node:crypto";
import zlib from "node:zlib";
import fs from "node:fs";
import pathMod from "node:path";

// A small RGB PNG written here (CRC-32 per ISO 3309, zlib from node) for the upload tests.
const CRC = Array.from({ length: 256 }, (_, n) => {
  let c = n;
  for (let k = 0; k < 8; k++) c = c & 1 ? 0xedb88320 ^ (c >>> 1) : c >>> 1;
  return c >>> 0;
});
function crc32(buf) {
  let c = 0xffffffff;
  for (const b of buf) c = CRC[(c ^ b) & 0xff] ^ (c >>> 8);
  return (c ^ 0xffffffff) >>> 0;
}
function png(w, h, pixel) {
  const raw = Buffer.alloc((3 * w + 1) * h);
  for (let y = 0; y < h; y++) {
    raw[y * (3 * w + 1)] = 0;
    for (let x = 0; x < w; x++) pixel(x, y).forEach((v, i) => { raw[y * (3 * w + 1) + 1 + 3 * x + i] = v; });
  }
  const chunk = (tag, data) => {
    const len = Buffer.alloc(4); len.writeUInt32BE(data.length);
    const td = Buffer.concat([Buffer.from(tag), data]);
    const crc = Buffer.alloc(4); crc.writeUInt32BE(crc32(td));
    return Buffer.concat([len, td, crc]);
  };
  const ihdr = Buffer.alloc(13);
  ihdr.writeUInt32BE(w, 0); ihdr.writeUInt32BE(h, 4); ihdr[8] = 8; ihdr[9] = 2;
  return Buffer.concat([Buffer.from([137, 80, 78, 71, 13, 10, 26, 10]), chunk("IHDR", ihdr),
    chunk("IDAT", zlib.deflateSync(raw)), chunk("IEND", Buffer.alloc(0))]);
}

const [url, token, shots] = process.argv.slice(2);
let passed = 0;
let failed = 0;
function check(cond, what) {
  if (cond) passed++;
  else { failed++; console.log("FAIL", what); }
}

const browser = await chromium.launch({
  executablePath: process.env.CHROMIUM || "/usr/bin/chromium",
  args: ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
    "--disable-background-networking", "--disable-component-update", "--disable-sync"],
  timeout: 60000,
});
try {
  const page = await browser.newPage({ acceptDownloads: true });
  const errors = [];
  page.on("pageerror", (e) => errors.push(String(e)));
  page.on("response", (r) => { if (r.status() === 404) errors.push("404 " + r.url()); });
  const previewBodies = [];
  page.on("request", (r) => { if (r.url().includes("/v1/preview")) previewBodies.push(r.postData() || ""); });
  await page.setViewportSize({ width: 1400, height: 900 });
  page.on("request", (r) => { if (!r.url().startsWith(url) && !r.url().startsWith("blob:") && !r.url().startsWith("data:")) errors.push("external request " + r.url()); });
  await page.addInitScript((t) => sessionStorage.setItem("procbake-token", t), token);
  await page.goto(url + "/", { timeout: 30000 });
  await page.waitForFunction(() => Number(document.getElementById("after").dataset.previews || 0) >= 1, null, { timeout: 30000 });
  const first = await page.evaluate(async () => {
    const img = document.getElementById("after");
    const b = await (await fetch(img.src)).arrayBuffer();
    return { n: b.byteLength, w: img.naturalWidth, h: img.naturalHeight, bytes: Array.from(new Uint8Array(b)) };
  });
  check(first.w === 256 && first.h === 256, `first preview is 256x256 (64x64 at 4x): ${first.w}x${first.h}`);
  const before = createHash("sha256").update(Buffer.from(first.bytes)).digest("hex");
  check(await page.locator("#before").evaluate((i) => i.naturalWidth) === 64, "original shown");

  // Move the H slider; the preview must change.
  const t0 = Date.now();
  await page.locator("#H").fill("2.5");
  await page.waitForFunction(() => Number(document.getElementById("after").dataset.previews) >= 2, null, { timeout: 30000 });
  const ms = Date.now() - t0;
  const second = await page.evaluate(async () => Array.from(new Uint8Array(await (await fetch(document.getElementById("after").src)).arrayBuffer())));
  const after = createHash("sha256").update(Buffer.from(second)).digest("hex");
  check(before !== after, "the preview changed after moving H");
  const ptime = await page.locator("#ptime").textContent();
  console.log(`page: slider → new preview in ${ms} ms (page shows the request took ${ptime})`);
  check(ms < 3000, `slider to preview within 3 s on 2 shared cores: ${ms} ms`);

  // A second slider burst is debounced into few requests.
  let posts = 0;
  page.on("request", (r) => { if (r.url().endsWith("/v1/preview")) posts++; });
  for (const v of ["0.2", "0.3", "0.4", "0.5", "0.6"]) await page.locator("#r_min").fill(v);
  await page.waitForTimeout(1500);
  check(posts >= 1 && posts <= 3, `5 quick slider moves → ${posts} preview request(s)`);

  // Full bake: submit, wait, artifacts listed, one fetched through the page's link.
  await page.locator("#bake").click();
  await page.waitForFunction(() => document.getElementById("artifacts").dataset.count, null, { timeout: 120000 });
  const state = await page.locator("#job").getAttribute("data-state");
  check(state === "succeeded", `bake state ${state}`);
  const names = (await page.locator("#artifacts a").allTextContents()).filter((n) => !n.startsWith("all "));
  check(names.some((n) => n.startsWith("refined.png")) && names.some((n) => n.startsWith("report.json")), "artifacts listed: " + names.length);
  const top = await page.evaluate(() => [...document.querySelectorAll("#artifacts > li > a")].map((a) => a.textContent));
  check(top.length <= 10 && top.every((n) => !n.includes("/")) && names.some((n) => n.startsWith("pov/")),
    `the list shows the archive and the top-level results (${top.length}); luts/ and pov/ fold into one details`);
  const link = page.locator("#artifacts > li > a", { hasText: "refined.png" });
  const want = await link.getAttribute("data-sha256");
  const [dl] = await Promise.all([page.waitForEvent("download", { timeout: 30000 }), link.click()]);
  const path = await dl.path();
  const got = createHash("sha256").update(fs.readFileSync(path)).digest("hex");
  check(got === want, "downloaded refined.png matches its sha256");
  const [ad] = await Promise.all([page.waitForEvent("download", { timeout: 30000 }), page.locator("#archive").click()]);
  const tarBytes = fs.readFileSync(await ad.path());
  check(tarBytes.length > 1024 && tarBytes.length % 512 === 0 && tarBytes.subarray(257, 262).toString() === "ustar",
    `archive download: a ustar file of ${tarBytes.length} bytes`);
  check((await page.locator("#error").textContent()) === "", "no error shown: " + (await page.locator("#error").textContent()));
  const pjob = await page.evaluate(() => JSON.stringify([buildJob(true), buildJob(false)]));
  check(previewBodies.length > 0 && pjob.includes('"lut":{"size":256}') && !pjob.includes("period"),
    "preview and bake jobs send no period (the engine's default applies): " + pjob.slice(0, 200));

  // Layout: original and preview side by side at their true aspect, no horizontal overflow.
  const layout = async (w) => {
    await page.setViewportSize({ width: w, height: 900 });
    await page.waitForTimeout(200);
    return page.evaluate(() => {
      const r = (id) => document.getElementById(id).getBoundingClientRect();
      const b = r("before"), a = r("after"), e = document.getElementById("error");
      const img = (id) => document.getElementById(id);
      return { scrollW: document.documentElement.scrollWidth, innerW: window.innerWidth, b, a,
        bAspect: b.width / b.height, bNat: img("before").naturalWidth / img("before").naturalHeight,
        aAspect: a.width / a.height, aNat: img("after").naturalWidth / img("after").naturalHeight,
        errTop: e.getBoundingClientRect().top, controlsRight: document.querySelector(".controls").getBoundingClientRect().right,
        overflow: [...document.querySelectorAll(".controls *")].filter((x) => x.getBoundingClientRect().right >
          document.querySelector(".controls").getBoundingClientRect().right + 1).map((x) => x.tagName + "#" + x.id).slice(0, 5) };
    });
  };
  const shot = async (name) => {
    if (!shots) return;
    fs.mkdirSync(shots, { recursive: true });
    const p = pathMod.join(shots, name);
    await page.screenshot({ path: p, fullPage: true });
    console.log("page: screenshot " + p);
  };
  for (const w of [1400, 800]) {
    const L = await layout(w);
    check(L.scrollW <= L.innerW, `${w}x900: no horizontal overflow (${L.scrollW} > ${L.innerW})`);
    check(L.overflow.length === 0, `${w}x900: nothing sticks out of the controls: ${L.overflow}`);
    check(Math.abs(L.b.top - L.a.top) < 2 && L.a.left >= L.b.right, `${w}x900: original and preview side by side`);
    check(Math.abs(L.bAspect - L.bNat) < 0.02 && Math.abs(L.aAspect - L.aNat) < 0.02,
      `${w}x900: true aspect (original ${L.bAspect.toFixed(3)} vs ${L.bNat.toFixed(3)}, preview ${L.aAspect.toFixed(3)} vs ${L.aNat.toFixed(3)})`);
    if (w === 1400) check(L.a.top < 900 && L.controlsRight < L.b.left, "1400x900: the preview starts above the fold, beside the controls");
    await shot(`page_${w}x900_sample.png`);
  }
  await page.setViewportSize({ width: 1400, height: 900 });

  // A 320x200 texture of four colour blocks: the preview fits the limit (no 413), the
  // palette finds the four colours (k-means in CIELAB), the eyedropper picks one.
  const blocks = [[48, 80, 160], [192, 168, 112], [74, 122, 48], [230, 230, 235]];
  const W = 320, Hh = 200;
  const buf = png(W, Hh, (x, y) => blocks[(x < W / 2 ? 0 : 1) + (y < Hh / 2 ? 0 : 2)]);
  const n0 = Number(await page.locator("#after").getAttribute("data-previews"));
  await page.locator("#file").setInputFiles({ name: "blocks.png", mimeType: "image/png", buffer: buf });
  // (and the new preview decoded: the counter moves when its src is set, before the load)
  await page.waitForFunction((n) => Number(document.getElementById("after").dataset.previews) > n &&
    document.getElementById("after").complete && document.getElementById("after").naturalWidth > 0, n0, { timeout: 30000 });
  const pv = await page.evaluate(() => ({ w: document.getElementById("after").naturalWidth, h: document.getElementById("after").naturalHeight,
    err: document.getElementById("error").textContent, stale: document.getElementById("after").dataset.stale }));
  check(pv.w <= 512 && pv.h <= 512 && pv.w > 320 && Math.abs(pv.w / pv.h - 1.6) < 0.01 && pv.err === "" && pv.stale === "0",
    `320x200 texture previews within the limit at its aspect: ${pv.w}x${pv.h} ${pv.err}`);
  const reg = await page.locator("#after").getAttribute("data-region");
  check(reg === "384,240,512,320", `1280x800 output: the preview is the centre window 512x320 of it: ${reg}`);
  const npal = Number(await page.locator("#after").getAttribute("data-previews"));
  await page.locator("#palette").click();
  const cols = await page.$$eval("#materials input[type=color]", (xs) => xs.map((x) => x.value));
  const rgb = (h) => [1, 3, 5].map((i) => parseInt(h.slice(i, i + 2), 16));
  const matched = blocks.every((b) => cols.some((c) => rgb(c).every((v, i) => Math.abs(v - b[i]) <= 1)));
  check(cols.length === 4 && matched, `palette = the four block colours: ${cols}`);
  const fns = await page.$$eval("#materials select", (xs) => xs.map((x) => x.value));
  console.log("page: palette " + cols.map((c, i) => c + " " + fns[i]).join(", "));
  // The window's pixels are not a bilinear enlargement: inside the top-left block (5+
  // texels from any edge) bilinear is exactly the block's colour; the refinement is not.
  await page.waitForFunction((n) => Number(document.getElementById("after").dataset.previews) > n &&
    document.getElementById("after").dataset.stale === "0", npal, { timeout: 30000 });
  const dev = await page.evaluate(async (blk) => {
    const img = document.getElementById("after");
    const bm = await createImageBitmap(await (await fetch(img.src)).blob());
    const c = document.createElement("canvas");
    c.width = bm.width; c.height = bm.height;
    const ctx = c.getContext("2d");
    ctx.drawImage(bm, 0, 0);
    const d = ctx.getImageData(0, 0, 236, 140).data;
    let s = 0;
    for (let i = 0; i < d.length; i += 4) for (let k = 0; k < 3; k++) s += Math.abs(d[i + k] - blk[k]);
    return { mean: s / (d.length / 4 * 3), w: bm.width, h: bm.height };
  }, blocks[0]);
  check(dev.w === 512 && dev.mean > 2.0, `region preview differs from the bilinear enlargement (flat block): mean |d| ${dev.mean.toFixed(2)} of 255 > 2`);
  await shot("page_1400x900_blocks.png");
  // Drag on the original: the window follows (to the bottom-right corner of the output).
  const nb = Number(await page.locator("#after").getAttribute("data-previews"));
  const bb = await page.locator("#before").boundingBox();
  await page.mouse.move(bb.x + bb.width * 0.5, bb.y + bb.height * 0.5);
  await page.mouse.down();
  await page.mouse.move(bb.x + bb.width * 0.8, bb.y + bb.height * 0.8, { steps: 5 });
  await page.mouse.move(bb.x + bb.width * 0.99, bb.y + bb.height * 0.99, { steps: 5 });
  await page.mouse.up();
  await page.waitForFunction((n) => Number(document.getElementById("after").dataset.previews) > n &&
    document.getElementById("after").dataset.region === "768,480,512,320", nb, { timeout: 30000 });
  check(await page.locator("#window").isVisible(), "the window is drawn over the original");
  await shot("page_1400x900_region_dragged.png");
  // A/B toggle: the same window of the original, enlarged bilinearly, replaces the preview
  // and differs from it (the refinement adds detail); unchecked, the preview is back.
  // (after the drag's previews have settled: no request in flight, none scheduled)
  await page.waitForFunction(() => !state.inflight && document.getElementById("after").dataset.stale === "0", null, { timeout: 30000 });
  await page.waitForTimeout(400);
  const refinedSrc = await page.locator("#after").getAttribute("src");
  await page.locator("#compare").check();
  await page.waitForFunction(() => document.getElementById("after").dataset.view === "original" &&
    document.getElementById("after").complete, null, { timeout: 30000 });
  const ab = await page.evaluate(async (ref) => {
    // (the page's CSP allows fetch of blob: URLs only: the A/B view, a data: URL, is read
    // from the loaded <img> itself)
    const pix = async (src) => {
      const bm = await createImageBitmap(typeof src === "string" ? await (await fetch(src)).blob() : src);
      const c = new OffscreenCanvas(bm.width, bm.height), g = c.getContext("2d");
      g.drawImage(bm, 0, 0);
      return { d: g.getImageData(0, 0, bm.width, bm.height).data, w: bm.width, h: bm.height };
    };
    const o = await pix(document.getElementById("after")), r = await pix(ref);
    let s = 0;
    for (let i = 0; i < o.d.length; i += 4) for (let k = 0; k < 3; k++) s += Math.abs(o.d[i + k] - r.d[i + k]);
    return { ow: o.w, oh: o.h, rw: r.w, rh: r.h, mean: s / (o.d.length / 4 * 3) };
  }, refinedSrc);
  check(ab.ow === ab.rw && ab.oh === ab.rh, `A/B original window has the preview's size (${ab.ow}x${ab.oh} vs ${ab.rw}x${ab.rh})`);
  check(ab.mean > 2.0, `A/B: the refined preview differs from the original's bilinear window: mean |d| ${ab.mean.toFixed(2)} of 255 > 2`);
  await shot("page_1400x900_ab_original.png");
  await page.locator("#compare").uncheck();
  check(await page.locator("#after").getAttribute("src") === refinedSrc &&
    await page.locator("#after").getAttribute("data-view") === "refined", "A/B unchecked shows the refined preview again");
  // Eyedropper into a new row; that row then repeats a palette colour (the daemon refuses
  // two materials with one colour), so it is removed again afterwards.
  await page.locator("#addmat").click();
  const last = page.locator("#materials tbody tr").last();
  await last.click();
  const box = await page.locator("#before").boundingBox();
  await page.locator("#before").click({ position: { x: box.width * 0.75, y: box.height * 0.75 } });
  const picked = await last.locator("input[type=color]").inputValue();
  check(picked === "#e6e6eb", `eyedropper: the clicked texel's colour in the selected row: ${picked}`);
  await last.locator("button").click();
  await page.waitForFunction(() => document.getElementById("after").dataset.stale === "0" &&
    document.querySelectorAll("#materials tbody tr").length === 4, null, { timeout: 30000 });

  // An error is shown next to the preview, and the preview is marked stale.
  await page.evaluate(() => { document.getElementById("token").value = "wrong-token"; });
  const n1 = previewBodies.length;
  await page.locator("#H").fill("1.5");
  await page.waitForFunction(() => document.getElementById("after").dataset.stale === "1", null, { timeout: 30000 });
  const E = await page.evaluate(() => {
    const e = document.getElementById("error"), a = document.getElementById("after");
    return { text: e.textContent, top: e.getBoundingClientRect().top, bottom: e.getBoundingClientRect().bottom,
      aTop: a.getBoundingClientRect().top, inViews: !!e.closest(".views"), label: !document.getElementById("stale").hidden };
  });
  check(previewBodies.length > n1 && E.text.includes("preview: HTTP 401") && E.inViews && E.bottom <= E.aTop + 1 && E.top < 900 && E.label,
    `error next to the preview, visible, and the preview marked stale: ${JSON.stringify(E)}`);
  await shot("page_1400x900_error.png");
  await page.evaluate((t) => { document.getElementById("token").value = t; }, token);
  await page.locator("#H").fill("1");
  await page.waitForFunction(() => document.getElementById("after").dataset.stale === "0", null, { timeout: 30000 });
  check((await page.locator("#error").textContent()) === "", "a good preview clears the error and the stale mark");

  // Save and load the job as JSON.
  const [sv] = await Promise.all([page.waitForEvent("download", { timeout: 30000 }), page.locator("#savejob").click()]);
  const saved = JSON.parse(fs.readFileSync(await sv.path(), "utf8"));
  check(saved.materials.length === 4 && saved.interpolation.H === 1 && !JSON.stringify(saved).includes("period"),
    "saved job: 4 materials, H 1, no period");
  await page.locator("#H").fill("2");
  await page.locator("#loadjob").setInputFiles({ name: "job.json", mimeType: "application/json",
    buffer: Buffer.from(JSON.stringify(Object.assign(saved, { seed: 42 }))) });
  await page.waitForFunction(() => document.getElementById("loadjob").dataset.loaded === "job.json", null, { timeout: 10000 });
  check(await page.locator("#H").inputValue() === "1" && await page.locator("#seed").inputValue() === "42",
    "loading the job JSON restores the controls");
  check(errors.length === 0, "no page errors, 404s or external requests: " + errors.join("; "));
} finally {
  await browser.close();
}
console.log(`page_test: ${passed} checks passed, ${failed} failed`);
process.exit(failed ? 1 : 0);
