#include <array>
// SIMD batch paths against the scalar reference: every instruction set this CPU can run
// must give the scalar result bit for bit (SPEC §7 would allow 1e-6 relative; we use
// none of it), over 10⁶ points including lattice-aligned, negative and huge coordinates.
#include <catch2/catch.hpp>

#include <cmath>
#include <cstring>
#include <random>
#include <vector>

#include "engine/material.h"
#include "engine/lut.h"
#include "engine/noise_batch.h"
#include "noise_test_util.h"

using namespace procbake;
using procbake::test::count_mismatches;

namespace {

struct Points {
    std::vector<double> x, y, z;
};

// Mixed cases: ordinary points, exact lattice points and half-lattice points, tiny
// negatives (floor to −1, fraction rounding to 1), ±0, and huge magnitudes up to 1e12.
Points make_points(size_t n, uint64_t seed)
{
    std::mt19937_64 rng(seed);
    std::uniform_real_distribution<double> u(-300.0, 300.0);
    std::uniform_int_distribution<int> pick(0, 9);
    Points p;
    p.x.resize(n);
    p.y.resize(n);
    p.z.resize(n);
    auto one = [&]() {
        switch (pick(rng)) {
            case 0:
                return std::round(u(rng));  // lattice-aligned
            case 1:
                return std::round(u(rng)) + 0.5;
            case 2:
                return -1e-17 * (1 + pick(rng));  // fraction rounds to 1
            case 3:
                return pick(rng) < 5 ? 0.0 : -0.0;
            case 4:
                return u(rng) * 1e9;  // huge
            case 5:
                return std::ldexp(u(rng), 40);  // near 2^48
            default:
                return u(rng);
        }
    };
    for (size_t i = 0; i < n; ++i) {
        p.x[i] = one();
        p.y[i] = one();
        p.z[i] = one();
    }
    return p;
}

struct TargetGuard {
    ~TargetGuard() { set_simd_target("best"); }
};

}  // namespace

TEST_CASE("every SIMD target reproduces perlin3 and perlin2 bit for bit", "[noise_batch]")
{
    const size_t n = 1000003;  // not a multiple of any lane count: the tail is exercised
    Points p = make_points(n, 1);
    std::vector<double> ref3(n), ref2(n), got(n);
    NoisePerm perms[2] = {perlin_reference_perm(), make_perm(12345)};
    TargetGuard guard;
    REQUIRE(!simd_targets().empty());
    for (const NoisePerm& perm : perms) {
        for (size_t i = 0; i < n; ++i) {
            ref3[i] = perlin3(perm, p.x[i], p.y[i], p.z[i]);
            ref2[i] = perlin2(perm, p.x[i], p.y[i]);
        }
        for (const std::string& target : simd_targets()) {
            INFO("target " << target);
            REQUIRE(set_simd_target(target));
            CHECK(simd_target() == target);
            perlin3_batch(perm, p.x.data(), p.y.data(), p.z.data(), n, got.data());
            CHECK(count_mismatches(got, ref3) == 0);
            perlin2_batch(perm, p.x.data(), p.y.data(), n, got.data());
            CHECK(count_mismatches(got, ref2) == 0);
        }
    }
    CHECK(!set_simd_target("no-such-target"));
}

