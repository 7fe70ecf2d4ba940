// NoisePrecision::fast (float32 AVX-512 kernel, engine/src/noise_fast.cpp) against the
// exact path: |fast − exact| ≤ 1e-6 · A with A = Σ|w_i|/norm (the octave amplitudes'
// sum, the bound of the fBm's range), over 10⁶ points with lattice-aligned, signed-zero,
// tiny, negative, just-below-integer and huge coordinates. Also: determinism, batch
// sizes that are not a multiple of 16, out-of-range points equal to exact, and the
// fallback (no VBMI, SIMD off, target restricted) equal to exact bit for bit. Periodic
// tables (SPEC §5, per-axis periods): the same bound, and the tiling f(x + P) = f(x).
#include <catch2/catch.hpp>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <random>
#include <vector>

#include "engine/material.h"
#include "engine/noise_batch.h"
#include "noise_test_util.h"

using namespace procbake;
using procbake::test::amplitude;
using procbake::test::count_mismatches;

namespace {

struct Points {
    std::vector<double> x, y, z;
};

Points make_points(size_t n, uint64_t seed)
{
    std::mt19937_64 rng(seed);
    std::uniform_real_distribution<double> u(-300.0, 300.0);
    std::uniform_int_distribution<int> pick(0, 15);
    Points p;
    auto one = [&]() {
        switch (pick(rng)) {
            case 0:
                return std::round(u(rng));  // lattice-aligned
            case 1:
                return std::round(u(rng)) + 0.5;
            case 2:
                return -1e-17 * (1 + pick(rng));  // fraction rounds to 1
            case 3:
                return pick(rng) < 8 ? 0.0 : -0.0;
            case 4:
                return std::nextafter(std::round(u(rng)), -1e300);  // just below an integer
            case 5:
                return u(rng) * 1e-30;  // tiny
            case 6:
                return u(rng) * (1e9 / 300);  // up to 1e9
            case 7: {
                const double huge[] = {1e9, -1e9, 1e15, -1e15, 4503599627370496.0, -4503599627370496.0, 1e300};
                return huge[pick(rng) % 7];
            }
            case 8:
                return std::ldexp(u(rng), 25);  // ~1e10
            default:
                return u(rng);
        }
    };
    for (size_t i = 0; i < n; ++i) {
        p.x.push_back(one());
        p.y.push_back(one());
        p.z.push_back(one());
    }
    return p;
}

bool fast_available()
{
    return fast_noise_target().rfind("none", 0) != 0;
}

struct Guard {
    ~Guard()
    {
        set_simd_enabled(true);
        set_simd_target("best");
    }
};

// Max |fast − exact| over the points; fails on any point beyond bound (reporting the first).
double max_error(const std::vector<double>& fast, const std::vector<double>& exact, const Points& p, double bound,
                 size_t* beyond)
{
    double worst = 0;
    *beyond = 0;
    for (size_t i = 0; i < fast.size(); ++i) {
        const double e = std::fabs(fast[i] - exact[i]);
        if (!(e <= bound)) {
            if (*beyond == 0)
                UNSCOPED_INFO("first point beyond the bound: (" << p.x[i] << ", " << p.y[i] << ", " << p.z[i]
                                                                << ") fast " << fast[i] << " exact " << exact[i]);
            ++*beyond;
        }
        if (e > worst || e != e)
            worst = e;
    }
    return worst;
}

}  // namespace

