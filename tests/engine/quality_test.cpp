// Accuracy measurement and the error model (engine/quality.h, estimate_error in refine.h).
#include <catch2/catch.hpp>

#include <cmath>

#include "../../engine/src/refine_internal.h"
#include "engine/quality.h"
#include "engine/refine.h"

using namespace procbake;

namespace {

// A 16x16 texture with two colour regions, so both materials are in use.
Image two_regions(int n = 16)
{
    Image t(n, n, 4, ColorSpace::linear);
    for (int y = 0; y < n; ++y)
        for (int x = 0; x < n; ++x) {
            float* p = t.at(x, y);
            bool left = x < n / 2;
            p[0] = left ? 0.1f : 0.6f;
            p[1] = left ? 0.2f : 0.5f;
            p[2] = left ? 0.6f : 0.3f;
            p[3] = 1.0f;
        }
    return t;
}

Job job_of()
{
    Job j;
    j.output.width = 64;
    j.output.height = 64;
    j.interpolation.mode = InterpMode::fractal;
    for (int i = 0; i < 2; ++i) {
        MaterialSpec m;
        m.function.kind = i == 0 ? FunctionKind::water : FunctionKind::rock;
        m.function.params = default_params(m.function.kind);
        m.coef = 0.6;
        m.match = i == 0 ? Rgb{0.1, 0.2, 0.6} : Rgb{0.6, 0.5, 0.3};
        j.materials.push_back(m);
    }
    j.seed = 3;
    return j;
}

double full_rmse(const Image& a, const Image& b)
{
    double s = 0;
    int64_t n = 0;
    for (int y = 0; y < a.height; ++y)
        for (int x = 0; x < a.width; ++x)
            for (int c = 0; c < 3; ++c, ++n)
                s += std::pow(static_cast<double>(a.at(x, y)[c]) - b.at(x, y)[c], 2);
    return std::sqrt(s / n);
}

}  // namespace

TEST_CASE("a job measured against itself has no error; against its reference it has some", "[quality]")
{
    Image tex = two_regions();
    BakeInputs in{&tex, nullptr, nullptr};
    Job j = job_of();
    auto same = estimate_error(j, in, j, 256);
    REQUIRE(same);
    CHECK(same->rmse == 0);
    CHECK(same->max == 0);
    CHECK(same->samples == 256 * 3);
    auto vs_ref = estimate_error(j, in, reference_job(j, false), 256);
    REQUIRE(vs_ref);
    CHECK(vs_ref->rmse > 0);
    CHECK(vs_ref->max >= vs_ref->rmse);
}

namespace {

// job_of() with 32×32 LUT tiles over a period of 4.
Job lut_job_of()
{
    Job j = job_of();
    j.lut = LutSpec::with_size(32, 32);
    j.period = {PeriodMode::given, 4, 4};
    return j;
}

}  // namespace

TEST_CASE("the sparse estimate reads the pixels a full bake writes", "[quality]")
{
    Image tex = two_regions();
    BakeInputs in{&tex, nullptr, nullptr};
    const Job j = lut_job_of();
    const Job ref = reference_job(j, false);
    BakeOptions o;
    o.accuracy_reference = &ref;
    o.accuracy_pixels = 4096;  // every pixel of 64x64 on average once
    auto baked = bake(j, in, o);
    REQUIRE(baked);
    REQUIRE(baked->accuracy);
    // The standalone estimate (building its own tiles) gives the same numbers.
    auto alone = estimate_error(j, in, ref, 4096);
    REQUIRE(alone);
    CHECK(alone->rmse == baked->accuracy->rmse);
    CHECK(alone->max == baked->accuracy->max);
    // And it estimates the whole image's error.
    BakeOptions ro;
    ro.lut_evaluation = LutEvaluation::direct;
    auto full_ref = bake(ref, in, ro);
    REQUIRE(full_ref);
    const double full = full_rmse(baked->refined, full_ref->refined);
    INFO("sparse " << baked->accuracy->rmse << " full " << full);
    CHECK(baked->accuracy->rmse == Approx(full).epsilon(0.25));
}

