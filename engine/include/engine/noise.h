#pragma once
/// Noise bases (paper §3, SPEC §3). Rules shared by every function here:
///  - Domain: any finite double. The lattice cell is computed in double and reduced
///    exactly to an integer (int64, or an exact fmod for |x| ≥ 2^62), never by a
///    narrowing cast, so |P| = 1e12 is still finite, continuous and in range.
///  - Deterministic: the same (perm, point) gives the same bits on every thread and run.
///  - Perlin noise is 0 at every lattice point (integer coordinates).
#include <array>
#include <vector>
#include <cmath>
#include <cstdint>

namespace procbake {

/// Permutation table of improved noise, doubled to 512 entries.
struct NoisePerm {
    uint16_t p[512];
};

/// Ken Perlin's published permutation (seed 0).
const NoisePerm& perlin_reference_perm();
/// Seed 0 → Perlin's table; any other seed → a Fisher–Yates shuffle of 0…255 driven
/// by splitmix64(seed). Every seed gives a valid permutation.
NoisePerm make_perm(uint64_t seed);

/// Improved gradient noise, 3-D (K. Perlin, "Improving Noise", SIGGRAPH 2002): fade
/// 6t⁵−15t⁴+10t³, 12 edge gradients (16 hashed). With perlin_reference_perm() it equals
/// Perlin's reference implementation bit for bit in double (for |x|,|y|,|z| < 2^31,
/// where the reference's int cast is defined). Range: [−1.0363, 1.0363] (measured max
/// |n| ≈ 1.036 over 10⁷ points; analytic bound < 1.04).
double perlin3(const NoisePerm& perm, double x, double y, double z);
/// 2-D improved noise: exactly perlin3(x, y, 0), computed with 4 corners. Range [−1, 1].
double perlin2(const NoisePerm& perm, double x, double y);

/// Periodic (tileable) improved noise: lattice coordinates are reduced modulo the
/// integer period of their axis before hashing, so n(x + px, y) = n(x, y) for every x.
/// A period ≤ 0 leaves its axis aperiodic: that axis then hashes exactly as perlin3
/// does (perlin3_periodic(…, 0, 0, 0) equals perlin3 bit for bit). Range as perlin3/2.
double perlin3_periodic(const NoisePerm& perm, double x, double y, double z, int64_t px, int64_t py, int64_t pz);
double perlin2_periodic(const NoisePerm& perm, double x, double y, int64_t px, int64_t py);

/// Worley cellular noise (S. Worley, "A Cellular Texture Basis Function", SIGGRAPH 96):
/// one feature point per unit cell, placed by a 64-bit hash of the cell and the seed;
/// F1/F2 are the Euclidean distances to the nearest and second-nearest points (exact:
/// the search covers every cell that can hold them). Ranges: 2-D F1 ∈ [0, 1.415],
/// F2 ∈ [0, 2.0]; 3-D F1 ∈ [0, 1.74], F2 ∈ [0, 2.2]; F2 − F1 ≥ 0. Continuous.
/// Periods per axis, in cells: ≤ 0 leaves the axis aperiodic; otherwise cells on that
/// axis are taken modulo the period before hashing (F(x + px, y) = F(x, y)).
struct Worley {
    double f1;
    double f2;
};
Worley worley2(uint64_t seed, double x, double y, int64_t px = 0, int64_t py = 0);
/// The feature point of 2-D cell (cx, cy), in [cx, cx+1)×[cy, cy+1) (cells already wrapped).
std::array<double, 2> worley_point2(uint64_t seed, int64_t cx, int64_t cy);
Worley worley3(uint64_t seed, double x, double y, double z, int64_t px = 0, int64_t py = 0, int64_t pz = 0);
/// The feature point of 3-D cell (cx, cy, cz), in [cx, cx+1)×[cy, cy+1)×[cz, cz+1).
std::array<double, 3> worley_point3(uint64_t seed, int64_t cx, int64_t cy, int64_t cz);
/// The raw hash bits of cell (cx, cy, cz)'s feature point: coordinate k of the point is
/// c_k + bits[k]·2^-53, bits[k] < 2^53 (the 2-D point uses bits 0 and 1 of cz = 0). For
/// re-implementations that read the points as exact data (the POV scene, server/job/pov.h).
std::array<uint64_t, 3> worley_cell_bits(uint64_t seed, int64_t cx, int64_t cy, int64_t cz);
/// The cells of the 5×5 (dims 2) or 5×5×5 (dims 3) neighbourhood, as offsets (z = 0 in
/// 2-D), in the order the Worley search visits them: by the lower bound Σ max(|d| − 1, 0)²
/// of their gap, then by the number of non-zero offsets. Re-implementations of the search
/// (the POV-Ray scene) take this order to reproduce the engine's minimum bit for bit.
std::vector<std::array<int, 3>> worley_cell_order(int dims);
/// worley2(…).f1 and worley3(…).f1, bit for bit, searching fewer cells (F2 not needed).
double worley2_f1(uint64_t seed, double x, double y, int64_t px = 0, int64_t py = 0);
double worley3_f1(uint64_t seed, double x, double y, double z, int64_t px = 0, int64_t py = 0, int64_t pz = 0);

/// 64-bit mixing hash (splitmix64 finaliser, S. Vigna). Bijective on uint64.
uint64_t hash64(uint64_t x);
/// Hash of several integers, order-dependent.
uint64_t hash_combine(uint64_t h, uint64_t v);
/// A double in [0, 1) from the top 53 bits of h.
inline double hash_to_unit(uint64_t h)
{
    return static_cast<double>(h >> 11) * (1.0 / 9007199254740992.0);
}

/// std::floor(x) bit for bit (signed zero included) without a libm call: the x86-64
/// baseline has no rounding instruction, and floor is on every noise evaluation's path.
inline double fast_floor(double x)
{
    if (!(x > -4503599627370496.0 && x < 4503599627370496.0))  // |x| ≥ 2^52 is integral (or NaN)
        return x;
    double t = static_cast<double>(static_cast<int64_t>(x));
    t = t > x ? t - 1.0 : t;
    return t == 0.0 ? std::copysign(0.0, x) : t;  // floor(−0.0) is −0.0
}

/// lattice_floor for |floor(x)| ≥ 2^62 (out of line: never on a hot path).
int64_t lattice_floor_huge(double f);

/// floor(x) as an exact integer for |x| < 2^62; beyond that floor(x) mod 2^32, which
/// keeps every lattice hash (they only use the low bits) consistent. x must be finite.
/// Inline: it is on every sample's path (texture corners, LUT look-ups).
inline int64_t lattice_floor(double x)
{
    double f = fast_floor(x);
    // No double → int64 cast beyond 2^63 (undefined behaviour).
    if (std::fabs(f) < 4611686018427387904.0)  // 2^62
        return static_cast<int64_t>(f);
    return lattice_floor_huge(f);
}

}  // namespace procbake