TEST_CASE("fast fBm, turbulence and noise stay within 1e-6 of exact", "[noise_fast]")
{
    Guard guard;
    if (!fast_available()) {
        WARN("this CPU has no AVX-512 VBMI: NoisePrecision::fast falls back to exact (checked below)");
        return;
    }
    const size_t n = 1000003;
    Points p = make_points(n, 11);
    std::vector<double> exact(n), fast(n);
    struct Case {
        const char* name;
        FunctionKind kind;
        double octaves, lacunarity, H, scale;
        uint64_t seed;
        double footprint;
    };
    const Case cases[] = {
        {"fbm 6 octaves, λ 2, H 1", FunctionKind::fbm, 6, 2.0, 1.0, 1.0, 0, 0.0},
        {"fbm 5.5 octaves, λ 1.97, seed 7, band-limited", FunctionKind::fbm, 5.5, 1.97, 0.8, 0.37, 7, 0.05},
        {"turbulence 4 octaves", FunctionKind::turbulence, 4, 2.0, 1.0, 1.0, 3, 0.0},
        {"perlin", FunctionKind::perlin, 1, 2.0, 1.0, 1.0, 0, 0.0},
    };
    for (const Case& c : cases)
        for (int dims : {2, 3}) {
            FractalParams fp = default_params(c.kind);
            fp.octaves = c.octaves;
            fp.lacunarity = c.lacunarity;
            fp.H = c.H;
            fp.scale = c.scale;
            Octaves t = make_octaves(fp, c.seed, 1, c.footprint, {0.0, 0.0});
            fractal_batch(c.kind, t, p.x.data(), p.y.data(), p.z.data(), n, dims, exact.data());
            fractal_batch(c.kind, t, p.x.data(), p.y.data(), p.z.data(), n, dims, fast.data(), NoisePrecision::fast);
            const double A = c.kind == FunctionKind::perlin ? t.fade[0] : amplitude(t);
            size_t beyond = 0;
            const double err = max_error(fast, exact, p, 1e-6 * A, &beyond);
            std::printf("noise_fast: %s, %dD: max |fast - exact| = %.3g (bound %.3g)\n", c.name, dims, err, 1e-6 * A);
            INFO(c.name << ", dims " << dims << ": max error " << err << ", bound " << 1e-6 * A);
            CHECK(beyond == 0);
            CHECK(A > 0);
        }
}

TEST_CASE("fast plain noise batches (perlin3_batch / perlin2_batch) stay within 1e-6", "[noise_fast]")
{
    if (!fast_available())
        return;
    const size_t n = 200003;
    Points p = make_points(n, 12);
    std::vector<double> exact(n), fast(n);
    for (const NoisePerm& perm : {perlin_reference_perm(), make_perm(99)}) {
        size_t beyond = 0;
        perlin3_batch(perm, p.x.data(), p.y.data(), p.z.data(), n, exact.data());
        perlin3_batch(perm, p.x.data(), p.y.data(), p.z.data(), n, fast.data(), NoisePrecision::fast);
        const double e3 = max_error(fast, exact, p, 1e-6, &beyond);
        CHECK(beyond == 0);
        perlin2_batch(perm, p.x.data(), p.y.data(), n, exact.data());
        perlin2_batch(perm, p.x.data(), p.y.data(), n, fast.data(), NoisePrecision::fast);
        const double e2 = max_error(fast, exact, p, 1e-6, &beyond);
        CHECK(beyond == 0);
        std::printf("noise_fast: perlin3_batch max error %.3g, perlin2_batch %.3g (bound 1e-6)\n", e3, e2);
    }
}

TEST_CASE("fast fBm is deterministic and independent of the batch split", "[noise_fast]")
{
    Guard guard;
    FractalParams fp = default_params(FunctionKind::fbm);
    fp.octaves = 6;
    Octaves t = make_octaves(fp, 0, 0, 0.0, {0.0, 0.0});
    const size_t n = 4099;
    Points p = make_points(n, 13);
    for (int dims : {2, 3}) {
        std::vector<double> a(n), b(n), c(n, 7.0), exact(n);
        fbm_batch(t, p.x.data(), p.y.data(), p.z.data(), n, dims, a.data(), NoisePrecision::fast);
        fbm_batch(t, p.x.data(), p.y.data(), p.z.data(), n, dims, b.data(), NoisePrecision::fast);
        CHECK(count_mismatches(a, b) == 0);
        // Odd splits (1, 15, 17, …): every point gives the same bits in any batch.
        const size_t sizes[] = {1, 15, 17, 16, 31, 33, 1000};
        size_t i = 0, k = 0;
        while (i < n) {
            const size_t m = std::min(sizes[k++ % 7], n - i);
            fbm_batch(t, p.x.data() + i, p.y.data() + i, p.z.data() + i, m, dims, c.data() + i, NoisePrecision::fast);
            i += m;
        }
        CHECK(count_mismatches(a, c) == 0);
        // n = 1, 15, 17 alone, against exact within the bound, and nothing written past n.
        fbm_batch(t, p.x.data(), p.y.data(), p.z.data(), n, dims, exact.data());
        for (size_t m : {size_t{1}, size_t{15}, size_t{17}}) {
            std::vector<double> o(m + 1, 42.0);
            fbm_batch(t, p.x.data() + 3, p.y.data() + 3, p.z.data() + 3, m, dims, o.data(), NoisePrecision::fast);
            CHECK(o[m] == 42.0);
            for (size_t j = 0; j < m; ++j)
                CHECK(std::fabs(o[j] - exact[3 + j]) <= 1e-6);
        }
    }
}

