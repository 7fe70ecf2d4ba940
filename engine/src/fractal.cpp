#include "engine/fractal.h"

#include "fractal_impl.h"
#include "noise_impl.h"

#include <algorithm>
#include <cmath>

namespace procbake {

namespace {

constexpr double kNoiseBound = 1.04;  // |perlin| < 1.0363 (see noise.h)

double band_fade(double cells_per_pixel)
{
    return std::clamp((0.5 - cells_per_pixel) / 0.25, 0.0, 1.0);
}

}  // namespace

Octaves make_octaves(const FractalParams& p, uint64_t seed, uint64_t salt, double footprint,
                     std::array<double, 2> period)
{
    Octaves t;
    for (int a = 0; a < 2; ++a)
        t.tile[a] = period[a] > 0 ? period[a] : 0.0;
    t.offset_param = p.offset;
    t.gain = p.gain;
    t.basis = p.basis;
    t.perm = make_perm(seed);
    t.worley_seed = hash_combine(seed, salt);
    double octaves = std::clamp(p.octaves, 0.0, static_cast<double>(kMaxOctaves));
    int requested = static_cast<int>(std::ceil(octaves));
    double lacunarity = p.lacunarity > 1.0 ? p.lacunarity : 2.0;
    uint64_t h = hash_combine(hash64(seed), salt);
    double freq = p.scale;
    t.norm = 0;
    for (int i = 0; i < requested; ++i, freq *= lacunarity) {
        double spectral = std::pow(lacunarity, -static_cast<double>(i) * p.H);
        double fraction = std::min(1.0, octaves - i);
        t.norm += spectral * fraction;
        double fade = footprint > 0 ? band_fade(freq * footprint) : 1.0;
        if (fade <= 0)
            continue;  // finer than the pixel: dropped, but still counted in norm
        int k = t.count++;
        t.weight[k] = spectral * fraction * fade;
        t.fade[k] = fade;
        for (int a = 0; a < 3; ++a) {
            if (a < 2 && t.tile[a] > 0) {
                // Whole cells per period, so the octave tiles exactly (λ = 2.1 cannot).
                double cells = std::max(1.0, std::round(freq * t.tile[a]));
                t.freq[k][a] = cells / t.tile[a];
                t.period[k][a] = static_cast<int64_t>(cells);
            } else {
                t.freq[k][a] = freq;
                t.period[k][a] = 0;
            }
        }
        if (i == 0) {
            t.offset[k] = {0, 0, 0};
        } else {
            // Offsets in [0, 256) cells with 1/4096 steps: exact in double at any scale.
            for (int c = 0; c < 3; ++c) {
                h = hash64(h);
                t.offset[k][c] = static_cast<double>(h >> 44) / 4096.0;
            }
        }
    }
    return t;
}

double basis_value(const Octaves& t, int i, double x, double y, double z, int dims)
{
    const auto& n = t.period[i];
    if (t.basis == Basis::worley) {
        double f1 = dims == 3 ? worley3_f1(t.worley_seed + i, x, y, z, n[0], n[1], n[2])
                              : worley2_f1(t.worley_seed + i, x, y, n[0], n[1]);
        return 1.0 - 2.0 * std::min(f1, 1.0);
    }
    if (is_periodic(t))
        return dims == 3 ? perlin3_periodic(t.perm, x, y, z, n[0], n[1], n[2])
                         : perlin2_periodic(t.perm, x, y, n[0], n[1]);
    return dims == 3 ? perlin3(t.perm, x, y, z) : perlin2(t.perm, x, y);
}

namespace {

// n_i: octave i's basis at P·freq_i + offset_i.
inline double octave(const Octaves& t, int i, double x, double y, double z, int dims)
{
    const auto& o = t.offset[i];
    const auto& f = t.freq[i];
    return basis_value(t, i, x * f[0] + o[0], y * f[1] + o[1], z * f[2] + o[2], dims);
}

// Calls body(n) with n(i) = octave i's value at (x, y, z). The common case (Perlin basis,
// not periodic) gets a lambda that inlines the noise, so the octave loop carries no
// per-octave branch or call; every other case goes through basis_value. Both compute the
// same operations in the same order, so results are bit-identical.
template <typename Body>
inline double with_octaves(const Octaves& t, double x, double y, double z, int dims, Body&& body)
{
    if (t.basis == Basis::perlin && !is_periodic(t)) {
        if (dims == 3)
            return body([&](int i) {
                const auto& o = t.offset[i];
                const auto& f = t.freq[i];
                return detail::perlin3(t.perm, x * f[0] + o[0], y * f[1] + o[1], z * f[2] + o[2]);
            });
        return body([&](int i) {
            const auto& o = t.offset[i];
            const auto& f = t.freq[i];
            return detail::perlin2(t.perm, x * f[0] + o[0], y * f[1] + o[1]);
        });
    }
    return body([&](int i) { return octave(t, i, x, y, z, dims); });
}

}  // namespace

namespace {

// The fractal sums over octave values n(i) (the reference's operation order). One copy
// serves the scalar functions below (n evaluates the noise) and fractal_of_values (n
// reads values a batch already computed).
template <typename N>
double fbm_sum(const Octaves& t, N&& n)
{
    if (t.count == 0 || !(t.norm > 0))
        return 0.0;
    double sum = 0;
    for (int i = 0; i < t.count; ++i)
        sum += t.weight[i] * n(i);
    return sum / t.norm;
}

// fBm of |n(i)|: the same loop, the same operations.
template <typename N>
double turbulence_sum(const Octaves& t, N&& n)
{
    return fbm_sum(t, [&](int i) { return std::fabs(n(i)); });
}

template <typename N>
double multifractal_sum(const Octaves& t, N&& n)
{
    double v = 1.0;
    for (int i = 0; i < t.count; ++i)
        v *= t.offset_param + t.weight[i] * n(i);
    return v;
}

template <typename N>
double hetero_terrain_sum(const Octaves& t, N&& n)
{
    if (t.count == 0)
        return 0.0;
    double v = (t.offset_param + n(0)) * t.fade[0];
    for (int i = 1; i < t.count; ++i)
        v += (n(i) + t.offset_param) * t.weight[i] * v;
    return v;
}

template <typename N>
double hybrid_multifractal_sum(const Octaves& t, N&& n)
{
    if (t.count == 0)
        return 0.0;
    double r = (n(0) + t.offset_param) * t.weight[0];
    double weight = r;
    for (int i = 1; i < t.count; ++i) {
        weight = std::min(weight, 1.0);
        double s = (n(i) + t.offset_param) * t.weight[i];
        r += weight * s;
        weight *= s;
    }
    return r;
}

template <typename N>
double ridged_multifractal_sum(const Octaves& t, N&& n)
{
    if (t.count == 0)
        return 0.0;
    double s = t.offset_param - std::fabs(n(0));
    s *= s;
    double r = s * t.weight[0];
    for (int i = 1; i < t.count; ++i) {
        double weight = std::clamp(s * t.gain, 0.0, 1.0);
        s = t.offset_param - std::fabs(n(i));
        s = s * s * weight;
        r += s * t.weight[i];
    }
    return r;
}

}  // namespace

double fbm(const Octaves& t, double x, double y, double z, int dims)
{
    if (t.count == 0 || !(t.norm > 0))
        return 0.0;
    return with_octaves(t, x, y, z, dims, [&](auto&& n) { return fbm_sum(t, n); });
}

double turbulence(const Octaves& t, double x, double y, double z, int dims)
{
    if (t.count == 0 || !(t.norm > 0))
        return 0.0;
    return with_octaves(t, x, y, z, dims, [&](auto&& n) { return turbulence_sum(t, n); });
}

double multifractal(const Octaves& t, double x, double y, double z, int dims)
{
    return with_octaves(t, x, y, z, dims, [&](auto&& n) { return multifractal_sum(t, n); });
}

double hetero_terrain(const Octaves& t, double x, double y, double z, int dims)
{
    if (t.count == 0)
        return 0.0;
    return with_octaves(t, x, y, z, dims, [&](auto&& n) { return hetero_terrain_sum(t, n); });
}

double hybrid_multifractal(const Octaves& t, double x, double y, double z, int dims)
{
    if (t.count == 0)
        return 0.0;
    return with_octaves(t, x, y, z, dims, [&](auto&& n) { return hybrid_multifractal_sum(t, n); });
}

double ridged_multifractal(const Octaves& t, double x, double y, double z, int dims)
{
    if (t.count == 0)
        return 0.0;
    return with_octaves(t, x, y, z, dims, [&](auto&& n) { return ridged_multifractal_sum(t, n); });
}

double fractal_of_values(FunctionKind kind, const Octaves& t, const double* v, size_t stride)
{
    auto n = [&](int i) { return v[static_cast<size_t>(i) * stride]; };
    switch (kind) {
        case FunctionKind::fbm:
            return fbm_sum(t, n);
        case FunctionKind::turbulence:
            return turbulence_sum(t, n);
        case FunctionKind::multifractal:
            return multifractal_sum(t, n);
        case FunctionKind::hetero_terrain:
            return hetero_terrain_sum(t, n);
        case FunctionKind::hybrid_multifractal:
            return hybrid_multifractal_sum(t, n);
        case FunctionKind::ridged_multifractal:
            return ridged_multifractal_sum(t, n);
        default:
            return 0.0;
    }
}

std::array<double, 2> fractal_range(FunctionKind kind, const Octaves& t)
{
    const double b = kNoiseBound, off = t.offset_param;
    switch (kind) {
        case FunctionKind::perlin:
        case FunctionKind::fbm:
            return {-b, b};
        case FunctionKind::turbulence:
            return {0.0, b};
        case FunctionKind::multifractal: {
            double lo = 1, hi = 1;
            for (int i = 0; i < t.count; ++i) {
                double a = off - b * t.weight[i], c = off + b * t.weight[i];
                double cands[4] = {lo * a, lo * c, hi * a, hi * c};
                lo = *std::min_element(cands, cands + 4);
                hi = *std::max_element(cands, cands + 4);
            }
            return {lo, hi};
        }
        case FunctionKind::hetero_terrain: {
            double m = std::fabs(off) + b;
            double hi = m;
            for (int i = 1; i < t.count; ++i)
                hi *= 1 + m * t.weight[i];
            return {-hi, hi};
        }
        case FunctionKind::hybrid_multifractal: {
            double m = std::fabs(off) + b;
            double hi = m * (t.count > 0 ? t.weight[0] : 0);
            for (int i = 1; i < t.count; ++i)
                hi += m * t.weight[i] * std::max(1.0, m);
            return {-hi, hi};
        }
        case FunctionKind::ridged_multifractal: {
            // s = (offset − |n|)² with |n| ∈ [0, b]; the weights after octave 0 are ≤ 1.
            double m = std::max(off * off, (off - b) * (off - b));
            double hi = 0;
            for (int i = 0; i < t.count; ++i)
                hi += m * t.weight[i];
            return {0.0, hi};
        }
        case FunctionKind::worley_f1:
            return {0.0, 1.75};
        case FunctionKind::worley_f2:
            return {0.0, 2.25};
        case FunctionKind::worley_f2_f1:
            return {0.0, 2.25};
        default:
            return {0.0, 1.0};
    }
}

double eval_fractal(FunctionKind kind, const Octaves& t, double x, double y, double z, int dims)
{
    switch (kind) {
        case FunctionKind::perlin: {
            if (t.count == 0)
                return 0.0;
            const auto& f = t.freq[0];
            const auto& c = t.period[0];
            double n =
                is_periodic(t)
                    ? (dims == 3 ? perlin3_periodic(t.perm, x * f[0], y * f[1], z * f[2], c[0], c[1], c[2])
                                 : perlin2_periodic(t.perm, x * f[0], y * f[1], c[0], c[1]))
                    : (dims == 3 ? perlin3(t.perm, x * f[0], y * f[1], z * f[2]) : perlin2(t.perm, x * f[0], y * f[1]));
            return t.fade[0] * n;
        }
        case FunctionKind::fbm:
            return fbm(t, x, y, z, dims);
        case FunctionKind::turbulence:
            return turbulence(t, x, y, z, dims);
        case FunctionKind::multifractal:
            return multifractal(t, x, y, z, dims);
        case FunctionKind::hetero_terrain:
            return hetero_terrain(t, x, y, z, dims);
        case FunctionKind::hybrid_multifractal:
            return hybrid_multifractal(t, x, y, z, dims);
        case FunctionKind::ridged_multifractal:
            return ridged_multifractal(t, x, y, z, dims);
        case FunctionKind::worley_f1:
        case FunctionKind::worley_f2:
        case FunctionKind::worley_f2_f1: {
            if (t.count == 0)
                return 0.0;
            const auto& f = t.freq[0];
            const auto& c = t.period[0];
            Worley w = dims == 3 ? worley3(t.worley_seed, x * f[0], y * f[1], z * f[2], c[0], c[1], c[2])
                                 : worley2(t.worley_seed, x * f[0], y * f[1], c[0], c[1]);
            double v = kind == FunctionKind::worley_f1 ? w.f1 : kind == FunctionKind::worley_f2 ? w.f2 : w.f2 - w.f1;
            return t.fade[0] * v;
        }
        default:
            return 0.0;
    }
}

}  // namespace procbake
