// The batch Worley functions (noise_batch.h: worley2_batch, worley3_batch, the f1 forms,
// and fractal_batch / pattern_batch with Worley noise) against the scalar reference,
// memcmp of every result: rows of close points (the case the cell cache serves), points
// scattered over many cells (the cache's collisions), lattice points and cell boundaries,
// huge coordinates (2^51 and up), NaN and ±Inf, periodic seams.
#include <catch2/catch.hpp>

#include <cmath>
#include <cstring>
#include <limits>
#include <random>
#include <vector>

#include "engine/material.h"
#include "engine/noise_batch.h"
#include "simd_targets_test_util.h"

using namespace procbake;

namespace {

struct Points {
    std::vector<double> x, y, z;
    void add(double a, double b, double c)
    {
        x.push_back(a);
        y.push_back(b);
        z.push_back(c);
    }
    size_t size() const { return x.size(); }
};

// Hard single values: lattice points, one ulp either side of a cell boundary, ±0, huge
// magnitudes (2^51 and beyond, where the fraction is 0 or 0.5), NaN and ±Inf.
double hard_value(std::mt19937_64& rng)
{
    std::uniform_int_distribution<int> pick(0, 11), cell(-40, 40);
    const double c = cell(rng);
    switch (pick(rng)) {
        case 0:
            return c;
        case 1:
            return std::nextafter(c, -1e300);
        case 2:
            return std::nextafter(c, 1e300);
        case 3:
            return pick(rng) < 6 ? 0.0 : -0.0;
        case 4:
            return std::ldexp(1.0, 51) + c * 0.5;
        case 5:
            return -std::ldexp(1.0, 52) - c;
        case 6:
            return std::ldexp(1.0 + c / 64.0, 62);
        case 7:
            return 1e300 * c;
        case 8:
            return std::numeric_limits<double>::quiet_NaN();
        case 9:
            return c < 0 ? -std::numeric_limits<double>::infinity() : std::numeric_limits<double>::infinity();
        default:
            return c + 0.5;
    }
}

// n points: a third in bake-like rows (constant y and z, x stepping by 1/29 cell: long
// runs in one neighbourhood), a third scattered over ±300 cells, a third mixing hard
// values into either.
Points make_points(size_t n, uint64_t seed, double period)
{
    std::mt19937_64 rng(seed);
    std::uniform_real_distribution<double> u(-300.0, 300.0), unit(0.0, 1.0);
    Points p;
    while (p.size() < n) {
        double y = u(rng), z = u(rng) * 0.1, x0 = u(rng);
        if (period > 0)  // rows across the seam at 0 and at a period boundary
            x0 = std::round(x0 / period) * period - 3.0;
        for (int i = 0; i < 400 && p.size() < n; ++i)
            p.add(x0 + i / 29.0, y, z);
        for (int i = 0; i < 400 && p.size() < n; ++i)
            p.add(u(rng), u(rng), u(rng));
        for (int i = 0; i < 400 && p.size() < n; ++i) {
            const int which = static_cast<int>(unit(rng) * 3);
            p.add(which == 0 ? hard_value(rng) : u(rng), which == 1 ? hard_value(rng) : y,
                  which == 2 ? hard_value(rng) : z);
        }
    }
    return p;
}

bool same_bits(double a, double b)
{
    return std::memcmp(&a, &b, sizeof a) == 0;
}

size_t mismatches(const std::vector<double>& a, const std::vector<double>& b)
{
    size_t bad = 0;
    for (size_t i = 0; i < a.size(); ++i)
        bad += !same_bits(a[i], b[i]);
    return bad;
}

}  // namespace

TEST_CASE("worley2_batch and worley2_f1_batch give worley2's bits over 10^6 points", "[worley_batch]")
{
    const size_t n = 1000000;
    for (int64_t period : {int64_t(0), int64_t(7), int64_t(64)}) {
        INFO("period " << period);
        Points p = make_points(n / 3, 11 + static_cast<uint64_t>(period), static_cast<double>(period));
        const uint64_t seed = 0x9e37 + static_cast<uint64_t>(period);
        std::vector<Worley> got(p.size());
        std::vector<double> f1(p.size());
        worley2_batch(seed, p.x.data(), p.y.data(), p.size(), period, period, got.data());
        worley2_f1_batch(seed, p.x.data(), p.y.data(), p.size(), period, period, f1.data());
        size_t bad = 0, bad_f1 = 0;
        for (size_t i = 0; i < p.size(); ++i) {
            const Worley w = worley2(seed, p.x[i], p.y[i], period, period);
            bad += !same_bits(w.f1, got[i].f1) || !same_bits(w.f2, got[i].f2);
            bad_f1 += !same_bits(worley2_f1(seed, p.x[i], p.y[i], period, period), f1[i]);
        }
        CHECK(bad == 0);
        CHECK(bad_f1 == 0);
    }
}

