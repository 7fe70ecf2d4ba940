#!/usr/bin/env python3
"""Issue 13 end to end through the CLI: a LUT bake stands for the direct bake of the same
job (`procbake compare` of their refined.exr stays within the max report.json states, plus
two half-float roundings of the EXRs), on the sample, on a texture generated here and on one
the project did not make (Blender's fabric_diffuse.png, from Debian's blender-data); the
default period reports one repeat and no warning; a small period warns (report and CLI);
with wrap repeat and the default period the refined output tiles (seams, below).

  period_test.py PROCBAKE SOURCE_DIR
"""
import json, math, os, re, subprocess, sys, tempfile

sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", "clients"))
sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", "reference"))
import png16  # noqa: E402
import tinypng  # noqa: E402

exe, src = sys.argv[1], os.path.abspath(sys.argv[2])
failed = 0
HALF_LSB = math.ceil(2 * 2.0 ** -11 * 65535) + 1  # two half roundings of values <= 1, and LSB16 rounding


def check(ok, what):
    global failed
    print(("ok   " if ok else "FAIL ") + what)
    failed += 0 if ok else 1


def bake(d, name, job):
    path = os.path.join(d, name + ".json")
    json.dump(job, open(path, "w"))
    p = subprocess.run([exe, "bake", path, "--out", os.path.join(d, name), "--threads", "2"], capture_output=True, text=True)
    if p.returncode != 0:
        raise SystemExit(name + ": " + p.stderr)
    return json.load(open(os.path.join(d, name, "report.json"))), p.stderr


OUTSIDE_SRC = "/usr/share/blender/scripts/addons/archimesh/images/fabric_diffuse.png"

with tempfile.TemporaryDirectory() as d:
    gen = os.path.join(d, "gen.png")
    tinypng.write(gen, 80, 50, lambda x, y: (int(127 + 100 * math.sin(x / 7.0)), int(127 + 100 * math.cos(y / 5.0 + x / 11.0)),
                                             (x * y % 17) * 15))
    sample = json.load(open(os.path.join(src, "scripts", "sample", "job.json")))
    sample["texture"] = os.path.join(src, "scripts", "sample", "texture.png")
    sample["outputs"] = ["refined"]
    gen_job = {"texture": gen, "output": {"scale": 4}, "interpolation": {"mode": "fractal"},
               "materials": [{"function": "rock", "coef": 0.7}], "blend": {"mode": "nonuniform"},
               "lut": {"density": 6}, "outputs": ["refined"], "seed": 5}
    # A texture the project did not make: Blender's own fabric texture (package blender-data,
    # installed with blender by scripts/deps.sh), a 96x64 crop of its 512x512 photograph.
    # Missing, it is a failure (not a skip), and the other cases still run.
    cases = [("sample", sample), ("generated", gen_job)]
    outside = os.path.join(d, "outside.png")
    have = os.path.isfile(OUTSIDE_SRC) and subprocess.run(
        ["oiiotool", OUTSIDE_SRC, "--cut", "96x64+200+150", "-o", outside]).returncode == 0
    check(have, "outside texture " + OUTSIDE_SRC + " read and cropped (blender-data and oiiotool come with "
          "scripts/deps.sh test)")
    if have:
        cases.append(("outside", dict(sample, texture=outside, output={"scale": 4})))
    for name, job in cases:
        rl, _ = bake(d, name + "_lut", job)
        dj = dict(job)
        del dj["lut"]
        bake(d, name + "_direct", dj)
        stated = [e for e in rl["lut_errors"] if e["name"] == "bake"][0]["max"]
        p = subprocess.run([exe, "compare", os.path.join(d, name + "_lut", "refined.exr"),
                            os.path.join(d, name + "_direct", "refined.exr"), "--tolerance", "65535"],
                           capture_output=True, text=True)
        got = int(re.search(r"max (\d+) LSB16", p.stdout + p.stderr).group(1))
        bound = math.ceil(stated * 65535) + HALF_LSB
        check(got <= bound, "%s: compare LUT vs direct max %d LSB16 <= report's %.5g (%d LSB16 with half rounding)"
              % (name, got, stated, bound))
        check(stated > 0, name + ": the LUT bake differs from the direct bake (tiles really sampled)")
        per = rl["plan"]["period"]
        check(max(per["repeats"]) <= 1 and "warning" not in per, name + ": default period repeats %s (at most once), no warning" % per["repeats"])

    rs, err = bake(d, "small", {"texture": gen, "output": {"scale": 4}, "period": 16,
                                "materials": [{"function": "rock", "coef": 0.9}], "outputs": ["refined"]})
    per = rs["plan"]["period"]
    check("warning" in per and "warning:" in err and per["repeats"] == [5, 3.125] and per["output_pixels"] == [64, 64],
          "period 16: report and CLI warn, repeats %s, period %s output pixels" % (per["repeats"], per["output_pixels"]))


