"""Golden image from an independent implementation (issue 14): a small direct bake computed
here in Python + numpy from SPEC.md's formulas, compared with the engine's refined output.

Nothing of procbake's computation is reused: Perlin's improved noise comes from
improved_noise.py (his published reference; seed 0 selects his permutation, SPEC §3),
the rest is written below from SPEC §1-5 — pixel-centre sampling, the lattice, the
fractal weights of eq. 2 with r_min and the quantised corner offsets, fBm with
fractional octaves, per-octave offsets and the band-limit fade, the periodic variant
(frequencies rounded to whole cells per period), Blender's multifractal
Π(offset + w_i·n_i), the non-uniform blend of eq. 4/5 with a tinted ramp, mirror wrap.
What SPEC leaves to the implementation — the hash constants that place octave offsets,
pattern offsets and corner offsets (splitmix64, S. Vigna's published finaliser) and the
salts that tell functions apart — is restated here from the engine's documented
conventions (engine/src/noise.cpp, fractal.cpp, refine.cpp, sample.cpp, refine_functions.cpp).

Bound: 1 LSB16, a constant. Both sides compute in double and round to 16 bits with
floor(clamp(v)·65535 + 0.5); the engine stores its refined image as float first and sums
in its own order, so a value within float rounding of a rounding tie may land one 16-bit
step away. Any wrong weight, octave, offset, fade or blend moves values by far more.

Usage: golden_direct_test.py PROCBAKE_CLI [--keep DIR]. Exit 0 pass, 1 fail."""
import json
import math
import os
import subprocess
import sys
import tempfile

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import improved_noise  # noqa: E402
import png16  # noqa: E402

M64 = (1 << 64) - 1
P = improved_noise.P


# ---- hashes (splitmix64 finaliser) -------------------------------------------------------
def hash64(x):
    x = (x + 0x9E3779B97F4A7C15) & M64
    x = ((x ^ (x >> 30)) * 0xBF58476D1CE4E5B9) & M64
    x = ((x ^ (x >> 27)) * 0x94D049BB133111EB) & M64
    return x ^ (x >> 31)


def hash_combine(h, v):
    return hash64(h ^ ((v + 0x632BE59BD9B4E019 + (h << 6) + (h >> 2)) & M64))


# ---- periodic improved noise, 2-D (the z = 0 face of Perlin's 3-D noise) ---------------
def noise2_periodic(x, y, nx, ny):
    fx, fy = math.floor(x), math.floor(y)
    X, Y = fx % nx, fy % ny
    X1, Y1 = (X + 1) % nx, (Y + 1) % ny
    x -= fx
    y -= fy
    u, v = improved_noise.fade(x), improved_noise.fade(y)
    a, b = P[X & 255], P[X1 & 255]
    g = improved_noise.grad
    lerp = improved_noise.lerp
    return lerp(v, lerp(u, g(P[P[a + (Y & 255)]], x, y, 0), g(P[P[b + (Y & 255)]], x - 1, y, 0)),
                lerp(u, g(P[P[a + (Y1 & 255)]], x, y - 1, 0), g(P[P[b + (Y1 & 255)]], x - 1, y - 1, 0)))


# ---- octave tables (SPEC §3, §5) --------------------------------------------------------
def band_fade(cells_per_pixel):
    # Octaves finer than the pixel fade out between 0.25 and 0.5 cycles per pixel.
    return min(max((0.5 - cells_per_pixel) / 0.25, 0.0), 1.0)


def octaves(octs, H, lac, scale, seed, salt, footprint, tile):
    """Returns (list of (weight, fx, fy, nx, ny, ox, oy), norm)."""
    out, norm, freq = [], 0.0, scale
    h = hash_combine(hash64(seed), salt)
    for i in range(int(math.ceil(octs))):
        spectral = lac ** (-i * H)
        fraction = min(1.0, octs - i)
        norm += spectral * fraction
        fade = band_fade(freq * footprint)
        if fade > 0:
            cells = [max(1.0, float(round(freq * tile[a]))) for a in range(2)]
            off = [0.0, 0.0, 0.0]
            if i > 0:
                for c in range(3):
                    h = hash64(h)
                    off[c] = (h >> 44) / 4096.0
            out.append((spectral * fraction * fade, cells[0] / tile[0], cells[1] / tile[1], int(cells[0]),
                        int(cells[1]), off[0], off[1]))
        freq *= lac
    return out, norm


