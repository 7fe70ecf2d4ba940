// Fractal sums: spectral weights (with the paper's erratum), octave offsets,
// fractional octaves, band limiting, ranges, periodic tables.
#include <catch2/catch.hpp>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstring>
#include <random>

#include "engine/fractal.h"
#include "engine/material.h"

using namespace procbake;

namespace {

FractalParams params(double octaves, double H, double lac, double scale = 1.0)
{
    FractalParams p;
    p.octaves = octaves;
    p.H = H;
    p.lacunarity = lac;
    p.scale = scale;
    return p;
}

}  // namespace

TEST_CASE("spectral weights are lacunarity^(-i*H), decreasing from 1", "[fractal]")
{
    Octaves t = make_octaves(params(6, 0.8, 2.0), 0, 0, 0, {0.0, 0.0});
    REQUIRE(t.count == 6);
    CHECK(t.weight[0] == 1.0);
    for (int i = 1; i < 6; ++i) {
        CHECK(t.weight[i] == Approx(std::pow(2.0, -0.8 * i)).epsilon(1e-15));
        CHECK(t.weight[i] < t.weight[i - 1]);
        for (int a = 0; a < 3; ++a)
            CHECK(t.freq[i][a] == Approx(std::pow(2.0, i)));
    }
    // H = 0: every octave weighs 1 (white spectrum), still finite and normalised.
    Octaves flat = make_octaves(params(5, 0.0, 2.0), 0, 0, 0, {0.0, 0.0});
    for (int i = 0; i < 5; ++i)
        CHECK(flat.weight[i] == 1.0);
    CHECK(flat.norm == 5.0);
}

TEST_CASE("fbm with one octave is Perlin's noise; octaves never share lattice zeros", "[fractal]")
{
    Octaves one = make_octaves(params(1, 1, 2), 0, 0, 0, {0.0, 0.0});
    const NoisePerm& ref = perlin_reference_perm();
    std::mt19937_64 rng(4);
    std::uniform_real_distribution<double> d(-20, 20);
    for (int i = 0; i < 10000; ++i) {
        double x = d(rng), y = d(rng), z = d(rng);
        double a = fbm(one, x, y, z, 3), b = perlin3(ref, x, y, z);
        REQUIRE(std::memcmp(&a, &b, sizeof a) == 0);
    }
    // With lacunarity 2 and no offsets, fBm would be 0 at every integer point.
    Octaves many = make_octaves(params(5, 1, 2), 0, 0, 0, {0.0, 0.0});
    int zeros = 0;
    for (int x = -10; x < 10; ++x)
        for (int y = -10; y < 10; ++y)
            zeros += fbm(many, x, y, 0, 2) == 0.0;
    CHECK(zeros == 0);
}

TEST_CASE("fractional octaves blend the last octave continuously", "[fractal][stability]")
{
    const double x = 3.3, y = -1.7;
    double prev = fbm(make_octaves(params(3.0, 1, 2), 0, 0, 0, {0.0, 0.0}), x, y, 0, 2);
    for (double o = 3.0; o <= 4.0; o += 1.0 / 64) {
        double v = fbm(make_octaves(params(o, 1, 2), 0, 0, 0, {0.0, 0.0}), x, y, 0, 2);
        CHECK(std::fabs(v - prev) < 0.05);
        prev = v;
    }
    Octaves t = make_octaves(params(3.5, 1, 2), 0, 0, 0, {0.0, 0.0});
    CHECK(t.count == 4);
    CHECK(t.weight[3] == Approx(0.5 * std::pow(2.0, -3.0)));
}

TEST_CASE("band limit drops octaves finer than the output pixel", "[fractal][bandlimit]")
{
    // Footprint 1 domain unit per pixel: cells/pixel = freq. Octave freqs 1,2,4,...
    // fade = clamp((0.5 − c)/0.25, 0, 1): freq 0.25 → 1, 0.375 → 0.5, ≥ 0.5 → dropped.
    Octaves t = make_octaves(params(8, 1, 2, 0.25), 0, 0, 1.0, {0.0, 0.0});
    REQUIRE(t.count == 1);
    CHECK(t.fade[0] == 1.0);
    Octaves u = make_octaves(params(8, 1, 2, 0.375 / 2), 0, 0, 1.0, {0.0, 0.0});
    REQUIRE(u.count == 2);
    CHECK(u.fade[1] == Approx(0.5));
    // Normalisation keeps the unfaded weights, so the low octaves keep their amplitude.
    Octaves full = make_octaves(params(8, 1, 2, 0.25), 0, 0, 0, {0.0, 0.0});
    CHECK(t.norm == full.norm);
    // A tiny footprint (extreme magnification) keeps every octave.
    CHECK(make_octaves(params(8, 1, 2, 1), 0, 0, 1.0 / 4096, {0.0, 0.0}).count == 8);
    // Octaves at the hard maximum with no band limit: all 16, finite.
    Octaves maxed = make_octaves(params(kMaxOctaves, 0.5, 2), 0, 0, 0, {0.0, 0.0});
    CHECK(maxed.count == kMaxOctaves);
    CHECK(std::isfinite(fbm(maxed, 0.3, 0.4, 0, 2)));
}

