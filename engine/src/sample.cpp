#include "engine/sample.h"

#include <cmath>

#include "engine/noise.h"

namespace procbake {

int64_t wrap_index(int64_t i, int64_t n, WrapMode mode)
{
    if (n <= 1)
        return 0;
    switch (mode) {
    case WrapMode::repeat: {
        int64_t r = i % n;
        return r < 0 ? r + n : r;
    }
    case WrapMode::clamp: return i < 0 ? 0 : (i >= n ? n - 1 : i);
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

Corners bilinear_corners(double u, double v, int64_t width, int64_t height, WrapMode mode)
{
    Corners c;
    double sx = u - 0.5, sy = v - 0.5;
    double fx = std::floor(sx), fy = std::floor(sy);
    int64_t i0 = lattice_floor(sx), j0 = lattice_floor(sy);
    double tx = sx - fx, ty = sy - fy;
    int64_t x0 = wrap_index(i0, width, mode), x1 = wrap_index(i0 + 1, width, mode);
    int64_t y0 = wrap_index(j0, height, mode), y1 = wrap_index(j0 + 1, height, mode);
    c.x = {x0, x1, x0, x1};
    c.y = {y0, y0, y1, y1};
    c.w = {(1 - tx) * (1 - ty), tx * (1 - ty), (1 - tx) * ty, tx * ty};
    return c;
}

std::array<int64_t, 2> nearest_texel(double u, double v, int64_t width, int64_t height, WrapMode mode)
{
    return {wrap_index(lattice_floor(u), width, mode), wrap_index(lattice_floor(v), height, mode)};
}

void corner_offset(uint64_t seed, int64_t cx, int64_t cy, int* kx, int* ky)
{
    uint64_t h = hash_combine(hash_combine(hash64(seed ^ 0x0ff5e7ull), static_cast<uint64_t>(cx)),
                              static_cast<uint64_t>(cy));
    *kx = static_cast<int>(h & 16383);          // [0, 64·256)
    *ky = static_cast<int>((h >> 14) & 16383);
}

std::array<double, 4> fractal_weights(const std::array<double, 4>& w, const std::array<double, 4>& R,
                                      double r_min, double amplitude)
{
    if (amplitude == 0.0)
        return w;
    std::array<double, 4> wr;
    double sum = 0;
    for (int i = 0; i < 4; ++i) {
        double r = r_min + (1.0 - r_min) * (1.0 - amplitude + amplitude * R[i]);
        wr[i] = w[i] * r;
        sum += wr[i];
    }
    // 0/0 guard of eq. 2: only reachable with r_min = 0 and R = 0 at every corner.
    if (!(sum >= 1e-12))
        return w;
    for (int i = 0; i < 4; ++i)
        wr[i] /= sum;
    return wr;
}

}  // namespace procbake