TEST_CASE("fast fBm: out-of-range points equal the exact result", "[noise_fast]")
{
    FractalParams fp = default_params(FunctionKind::fbm);
    fp.octaves = 6;
    Octaves t = make_octaves(fp, 0, 0, 0.0, {0.0, 0.0});
    // Beyond the fixed-point range (|P·freq| ≥ 2^38) and beyond int64 (≥ 2^62): the exact
    // path, per point, whatever the other points of the batch are.
    // Not finite (NaN or ±Inf on any one axis, the others in range) likewise.
    const double nan = std::nan(""), inf = HUGE_VAL;
    std::vector<double> x = {1e12, -3e13, 1e15, 4503599627370496.0, 9.3e18, -1e300, 0.25, 1e300, 3.5, nan, 0.3, 0.3,
                             inf,  0.3,   -inf};
    std::vector<double> y = {0.5, 2.0, -1e15, 0.75, 1.5, 2.5, 1e20, 0.5, 0.5, 0.4, nan, 0.4, 0.4, -inf, 0.4};
    std::vector<double> z = {1.25, 1e16, 0.5, 3.0, 0.0, -0.0, 0.5, 7.0, 1e14, 0.5, 0.5, nan, 0.5, 0.5, 0.5};
    const size_t n = x.size();
    std::vector<double> fast(n), exact(n);
    for (int dims : {2, 3}) {
        fbm_batch(t, x.data(), y.data(), z.data(), n, dims, exact.data());
        fbm_batch(t, x.data(), y.data(), z.data(), n, dims, fast.data(), NoisePrecision::fast);
        for (size_t i = 0; i < n; ++i) {
            INFO("point " << i << ", dims " << dims);
            const bool in_range = std::fabs(x[i]) * 32 < 1e11 && std::fabs(y[i]) * 32 < 1e11 &&
                                  (dims == 2 || std::fabs(z[i]) * 32 < 1e11);
            if (in_range)
                CHECK(std::fabs(fast[i] - exact[i]) <= 1e-6);
            else
                CHECK(std::memcmp(&fast[i], &exact[i], sizeof(double)) == 0);
        }
    }
}

TEST_CASE("the fast path falls back to exact bit for bit", "[noise_fast]")
{
    Guard guard;
    const size_t n = 10007;
    Points p = make_points(n, 14);
    FunctionSpec f{FunctionKind::fbm, default_params(FunctionKind::fbm)};
    f.params.octaves = 6;
    Pattern pat = make_pattern(f, 0, 0, 0.0, {0.0, 0.0});
    std::vector<double> exact(n), got(n);
    auto same = [&](const char* why) {
        INFO(why);
        fbm_batch(pat.main, p.x.data(), p.y.data(), p.z.data(), n, 3, exact.data());
        fbm_batch(pat.main, p.x.data(), p.y.data(), p.z.data(), n, 3, got.data(), NoisePrecision::fast);
        CHECK(count_mismatches(got, exact) == 0);
        pattern_batch(pat, p.x.data(), p.y.data(), p.z.data(), n, 3, exact.data());
        pattern_batch(pat, p.x.data(), p.y.data(), p.z.data(), n, 3, got.data(), NoisePrecision::fast);
        CHECK(count_mismatches(got, exact) == 0);
    };
    if (!fast_available()) {
        CHECK(fast_noise_target() == "none (exact fallback)");
        same("no AVX-512 VBMI on this CPU");
    }
    set_simd_enabled(false);
    CHECK(fast_noise_target() == "none (exact fallback)");
    same("SIMD off");
    set_simd_enabled(true);
    for (const std::string& target : simd_targets())
        if (target.rfind("AVX3", 0) != 0) {
            REQUIRE(set_simd_target(target));
            CHECK(fast_noise_target() == "none (exact fallback)");
            same(target.c_str());
        }
    set_simd_target("best");
    // Kinds and tables without a fast kernel: exact, bit for bit.
    const FunctionKind kinds[] = {FunctionKind::ridged_multifractal, FunctionKind::hybrid_multifractal,
                                  FunctionKind::worley_f1};
    for (FunctionKind kind : kinds) {
        Octaves t = make_octaves(default_params(kind), 5, 0, 0.0, {0.0, 0.0});
        fractal_batch(kind, t, p.x.data(), p.y.data(), p.z.data(), n, 3, exact.data());
        fractal_batch(kind, t, p.x.data(), p.y.data(), p.z.data(), n, 3, got.data(), NoisePrecision::fast);
        CHECK(count_mismatches(got, exact) == 0);
    }
}

