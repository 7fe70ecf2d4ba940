#pragma once
/// Texture sampling (paper §2, SPEC §1-2). Shared rules: texture-space point (u, v)
/// has texel (i, j) at (i + 0.5, j + 0.5); lattice s = u − 0.5, i0 = ⌊s⌋, tx = s − i0,
/// computed in double and int64; corners outside the grid follow the wrap mode.
#include <array>
#include <cstddef>
#include <cstdint>

#include "engine/job.h"
#include "engine/noise.h"

namespace procbake {

/// Maps any integer texel index into [0, n) (n ≥ 1). repeat: modulo; clamp: edge;
/// mirror: reflect with the edge texel repeated (…2 1 0 0 1 2… at the left border).
/// Inline: on every sample's path.
inline int64_t wrap_index(int64_t i, int64_t n, WrapMode mode)
{
    if (n <= 1)
        return 0;
    switch (mode) {
        case WrapMode::repeat: {
            int64_t r = i % n;
            return r < 0 ? r + n : r;
        }
        case WrapMode::clamp:
            return i < 0 ? 0 : (i >= n ? n - 1 : i);
        case WrapMode::mirror: {
            int64_t period = 2 * n;
            int64_t r = i % period;
            if (r < 0)
                r += period;
            return r < n ? r : period - 1 - r;
        }
    }
    return 0;
}


/// The k = 4 corners U1..U4 = (i0, j0), (i0+1, j0), (i0, j0+1), (i0+1, j0+1) of the
/// cell around (u, v), their wrapped texel coordinates, and the bilinear weights
/// w1 = (1−tx)(1−ty), w2 = tx(1−ty), w3 = (1−tx)ty, w4 = tx·ty (SPEC §2 erratum: the
/// opposite areas, not the printed distances). Weights are in [0, 1] and sum to 1
/// up to rounding.
struct Corners {
    std::array<int64_t, 4> x{};
    std::array<int64_t, 4> y{};
    std::array<double, 4> w{};
};
/// One axis of the lattice: i0 = ⌊u − 0.5⌋ (u finite) and t = (u − 0.5) − ⌊u − 0.5⌋ ∈ [0, 1).
struct LatticeCoord {
    int64_t i0;
    double t;
};
inline LatticeCoord lattice_coord(double u)
{
    double s = u - 0.5;
    return {lattice_floor(s), s - fast_floor(s)};  // fast_floor: std::floor bit for bit
}
/// The bilinear weights w1..w4 of Corners for the cell fractions (tx, ty).
inline std::array<double, 4> bilinear_weights(double tx, double ty)
{
    return {(1 - tx) * (1 - ty), tx * (1 - ty), (1 - tx) * ty, tx * ty};
}
inline Corners bilinear_corners(double u, double v, int64_t width, int64_t height, WrapMode mode)
{
    Corners c;
    const LatticeCoord lx = lattice_coord(u), ly = lattice_coord(v);
    int64_t x0 = wrap_index(lx.i0, width, mode), x1 = wrap_index(lx.i0 + 1, width, mode);
    int64_t y0 = wrap_index(ly.i0, height, mode), y1 = wrap_index(ly.i0 + 1, height, mode);
    c.x = {x0, x1, x0, x1};
    c.y = {y0, y0, y1, y1};
    c.w = bilinear_weights(lx.t, ly.t);
    return c;
}


/// The texel containing (u, v) — nearest interpolation, the jaggy baseline.
std::array<int64_t, 2> nearest_texel(double u, double v, int64_t width, int64_t height, WrapMode mode);

/// Per-corner offset o(U_i) of eq. 2, from the wrapped corner coordinates and the
/// seed: multiples of 1/256 in [0, 64) per axis. `kx`, `ky` receive the integers
/// (offset = k/256) so an offset map can store them exactly.
void corner_offset(uint64_t seed, int64_t cx, int64_t cy, int* kx, int* ky);

/// Fractal weights of eq. 2 (SPEC reading): given bilinear weights w_i and
/// R_i = R(P·s_r + o(U_i)) ∈ [0, 1], r_i = r_min + (1 − r_min)·(1 − a + a·R_i) and
/// ŵ_i = w_i·r_i / Σ w_j·r_j. The result is in [0, 1] and sums to 1. With r_min > 0 the
/// denominator is ≥ r_min·Σw; when it is below 1e-12 (possible only with r_min = 0)
/// the bilinear weights are returned. amplitude = 0 returns the bilinear weights exactly.
std::array<double, 4> fractal_weights(const std::array<double, 4>& w, const std::array<double, 4>& R, double r_min,
                                      double amplitude);

/// fractal_weights over a row of `count` samples in place, across SIMD lanes:
/// {w[4i..4i+3]} ← fractal_weights({w[4i..]}, {R[4i..]}, r_min, amplitude) for i < count
/// (corner k of sample i at 4i + k), bit for bit on every instruction set (the same
/// operations in the same order per lane, no FMA), NaN and Inf propagated as there.
void fractal_weights_row(double* w, const double* R, size_t count, double r_min, double amplitude);

}  // namespace procbake
