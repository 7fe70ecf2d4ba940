#pragma once
/// Pre-evaluated look-up tiles of f, f2 and R (paper §4 "Optimization", SPEC §5).
/// Layout, pinned so another renderer rebuilds it exactly: an N_x × N_y tile covers one
/// period P_x × P_y of its function (any sizes: non-square, non-power-of-two); texel
/// (a, b), row b from the top, holds the value at ((a + 0.5)·P_x/N_x, (b + 0.5)·P_y/N_y);
/// rows grow with +v; sampling is bilinear with texel centres at +0.5 and wraps on both
/// axes. Values are patterns in [0, 1], stored quantised to 16 bits (k/65535) — exactly
/// what the 16-bit PNG artifact holds, so a bake from the tile and a render from the PNG
/// read the same numbers.
#include <array>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <string>
#include <vector>

#include "engine/buffer.h"
#include "engine/image.h"
#include "engine/material.h"
#include "engine/noise.h"

namespace procbake {

struct LutTile {
    std::string name;  ///< artifact stem: "lut_f_0_water", "lut_f2", "lut_r"
    int size_x = 0;  ///< N_x, texels per row
    int size_y = 0;  ///< N_y, rows
    double period_x = 0;  ///< P_x, domain units the tile covers along x (> 0)
    double period_y = 0;  ///< P_y
    // A buffer that resize() leaves unset (engine/buffer.h): the threads filling its rows write every
    // texel, so they, not a serial zero-fill, first-touch the pages (that fill and its
    // page faults were ~45% of the "luts" stage, all serial). Whoever fills a tile sets every value.
    // Only the values are stored (a tile of 512² is then exactly one 2 MiB page; the 16-bit
    // codes beside them were read by nothing but tests, and cost 128 more page faults a tile).
    std::vector<double, BufferAllocator<double>> values;  ///< N_x·N_y, row-major: code(i) / 65535

    /// The 16-bit code of texel i, in [0, 65535]: values[i] · 65535 rounded (the product is
    /// within an ulp of the integer code). values[i] must be set (a filled tile's are).
    uint16_t code(size_t i) const { return static_cast<uint16_t>(std::lround(values[i] * 65535.0)); }
};

/// A tile of a pattern that is periodic with `period` (built with it), in two steps so
/// several tiles share one pool of threads (build_tiles, engine/src/refine_functions.cpp):
/// lut_tile_shell sizes the tile (N_x, N_y ≥ 1 enforced) with its buffers unset, and
/// fill_lut_rows sets rows [b0, b1) of it (clipped to [0, N_y)) to the pattern's values at
/// their texel centres, quantised. Every row filled once, by any threads in any order,
/// gives the same tile bit for bit. Threads: distinct rows of one tile may be filled at once.
LutTile lut_tile_shell(const std::string& name, int nx, int ny, std::array<double, 2> period);
void fill_lut_rows(LutTile& t, const Pattern& periodic, int b0, int b1);

/// (c mod n) for an integral lattice index c and n ≥ 1, in [0, n).
inline int64_t lut_wrap(int64_t c, int64_t n)
{
    int64_t r = c % n;
    return r < 0 ? r + n : r;
}

/// Bilinear, wrapping sample of the tile at domain point (x, y). Range [0, 1].
/// Inline: a LUT bake calls it several times per sample.
inline double sample_lut(const LutTile& t, double x, double y)
{
    const int64_t nx = t.size_x, ny = t.size_y;
    double sx = x * (nx / t.period_x) - 0.5, sy = y * (ny / t.period_y) - 0.5;
    // fast_floor is std::floor bit for bit without the libm call.
    double fx = fast_floor(sx), fy = fast_floor(sy);
    double tx = sx - fx, ty = sy - fy;
    int64_t i0 = lut_wrap(lattice_floor(sx), nx), j0 = lut_wrap(lattice_floor(sy), ny);
    int64_t i1 = i0 + 1 == nx ? 0 : i0 + 1, j1 = j0 + 1 == ny ? 0 : j0 + 1;
    const double* v = t.values.data();
    double a = v[j0 * nx + i0], b = v[j0 * nx + i1], c = v[j1 * nx + i0], d = v[j1 * nx + i1];
    return (1 - tx) * (1 - ty) * a + tx * (1 - ty) * b + (1 - tx) * ty * c + tx * ty * d;
}

/// sample_lut(t, x[i], y[i]) for i < n, bit for bit, vectorised across points (Highway
/// gathers, runtime dispatch; engine/src/noise_batch.cpp) for any N_x, N_y; the scalar
/// loop with set_simd_enabled(false). Range [0, 1].
void sample_lut_batch(const LutTile& t, const double* x, const double* y, size_t n, double* out);

/// The tile as a 1-channel `data` image of its values (for EXR/PNG artifacts).
Image lut_image(const LutTile& t);

}  // namespace procbake
