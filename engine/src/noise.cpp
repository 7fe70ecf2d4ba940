#include "engine/noise.h"

#include <algorithm>

#include "noise_impl.h"
#include "worley_search.h"

#include <cmath>
#include <limits>

namespace procbake {

namespace {

using detail::fade;
using detail::grad;
using detail::lerp;

// The permutation published with K. Perlin's reference implementation of improved
// noise (2002). It is data that must match the reference exactly for seed 0.
constexpr uint16_t kPerlinPermutation[256] = {
    151, 160, 137, 91,  90,  15,  131, 13,  201, 95,  96,  53,  194, 233, 7,   225, 140, 36,  103, 30,  69,  142,
    8,   99,  37,  240, 21,  10,  23,  190, 6,   148, 247, 120, 234, 75,  0,   26,  197, 62,  94,  252, 219, 203,
    117, 35,  11,  32,  57,  177, 33,  88,  237, 149, 56,  87,  174, 20,  125, 136, 171, 168, 68,  175, 74,  165,
    71,  134, 139, 48,  27,  166, 77,  146, 158, 231, 83,  111, 229, 122, 60,  211, 133, 230, 220, 105, 92,  41,
    55,  46,  245, 40,  244, 102, 143, 54,  65,  25,  63,  161, 1,   216, 80,  73,  209, 76,  132, 187, 208, 89,
    18,  169, 200, 196, 135, 130, 116, 188, 159, 86,  164, 100, 109, 198, 173, 186, 3,   64,  52,  217, 226, 250,
    124, 123, 5,   202, 38,  147, 118, 126, 255, 82,  85,  212, 207, 206, 59,  227, 47,  16,  58,  17,  182, 189,
    28,  42,  223, 183, 170, 213, 119, 248, 152, 2,   44,  154, 163, 70,  221, 153, 101, 155, 167, 43,  172, 9,
    129, 22,  39,  253, 19,  98,  108, 110, 79,  113, 224, 232, 178, 185, 112, 104, 218, 246, 97,  228, 251, 34,
    242, 193, 238, 210, 144, 12,  191, 179, 162, 241, 81,  51,  145, 235, 249, 14,  239, 107, 49,  192, 214, 31,
    181, 199, 106, 157, 184, 84,  204, 176, 115, 121, 50,  45,  127, 4,   150, 254, 138, 236, 205, 93,  222, 114,
    67,  29,  24,  72,  243, 141, 128, 195, 78,  66,  215, 61,  156, 180};

NoisePerm build_reference()
{
    NoisePerm perm{};
    for (int i = 0; i < 256; ++i)
        perm.p[i] = perm.p[i + 256] = kPerlinPermutation[i];
    return perm;
}

}  // namespace

int64_t lattice_floor_huge(double f)
{
    // Every hash uses only the low bits, and 2^32 divides 2^64, so reducing mod 2^32
    // is consistent.
    return static_cast<int64_t>(std::fmod(f, 4294967296.0));
}

const NoisePerm& perlin_reference_perm()
{
    static const NoisePerm perm = build_reference();
    return perm;
}

uint64_t hash64(uint64_t x)
{
    // splitmix64 finaliser (S. Vigna, public domain description of the algorithm).
    x += 0x9e3779b97f4a7c15ull;
    x = (x ^ (x >> 30)) * 0xbf58476d1ce4e5b9ull;
    x = (x ^ (x >> 27)) * 0x94d049bb133111ebull;
    return x ^ (x >> 31);
}

uint64_t hash_combine(uint64_t h, uint64_t v)
{
    return hash64(h ^ (v + 0x632be59bd9b4e019ull + (h << 6) + (h >> 2)));
}

NoisePerm make_perm(uint64_t seed)
{
    if (seed == 0)
        return perlin_reference_perm();
    uint16_t p[256];
    for (int i = 0; i < 256; ++i)
        p[i] = static_cast<uint16_t>(i);
    uint64_t state = hash64(seed);
    for (int i = 255; i > 0; --i) {
        state = hash64(state);
        int j = static_cast<int>(state % static_cast<uint64_t>(i + 1));
        uint16_t t = p[i];
        p[i] = p[j];
        p[j] = t;
    }
    NoisePerm perm{};
    for (int i = 0; i < 256; ++i)
        perm.p[i] = perm.p[i + 256] = p[i];
    return perm;
}

double perlin3(const NoisePerm& perm, double x, double y, double z)
{
    return detail::perlin3(perm, x, y, z);
}

double perlin2(const NoisePerm& perm, double x, double y)
{
    return detail::perlin2(perm, x, y);
}

namespace {

// Lattice index pair of one axis of periodic noise: (c mod P) & 255 and
// ((c mod P) + 1 mod P) & 255; P ≤ 0 leaves the axis aperiodic (c & 255, (c + 1) & 255,
// which is what Perlin's reference does with its doubled table).
inline void periodic_cells(double x, int64_t period, int* c0, int* c1)
{
    int64_t c = lattice_floor(x);
    if (period <= 0) {
        *c0 = static_cast<int>(c & 255);
        *c1 = static_cast<int>((c + 1) & 255);
        return;
    }
    int64_t r = detail::positive_mod(c, period);
    *c0 = static_cast<int>(r & 255);
    *c1 = static_cast<int>((r + 1 == period ? 0 : r + 1) & 255);
}

}  // namespace

double perlin3_periodic(const NoisePerm& perm, double x, double y, double z, int64_t px, int64_t py, int64_t pz)
{
    const uint16_t* p = perm.p;
    int X0, X1, Y0, Y1, Z0, Z1;
    periodic_cells(x, px, &X0, &X1);
    periodic_cells(y, py, &Y0, &Y1);
    periodic_cells(z, pz, &Z0, &Z1);
    x -= fast_floor(x);
    y -= fast_floor(y);
    z -= fast_floor(z);
    double u = fade(x), v = fade(y), w = fade(z);
    auto h = [&](int X, int Y, int Z) { return p[p[p[X] + Y] + Z]; };
    return lerp(w,
                lerp(v, lerp(u, grad(h(X0, Y0, Z0), x, y, z), grad(h(X1, Y0, Z0), x - 1, y, z)),
                     lerp(u, grad(h(X0, Y1, Z0), x, y - 1, z), grad(h(X1, Y1, Z0), x - 1, y - 1, z))),
                lerp(v, lerp(u, grad(h(X0, Y0, Z1), x, y, z - 1), grad(h(X1, Y0, Z1), x - 1, y, z - 1)),
                     lerp(u, grad(h(X0, Y1, Z1), x, y - 1, z - 1), grad(h(X1, Y1, Z1), x - 1, y - 1, z - 1))));
}

double perlin2_periodic(const NoisePerm& perm, double x, double y, int64_t px, int64_t py)
{
    const uint16_t* p = perm.p;
    int X0, X1, Y0, Y1;
    periodic_cells(x, px, &X0, &X1);
    periodic_cells(y, py, &Y0, &Y1);
    x -= fast_floor(x);
    y -= fast_floor(y);
    double u = fade(x), v = fade(y);
    auto h = [&](int X, int Y) { return p[p[p[X] + Y]]; };
    return lerp(v, lerp(u, grad(h(X0, Y0), x, y, 0.0), grad(h(X1, Y0), x - 1, y, 0.0)),
                lerp(u, grad(h(X0, Y1), x, y - 1, 0.0), grad(h(X1, Y1), x - 1, y - 1, 0.0)));
}

std::array<double, 2> worley_point2(uint64_t seed, int64_t cx, int64_t cy)
{
    uint64_t h = worley::cell_hash(worley::seed_hash(seed), cx, cy, 0);
    return {static_cast<double>(cx) + hash_to_unit(h), static_cast<double>(cy) + hash_to_unit(hash64(h))};
}

std::vector<std::array<int, 3>> worley_cell_order(int dims)
{
    std::vector<std::array<int, 3>> d;
    for (int z = (dims == 3 ? -2 : 0); z <= (dims == 3 ? 2 : 0); ++z)
        for (int y = -2; y <= 2; ++y)
            for (int x = -2; x <= 2; ++x)
                d.push_back({x, y, z});
    auto key = [](const std::array<int, 3>& c) {
        int far = 0, nonzero = 0;
        for (int v : c) {
            int a = v < 0 ? -v : v;
            far += a > 1 ? (a - 1) * (a - 1) : 0;
            nonzero += a != 0;
        }
        return far * 8 + nonzero;
    };
    std::stable_sort(d.begin(), d.end(), [&](const auto& a, const auto& b) { return key(a) < key(b); });
    return d;
}

std::array<uint64_t, 3> worley_cell_bits(uint64_t seed, int64_t cx, int64_t cy, int64_t cz)
{
    uint64_t h = worley::cell_hash(worley::seed_hash(seed), cx, cy, cz);
    uint64_t h2 = hash64(h);
    return {h >> 11, h2 >> 11, hash64(h2) >> 11};
}

std::array<double, 3> worley_point3(uint64_t seed, int64_t cx, int64_t cy, int64_t cz)
{
    uint64_t h = worley::cell_hash(worley::seed_hash(seed), cx, cy, cz);
    uint64_t h2 = hash64(h);
    return {static_cast<double>(cx) + hash_to_unit(h), static_cast<double>(cy) + hash_to_unit(h2),
            static_cast<double>(cz) + hash_to_unit(hash64(h2))};
}

Worley worley2(uint64_t seed, double x, double y, int64_t px, int64_t py)
{
    worley::DirectCells<2> cells(seed, px, py, 0);
    return worley::worley_search<2, true>(cells, x, y, 0.0);
}

Worley worley3(uint64_t seed, double x, double y, double z, int64_t px, int64_t py, int64_t pz)
{
    worley::DirectCells<3> cells(seed, px, py, pz);
    return worley::worley_search<3, true>(cells, x, y, z);
}

double worley2_f1(uint64_t seed, double x, double y, int64_t px, int64_t py)
{
    worley::DirectCells<2> cells(seed, px, py, 0);
    return worley::worley_search<2, false>(cells, x, y, 0.0).f1;
}

double worley3_f1(uint64_t seed, double x, double y, double z, int64_t px, int64_t py, int64_t pz)
{
    worley::DirectCells<3> cells(seed, px, py, pz);
    return worley::worley_search<3, false>(cells, x, y, z).f1;
}

}  // namespace procbake
