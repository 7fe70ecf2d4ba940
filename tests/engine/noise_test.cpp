// Noise bases: reference agreement, lattice zeros, ranges, continuity, large
// coordinates, periodicity, Worley exactness. Perlin's reference values themselves are
// checked from outside the code by tests/e2e/perlin_reference_test.py.
#include <catch2/catch.hpp>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <limits>
#include <random>

#include "engine/noise.h"

using namespace procbake;

namespace {

bool same_bits(double a, double b)
{
    return std::memcmp(&a, &b, sizeof a) == 0;
}

}  // namespace

TEST_CASE("perlin permutation tables are permutations of 0..255", "[noise]")
{
    for (uint64_t seed : {0ull, 1ull, 7ull, 123456789ull}) {
        NoisePerm p = make_perm(seed);
        bool seen[256] = {};
        for (int i = 0; i < 256; ++i) {
            REQUIRE(p.p[i] < 256);
            REQUIRE_FALSE(seen[p.p[i]]);
            seen[p.p[i]] = true;
            REQUIRE(p.p[i + 256] == p.p[i]);
        }
    }
    // Perlin's table starts 151, 160, 137, 91 and ends 156, 180 (published table).
    const NoisePerm& r = perlin_reference_perm();
    CHECK(r.p[0] == 151);
    CHECK(r.p[1] == 160);
    CHECK(r.p[254] == 156);
    CHECK(r.p[255] == 180);
    CHECK(std::memcmp(make_perm(1).p, r.p, sizeof r.p) != 0);
}

TEST_CASE("gradient noise is zero at every lattice point", "[noise]")
{
    const NoisePerm& p = perlin_reference_perm();
    for (int x = -20; x <= 20; x += 3)
        for (int y = -20; y <= 20; y += 5)
            for (int z = -6; z <= 6; z += 2) {
                CHECK(perlin3(p, x, y, z) == 0.0);
                CHECK(perlin2(p, x, y) == 0.0);
            }
    CHECK(perlin3(p, 1e9, -3e9, 4e12) == 0.0);
}

TEST_CASE("perlin2 is exactly perlin3 at z = 0", "[noise]")
{
    std::mt19937_64 rng(42);
    std::uniform_real_distribution<double> d(-300, 300);
    for (uint64_t seed : {0ull, 5ull}) {
        NoisePerm p = make_perm(seed);
        for (int i = 0; i < 100000; ++i) {
            double x = d(rng), y = d(rng);
            REQUIRE(same_bits(perlin2(p, x, y), perlin3(p, x, y, 0.0)));
        }
    }
}

TEST_CASE("perlin noise stays in its documented range over 10^6 points", "[noise][range]")
{
    std::mt19937_64 rng(1);
    std::uniform_real_distribution<double> d(-1000, 1000);
    const NoisePerm& p = perlin_reference_perm();
    double lo3 = 0, hi3 = 0, lo2 = 0, hi2 = 0;
    for (int i = 0; i < 1000000; ++i) {
        double v3 = perlin3(p, d(rng), d(rng), d(rng));
        double v2 = perlin2(p, d(rng), d(rng));
        lo3 = std::min(lo3, v3);
        hi3 = std::max(hi3, v3);
        lo2 = std::min(lo2, v2);
        hi2 = std::max(hi2, v2);
    }
    CHECK(lo3 >= -1.0363);
    CHECK(hi3 <= 1.0363);
    CHECK(lo2 >= -1.0);
    CHECK(hi2 <= 1.0);
    // The range is used, not collapsed (a broken gradient table would shrink it).
    CHECK(hi3 > 0.8);
    CHECK(lo3 < -0.8);
}

TEST_CASE("perlin noise is continuous, across lattice borders too", "[noise][continuity]")
{
    const NoisePerm& p = perlin_reference_perm();
    // |∇n| ≤ about 2.5 for improved noise, so a step of h changes n by < 2.5h.
    const double h = 1e-7;
    std::mt19937_64 rng(3);
    std::uniform_real_distribution<double> d(-50, 50);
    for (int i = 0; i < 20000; ++i) {
        double x = d(rng), y = d(rng), z = d(rng);
        CHECK(std::fabs(perlin3(p, x + h, y, z) - perlin3(p, x, y, z)) < 3 * h);
    }
    for (int k = -5; k <= 5; ++k) {
        double x = k;  // exactly on a lattice plane
        CHECK(std::fabs(perlin3(p, std::nextafter(x, -1e9), 0.3, 0.7) - perlin3(p, x, 0.3, 0.7)) < 1e-12);
        CHECK(std::fabs(perlin2(p, std::nextafter(x, -1e9), 0.3) - perlin2(p, x, 0.3)) < 1e-12);
    }
}

