#pragma once
// Inline kernels of improved noise (K. Perlin, "Improving Noise", SIGGRAPH 2002), shared
// by noise.cpp (the public functions) and fractal.cpp (fBm loops that inline them).
// Internal: not part of the engine's contract; noise.h states the rules. Every function
// here computes exactly what the reference computes, in its operation order.
#include <cmath>
#include <cstdint>

#include "engine/noise.h"

namespace procbake::detail {

// a mod m in [0, m), m > 0.
inline int64_t positive_mod(int64_t a, int64_t m)
{
    int64_t r = a % m;
    return r < 0 ? r + m : r;
}

// Quintic fade 6t^5 - 15t^4 + 10t^3, in the reference's operation order.
inline double fade(double t)
{
    return t * t * t * (t * (t * 6 - 15) + 10);
}
inline double lerp(double t, double a, double b)
{
    return a + t * (b - a);
}

// The reference's gradient selection: one of 12 cube-edge gradients (16 hashed).
// Used once, to build kGrad; the hot path must not branch on a random hash.
constexpr double reference_grad(int h, double x, double y, double z)
{
    double u = h < 8 ? x : y;
    double v = h < 4 ? y : (h == 12 || h == 14 ? x : z);
    return ((h & 1) == 0 ? u : -u) + ((h & 2) == 0 ? v : -v);
}

struct GradTable {
    double g[16][3];
};

constexpr GradTable make_grad_table()
{
    GradTable t{};
    for (int h = 0; h < 16; ++h) {
        t.g[h][0] = reference_grad(h, 1, 0, 0);
        t.g[h][1] = reference_grad(h, 0, 1, 0);
        t.g[h][2] = reference_grad(h, 0, 0, 1);
    }
    return t;
}

inline constexpr GradTable kGrad = make_grad_table();

// Gradient dot (x, y, z), branch-free. Bit-identical to the reference: each gradient has
// exactly two non-zero components ±1, so the sum is (±a ± b) plus a signed zero, and the
// fractions are never −0, so the zero term cannot change any bit.
inline double grad(int hash, double x, double y, double z)
{
    const double* g = kGrad.g[hash & 15];
    return g[0] * x + g[1] * y + g[2] * z;
}

// Splits x into lattice index (low 8 bits) and fraction in [0, 1].
inline void split(double x, int* cell, double* frac)
{
    double f = fast_floor(x);
    // |f| < 2^62 covers every coordinate whose fraction still means anything; beyond,
    // lattice_floor reduces exactly.
    *cell = std::fabs(f) < 4611686018427387904.0 ? static_cast<int>(static_cast<int64_t>(f) & 255)
                                                 : static_cast<int>(lattice_floor(x) & 255);
    *frac = x - f;
}

inline double perlin3(const NoisePerm& perm, double x, double y, double z)
{
    const uint16_t* p = perm.p;
    int X, Y, Z;
    split(x, &X, &x);
    split(y, &Y, &y);
    split(z, &Z, &z);
    double u = fade(x), v = fade(y), w = fade(z);
    int A = p[X] + Y, AA = p[A] + Z, AB = p[A + 1] + Z;
    int B = p[X + 1] + Y, BA = p[B] + Z, BB = p[B + 1] + Z;
    return lerp(w,
                lerp(v, lerp(u, grad(p[AA], x, y, z), grad(p[BA], x - 1, y, z)),
                     lerp(u, grad(p[AB], x, y - 1, z), grad(p[BB], x - 1, y - 1, z))),
                lerp(v, lerp(u, grad(p[AA + 1], x, y, z - 1), grad(p[BA + 1], x - 1, y, z - 1)),
                     lerp(u, grad(p[AB + 1], x, y - 1, z - 1), grad(p[BB + 1], x - 1, y - 1, z - 1))));
}

inline double perlin2(const NoisePerm& perm, double x, double y)
{
    // perlin3 at z = 0: Z = 0, w = fade(0) = 0 and lerp(0, a, b) = a + 0·(b − a) = a
    // exactly (b − a is finite), so only the z = 0 face of the cell is needed.
    const uint16_t* p = perm.p;
    int X, Y;
    split(x, &X, &x);
    split(y, &Y, &y);
    double u = fade(x), v = fade(y);
    int A = p[X] + Y, AA = p[A], AB = p[A + 1];
    int B = p[X + 1] + Y, BA = p[B], BB = p[B + 1];
    return lerp(v, lerp(u, grad(p[AA], x, y, 0.0), grad(p[BA], x - 1, y, 0.0)),
                lerp(u, grad(p[AB], x, y - 1, 0.0), grad(p[BB], x - 1, y - 1, 0.0)));
}

}  // namespace procbake::detail