TEST_CASE("fast patterns stay within 1e-6 of exact", "[noise_fast]")
{
    if (!fast_available())
        return;
    const size_t n = 100003;
    Points p = make_points(n, 15);
    std::vector<double> exact(n), fast(n);
    for (FunctionKind kind : {FunctionKind::fbm, FunctionKind::water, FunctionKind::snow, FunctionKind::turbulence,
                              FunctionKind::sand, FunctionKind::grass}) {
        FunctionSpec f{kind, default_params(kind)};
        Pattern pat = make_pattern(f, 0, 3, 0.0, {0.0, 0.0});
        pattern_batch(pat, p.x.data(), p.y.data(), p.z.data(), n, 3, exact.data());
        pattern_batch(pat, p.x.data(), p.y.data(), p.z.data(), n, 3, fast.data(), NoisePrecision::fast);
        size_t beyond = 0;
        INFO(to_string(kind));
        max_error(fast, exact, p, 1e-6, &beyond);
        CHECK(beyond == 0);
    }
}

namespace {

// Periodic tables of the kinds with a fast kernel: per-axis periods (non-square, a
// 1 × 1 period, λ 2.1 so every octave's cells per period are rounded per axis).
struct PeriodicCase {
    const char* name;
    FunctionKind kind;
    double octaves, lacunarity;
    std::array<double, 2> period;
};
const PeriodicCase kPeriodicCases[] = {
    {"fbm 6 octaves, period 8 x 8", FunctionKind::fbm, 6, 2.0, {8.0, 8.0}},
    {"fbm 5.5 octaves, λ 2.1, period 4 x 2.5", FunctionKind::fbm, 5.5, 2.1, {4.0, 2.5}},
    {"turbulence 4 octaves, period 1 x 1", FunctionKind::turbulence, 4, 2.0, {1.0, 1.0}},
    {"fbm 3 octaves, period 300 x 0.75", FunctionKind::fbm, 3, 2.0, {300.0, 0.75}},
    {"perlin, period 2 x 3", FunctionKind::perlin, 1, 2.0, {2.0, 3.0}},
};

Octaves periodic_table(const PeriodicCase& c)
{
    FractalParams fp = default_params(c.kind);
    fp.octaves = c.octaves;
    fp.lacunarity = c.lacunarity;
    return make_octaves(fp, 3, 2, 0.0, c.period);
}

}  // namespace