TEST_CASE("noise at huge and negative coordinates is finite, in range, continuous", "[noise][stability]")
{
    const NoisePerm& p = perlin_reference_perm();
    for (double base : {1e3, 1e6, 1e9, -1e9, 1e12, -1e12, 1e15, 1e18, 1e300}) {
        for (double f : {0.25, 0.5, 0.75}) {
            double x = base + f * (std::fabs(base) < 1e15 ? 1 : 0);
            double v = perlin3(p, x, 0.5 * x, 0.3);
            REQUIRE(std::isfinite(v));
            REQUIRE(std::fabs(v) <= 1.0363);
            double w = perlin2(p, x, 0.37);
            REQUIRE(std::isfinite(w));
            REQUIRE(std::fabs(w) <= 1.0);
        }
        int64_t c = lattice_floor(base);
        (void)c;
    }
    // At 1e9 the fraction still has ~1e-7 resolution: neighbouring samples agree.
    double x = 1e9 + 0.25;
    double step = 1.0 / 1024;
    for (int i = 0; i < 100; ++i) {
        double a = perlin2(p, x + i * step, 0.6), b = perlin2(p, x + (i + 1) * step, 0.6);
        CHECK(std::fabs(a - b) < 3 * step);
    }
    CHECK(lattice_floor(-0.5) == -1);
    CHECK(lattice_floor(3e9) == 3000000000LL);
    CHECK(lattice_floor(-1e12) == -1000000000000LL);
    CHECK((lattice_floor(1e30) & 255) == static_cast<int64_t>(std::fmod(1e30, 256.0)));
}

TEST_CASE("periodic noise tiles with its integer period", "[noise][lut]")
{
    NoisePerm p = make_perm(9);
    std::mt19937_64 rng(5);
    std::uniform_real_distribution<double> d(0, 10);
    for (int64_t period : {1, 3, 8, 300}) {
        for (int i = 0; i < 2000; ++i) {
            double x = d(rng), y = d(rng), z = d(rng);
            double a = perlin3_periodic(p, x, y, z, period, period, period);
            double b = perlin3_periodic(p, x + period, y - period, z + 2 * period, period, period, period);
            REQUIRE(std::fabs(a - b) < 1e-9);
            double c = perlin2_periodic(p, x, y, period, period);
            double e = perlin2_periodic(p, x - 3 * period, y + period, period, period);
            REQUIRE(std::fabs(c - e) < 1e-9);
        }
    }
    // With a period of 256 cells the periodic noise is the plain noise.
    for (int i = 0; i < 1000; ++i) {
        double x = d(rng), y = d(rng), z = d(rng);
        REQUIRE(same_bits(perlin3_periodic(p, x, y, z, 256, 256, 256), perlin3(p, x, y, z)));
    }
}

TEST_CASE("worley F1 and F2 equal a brute-force search", "[noise][worley]")
{
    // Brute force over a 9×9 block of cells around the query, from the documented
    // one-point-per-cell placement: the pruned search must find exactly the same F1, F2.
    std::mt19937_64 rng(8);
    std::uniform_real_distribution<double> d(-100, 100);
    for (int i = 0; i < 20000; ++i) {
        double x = d(rng), y = d(rng);
        double b1 = 1e9, b2 = 1e9;
        int64_t cx = static_cast<int64_t>(std::floor(x)), cy = static_cast<int64_t>(std::floor(y));
        for (int64_t j = cy - 4; j <= cy + 4; ++j)
            for (int64_t k = cx - 4; k <= cx + 4; ++k) {
                auto pt = worley_point2(3, k, j);
                double dd = std::hypot(pt[0] - x, pt[1] - y);
                if (dd < b1) {
                    b2 = b1;
                    b1 = dd;
                } else if (dd < b2) {
                    b2 = dd;
                }
            }
        Worley w = worley2(3, x, y);
        REQUIRE(w.f1 == Approx(b1).margin(1e-12));
        REQUIRE(w.f2 == Approx(b2).margin(1e-12));
    }
    for (int i = 0; i < 200000; ++i) {
        double x = d(rng), y = d(rng);
        Worley w = worley2(3, x, y);
        REQUIRE(w.f1 >= 0);
        REQUIRE(w.f1 <= 1.415);
        REQUIRE(w.f2 >= w.f1);
        REQUIRE(w.f2 <= 2.0);
        Worley w3 = worley3(3, x, y, 0.5 * x);
        REQUIRE(w3.f1 <= 1.74);
        REQUIRE(w3.f2 >= w3.f1);
        REQUIRE(w3.f2 <= 2.2);
    }
    // Continuity: F1 and F2 are 1-Lipschitz.
    for (int i = 0; i < 20000; ++i) {
        double x = d(rng), y = d(rng), h = 1e-6;
        Worley a = worley2(1, x, y), b = worley2(1, x + h, y);
        REQUIRE(std::fabs(a.f1 - b.f1) <= h * 1.0000001);
        REQUIRE(std::fabs(a.f2 - b.f2) <= h * 1.0000001);
    }
}