# Seams (item 5). A line step is the RMS over one pixel line (all rows, RGB, 16-bit codes)
# of |a(x+1) − a(x)|; the seam's step joins the last column to the first (row likewise).
# The seam is compared with the interior steps of the same phase — the steps between the
# last pixel of texel k−1 and the first of texel k, k = 1 … W−1 — because nearest jumps
# only there. Bound: seam step ≤ 1.6 × the median of those interior steps (measured here:
# 0.7–1.2 × on every mode). A control with a period that is not the texture's (so the
# functions do not tile) must exceed it (measured: 2.2–2.6 ×).
SEAM_FACTOR = 1.6


def line_steps(path, m):
    w, h, ch, rows = png16.read_codes(path)
    px = [[rows[y][x * ch:x * ch + 3] for x in range(w)] for y in range(h)]

    def rms(pairs):
        s = sum((a[c] - b[c]) ** 2 for a, b in pairs for c in range(3))
        return math.sqrt(s / (3 * len(pairs)))

    col = lambda x0, x1: rms([(px[y][x0], px[y][x1]) for y in range(h)])
    row = lambda y0, y1: rms([(px[y0][x], px[y1][x]) for x in range(w)])
    return ((col(w - 1, 0), sorted(col(k * m - 1, k * m) for k in range(1, w // m))),
            (row(h - 1, 0), sorted(row(k * m - 1, k * m) for k in range(1, h // m))))


def seam_verdict(path, m):
    out = []
    for (seam, inner), axis in zip(line_steps(path, m), ("left/right", "top/bottom")):
        med = inner[len(inner) // 2]
        out.append((seam <= SEAM_FACTOR * med, "%s seam step %.1f, interior median %.1f (max %.1f)" % (axis, seam, med, inner[-1])))
    return out


with tempfile.TemporaryDirectory() as d:
    TW, TH = 24, 16  # smooth and periodic across the wrap: the texture itself tiles
    tile = os.path.join(d, "tile.png")
    tinypng.write(tile, TW, TH, lambda x, y: (int(128 + 10 * math.sin(2 * math.pi * x / TW)),
                                               int(128 + 10 * math.cos(2 * math.pi * (x / TW + 2 * y / TH))),
                                               int(128 + 8 * math.sin(2 * math.pi * y / TH))))
    base = {"texture": tile, "interpolation": {"wrap": "repeat"}, "blend": {"mode": "nonuniform"},
            "materials": [{"function": "rock", "coef": 0.8}], "outputs": ["refined"], "seed": 3}
    for mode in ("nearest", "bilinear", "fractal"):
        for lut in (False, True):
            for m in (2, 4):
                job = json.loads(json.dumps(base))
                job["interpolation"]["mode"] = mode
                job["output"] = {"scale": m}
                if lut:
                    job["lut"] = {}
                name = "seam_%s_%s_%d" % (mode, "lut" if lut else "direct", m)
                bake(d, name, job)
                for ok, what in seam_verdict(os.path.join(d, name, "refined.png"), m):
                    check(ok, "%s: %s <= %g x median" % (name, what, SEAM_FACTOR))
    job = json.loads(json.dumps(base))
    job.update({"period": [TW + 5, TH + 3], "output": {"scale": 4}, "lut": {}})
    job["interpolation"]["mode"] = "fractal"
    bake(d, "seam_control", job)
    for ok, what in seam_verdict(os.path.join(d, "seam_control", "refined.png"), 4):
        check(not ok, "control, period %dx%d (not the texture's): %s exceeds %g x median" % (TW + 5, TH + 3, what, SEAM_FACTOR))


# No wallpaper at the defaults (item 4): the flat 64² texture, rock coef 0.9 and
# quality.max_rmse 0.003 once baked through LUT 32 with period 4, so that a(x+16) = a(x)
# exactly. Now: the mean |a(x+16) − a(x)| (linear, RGB) of the budget bake is at least half
# the direct bake's own; and the budget holds over every pixel against a reference baked
# here by direct evaluation (16 samples per pixel, 16 octaves: quality.h's reference),
# computed in this file from the two 16-bit PNGs (sRGB decoded here).
REF_OCTAVES = 16  # kReferenceOctaves = kMaxOctaves (engine/quality.h)


def linear_rows(path):
    w, h, ch, rows = png16.read_codes(path)
    dec = lambda c: c / 12.92 if c <= 0.04045 else ((c + 0.055) / 1.055) ** 2.4
    return w, h, [[[dec(r[x * ch + c] / 65535.0) for c in range(3)] for x in range(w)] for r in rows]


def shift_diff(img, k):
    w, h, px = img
    return sum(abs(px[y][x + k][c] - px[y][x][c]) for y in range(h) for x in range(w - k) for c in range(3)) / (3 * h * (w - k))


with tempfile.TemporaryDirectory() as d:
    flat = os.path.join(d, "flat.png")
    tinypng.write(flat, 64, 64, lambda x, y: (140, 120, 100))
    # 4 samples per pixel: with the shipped defaults (issue 16) the 1-sample floor of this
    # job is about 0.0031, above the budget, which the engine then refuses.
    base = {"texture": flat, "output": {"scale": 4, "samples": 4}, "materials": [{"function": "rock", "coef": 0.9}],
            "outputs": ["refined"], "seed": 1}
    q = dict(base, quality={"max_rmse": 0.003})
    rq, _ = bake(d, "flat_budget", q)
    bake(d, "flat_direct", base)
    ref = json.loads(json.dumps(rq["job"]))
    for k in ("lut", "quality"):
        ref.pop(k, None)
    ref["output"] = dict(ref["output"], samples=16, band_limit=True)
    for m in ref["materials"]:
        m["octaves"] = REF_OCTAVES
    ref["interpolation"]["octaves"] = REF_OCTAVES
    bake(d, "flat_reference", ref)
    a = linear_rows(os.path.join(d, "flat_budget", "refined.png"))
    b = linear_rows(os.path.join(d, "flat_direct", "refined.png"))
    r = linear_rows(os.path.join(d, "flat_reference", "refined.png"))
    sa, sb = shift_diff(a, 16), shift_diff(b, 16)
    check(sa >= 0.5 * sb and sb > 0, "flat 64², budget bake: mean |a(x+16) - a(x)| %.4g >= half the direct bake's %.4g "
          "(lut.density %s)" % (sa, sb, rq["plan"]["period"]["lut"]["density"]))
    w, h, pa = a
    se = sum((pa[y][x][c] - r[2][y][x][c]) ** 2 for y in range(h) for x in range(w) for c in range(3))
    rmse = math.sqrt(se / (3 * w * h))
    check(rq["quality"]["met"] and rmse <= 0.003 + 2e-5,
          "flat 64², max_rmse 0.003: rmse %.5g over all %d pixels against the direct 16-spp reference baked here "
          "(report says %.5g; allowance 2e-5 for the two 16-bit roundings)" % (rmse, w * h, rq["quality"]["measured_rmse"]))

print("%d failed" % failed)
sys.exit(1 if failed else 0)