TEST_CASE("every fractal function stays in fractal_range over 10^6 points", "[fractal][range]")
{
    const FunctionKind kinds[] = {FunctionKind::fbm,
                                  FunctionKind::turbulence,
                                  FunctionKind::multifractal,
                                  FunctionKind::hetero_terrain,
                                  FunctionKind::hybrid_multifractal,
                                  FunctionKind::ridged_multifractal};
    std::mt19937_64 rng(11);
    std::uniform_real_distribution<double> d(-500, 500);
    for (FunctionKind k : kinds) {
        FractalParams p = default_params(k);
        p.octaves = 6;
        Octaves t = make_octaves(p, 3, 1, 0, {0.0, 0.0});
        auto r = fractal_range(k, t);
        double lo = 1e300, hi = -1e300;
        const int n = 1000000 / 6;
        for (int i = 0; i < n; ++i) {
            double v = eval_fractal(k, t, d(rng), d(rng), d(rng), 3);
            REQUIRE(std::isfinite(v));
            lo = std::min(lo, v);
            hi = std::max(hi, v);
        }
        INFO(to_string(k) << " measured [" << lo << ", " << hi << "] documented [" << r[0] << ", " << r[1] << "]");
        CHECK(lo >= r[0]);
        CHECK(hi <= r[1]);
        CHECK(hi > lo);
    }
}

TEST_CASE("every pattern is in [0, 1] and continuous", "[material][range]")
{
    std::mt19937_64 rng(12);
    std::uniform_real_distribution<double> d(-200, 200);
    for (int k = 0; k < kFunctionKindCount; ++k) {
        FunctionSpec f{static_cast<FunctionKind>(k), default_params(static_cast<FunctionKind>(k))};
        Pattern p = make_pattern(f, 7, 3, 0, {0.0, 0.0});
        INFO(to_string(f.kind));
        for (int i = 0; i < 20000; ++i) {
            double x = d(rng), y = d(rng);
            double v = pattern_value(p, x, y, 0, 2);
            REQUIRE(v >= 0.0);
            REQUIRE(v <= 1.0);
            double w = pattern_value(p, x + 1e-7, y, 0, 2);
            REQUIRE(std::fabs(v - w) < 1e-3);
        }
    }
}

TEST_CASE("periodic tables round frequencies and tile exactly", "[fractal][lut]")
{
    // λ = 2.1 cannot tile; each octave's cells per period are rounded to an integer.
    const double L = 4;
    Octaves t = make_octaves(params(4, 1, 2.1, 1), 5, 0, 0, {L, L});
    for (int i = 0; i < t.count; ++i) {
        for (int a = 0; a < 2; ++a) {
            double cells = t.freq[i][a] * L;
            CHECK(cells == std::round(cells));
            CHECK(t.period[i][a] == static_cast<int64_t>(cells));
        }
        CHECK(t.period[i][2] == 0);  // z stays aperiodic
    }
    std::mt19937_64 rng(6);
    std::uniform_real_distribution<double> d(0, L);
    for (int i = 0; i < 5000; ++i) {
        double x = d(rng), y = d(rng);
        REQUIRE(std::fabs(fbm(t, x, y, 0, 2) - fbm(t, x + L, y - L, 0, 2)) < 1e-9);
    }
}