TEST_CASE("3-D worley equals a brute-force search; the F1-only search gives F1 bit for bit", "[noise][worley]")
{
    // The search visits near cells first and skips cells that cannot beat its bound;
    // the minimum must not depend on that: brute force over 7×7×7 cells from the
    // documented placement (worley_point3), and F1 alone (a tighter bound, so other
    // cells skipped) equal to worley3's F1 bit for bit.
    std::mt19937_64 rng(9);
    std::uniform_real_distribution<double> d(-50, 50);
    for (int i = 0; i < 4000; ++i) {
        double x = d(rng), y = d(rng), z = d(rng);
        double b1 = 1e9, b2 = 1e9;
        int64_t cx = static_cast<int64_t>(std::floor(x)), cy = static_cast<int64_t>(std::floor(y)),
                cz = static_cast<int64_t>(std::floor(z));
        for (int64_t l = cz - 3; l <= cz + 3; ++l)
            for (int64_t j = cy - 3; j <= cy + 3; ++j)
                for (int64_t k = cx - 3; k <= cx + 3; ++k) {
                    auto pt = worley_point3(5, k, j, l);
                    double dd =
                        std::sqrt((pt[0] - x) * (pt[0] - x) + (pt[1] - y) * (pt[1] - y) + (pt[2] - z) * (pt[2] - z));
                    if (dd < b1) {
                        b2 = b1;
                        b1 = dd;
                    } else if (dd < b2) {
                        b2 = dd;
                    }
                }
        Worley w = worley3(5, x, y, z);
        REQUIRE(w.f1 == Approx(b1).margin(1e-12));
        REQUIRE(w.f2 == Approx(b2).margin(1e-12));
    }
    for (int i = 0; i < 200000; ++i) {
        // Lattice-aligned and near-lattice points too, where gaps are 0 or 1 exactly.
        double x = d(rng), y = d(rng), z = d(rng);
        if (i % 4 == 1)
            x = std::floor(x);
        if (i % 4 == 2)
            y = std::nextafter(std::floor(y), -1e9);
        const int64_t period = i % 3 == 0 ? 7 : 0;
        REQUIRE(worley3_f1(5, x, y, z, period, period + 2, period) ==
                worley3(5, x, y, z, period, period + 2, period).f1);
        REQUIRE(worley2_f1(5, x, y, period, period) == worley2(5, x, y, period, period).f1);
    }
}

namespace {

// d² from the query's cell fraction to the feature point of the cell at offset (dx, dy, dz),
// in the search's own arithmetic (offset + point − fraction per axis), from the documented
// point bits (worley_cell_bits) of the wrapped cell: a full 5×5(×5) search built without
// the engine's search code, for a bit-for-bit comparison.
double brute_worley_f1(int dims, uint64_t seed, double x, double y, double z, int64_t px, int64_t py, int64_t pz)
{
    auto wrap = [](int64_t c, int64_t p) { return p > 0 ? ((c % p) + p) % p : c; };
    const double f[3] = {x - std::floor(x), y - std::floor(y), dims == 3 ? z - std::floor(z) : 0.0};
    const int64_t c[3] = {static_cast<int64_t>(std::floor(x)), static_cast<int64_t>(std::floor(y)),
                          dims == 3 ? static_cast<int64_t>(std::floor(z)) : 0};
    double best = std::numeric_limits<double>::infinity();
    for (int dz = (dims == 3 ? -2 : 0); dz <= (dims == 3 ? 2 : 0); ++dz)
        for (int dy = -2; dy <= 2; ++dy)
            for (int dx = -2; dx <= 2; ++dx) {
                auto b = worley_cell_bits(seed, wrap(c[0] + dx, px), wrap(c[1] + dy, py),
                                          dims == 3 ? wrap(c[2] + dz, pz) : 0);
                const int d[3] = {dx, dy, dz};
                double d2 = 0;
                for (int a = 0; a < dims; ++a) {
                    double q = d[a] + static_cast<double>(b[a]) * (1.0 / 9007199254740992.0) - f[a];
                    d2 += q * q;
                }
                best = std::min(best, d2);
            }
    return std::sqrt(best);
}

}  // namespace

