#!/usr/bin/env python3
"""Detail contrast of a refinement (issue 16 item 3): how much a bake differs from a plain
bilinear enlargement of its texture, per material, in linear light.

    detail_contrast.py PROCBAKE REPO [--check] [--job sample|defaults] [--texture sample|outside]

For each texture (the bundled sample and an outside texture rendered by POV-Ray's `bozo`
pigment, independent of procbake's noise) and each job (the sample job as shipped, and a
job that sets only the materials' colours and functions, so the materials' defaults
apply), it bakes with `procbake bake`, reads `refined.png` back through oiiotool (16-bit
PPM), decodes sRGB to linear, and subtracts a bilinear enlargement of the texture computed
here from SPEC §1 (pixel centres, clamp wrap) - an implementation independent of the
engine's. Each output pixel belongs to the material its texel selects (nearest reference
colour in CIELAB, CIE 15 formulas reimplemented here). Printed per material: sigma of the
detail D = bake - bilinear over the pixels and RGB channels (linear units), and sigma
relative to the mean of the bilinear enlargement (how visible the detail is).

--check: exit 1 unless every material of the defaults job shows a relative detail sigma of
at least MIN_RELATIVE_SIGMA on both textures (materials covering over 2 % of the output).
The bar is a constant chosen for visibility - 5 % local contrast, a few times the ~2 %
Weber fraction of luminance - never taken from the values measured (the defaults before
issue 16 gave 0.5-3.7 %, the ones after 5.5-11.7 %). Python 3 standard library + oiiotool + povray; exit 77 when
oiiotool or povray is missing.
"""
import json
import math
import os
import shutil
import subprocess
import sys
import tempfile

MIN_RELATIVE_SIGMA = 0.05

SAMPLE_MATERIALS = [("#3050a0", "water"), ("#c0a870", "sand"), ("#4a7a30", "grass"), ("#7a7068", "rock")]

# The outside texture: POV-Ray's bozo pattern through a terrain colour map (water, shore,
# sand, grass, rock), rendered flat and orthographic at 96x72 texels.
OUTSIDE_SCENE = """#version 3.7;
global_settings { assumed_gamma 1.0 }
camera { orthographic location <0.5, 0.5, -1> direction z right x up y }
plane { z, 0 pigment { bozo turbulence 0.35 octaves 5 scale 0.18
  color_map { [0.00 rgb <0.03, 0.07, 0.32>] [0.38 rgb <0.05, 0.14, 0.40>]
              [0.44 rgb <0.50, 0.40, 0.20>] [0.55 rgb <0.07, 0.20, 0.03>]
              [0.75 rgb <0.10, 0.24, 0.05>] [0.80 rgb <0.18, 0.16, 0.14>]
              [1.00 rgb <0.22, 0.20, 0.18>] } }
  finish { ambient 1 diffuse 0 } }
"""
OUTSIDE_MATERIALS = [("#15295b", "water"), ("#b9a679", "sand"), ("#4e7d2c", "grass"), ("#76706a", "rock")]


def srgb_to_linear(c):
    return c / 12.92 if c <= 0.04045 else ((c + 0.055) / 1.055) ** 2.4


def lab(rgb_linear):
    r, g, b = rgb_linear
    xyz = (0.4124564 * r + 0.3575761 * g + 0.1804375 * b, 0.2126729 * r + 0.7151522 * g + 0.072175 * b,
           0.0193339 * r + 0.119192 * g + 0.9503041 * b)
    white = (0.95047, 1.0, 1.08883)

    def f(t):
        return t ** (1 / 3) if t > 216 / 24389 else (24389 / 27 * t + 16) / 116
    fx, fy, fz = (f(v / w) for v, w in zip(xyz, white))
    return (116 * fy - 16, 500 * (fx - fy), 200 * (fy - fz))


def read_ppm(path):
    """An 8- or 16-bit binary PPM (P6) as (w, h, [r, g, b, ...] in [0, 1], sRGB-encoded)."""
    with open(path, "rb") as f:
        data = f.read()
    fields, pos = [], 0
    while len(fields) < 4:
        while data[pos:pos + 1].isspace():
            pos += 1
        if data[pos:pos + 1] == b"#":
            pos = data.index(b"\n", pos)
            continue
        end = pos
        while not data[end:end + 1].isspace():
            end += 1
        fields.append(data[pos:end])
        pos = end
    pos += 1
    magic, w, h, maxval = fields[0], int(fields[1]), int(fields[2]), int(fields[3])
    if magic != b"P6":
        raise ValueError(f"{path}: not a binary PPM")
    n = w * h * 3
    if maxval < 256:
        vals = data[pos:pos + n]
    else:
        raw = data[pos:pos + 2 * n]
        vals = [(raw[2 * i] << 8) | raw[2 * i + 1] for i in range(n)]
    return w, h, [v / maxval for v in vals]


def to_ppm(src, dst):
    subprocess.run(["oiiotool", src, "-o", dst], check=True, capture_output=True)
    return read_ppm(dst)