TEST_CASE("the sparse estimate's differences are the full bakes' at its pixels, bit for bit", "[quality]")
{
    Image tex = two_regions();
    BakeInputs in{&tex, nullptr, nullptr};
    Job j = lut_job_of();
    j.output.samples = 4;  // 2×2 samples a pixel: a pixel's samples must stay together
    const Job ref = reference_job(j, false);
    BakeOptions ro;
    ro.lut_evaluation = LutEvaluation::direct;
    auto full_ref = bake(ref, in, ro);
    REQUIRE(full_ref);
    for (int threads : {1, 3}) {
        INFO("threads " << threads);
        BakeOptions o;
        o.threads = threads;
        o.accuracy_reference = &ref;
        o.accuracy_pixels = 777;  // 24 blocks of 32 and a last one of 9
        auto baked = bake(j, in, o);
        REQUIRE(baked);
        REQUIRE(baked->accuracy);
        const Image& a = baked->refined;
        const Image& b = full_ref->refined;
        REQUIRE(a.width == b.width);
        double sum = 0, max = 0;
        for (int i = 0; i < o.accuracy_pixels; ++i) {
            const auto p = accuracy_pixel(ref.seed, i, a.width, a.height);
            for (int c = 0; c < 3; ++c) {
                const double d = std::fabs(static_cast<double>(a.at(p[0], p[1])[c]) - b.at(p[0], p[1])[c]);
                sum += d * d;
                max = std::max(max, d);
            }
        }
        CHECK(baked->accuracy->samples == 777 * 3);
        CHECK(baked->accuracy->max == max);
        CHECK(baked->accuracy->rmse == std::sqrt(sum / (777 * 3)));
        CHECK(max > 0);
    }
}

TEST_CASE("direct evaluation of a LUT job is the periodic functions, which tiles approach", "[quality][lut]")
{
    Image tex = two_regions();
    BakeInputs in{&tex, nullptr, nullptr};
    Job j = job_of();
    j.lut = LutSpec::with_size(16, 16);
    j.period = {PeriodMode::given, 4, 4};
    BakeOptions direct;
    direct.lut_evaluation = LutEvaluation::direct;
    auto d = bake(j, in, direct);
    REQUIRE(d);
    CHECK(d->luts.empty());
    CHECK(d->counts.lut_samples == 0);
    double prev = 1e9;
    for (int n : {16, 64, 256}) {
        j.lut->size_x = j.lut->size_y = n;
        auto t = bake(j, in, BakeOptions{});
        REQUIRE(t);
        const double e = full_rmse(t->refined, d->refined);
        INFO("N " << n << " rmse vs direct " << e);
        CHECK(e < prev);
        prev = e;
    }
    CHECK(prev < 1e-3);
}

TEST_CASE("octave_tail falls to 0 at the converged count, dropped octaves included", "[quality]")
{
    Image tex = two_regions();
    BakeInputs in{&tex, nullptr, nullptr};
    Job j = job_of();
    auto plan = make_plan(j, in);
    REQUIRE(plan);
    double prev = 2;
    for (int k = 1; k <= kMaxOctaves; ++k) {
        double t = octave_tail(j, *plan, k);
        CHECK(t <= prev);
        CHECK(t >= 0);
        prev = t;
    }
    CHECK(octave_tail(j, *plan, 1) > 0.1);
    CHECK(octave_tail(j, *plan, kReferenceOctaves) == Approx(0).margin(1e-12));
    // Octaves the band limit drops still count in the normalisation (fractal.cpp), so
    // stopping at the visible count still differs from the converged sum.
    const int v = visible_octaves(j, *plan);
    REQUIRE(v < kReferenceOctaves);
    CHECK(octave_tail(j, *plan, v) > 0);
    // Without the band limit every octave counts up to the reference's.
    j.output.band_limit = false;
    auto unlimited = make_plan(j, in);
    REQUIRE(unlimited);
    CHECK(visible_octaves(j, *unlimited) == kReferenceOctaves);
}

TEST_CASE("choose_quality: a looser target never costs more, and respects max_lut_size", "[quality]")
{
    Image tex = two_regions();
    BakeInputs in{&tex, nullptr, nullptr};
    Job j = job_of();
    j.lut = LutSpec{};
    auto plan = make_plan(j, in);
    REQUIRE(plan);
    const QualityModel m = fitted_quality_model();
    double prev_cost = 1e300;
    for (double target : {1e-4, 1e-3, 1e-2, 1e-1}) {
        auto c = choose_quality(m, j, *plan, target, 0.0, 1024);
        REQUIRE(c);
        INFO("target " << target << ": " << to_string(*c));
        CHECK(c->cost <= prev_cost);
        const double nx = std::round(plan->period[0] * c->density), ny = std::round(plan->period[1] * c->density);
        CHECK(nx <= 1024);
        CHECK(ny <= 1024);
        if (c->predicted_rmse > target)  // unreachable target: the most accurate candidate, the densest that fits
            CHECK(std::max(std::round(plan->period[0] * 2 * c->density), std::round(plan->period[1] * 2 * c->density)) >
                  1024);
        prev_cost = c->cost;
    }
}