def octave_values(table, x, y):
    return [noise2_periodic(x * fx + ox, y * fy + oy, nx, ny) for (_, fx, fy, nx, ny, ox, oy) in table]


def fbm01(table, norm, x, y):
    n = octave_values(table, x, y)
    s = 0.0
    for (w, *_), v in zip(table, n):
        s += w * v
    return min(max(0.5 + s / norm, 0.0), 1.0)


def multifractal01(table, offset, x, y):
    n = octave_values(table, x, y)
    v, lo, hi, b = 1.0, 1.0, 1.0, 1.04  # b: |noise| < 1.04 (SPEC §3: the range is stated)
    for (w, *_), nv in zip(table, n):
        v *= offset + w * nv
        c = [lo * (offset - b * w), lo * (offset + b * w), hi * (offset - b * w), hi * (offset + b * w)]
        lo, hi = min(c), max(c)
    return min(max((v - lo) / (hi - lo), 0.0), 1.0)


def pattern_offset(seed, m):
    h = hash_combine(hash64(seed ^ 0x0FF5E7A11), (m + 1) & M64)
    return (h & 65535) / 256.0 + 1.0 / 512.0, ((h >> 16) & 65535) / 256.0 + 1.0 / 512.0


def corner_offset(seed, cx, cy):
    h = hash_combine(hash_combine(hash64(seed ^ 0x0FF5E7), cx), cy)
    return (h & 16383) / 256.0, ((h >> 14) & 16383) / 256.0


def mirror(i, n):
    r = i - 2 * n * math.floor(i / (2 * n))
    return int(r if r < n else 2 * n - 1 - r)


# ---- the job ----------------------------------------------------------------------------
N, SCALE, SEED, PERIOD = 12, 6, 0, 6.0
R_MIN, AMP, SR = 0.3, 1.0, 1.0
FBM = {"octaves": 2.5, "H": 0.8, "lacunarity": 2.0, "scale": 0.4}
MF = {"octaves": 3, "H": 0.9, "lacunarity": 2.0, "scale": 0.3, "offset": 0.9}
F2 = {"octaves": 2, "H": 1.0, "lacunarity": 2.0, "scale": 0.25}
R_OCT, R_H, R_LAC = 3, 0.9, 2.0
MATS = [("fbm", FBM, 0.6, 0.6, 1.4), ("multifractal", MF, 0.8, 0.4, 1.6)]  # kind, params, coef, lo, hi