TEST_CASE("worley F1 equals a full search bit for bit, periodic or not, at huge and negative cells", "[noise][worley]")
{
    // Guards the search's cached cell hashes (seed term, columns, wrapped spans): any
    // different hash or wrap moves a feature point and changes the bits.
    std::mt19937_64 rng(17);
    const double ranges[3] = {30.0, 1e6, 1e12};
    const int64_t periods[4] = {0, 1, 3, 7};
    for (int i = 0; i < 60000; ++i) {
        std::uniform_real_distribution<double> d(-ranges[i % 3], ranges[i % 3]);
        double x = d(rng), y = d(rng), z = d(rng);
        if (i % 5 == 1)
            x = std::floor(x);  // on a lattice line: fraction 0, gaps exactly 0 or 1
        if (i % 5 == 2)
            y = std::nextafter(std::floor(y), -2e12);
        const int64_t px = periods[i % 4], py = periods[(i / 4) % 4], pz = periods[(i / 16) % 4];
        const uint64_t seed = static_cast<uint64_t>(i % 11);
        REQUIRE(worley2_f1(seed, x, y, px, py) == brute_worley_f1(2, seed, x, y, 0, px, py, 0));
        REQUIRE(worley2(seed, x, y, px, py).f1 == brute_worley_f1(2, seed, x, y, 0, px, py, 0));
        if (i % 4 == 0)
            REQUIRE(worley3_f1(seed, x, y, z, px, py, pz) == brute_worley_f1(3, seed, x, y, z, px, py, pz));
    }
}

TEST_CASE("periodic worley tiles", "[noise][worley][lut]")
{
    std::mt19937_64 rng(2);
    std::uniform_real_distribution<double> d(0, 8);
    for (int i = 0; i < 5000; ++i) {
        double x = d(rng), y = d(rng);
        Worley a = worley2(4, x, y, 4, 4), b = worley2(4, x + 4, y - 8, 4, 4);
        REQUIRE(std::fabs(a.f1 - b.f1) < 1e-9);
        REQUIRE(std::fabs(a.f2 - b.f2) < 1e-9);
        // Per axis: 5 × 3 cells, and 3-D with z aperiodic.
        Worley c = worley2(4, x, y, 5, 3), e = worley2(4, x - 5, y + 6, 5, 3);
        REQUIRE(std::fabs(c.f1 - e.f1) < 1e-9);
        REQUIRE(std::fabs(c.f2 - e.f2) < 1e-9);
        Worley g = worley3(4, x, y, 0.3 * x, 5, 3, 0), h = worley3(4, x + 10, y - 3, 0.3 * x, 5, 3, 0);
        REQUIRE(std::fabs(g.f1 - h.f1) < 1e-9);
        REQUIRE(std::fabs(g.f2 - h.f2) < 1e-9);
    }
    // An axis with period 0 is the aperiodic search, bit for bit.
    for (int i = 0; i < 2000; ++i) {
        double x = d(rng) * 100 - 400, y = d(rng) * 100 - 400;
        REQUIRE(worley2(4, x, y, 0, 0).f1 == worley2(4, x, y).f1);
        REQUIRE(worley2(4, x, y, 0, 0).f2 == worley2(4, x, y).f2);
    }
}