TEST_CASE("every SIMD target reproduces the fractal sums and patterns", "[noise_batch]")
{
    const size_t n = 20011;
    Points p = make_points(n, 2);
    // Bake-like coordinates too (texels, small), where periodic tables apply.
    Points q;
    std::mt19937_64 rng(3);
    std::uniform_real_distribution<double> u(-20.0, 300.0);
    for (size_t i = 0; i < n; ++i) {
        q.x.push_back(u(rng));
        q.y.push_back(u(rng));
        q.z.push_back(u(rng) * 0.01);
    }
    const FunctionKind kinds[] = {FunctionKind::fbm,
                                  FunctionKind::turbulence,
                                  FunctionKind::multifractal,
                                  FunctionKind::hetero_terrain,
                                  FunctionKind::hybrid_multifractal,
                                  FunctionKind::ridged_multifractal,
                                  FunctionKind::water,
                                  FunctionKind::sand,
                                  FunctionKind::grass,
                                  FunctionKind::rock,
                                  FunctionKind::snow,
                                  FunctionKind::marble};
    std::vector<double> ref(n), got(n);
    TargetGuard guard;
    for (FunctionKind kind : kinds)
        // Aperiodic, square periodic, and a non-square period with a non-integer axis
        // (x and y then have different frequencies and lattice periods; z stays aperiodic).
        for (std::array<double, 2> period : {std::array<double, 2>{0.0, 0.0}, {8.0, 8.0}, {64.0, 37.5}})
            for (int dims : {2, 3})
                for (const Points* pts : {&p, &q}) {
                    FunctionSpec f{kind, default_params(kind)};
                    f.params.octaves = 5.5;  // a fractional octave too
                    f.params.lacunarity = period[0] > 0 ? 2.1 : 1.97;
                    Pattern pat = make_pattern(f, period[0] > 0 ? 7 : 0, 3, 0.01, period);
                    for (size_t i = 0; i < n; ++i)
                        ref[i] = pattern_value(pat, pts->x[i], pts->y[i], pts->z[i], dims);
                    std::vector<double> raw(n);
                    const bool fractal = !is_material(kind);
                    if (fractal)
                        for (size_t i = 0; i < n; ++i)
                            raw[i] = eval_fractal(kind, pat.main, pts->x[i], pts->y[i], pts->z[i], dims);
                    for (const std::string& target : simd_targets()) {
                        INFO("target " << target << ", " << to_string(kind) << ", period " << period[0] << " x "
                                       << period[1] << ", dims " << dims);
                        REQUIRE(set_simd_target(target));
                        pattern_batch(pat, pts->x.data(), pts->y.data(), pts->z.data(), n, dims, got.data());
                        CHECK(count_mismatches(got, ref) == 0);
                        if (fractal) {
                            fractal_batch(kind, pat.main, pts->x.data(), pts->y.data(), pts->z.data(), n, dims,
                                          got.data());
                            CHECK(count_mismatches(got, raw) == 0);
                        }
                    }
                }
}

TEST_CASE("every octave count, grouped or not, reproduces the scalar fractal sums", "[noise_batch]")
{
    // The vector kernels evaluate octaves three at a time, the rest one by one: counts
    // 1…8 cover every split (no group, groups with 0, 1 and 2 left over), at
    // ordinary, lattice-aligned and huge coordinates (the 2^51 split bound per vector).
    const size_t n = 4099;
    Points p = make_points(n, 4);
    std::vector<double> ref(n), got(n);
    TargetGuard guard;
    for (int octaves = 1; octaves <= 8; ++octaves)
        for (FunctionKind kind : {FunctionKind::fbm, FunctionKind::ridged_multifractal})
            for (int dims : {2, 3})
                // Aperiodic; periods of 32·2^i cells (multiples of 256 from octave 3 on,
                // with an aperiodic z); periods of 12·2^i and 5·2^i cells (seams).
                for (std::array<double, 2> period : {std::array<double, 2>{0.0, 0.0}, {32.0, 32.0}, {12.0, 5.0}}) {
                    FractalParams fp = default_params(kind);
                    fp.octaves = octaves;
                    fp.lacunarity = 2.0;
                    const Octaves t = make_octaves(fp, 0, 0, 0.0, period);
                    REQUIRE(t.count == octaves);
                    for (size_t i = 0; i < n; ++i)
                        ref[i] = eval_fractal(kind, t, p.x[i], p.y[i], p.z[i], dims);
                    for (const std::string& target : simd_targets()) {
                        INFO("target " << target << ", " << to_string(kind) << ", octaves " << octaves << ", dims "
                                       << dims << ", period " << period[0] << " x " << period[1]);
                        REQUIRE(set_simd_target(target));
                        fractal_batch(kind, t, p.x.data(), p.y.data(), p.z.data(), n, dims, got.data());
                        CHECK(count_mismatches(got, ref) == 0);
                    }
                }
}

