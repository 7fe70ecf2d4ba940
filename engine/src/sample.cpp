#include "engine/sample.h"

#include <cmath>

#include "engine/noise.h"

namespace procbake {

std::array<int64_t, 2> nearest_texel(double u, double v, int64_t width, int64_t height, WrapMode mode)
{
    return {wrap_index(lattice_floor(u), width, mode), wrap_index(lattice_floor(v), height, mode)};
}

void corner_offset(uint64_t seed, int64_t cx, int64_t cy, int* kx, int* ky)
{
    uint64_t h =
        hash_combine(hash_combine(hash64(seed ^ 0x0ff5e7ull), static_cast<uint64_t>(cx)), static_cast<uint64_t>(cy));
    *kx = static_cast<int>(h & 16383);  // [0, 64·256)
    *ky = static_cast<int>((h >> 14) & 16383);
}

std::array<double, 4> fractal_weights(const std::array<double, 4>& w, const std::array<double, 4>& R, double r_min,
                                      double amplitude)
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