// Closed forms (issue 14, item 4): each function over 3 octaves recomputed by hand from
// the three noise values n_i = perlin3(P·λ^i + o_i), with the octave offsets o_i
// recomputed from their definition (fractal.h: hash64 chain, 1/4096 steps) rather than
// read from the table, so zeroing or moving them fails here.
TEST_CASE("multifractals and turbulence equal their closed forms over 3 octaves", "[fractal][closed]")
{
    // Offset 0.7 keeps every clamp inactive; offset 1 makes hybrid's min(weight, 1) and
    // ridged's clamp(s·gain, 0, 1) bite at some of the points (counted below).
    int hybrid_clamped = 0, ridged_clamped = 0;
    for (const double o : {0.7, 1.0}) {
        FractalParams p = params(3, 1.0, 2.0);
        p.offset = o;
        p.gain = 2.0;
        const uint64_t seed = 5, salt = 9;
        Octaves t = make_octaves(p, seed, salt, 0, {0.0, 0.0});
        REQUIRE(t.count == 3);
        // Weights 1, 1/2, 1/4; frequencies 1, 2, 4; norm 1.75.
        CHECK(t.weight[0] == 1.0);
        CHECK(t.weight[1] == 0.5);
        CHECK(t.weight[2] == 0.25);
        CHECK(t.norm == 1.75);
        // Octave offsets: octave 0 none; then three hash64 steps each, (h >> 44) / 4096.
        double off[3][3] = {{0, 0, 0}};
        uint64_t h = hash_combine(hash64(seed), salt);
        for (int i = 1; i < 3; ++i)
            for (int c = 0; c < 3; ++c) {
                h = hash64(h);
                off[i][c] = static_cast<double>(h >> 44) / 4096.0;
            }
        for (int i = 0; i < 3; ++i)
            for (int c = 0; c < 3; ++c)
                CHECK(t.offset[i][c] == off[i][c]);
        CHECK(off[1][0] != 0.0);
        CHECK(off[2][1] != 0.0);

        const NoisePerm perm = make_perm(seed);
        const double f[3] = {1, 2, 4}, w[3] = {1, 0.5, 0.25}, g = 2.0;
        std::mt19937_64 rng(14);
        std::uniform_real_distribution<double> d(-30, 30);
        for (int k = 0; k < 200; ++k) {
            const std::array<double, 3> P{d(rng), d(rng), d(rng)};
            double n[3];
            for (int i = 0; i < 3; ++i)
                n[i] = perlin3(perm, P[0] * f[i] + off[i][0], P[1] * f[i] + off[i][1], P[2] * f[i] + off[i][2]);
            INFO("P = " << P[0] << ", " << P[1] << ", " << P[2]);
            CHECK(fbm(t, P[0], P[1], P[2], 3) == Approx((n[0] + 0.5 * n[1] + 0.25 * n[2]) / 1.75).epsilon(1e-14));
            CHECK(turbulence(t, P[0], P[1], P[2], 3) ==
                  Approx((std::fabs(n[0]) + 0.5 * std::fabs(n[1]) + 0.25 * std::fabs(n[2])) / 1.75).epsilon(1e-14));
            // Multifractal, Blender's Musgrave-node form Π(offset + w_i·n_i) (fractal.h) ...
            const double mf = (o + n[0]) * (o + 0.5 * n[1]) * (o + 0.25 * n[2]);
            CHECK(multifractal(t, P[0], P[1], P[2], 3) == Approx(mf).epsilon(1e-14));
            // ... not the book's Π((n_i + offset)·w_i).
            const double book = (n[0] + o) * 1.0 * (n[1] + o) * 0.5 * (n[2] + o) * 0.25;
            CHECK(std::fabs(multifractal(t, P[0], P[1], P[2], 3) - book) > 1e-3);
            // Heterogeneous terrain: v = offset + n_0, v += (n_i + offset)·w_i·v.
            double v = o + n[0];
            v += (n[1] + o) * 0.5 * v;
            v += (n[2] + o) * 0.25 * v;
            CHECK(hetero_terrain(t, P[0], P[1], P[2], 3) == Approx(v).epsilon(1e-14));
            // Hybrid: r = (n_0 + offset)·w_0, weight = r; weight = min(weight, 1),
            // s = (n_i + offset)·w_i, r += weight·s, weight *= s.
            double r = (n[0] + o) * 1.0, wt = r;
            for (int i = 1; i < 3; ++i) {
                hybrid_clamped += wt > 1.0;
                wt = std::min(wt, 1.0);
                double s = (n[i] + o) * w[i];
                r += wt * s;
                wt *= s;
            }
            CHECK(hybrid_multifractal(t, P[0], P[1], P[2], 3) == Approx(r).epsilon(1e-14));
            // Ridged: s = (offset − |n_0|)², r = s; weight = clamp(s·gain, 0, 1),
            // s = (offset − |n_i|)²·weight, r += s·w_i.
            double s0 = (o - std::fabs(n[0])) * (o - std::fabs(n[0]));
            ridged_clamped += s0 * g > 1.0;
            double wt1 = std::clamp(s0 * g, 0.0, 1.0);
            double s1 = (o - std::fabs(n[1])) * (o - std::fabs(n[1])) * wt1;
            double wt2 = std::clamp(s1 * g, 0.0, 1.0);
            double s2 = (o - std::fabs(n[2])) * (o - std::fabs(n[2])) * wt2;
            CHECK(ridged_multifractal(t, P[0], P[1], P[2], 3) == Approx(s0 + s1 * 0.5 + s2 * 0.25).epsilon(1e-14));
        }
    }
    CHECK(hybrid_clamped > 0);
    CHECK(ridged_clamped > 0);
}