TEST_CASE("worley3_batch and worley3_f1_batch give worley3's bits", "[worley_batch]")
{
    const size_t n = 150000;
    for (int64_t period : {int64_t(0), int64_t(5)}) {
        INFO("period " << period);
        Points p = make_points(n, 21 + static_cast<uint64_t>(period), static_cast<double>(period));
        std::vector<Worley> got(n);
        std::vector<double> f1(n);
        worley3_batch(77, p.x.data(), p.y.data(), p.z.data(), n, period, period + 3, period, got.data());
        worley3_f1_batch(77, p.x.data(), p.y.data(), p.z.data(), n, period, period + 3, period, f1.data());
        size_t bad = 0, bad_f1 = 0;
        for (size_t i = 0; i < n; ++i) {
            const Worley w = worley3(77, p.x[i], p.y[i], p.z[i], period, period + 3, period);
            bad += !same_bits(w.f1, got[i].f1) || !same_bits(w.f2, got[i].f2);
            bad_f1 += !same_bits(worley3_f1(77, p.x[i], p.y[i], p.z[i], period, period + 3, period), f1[i]);
        }
        CHECK(bad == 0);
        CHECK(bad_f1 == 0);
    }
}

TEST_CASE("a batch of one point, of none, and a point repeated give the reference", "[worley_batch]")
{
    const double x[3] = {0.25, 0.25, 0.25}, y[3] = {-1.0, -1.0, -1.0};
    Worley w[3];
    worley2_batch(5, x, y, 0, 0, 0, w);  // n = 0 touches nothing
    worley2_batch(5, x, y, 3, 0, 0, w);
    const Worley r = worley2(5, 0.25, -1.0);
    for (const Worley& v : w) {
        CHECK(same_bits(v.f1, r.f1));
        CHECK(same_bits(v.f2, r.f2));
    }
    CHECK(r.f1 <= r.f2);
}

namespace {

void check_worley_patterns()
{
    const size_t n = 6007;
    const FunctionKind kinds[] = {FunctionKind::worley_f1,           FunctionKind::worley_f2,
                                  FunctionKind::worley_f2_f1,        FunctionKind::fbm,
                                  FunctionKind::turbulence,          FunctionKind::multifractal,
                                  FunctionKind::hetero_terrain,      FunctionKind::hybrid_multifractal,
                                  FunctionKind::ridged_multifractal, FunctionKind::grass};
    std::vector<double> ref(n), got(n), raw(n);
    for (std::array<double, 2> period : {std::array<double, 2>{0.0, 0.0}, {8.0, 8.0}, {64.0, 37.5}}) {
        Points p = make_points(n, 5 + static_cast<uint64_t>(period[1]), period[0]);
        for (FunctionKind kind : kinds)
            for (int dims : {2, 3}) {
                INFO(to_string(kind) << ", period " << period[0] << " x " << period[1] << ", dims " << dims);
                FunctionSpec f{kind, default_params(kind)};
                f.params.octaves = 3.5;
                f.params.basis = Basis::worley;  // the sums' basis; grass's clumps are Worley anyway
                Pattern pat = make_pattern(f, 9, 4, 0.01, period);
                for (size_t i = 0; i < n; ++i)
                    ref[i] = pattern_value(pat, p.x[i], p.y[i], p.z[i], dims);
                pattern_batch(pat, p.x.data(), p.y.data(), p.z.data(), n, dims, got.data());
                CHECK(mismatches(got, ref) == 0);
                if (is_material(kind))
                    continue;
                for (size_t i = 0; i < n; ++i)
                    raw[i] = eval_fractal(kind, pat.main, p.x[i], p.y[i], p.z[i], dims);
                fractal_batch(kind, pat.main, p.x.data(), p.y.data(), p.z.data(), n, dims, got.data());
                CHECK(mismatches(got, raw) == 0);
                // A null z is z = 0, as the scalar loop reads it.
                for (size_t i = 0; i < n; ++i)
                    raw[i] = eval_fractal(kind, pat.main, p.x[i], p.y[i], 0.0, dims);
                fractal_batch(kind, pat.main, p.x.data(), p.y.data(), nullptr, n, dims, got.data());
                CHECK(mismatches(got, raw) == 0);
            }
    }
}

}  // namespace

TEST_CASE("fractal_batch and pattern_batch with Worley noise give the scalar bits on every SIMD target",
          "[worley_batch]")
{
    test::on_every_simd_target(check_worley_patterns);
}