TEST_CASE("the scalar switch gives the same numbers", "[noise_batch]")
{
    Points p = make_points(1000, 4);
    FunctionSpec f{FunctionKind::fbm, default_params(FunctionKind::fbm)};
    Pattern pat = make_pattern(f, 0, 0, 0.0, {0.0, 0.0});
    std::vector<double> a(1000), b(1000);
    pattern_batch(pat, p.x.data(), p.y.data(), p.z.data(), 1000, 3, a.data());
    set_simd_enabled(false);
    CHECK(simd_target() == "off");
    pattern_batch(pat, p.x.data(), p.y.data(), p.z.data(), 1000, 3, b.data());
    set_simd_enabled(true);
    CHECK(count_mismatches(a, b) == 0);
}

TEST_CASE("sample_lut_batch equals sample_lut bit for bit", "[noise_batch][lut]")
{
    // A tile of codes k/65535 with structure, sampled at random, lattice-aligned (texel
    // centres and edges), negative, on and next to multiples of the tile size up to ~2^50
    // texels (the vector wrap's one correction), huge (≥ 2^51 after scaling: the scalar
    // fallback) and non-finite-free points; square, non-square and non-power-of-two tiles
    // (N_x × N_y over P_x × P_y); counts that are not multiples of the lane count.
    std::mt19937_64 rng(11);
    std::uniform_real_distribution<double> d(-500, 500);
    const struct {
        int nx, ny;
        double px, py;
    } shapes[] = {{1, 1, 4, 4},
                  {8, 8, 4, 4},
                  {64, 64, 4, 4},
                  {48, 48, 3, 3},
                  {48, 7, 3, 64},
                  {5, 64, 37.5, 4},
                  // 49 and 75: sizes whose reciprocal times a multiple k·N rounds below k
                  // (49·fl(1/49) < 1; k = −7 for 75), the case the vector wrap corrects.
                  {49, 75, 3, 5}};
    for (const auto& sh : shapes) {
        const int size = sh.nx;
        LutTile t;
        t.name = "t";
        t.size_x = sh.nx;
        t.size_y = sh.ny;
        t.period_x = sh.px;
        t.period_y = sh.py;
        t.values.resize(static_cast<size_t>(sh.nx) * sh.ny);
        for (double& v : t.values)
            v = static_cast<double>(rng() & 65535) / 65535.0;
        for (size_t n : {size_t(1), size_t(7), size_t(17), size_t(100003)}) {
            std::vector<double> x(n), y(n), got(n);
            for (size_t i = 0; i < n; ++i) {
                x[i] = d(rng);
                y[i] = d(rng);
                if (i % 5 == 1)
                    x[i] = std::floor(x[i]) * t.period_x / size + 0.5 * t.period_x / size;  // a texel centre
                if (i % 5 == 2)
                    y[i] = std::floor(y[i]);
                if (i % 97 == 3)
                    x[i] = 1e17 + i;  // beyond 2^51 once scaled
                if (i % 89 == 4)
                    y[i] = -0.0;
                if (i % 7 == 5) {
                    // On or next to a multiple of N (k·N + {-1, 0, 1} texels, k up to ~2^50 / N
                    // either sign): where the vector wrap's quotient can fall just below k.
                    const int64_t k = static_cast<int64_t>(rng() >> (14 + rng() % 40)) * (rng() % 2 ? 1 : -1);
                    const double m = static_cast<double>(k * sh.nx + static_cast<int64_t>(rng() % 3) - 1);
                    x[i] = (m + 0.5) * (t.period_x / sh.nx);
                    y[i] = (static_cast<double>(k * sh.ny) + 0.5) * (t.period_y / sh.ny);
                }
            }
            std::vector<double> want(n);
            for (size_t i = 0; i < n; ++i)
                want[i] = sample_lut(t, x[i], y[i]);
            TargetGuard guard;
            for (const std::string& target : simd_targets()) {
                INFO("N " << sh.nx << "x" << sh.ny << ", n " << n << ", target " << target);
                REQUIRE(set_simd_target(target));
                sample_lut_batch(t, x.data(), y.data(), n, got.data());
                CHECK(count_mismatches(got, want) == 0);
            }
        }
    }
}
