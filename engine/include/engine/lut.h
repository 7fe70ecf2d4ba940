#pragma once
/// Pre-evaluated look-up tiles of f, f2 and R (paper §4 "Optimization", SPEC §5).
/// Layout, pinned so another renderer rebuilds it exactly: an N×N tile covers L
/// domain units; texel (a, b), row b from the top, holds the value at
/// ((a + 0.5)·L/N, (b + 0.5)·L/N); rows grow with +v; sampling is bilinear with texel
/// centres at +0.5 and wraps. Values are patterns in [0, 1], stored quantised to
/// 16 bits (k/65535) — exactly what the 16-bit PNG artifact holds, so a bake from the
/// tile and a render from the PNG read the same numbers.
#include <cstddef>
#include <cstdint>
#include <string>
#include <vector>

#include "engine/image.h"
#include "engine/material.h"
#include "engine/noise.h"

namespace procbake {

struct LutTile {
    std::string name;       ///< artifact stem: "lut_f_0_water", "lut_f2", "lut_r"
    int size = 0;           ///< N
    double period = 0;      ///< L
    std::vector<uint16_t> codes;  ///< N·N, row-major, the 16-bit codes
    std::vector<double> values;   ///< codes[i] / 65535
};

/// Evaluates a periodic pattern (built with period = L) at the N×N texel centres.
/// `threads` ≥ 1; the result does not depend on it.
LutTile bake_lut(const std::string& name, const Pattern& periodic, int size, double period, int threads);

/// Bilinear, wrapping sample of the tile at domain point (x, y). Range [0, 1].
/// Inline: a LUT bake calls it several times per sample.
inline double sample_lut(const LutTile& t, double x, double y)
{
    const int64_t n = t.size;
    double sx = x * (n / t.period) - 0.5, sy = y * (n / t.period) - 0.5;
    // fast_floor is std::floor bit for bit without the libm call; N is a power of two
    // (SPEC §5), so the wrap is a mask (same value as the positive remainder).
    double fx = fast_floor(sx), fy = fast_floor(sy);
    double tx = sx - fx, ty = sy - fy;
    int64_t i0, j0;
    if ((n & (n - 1)) == 0) {
        i0 = lattice_floor(sx) & (n - 1);
        j0 = lattice_floor(sy) & (n - 1);
    } else {
        i0 = lattice_floor(sx) % n;
        j0 = lattice_floor(sy) % n;
        if (i0 < 0)
            i0 += n;
        if (j0 < 0)
            j0 += n;
    }
    int64_t i1 = i0 + 1 == n ? 0 : i0 + 1, j1 = j0 + 1 == n ? 0 : j0 + 1;
    const double* v = t.values.data();
    double a = v[j0 * n + i0], b = v[j0 * n + i1], c = v[j1 * n + i0], d = v[j1 * n + i1];
    return (1 - tx) * (1 - ty) * a + tx * (1 - ty) * b + (1 - tx) * ty * c + tx * ty * d;
}


/// sample_lut(t, x[i], y[i]) for i < n, bit for bit, vectorised across points (Highway
/// gathers, runtime dispatch; engine/src/noise_batch.cpp) for power-of-two N; the scalar
/// loop otherwise or with set_simd_enabled(false). Range [0, 1].
void sample_lut_batch(const LutTile& t, const double* x, const double* y, size_t n, double* out);

/// The tile as a 1-channel `data` image of its values (for EXR/PNG artifacts).
Image lut_image(const LutTile& t);

}  // namespace procbake