def inputs(d):
    y, x = np.mgrid[0:N, 0:N]
    tex = np.zeros((N, N, 3), dtype=np.int64)
    tex[..., 0] = (9000 + 3000 * x + 1500 * ((x * 7 + y * 5) % 4)) % 65536
    tex[..., 1] = (20000 + 2500 * y) % 65536
    tex[..., 2] = (40000 - 2000 * x + 1000 * y) % 65536
    labels = ((x + 2 * y) // 5) % 3  # 0: fbm, 1: multifractal, 2: no material
    png16.write16(os.path.join(d, "texture.png"), tex)
    png16.write16(os.path.join(d, "labels.png"), labels * 257)  # 16-bit grey k·257 reads as k/255
    job = {
        "texture": "texture.png", "labels": "labels.png", "colorspace": "linear",
        "output": {"scale": SCALE},
        "interpolation": {"mode": "fractal", "wrap": "mirror", "r_min": R_MIN, "amplitude": AMP,
                          "octaves": R_OCT, "H": R_H, "lacunarity": R_LAC, "scale": SR},
        "materials": [dict(function=k, label=i, coef=c, ramp={"lo": lo, "hi": hi}, **p)
                      for i, (k, p, c, lo, hi) in enumerate(MATS)],
        "blend": {"mode": "nonuniform", "f2": dict(function="fbm", **F2)},
        "period": PERIOD, "outputs": ["refined", "pov"], "seed": SEED}
    with open(os.path.join(d, "job.json"), "w") as f:
        json.dump(job, f)
    return tex, labels


def reference(tex, labels):
    W = H = N
    Wo = Ho = N * SCALE
    footprint = max(W / Wo, H / Ho)
    tile = (PERIOD, PERIOD)
    texf = (tex / 65535.0).astype(np.float32).astype(np.float64)  # the engine holds texels as float
    mats = []
    for m, (kind, p, coef, lo, hi) in enumerate(MATS):
        t, norm = octaves(p["octaves"], p["H"], p["lacunarity"], p["scale"], SEED, 0x1000 + m, footprint, tile)
        mats.append((kind, t, norm, p.get("offset", 1.0), coef, lo, hi, pattern_offset(SEED, m)))
    f2t, f2n = octaves(F2["octaves"], F2["H"], F2["lacunarity"], F2["scale"], SEED, 0xF2, footprint, tile)
    f2o = pattern_offset(SEED, -1)
    rt, rn = octaves(R_OCT, R_H, R_LAC, 1.0, SEED, 0x52, footprint * SR, (PERIOD * SR, PERIOD * SR))
    out = np.zeros((Ho, Wo, 3), dtype=np.int64)
    for py in range(Ho):
        for px in range(Wo):
            su, sv = (px + 0.5) * (W / Wo), (py + 0.5) * (H / Ho)
            s, t = su - 0.5, sv - 0.5
            i0, j0 = math.floor(s), math.floor(t)
            tx, ty = s - i0, t - j0
            xs, ys = (mirror(i0, W), mirror(i0 + 1, W)), (mirror(j0, H), mirror(j0 + 1, H))
            corners = [(xs[0], ys[0]), (xs[1], ys[0]), (xs[0], ys[1]), (xs[1], ys[1])]
            w = [(1 - tx) * (1 - ty), tx * (1 - ty), (1 - tx) * ty, tx * ty]
            # eq. 2: r_i = r_min + (1 − r_min)·(1 − a + a·R(P·s_r + o(U_i)))
            a = []
            for k, (cx, cy) in enumerate(corners):
                ox, oy = corner_offset(SEED, cx, cy)
                R = fbm01(rt, rn, su * SR + ox, sv * SR + oy)
                a.append(w[k] * (R_MIN + (1 - R_MIN) * (1 - AMP + AMP * R)))
            tot = a[0] + a[1] + a[2] + a[3]
            wh = w if tot < 1e-12 else [ak / tot for ak in a]
            f2 = fbm01(f2t, f2n, su + f2o[0], sv + f2o[1])
            pat = {}
            for k, (cx, cy) in enumerate(corners):
                m = int(labels[cy, cx])
                if m < len(mats) and m not in pat:
                    kind, tb, norm, off, *_rest, po = mats[m]
                    x, y = su + po[0], sv + po[1]
                    pat[m] = fbm01(tb, norm, x, y) if kind == "fbm" else multifractal01(tb, off, x, y)
            for c in range(3):
                v = 0.0
                for k, (cx, cy) in enumerate(corners):
                    tv = texf[cy, cx, c]
                    m = int(labels[cy, cx])
                    if m < len(mats):
                        coef, lo, hi = mats[m][4], mats[m][5], mats[m][6]
                        # eq. 4/5 with the ramp tinted by the texel: f = Tex·(lo + (hi − lo)·p)
                        tv = tv * (1 - coef * f2) + (tv * (lo + (hi - lo) * pat[m])) * coef * f2
                    v += wh[k] * tv
                v = float(np.float32(v))  # the engine's refined image is float
                out[py, px, c] = math.floor(min(max(v, 0.0), 1.0) * 65535 + 0.5)
    return out


def main():
    cli = sys.argv[1]
    keep = sys.argv[sys.argv.index("--keep") + 1] if "--keep" in sys.argv else None
    d = keep or tempfile.mkdtemp(prefix="golden_direct_")
    os.makedirs(d, exist_ok=True)
    tex, labels = inputs(d)
    r = subprocess.run([cli, "bake", os.path.join(d, "job.json"), "--out", os.path.join(d, "out"), "--threads", "2"],
                       capture_output=True, text=True, timeout=300)
    if r.returncode != 0:
        print("FAIL: bake: " + r.stdout + r.stderr)
        return 1
    engine = png16.read(os.path.join(d, "out", "pov", "reference.png"))[..., :3].astype(np.int64)
    ref = reference(tex, labels)
    diff = np.abs(engine - ref)
    mx = int(diff.max())
    y, x, c = np.unravel_index(int(diff.argmax()), diff.shape)
    print("golden direct bake %dx%d: max %d LSB16 at (%d, %d) channel %d, RMSE %.4f LSB16, %d of %d values > 1"
          % (ref.shape[1], ref.shape[0], mx, x, y, c, float(np.sqrt((diff.astype(float) ** 2).mean())),
             int((diff > 1).sum()), diff.size))
    if mx > 1:
        print("FAIL: the engine's refined image differs from the independent reference by more than 1 LSB16")
        return 1
    print("PASS")
    return 0


if __name__ == "__main__":
    sys.exit(main())