TEST_CASE("periodic noise has a period per axis; period 0 leaves an axis aperiodic", "[noise][lut]")
{
    NoisePerm p = make_perm(9);
    std::mt19937_64 rng(8);
    std::uniform_real_distribution<double> d(-600, 600);
    for (int i = 0; i < 20000; ++i) {
        double x = d(rng), y = d(rng), z = d(rng);
        if (i % 7 == 1)
            x = std::floor(x);  // lattice-aligned
        // Non-square, non-power-of-two periods: 5 cells along x, 37 along y.
        REQUIRE(std::fabs(perlin2_periodic(p, x, y, 5, 37) - perlin2_periodic(p, x + 5, y - 74, 5, 37)) < 1e-9);
        REQUIRE(std::fabs(perlin3_periodic(p, x, y, z, 5, 37, 0) - perlin3_periodic(p, x - 10, y + 37, z, 5, 37, 0)) <
                1e-9);
        // Every axis aperiodic: Perlin's noise bit for bit (the reference path).
        REQUIRE(same_bits(perlin3_periodic(p, x, y, z, 0, 0, 0), perlin3(p, x, y, z)));
        REQUIRE(same_bits(perlin2_periodic(p, x, y, 0, 0), perlin2(p, x, y)));
        // An aperiodic z alone hashes as the plain noise does along z.
        REQUIRE(same_bits(perlin3_periodic(p, x, y, z, 256, 256, 0), perlin3(p, x, y, z)));
    }
    // Continuous across the wrap: the last cell's far corner is cell 0 again.
    for (int i = 0; i < 2000; ++i) {
        double y = d(rng), z = d(rng);
        REQUIRE(std::fabs(perlin2_periodic(p, 5 - 1e-9, y, 5, 37) - perlin2_periodic(p, 1e-9, y, 5, 37)) < 1e-6);
        REQUIRE(std::fabs(perlin3_periodic(p, 3.3, 37 - 1e-9, z, 5, 37, 0) -
                          perlin3_periodic(p, 3.3, 1e-9, z, 5, 37, 0)) < 1e-6);
    }
    // A period of one cell per axis is allowed: the lattice repeats every cell.
    CHECK(std::fabs(perlin2_periodic(p, 0.3, 0.7, 1, 1) - perlin2_periodic(p, 7.3, -2.3, 1, 1)) < 1e-12);
}

namespace {

// The reference's gradient selection with its branches, written from Perlin's published
// algorithm, to check the engine's branch-free table against it.
double branchy_grad(int hash, double x, double y, double z)
{
    int h = hash & 15;
    double u = h < 8 ? x : y;
    double v = h < 4 ? y : (h == 12 || h == 14 ? x : z);
    return ((h & 1) == 0 ? u : -u) + ((h & 2) == 0 ? v : -v);
}

double branchy_noise(const NoisePerm& perm, double x, double y, double z)
{
    const uint16_t* p = perm.p;
    auto fade = [](double t) { return t * t * t * (t * (t * 6 - 15) + 10); };
    auto lerp = [](double t, double a, double b) { return a + t * (b - a); };
    int X = static_cast<int>(std::floor(x)) & 255, Y = static_cast<int>(std::floor(y)) & 255,
        Z = static_cast<int>(std::floor(z)) & 255;
    x -= std::floor(x);
    y -= std::floor(y);
    z -= std::floor(z);
    double u = fade(x), v = fade(y), w = fade(z);
    int A = p[X] + Y, AA = p[A] + Z, AB = p[A + 1] + Z, B = p[X + 1] + Y, BA = p[B] + Z, BB = p[B + 1] + Z;
    return lerp(w,
                lerp(v, lerp(u, branchy_grad(p[AA], x, y, z), branchy_grad(p[BA], x - 1, y, z)),
                     lerp(u, branchy_grad(p[AB], x, y - 1, z), branchy_grad(p[BB], x - 1, y - 1, z))),
                lerp(v, lerp(u, branchy_grad(p[AA + 1], x, y, z - 1), branchy_grad(p[BA + 1], x - 1, y, z - 1)),
                     lerp(u, branchy_grad(p[AB + 1], x, y - 1, z - 1), branchy_grad(p[BB + 1], x - 1, y - 1, z - 1))));
}

}  // namespace

TEST_CASE("branch-free gradients and fast floor equal the reference's, bit for bit", "[noise]")
{
    std::mt19937_64 rng(77);
    std::uniform_real_distribution<double> d(-300, 300);
    for (uint64_t seed : {0ull, 3ull}) {
        NoisePerm p = make_perm(seed);
        for (int i = 0; i < 1000000; ++i) {
            double x = d(rng), y = d(rng), z = d(rng);
            // Lattice-aligned coordinates give zero fractions and signed-zero terms.
            if (i % 3 == 0)
                x = std::round(x);
            if (i % 5 == 0)
                y = std::round(y) + 0.5;
            if (i % 7 == 0)
                z = std::round(z);
            REQUIRE(same_bits(perlin3(p, x, y, z), branchy_noise(p, x, y, z)));
        }
    }
    for (double x : {-0.0, 0.0, 0.3, -0.3, 1.0, -1.0, -1e-320, 4503599627370495.5, -4503599627370497.0, 1e300, -2.5})
        CHECK(same_bits(fast_floor(x), std::floor(x)));
}