def bilinear(tex, tw, th, ow, oh):
    """SPEC §1-2: pixel (x, y) samples u = (x + 0.5)·W/W'; s = u − 0.5; clamp wrap."""
    def axis(o, t, n):
        s = (o + 0.5) * t / n - 0.5
        i0 = math.floor(s)
        f = s - i0
        return min(max(i0, 0), t - 1), min(max(i0 + 1, 0), t - 1), f
    xs = [axis(x, tw, ow) for x in range(ow)]
    out = []
    for y in range(oh):
        j0, j1, fy = axis(y, th, oh)
        for (i0, i1, fx) in xs:
            for c in range(3):
                a = tex[(j0 * tw + i0) * 3 + c] * (1 - fx) + tex[(j0 * tw + i1) * 3 + c] * fx
                b = tex[(j1 * tw + i0) * 3 + c] * (1 - fx) + tex[(j1 * tw + i1) * 3 + c] * fx
                out.append(a * (1 - fy) + b * fy)
    return out


def measure(procbake, work, texture, materials, job_kind):
    """Bake `job_kind` on `texture`; per material (sigma, relative sigma, pixel share)."""
    tw, th, tex = to_ppm(texture, os.path.join(work, "tex.ppm"))
    tex = [srgb_to_linear(v) for v in tex]
    if job_kind == "sample":
        with open(os.path.join(REPO, "scripts", "sample", "job.json")) as f:
            job = json.load(f)
        job["outputs"] = ["refined"]
        job.pop("lut", None)  # direct evaluation: the detail itself, not its LUT error
    else:
        # Only what a user must say: colours and functions. coef, ramp, f2 are the defaults.
        job = {"blend": {"mode": "nonuniform"},
               "materials": [{"match": c, "function": fn} for c, fn in materials], "seed": 7}
    job["texture"] = os.path.abspath(texture)
    job["output"] = {"scale": 8 if job_kind == "sample" else 4, "formats": ["png"]}
    job["colorspace"] = "srgb"
    out = os.path.join(work, "out-" + job_kind)
    shutil.rmtree(out, ignore_errors=True)
    job_path = os.path.join(work, "job.json")
    with open(job_path, "w") as f:
        json.dump(job, f)
    subprocess.run([procbake, "bake", job_path, "--out", out], check=True, capture_output=True)
    ow, oh, baked = to_ppm(os.path.join(out, "refined.png"), os.path.join(work, "out.ppm"))
    baked = [srgb_to_linear(v) for v in baked]
    bil = bilinear(tex, tw, th, ow, oh)
    refs = [lab([srgb_to_linear(int(c[k:k + 2], 16) / 255) for k in (1, 3, 5)]) for c, _ in materials]
    texel_mat = []
    for t in range(tw * th):
        L = lab(tex[3 * t:3 * t + 3])
        texel_mat.append(min(range(len(refs)), key=lambda m: sum((a - b) ** 2 for a, b in zip(L, refs[m]))))
    acc = [[0, 0.0, 0.0, 0.0] for _ in materials]  # n, sum d, sum d², sum bilinear
    for y in range(oh):
        ty = min(int((y + 0.5) * th / oh), th - 1)
        for x in range(ow):
            tx = min(int((x + 0.5) * tw / ow), tw - 1)
            a = acc[texel_mat[ty * tw + tx]]
            for c in range(3):
                k = (y * ow + x) * 3 + c
                d = baked[k] - bil[k]
                a[0] += 1
                a[1] += d
                a[2] += d * d
                a[3] += bil[k]
    rows = []
    for (color, fn), (n, s, s2, sb) in zip(materials, acc):
        if n == 0:
            rows.append((fn, color, 0.0, 0.0, 0.0))
            continue
        sigma = math.sqrt(max(0.0, s2 / n - (s / n) ** 2))
        mean = sb / n
        rows.append((fn, color, sigma, sigma / mean if mean > 0 else 0.0, n / (3 * ow * oh)))
    return rows


def outside_texture(work):
    scene = os.path.join(work, "outside.pov")
    with open(scene, "w") as f:
        f.write(OUTSIDE_SCENE)
    png = os.path.join(work, "outside.png")
    env = dict(os.environ, LC_ALL="C")
    subprocess.run(["povray", "-D", "-V", "+WT1", "-A", "+FN8", "File_Gamma=sRGB", "+I" + scene, "+O" + png,
                    "+W96", "+H72"], check=True, capture_output=True, cwd=work, env=env)
    return png


REPO = None


def main():
    global REPO
    args = sys.argv[1:]
    check = "--check" in args
    args = [a for a in args if a != "--check"]
    if len(args) != 2:
        print(__doc__, file=sys.stderr)
        return 2
    procbake, REPO = args
    for tool in ("oiiotool", "povray"):
        if not shutil.which(tool):
            print(f"SKIP: {tool} is not installed")
            return 77
    failures = []
    with tempfile.TemporaryDirectory(prefix="procbake-detail-") as work:
        textures = [("sample", os.path.join(REPO, "scripts", "sample", "texture.png"), SAMPLE_MATERIALS),
                    ("outside", outside_texture(work), OUTSIDE_MATERIALS)]
        print("texture  job       material  sigma(D) linear  relative  share")
        for tname, path, mats in textures:
            for job_kind in ("sample", "defaults"):
                if tname == "outside" and job_kind == "sample":
                    continue  # the sample job's colours belong to the sample texture
                for fn, color, sigma, rel, share in measure(procbake, work, path, mats, job_kind):
                    print(f"{tname:8} {job_kind:9} {fn:8}  {sigma:.4f}           {rel:.3f}     {share:.2f}")
                    if check and job_kind == "defaults" and share > 0.02 and rel < MIN_RELATIVE_SIGMA:
                        failures.append(f"{tname}/{fn}: relative detail sigma {rel:.3f} < {MIN_RELATIVE_SIGMA}")
    for f in failures:
        print("FAIL:", f)
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