TEST_CASE("fast periodic noise stays within 1e-6 of exact, at seams and lattice points too", "[noise_fast][period]")
{
    if (!fast_available()) {
        WARN("this CPU has no AVX-512 VBMI: NoisePrecision::fast falls back to exact");
        return;
    }
    const size_t n = 300007;
    Points p = make_points(n, 21);
    for (const PeriodicCase& c : kPeriodicCases) {
        const Octaves t = periodic_table(c);
        REQUIRE(is_periodic(t));
        // Replace a third of the points by points on and next to the period's seams
        // (k·P, k·P ± 1 ulp, negative multiples), where the cell pair wraps.
        Points q = p;
        std::mt19937_64 rng(5);
        std::uniform_int_distribution<int> k(-40, 40), pick(0, 2);
        for (size_t i = 0; i < n; i += 3) {
            double* a[2] = {&q.x[i], &q.y[i]};
            for (int ax = 0; ax < 2; ++ax) {
                const double s = k(rng) * c.period[ax];
                const int w = pick(rng);
                *a[ax] = w == 0 ? s : std::nextafter(s, w == 1 ? -1e300 : 1e300);
            }
        }
        for (int dims : {2, 3}) {
            std::vector<double> exact(n), fast(n);
            fractal_batch(c.kind, t, q.x.data(), q.y.data(), q.z.data(), n, dims, exact.data());
            fractal_batch(c.kind, t, q.x.data(), q.y.data(), q.z.data(), n, dims, fast.data(), NoisePrecision::fast);
            const double A = c.kind == FunctionKind::perlin ? t.fade[0] : amplitude(t);
            size_t beyond = 0;
            const double err = max_error(fast, exact, q, 1e-6 * A, &beyond);
            std::printf("noise_fast: periodic %s, %dD: max |fast - exact| = %.3g (bound %.3g)\n", c.name, dims, err,
                        1e-6 * A);
            INFO(c.name << ", dims " << dims << ": max error " << err);
            CHECK(beyond == 0);
            CHECK(err > 0);  // the fast kernel ran (exact would be 0)
            // One point alone (a batch of 1) gives the same bits as in the big batch.
            double one = 0;
            fractal_batch(c.kind, t, q.x.data() + 7, q.y.data() + 7, q.z.data() + 7, 1, dims, &one,
                          NoisePrecision::fast);
            CHECK(std::memcmp(&one, &fast[7], sizeof one) == 0);
        }
    }
}

TEST_CASE("fast periodic noise tiles: f(x + k·Px, y + j·Py) = f(x, y) bit for bit", "[noise_fast][period]")
{
    // Power-of-two periods and points on a 1/64 grid: freq = n/P, x·freq and
    // x·freq + offset are exact in double (offsets are multiples of 1/4096), so a shift by
    // whole periods moves every octave's point by exactly its period in cells, and the
    // lattice wrap alone must make the values equal (both precisions).
    const PeriodicCase cases[] = {
        {"fbm 6 octaves, period 8 x 8", FunctionKind::fbm, 6, 2.0, {8.0, 8.0}},
        {"fbm 5.5 octaves, λ 2.1, period 4 x 2", FunctionKind::fbm, 5.5, 2.1, {4.0, 2.0}},
        {"turbulence 4 octaves, period 1 x 1", FunctionKind::turbulence, 4, 2.0, {1.0, 1.0}},
        {"perlin, period 0.5 x 16", FunctionKind::perlin, 1, 2.0, {0.5, 16.0}},
    };
    for (const PeriodicCase& c : cases) {
        const Octaves t = periodic_table(c);
        std::vector<double> x, y, z, xs, ys;
        for (int i = 0; i < 40; ++i)
            for (int j = 0; j < 40; ++j) {
                x.push_back(std::ldexp(i - 20, -6) * c.period[0] * 2);  // within ±0.6 periods
                y.push_back(std::ldexp(j, -6) * c.period[1]);
                z.push_back(0.25 * (i % 4));
                const int kx = (i * 7 + j) % 9 - 4, ky = (i + 3 * j) % 7 - 3;  // −4…4, −3…3 periods
                xs.push_back(x.back() + kx * c.period[0]);
                ys.push_back(y.back() + ky * c.period[1]);
            }
        const size_t n = x.size();
        for (int dims : {2, 3})
            for (NoisePrecision prec : {NoisePrecision::exact, NoisePrecision::fast}) {
                std::vector<double> a(n), b(n);
                fractal_batch(c.kind, t, x.data(), y.data(), z.data(), n, dims, a.data(), prec);
                fractal_batch(c.kind, t, xs.data(), ys.data(), z.data(), n, dims, b.data(), prec);
                INFO(c.name << ", dims " << dims << (prec == NoisePrecision::fast ? ", fast" : ", exact"));
                CHECK(count_mismatches(a, b) == 0);
            }
    }
}
