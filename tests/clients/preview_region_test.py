#!/usr/bin/env python3
"""Region preview = final (issue 16 item 2, issue 13 item 6), over real loopback HTTP.

POST /v1/preview?region=x,y,w,h&depth=16 bakes only that window of the full-resolution
output; its pixels must equal the same window of refined.png from a full bake
(POST /v1/jobs) of the same job exactly, for a LUT bake and for a direct bake (the region
bake computes each pixel as the whole bake does, and both are encoded as 16-bit sRGB).
The window is cut from the full bake by oiiotool and both images are read back through
oiiotool (16-bit PPM), not through procbake. Also: the window is not a bilinear
enlargement (its linear RGB differs from one computed here from SPEC §1 by a constant
margin), the whole output of such a job is refused (413 naming output, pointing at
region), and bad regions get 400/413 naming the field and the allowed range.
usage: preview_region_test.py PROCBAKED SOURCE_DIR"""
import json
import os
import shutil
import subprocess
import sys

here = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(here, "..", "service"))
sys.path.insert(0, here)
import common  # noqa: E402
import detail_contrast as dc  # noqa: E402

c = common.Checker("preview_region_test")
# Mean |preview - bilinear| in linear RGB below this means the window shows no refinement.
MIN_MEAN_DETAIL = 0.004


def preview(d, job, tex, query, tok):
    body, ctype = common.multipart([("job", "job.json", json.dumps(job).encode(), "application/json"),
                                    ("texture", "texture.png", tex, "image/png")])
    return common.request(d, "POST", "/v1/preview" + query, body, {"Content-Type": ctype}, tok, timeout=120)


def full_bake(d, job, tex, tok, tmp, name):
    st, _, body = common.submit(d, job, images={"texture": tex}, token=tok)
    c.check(st == 202, "%s: full bake accepted: %s %s" % (name, st, body))
    j = common.wait_state(d, body["id"], token=tok, timeout=240)
    c.check(j["state"] == "succeeded", "%s: full bake succeeded: %s" % (name, j.get("error")))
    st, _, png = common.request(d, "GET", "/v1/jobs/%s/artifacts/refined.png" % body["id"], token=tok, timeout=60)
    c.check(st == 200, "%s: refined.png fetched (%s)" % (name, st))
    path = os.path.join(tmp, name + "-full.png")
    with open(path, "wb") as f:
        f.write(png)
    return path


def same_window(d, job, tex, tok, tmp, name, x, y, w, h):
    st, hd, png = preview(d, job, tex, "?region=%d,%d,%d,%d&depth=16" % (x, y, w, h), tok)
    if not c.check(st == 200 and hd.get("content-type") == "image/png", "%s: region preview 200: %s %s" %
                   (name, st, png[:300])):
        return None
    pv = os.path.join(tmp, name + "-preview.png")
    with open(pv, "wb") as f:
        f.write(png)
    full = full_bake(d, job, tex, tok, tmp, name)
    cut = os.path.join(tmp, name + "-cut.png")
    subprocess.run(["oiiotool", full, "--cut", "%dx%d+%d+%d" % (w, h, x, y), "-o", cut], check=True)
    pw, ph, pvals = dc.to_ppm(pv, os.path.join(tmp, name + "-p.ppm"))
    cw, ch, cvals = dc.to_ppm(cut, os.path.join(tmp, name + "-c.ppm"))
    c.check((pw, ph) == (w, h), "%s: the preview is the region's size: %dx%d" % (name, pw, ph))
    diff = [i for i in range(min(len(pvals), len(cvals))) if pvals[i] != cvals[i]]
    c.check((pw, ph) == (cw, ch) and not diff,
            "%s: preview = the same window of the full bake, exactly (%d of %d values differ)" %
            (name, len(diff), len(pvals)))
    print("%s: window %dx%d+%d+%d, %d values, %d differ" % (name, w, h, x, y, len(pvals), len(diff)))
    return pvals


def not_bilinear(pvals, tex_path, tmp, scale, x, y, w, h):
    tw, th, tex = dc.to_ppm(tex_path, os.path.join(tmp, "tex.ppm"))
    tex = [dc.srgb_to_linear(v) for v in tex]
    ow, oh = tw * scale, th * scale
    # Only the window's rows of the bilinear enlargement (SPEC §1 pixel centres, clamp).
    bil = dc.bilinear(tex, tw, th, ow, oh)
    total = 0.0
    for j in range(h):
        for i in range(w):
            for k in range(3):
                total += abs(dc.srgb_to_linear(pvals[(j * w + i) * 3 + k]) - bil[((y + j) * ow + x + i) * 3 + k])
    mean = total / (w * h * 3)
    c.check(mean > MIN_MEAN_DETAIL, "the window differs from a bilinear enlargement: mean |d| %.4f > %.4f" %
            (mean, MIN_MEAN_DETAIL))
    print("region preview vs bilinear: mean |d| = %.4f linear" % mean)


def bad_regions(d, job, tex, tok):
    cases = [("?region=1,2,3", 400, "region", "x,y,w,h"),
             ("?region=0,0,0,16", 400, "region.w", "[1, 65536]"),
             ("?region=-1,0,16,16", 400, "region", "four non-negative integers"),
             ("?region=0,0,600,600", 413, "region", "262144"),
             ("?region=1000,0,100,100", 400, "region", "inside the output 1024x1024"),
             ("?depth=12&region=0,0,8,8", 400, "depth", "must be 8 or 16"),
             ("", 413, "output", "?region=x,y,w,h")]
    for query, want, field, text in cases:
        st, _, body = preview(d, job, tex, query, tok)
        try:
            p = json.loads(body)
        except ValueError:
            p = {}
        c.check(st == want and p.get("field") == field and text in p.get("detail", ""),
                "preview%s: %d naming %s with %r (got %s %s)" % (query or " (whole 1024x1024)", want, field, text,
                                                                 st, body[:300]))


def main():
    procbaked, src = os.path.abspath(sys.argv[1]), sys.argv[2]
    if not shutil.which("oiiotool"):
        print("SKIP: oiiotool is not installed")
        sys.exit(77)
    dc.REPO = src
    tmp = common.tmpdir("procbake-preview-region-")
    d = None
    try:
        data = os.path.join(tmp, "data")
        os.makedirs(data)
        d = common.Daemon(procbaked, data, auth=True).start()
        tok = common.TOKENS["alice"]
        tex_path = os.path.join(src, "scripts", "sample", "texture.png")
        with open(tex_path, "rb") as f:
            tex = f.read()
        with open(os.path.join(src, "scripts", "sample", "job.json")) as f:
            job = json.load(f)
        job.update(texture="texture.png", outputs=["refined"], output={"scale": 16, "formats": ["png"]})
        bad_regions(d, job, tex, tok)
        # A LUT bake (the sample's tiles, 1024x1024) and a direct bake (no lut, 768x768).
        win = (421, 333, 256, 192)
        pvals = same_window(d, job, tex, tok, tmp, "lut", *win)
        if pvals:
            not_bilinear(pvals, tex_path, tmp, 16, *win)
        direct = dict(job, output={"scale": 12, "formats": ["png"]})
        direct.pop("lut")
        same_window(d, direct, tex, tok, tmp, "direct", 700, 5, 68, 300)
    finally:
        common.finish(d, c, tmp)
    c.done()


if __name__ == "__main__":
    main()
