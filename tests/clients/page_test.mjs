// The tuning page in a real headless Chromium (Debian's), driven by playwright-core:
// load the page from procbaked, check the first preview, move a slider and check that the
// preview changed (and how fast), submit the full bake, wait, fetch an artifact through the
// page's own link. Talks only to 127.0.0.1. usage: node page_test.mjs URL TOKEN
import { chromium } from "playwright-core";
import { createHash } from "node:crypto";

const [url, token] = process.argv.slice(2);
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
  const names = await page.locator("#artifacts a").allTextContents();
  check(names.some((n) => n.startsWith("refined.png")) && names.some((n) => n.startsWith("report.json")), "artifacts listed: " + names.length);
  const link = page.locator("#artifacts a", { hasText: "refined.png" });
  const want = await link.getAttribute("data-sha256");
  const [dl] = await Promise.all([page.waitForEvent("download", { timeout: 30000 }), link.click()]);
  const path = await dl.path();
  const fs = await import("node:fs");
  const got = createHash("sha256").update(fs.readFileSync(path)).digest("hex");
  check(got === want, "downloaded refined.png matches its sha256");
  check((await page.locator("#error").textContent()) === "", "no error shown: " + (await page.locator("#error").textContent()));
  check(errors.length === 0, "no page errors or external requests: " + errors.join("; "));
} finally {
  await browser.close();
}
console.log(`page_test: ${passed} checks passed, ${failed} failed`);
process.exit(failed ? 1 : 0);
