// The refinement (eq. 3-5): closed forms, the plan's evaluation counts, determinism
// across threads, hard sizes and magnifications, LUT error against direct evaluation.
#include <catch2/catch.hpp>

#include <algorithm>
#include <cmath>
#include <cstring>

#include "engine/noise_batch.h"
#include "engine/refine.h"
#include "engine/sample.h"
#include "refine_fixtures.h"

using namespace procbake;
using namespace procbake::test;

namespace {

// Reference bilinear magnification written from SPEC §1-2 directly.
double bilinear_ref(const Image& t, double u, double v, int c, WrapMode wrap)
{
    double sx = u - 0.5, sy = v - 0.5;
    double fx = std::floor(sx), fy = std::floor(sy);
    double tx = sx - fx, ty = sy - fy;
    auto at = [&](double i, double j) {
        int64_t x = wrap_index(static_cast<int64_t>(i), t.width, wrap);
        int64_t y = wrap_index(static_cast<int64_t>(j), t.height, wrap);
        return static_cast<double>(t.at(static_cast<int>(x), static_cast<int>(y))[c]);
    };
    return (1 - tx) * (1 - ty) * at(fx, fy) + tx * (1 - ty) * at(fx + 1, fy) + (1 - tx) * ty * at(fx, fy + 1) +
           tx * ty * at(fx + 1, fy + 1);
}

bool same_image(const Image& a, const Image& b)
{
    return a.width == b.width && a.height == b.height && a.channels == b.channels &&
           std::memcmp(a.pixels.data(), b.pixels.data(), a.pixels.size() * sizeof(float)) == 0;
}

}  // namespace

TEST_CASE("eq. 3 with c = 0 is the bilinear texture", "[refine]")
{
    Image tex = checker(9, 7);
    Job j = two_material_job();
    j.interpolation.mode = InterpMode::bilinear;
    j.blend.mode = BlendMode::uniform;
    for (auto& m : j.materials)
        m.coef = 0;
    for (WrapMode wrap : {WrapMode::clamp, WrapMode::repeat, WrapMode::mirror}) {
        j.interpolation.wrap = wrap;
        BakeResult r = run(j, tex);
        REQUIRE(r.refined.width == 36);
        for (int y = 0; y < r.refined.height; ++y)
            for (int x = 0; x < r.refined.width; ++x)
                for (int c = 0; c < 3; ++c) {
                    double u = (x + 0.5) * 9 / 36.0, v = (y + 0.5) * 7 / 28.0;
                    REQUIRE(r.refined.at(x, y)[c] == Approx(bilinear_ref(tex, u, v, c, wrap)).margin(1e-6));
                }
        // Nothing procedural ran: coef 0 everywhere.
        CHECK(r.counts.material[0] == 0);
        CHECK(r.counts.material[1] == 0);
        CHECK(r.counts.f2 == 0);
    }
}

TEST_CASE("fractal interpolation with amplitude 0 is exactly bilinear", "[refine][fractal]")
{
    Image tex = checker(8, 8);
    Job j = two_material_job();
    Job b = j;
    b.interpolation.mode = InterpMode::bilinear;
    j.interpolation.amplitude = 0;
    CHECK(same_image(run(j, tex).refined, run(b, tex).refined));
    CHECK(run(j, tex).counts.r == 0);
}

TEST_CASE("nearest at magnification 1 returns the texture", "[refine]")
{
    Image tex = checker(5, 3);
    Job j;
    j.output.scale = 1;
    j.interpolation.mode = InterpMode::nearest;
    BakeResult r = run(j, tex);
    for (int y = 0; y < 3; ++y)
        for (int x = 0; x < 5; ++x)
            for (int c = 0; c < 3; ++c)
                REQUIRE(r.refined.at(x, y)[c] == tex.at(x, y)[c]);
}

TEST_CASE("a material no texel selects is never evaluated", "[refine][plan]")
{
    Image tex = checker(8, 8);
    Job j = two_material_job();
    MaterialSpec rock;
    rock.function = {FunctionKind::rock, default_params(FunctionKind::rock)};
    rock.coef = 0.9;
    rock.match = Rgb{0.9, 0.0, 0.9};  // magenta: no texel is closer to it
    j.materials.push_back(rock);
    BakeResult r = run(j, tex);
    CHECK(r.counts.material[2] == 0);
    // Exact counts, from the checker's own layout and SPEC §1-2 (not from the plan): a
    // sample evaluates material m once if some corner with a non-zero bilinear weight is
    // an m texel (c > 0 for both), f2 once if any corner has a material, R at 4 corners.
    // Scale 3 puts every third sample on a texel centre, where two bilinear weights are
    // exactly 0: those corners must not count (nor be evaluated).
    for (int scale : {4, 3}) {
        INFO("scale " << scale);
        j.output.scale = scale;
        if (scale != 4)
            r = run(j, tex);
        uint64_t want_m[2] = {0, 0}, want_f2 = 0, want_samples = 0;
        const int W = 8 * scale, H = 8 * scale;  // 8×8 at `scale`, 1 sample per pixel
        for (int y = 0; y < H; ++y)
            for (int x = 0; x < W; ++x) {
                const double u = (x + 0.5) * 8 / W, v = (y + 0.5) * 8 / H;
                const double sx = u - 0.5, sy = v - 0.5, fx = std::floor(sx), fy = std::floor(sy);
                const double tx = sx - fx, ty = sy - fy;
                const double w[4] = {(1 - tx) * (1 - ty), tx * (1 - ty), (1 - tx) * ty, tx * ty};
                bool seen[2] = {false, false};
                for (int k = 0; k < 4; ++k) {
                    if (w[k] == 0.0)
                        continue;
                    const int cx = std::clamp(static_cast<int>(fx) + (k & 1), 0, 7);
                    const int cy = std::clamp(static_cast<int>(fy) + (k >> 1), 0, 7);
                    seen[((cx / 2 + cy / 3) % 2) == 0 ? 0 : 1] = true;  // checker(): water or sand
                }
                want_m[0] += seen[0];
                want_m[1] += seen[1];
                want_f2 += seen[0] || seen[1];
                ++want_samples;
            }
        CHECK(r.counts.samples == want_samples);
        CHECK(r.counts.material[0] == want_m[0]);
        CHECK(r.counts.material[1] == want_m[1]);
        CHECK(r.counts.f2 == want_f2);
        CHECK(r.counts.r == 4 * want_samples);
    }
    j.output.scale = 4;
    REQUIRE(r.plan.materials_used.size() == 2);
    // A uniform blend never evaluates f2.
    j.blend.mode = BlendMode::uniform;
    CHECK(run(j, tex).counts.f2 == 0);
}

TEST_CASE("bakes are bit-identical for 1, 2 and 8 threads", "[refine][determinism]")
{
    Image tex = checker(16, 12);
    Job j = two_material_job();
    BakeResult a = run(j, tex, 1), b = run(j, tex, 2), c = run(j, tex, 8);
    CHECK(same_image(a.refined, b.refined));
    CHECK(same_image(a.refined, c.refined));
    CHECK(a.counts.material == c.counts.material);
    j.lut = LutSpec::with_size(64, 64);
    j.period = {PeriodMode::given, 4, 4};
    BakeResult d = run(j, tex, 1), e = run(j, tex, 8);
    CHECK(same_image(d.refined, e.refined));
}

TEST_CASE("hard sizes: 1x1, 1xN, Nx1 textures and magnifications 1, 2.5, 64, 1/2", "[refine][stability]")
{
    for (auto [w, h] : {std::pair{1, 1}, std::pair{1, 7}, std::pair{7, 1}}) {
        Image tex = checker(w, h);
        for (double scale : {1.0, 2.5, 64.0, 0.5}) {
            Job j = two_material_job();
            j.output.scale = scale;
            if (w * h * scale * scale > 70000)
                continue;
            BakeResult r = run(j, tex);
            REQUIRE(r.refined.width == std::max(1, static_cast<int>(std::lround(w * scale))));
            for (float v : r.refined.pixels)
                REQUIRE(std::isfinite(v));
        }
    }
    // A 1×1 texture with c = 0 is that colour everywhere.
    Image one = checker(1, 1);
    Job j;
    j.output.scale = 64;
    j.interpolation.mode = InterpMode::fractal;
    BakeResult r = run(j, one);
    for (int i = 0; i < r.refined.width * r.refined.height; ++i)
        REQUIRE(r.refined.pixels[static_cast<size_t>(i) * 3] == Approx(one.pixels[0]).margin(1e-7));
}

TEST_CASE("fractal interpolation is continuous across cell borders", "[refine][continuity]")
{
    // A smooth texture at high magnification: neighbouring pixels differ by little,
    // including where the lattice cell changes (every 32 pixels at 32×).
    Image tex(6, 6, 4);
    for (int y = 0; y < 6; ++y)
        for (int x = 0; x < 6; ++x) {
            float* p = tex.at(x, y);
            p[0] = x / 5.0f;
            p[1] = y / 5.0f;
            p[2] = 0.5f;
            p[3] = 1;
        }
    Job j;
    j.output.scale = 32;
    j.interpolation.mode = InterpMode::fractal;
    BakeResult r = run(j, tex);
    double worst = 0;
    for (int y = 0; y < r.refined.height; ++y)
        for (int x = 1; x < r.refined.width; ++x)
            worst = std::max(worst, static_cast<double>(std::fabs(r.refined.at(x, y)[0] - r.refined.at(x - 1, y)[0])));
    // Bilinear steps 0.2/32 = 0.00625 per pixel; the fractal weights may steepen that,
    // never jump.
    CHECK(worst < 0.05);
}

TEST_CASE("LUT error against direct evaluation falls as the tile grows", "[refine][lut]")
{
    Image tex = checker(16, 16);
    Job j = two_material_job();
    double prev = 1e9;
    for (int n : {16, 64, 256}) {
        j.lut = LutSpec::with_size(n, n);
        j.period = {PeriodMode::given, 4, 4};
        BakeResult r = run(j, tex);
        const ErrorStats* bake_err = nullptr;
        for (const auto& e : r.lut_errors)
            if (e.name == "bake")
                bake_err = &e;
        REQUIRE(bake_err);
        INFO("N = " << n << " rmse " << bake_err->rmse);
        CHECK(bake_err->rmse < prev);
        prev = bake_err->rmse;
        CHECK(r.counts.lut_samples > 0);
    }
    CHECK(prev < 0.01);
}

TEST_CASE("samples per pixel 1, 4, 16 evaluate that many points on a stratified grid", "[refine]")
{
    Image tex = checker(4, 4);
    for (int spp : {1, 4, 16}) {
        Job j = two_material_job();
        j.output.samples = spp;
        BakeResult r = run(j, tex);
        CHECK(r.plan.samples == spp);
        CHECK(r.counts.samples == static_cast<uint64_t>(spp) * 16 * 16);
    }
    // With c = 0 and a bilinear ramp, averaging a 2×2 grid of a linear function equals
    // the value at the pixel centre.
    Image ramp(4, 1, 4);
    for (int x = 0; x < 4; ++x) {
        float* p = ramp.at(x, 0);
        p[0] = x / 3.0f;
        p[1] = p[2] = 0;
        p[3] = 1;
    }
    Job j;
    j.output.scale = 4;
    j.output.samples = 4;
    BakeResult a = run(j, ramp);
    j.output.samples = 1;
    BakeResult b = run(j, ramp);
    for (int x = 2; x < 14; ++x)
        CHECK(a.refined.at(x, 0)[0] == Approx(b.refined.at(x, 0)[0]).margin(1e-6));
}

TEST_CASE("a bake split into regions is bit-identical to the whole bake", "[refine][determinism]")
{
    Image tex = checker(10, 7);
    Job j = two_material_job();
    j.output.scale = 3;
    j.outputs.height = j.outputs.normal = true;
    BakeInputs in{&tex, nullptr, nullptr};
    auto whole = bake(j, in, BakeOptions{});
    REQUIRE(whole.ok());
    const int W = whole->refined.width, H = whole->refined.height;
    // Uneven tiles, including 1-pixel ones at the borders, baked in reverse order.
    const int xs[] = {0, 1, 13, W - 1, W}, ys[] = {0, 8, H - 1, H};
    for (int b = 2; b >= 0; --b)
        for (int a = 3; a >= 0; --a) {
            BakeOptions o;
            o.threads = 1 + (a + b) % 3;
            o.region = Region{xs[a], ys[b], xs[a + 1], ys[b + 1]};
            auto t = bake(j, in, o);
            REQUIRE(t.ok());
            for (int y = ys[b]; y < ys[b + 1]; ++y)
                for (int x = xs[a]; x < xs[a + 1]; ++x) {
                    const int tx = x - xs[a], ty = y - ys[b];
                    for (int c = 0; c < whole->refined.channels; ++c)
                        REQUIRE(t->refined.at(tx, ty)[c] == whole->refined.at(x, y)[c]);
                    REQUIRE(t->height.at(tx, ty)[0] == whole->height.at(x, y)[0]);
                    for (int c = 0; c < 3; ++c)
                        REQUIRE(t->normal.at(tx, ty)[c] == whole->normal.at(x, y)[c]);
                }
        }
    BakeOptions bad;
    bad.region = Region{0, 0, W + 1, 2};
    auto e = bake(j, in, bad);
    REQUIRE_FALSE(e.ok());
    CHECK(e.error().message.find("region") != std::string::npos);
}

TEST_CASE("precision fast: within 1e-6 of exact, the same evaluations, thread-independent", "[refine][precision]")
{
    // water (fBm) and sand (turbulence) have fast kernels, so does R's fBm; the blend
    // is linear in the pattern values with coefficients ≤ 1, so the bake moves by at
    // most the patterns' bound (1e-6 × amplitude sum ≤ 2e-6, then halved by the
    // [-1, 1] → [0, 1] map) plus float rounding of the stored pixels.
    // Both the periodic job (every default job, SPEC §5) and an aperiodic one (period
    // "none") run the fast kernels.
    Image tex = checker(16, 12);
    Job j = two_material_job();
    const bool have_fast = fast_noise_target().rfind("none", 0) != 0;
    for (PeriodMode mode : {PeriodMode::automatic, PeriodMode::none}) {
        j.period.mode = mode;
        j.precision = NoisePrecision::exact;
        BakeResult exact = run(j, tex, 1);
        j.precision = NoisePrecision::fast;
        BakeResult fast = run(j, tex, 1), fast8 = run(j, tex, 8);
        CHECK(same_image(fast.refined, fast8.refined));
        CHECK(fast.counts.material == exact.counts.material);
        CHECK(fast.counts.r == exact.counts.r);
        double worst = 0;
        for (size_t i = 0; i < exact.refined.pixels.size(); ++i)
            worst = std::max(worst, std::fabs(static_cast<double>(fast.refined.pixels[i]) - exact.refined.pixels[i]));
        std::printf("precision fast vs exact (%s): max |difference| %.3g over %zu values (fast kernel: %s)\n",
                    mode == PeriodMode::none ? "period none" : "periodic", worst, exact.refined.pixels.size(),
                    fast_noise_target().c_str());
        INFO((mode == PeriodMode::none ? "period none" : "periodic"));
        CHECK(worst <= 2e-6);
        if (have_fast)
            CHECK(worst > 0);  // the fast path really ran
        else
            CHECK(same_image(fast.refined, exact.refined));
    }
}

TEST_CASE("every pixel of a bake is written: buffers poisoned at allocation keep no poison", "[refine][buffer]")
{
    // The output, height and normal images are allocated without zero fill
    // (Image::uninitialized); with poisoning on, a pixel the bake forgot holds the poison
    // NaN instead of a plausible 0.
    set_buffer_poison(true);
    struct Off {
        ~Off() { set_buffer_poison(false); }
    } off;
    auto poisoned = [](const Image& img) {
        size_t n = 0;
        for (float v : img.pixels) {
            uint32_t b;
            std::memcpy(&b, &v, 4);
            n += b == kBufferPoison;
        }
        return n;
    };
    Image tex = checker(10, 7);
    Job j = two_material_job();
    j.output.scale = 3;
    j.outputs.height = j.outputs.normal = true;
    BakeInputs in{&tex, nullptr, nullptr};
    for (bool lut : {false, true}) {
        j.lut = lut ? std::optional<LutSpec>(LutSpec::with_size(32, 32)) : std::nullopt;
        for (Region reg : {Region{0, 0, 30, 21}, Region{0, 0, 1, 1}, Region{29, 20, 30, 21}, Region{3, 5, 17, 6},
                           Region{7, 0, 8, 21}}) {
            for (int threads : {1, 3}) {
                INFO("lut " << lut << " region x [" << reg.x0 << ", " << reg.x1 << ") y [" << reg.y0 << ", " << reg.y1
                            << ") threads " << threads);
                BakeOptions o;
                o.threads = threads;
                o.region = reg;
                o.tile_cache = false;  // fresh tiles, allocated while poisoning is on
                auto r = bake(j, in, o);
                REQUIRE(r.ok());
                REQUIRE(r->refined.width == reg.width());
                CHECK(poisoned(r->refined) == 0);
                CHECK(poisoned(r->height) == 0);
                CHECK(poisoned(r->normal) == 0);
                // The tiles' values are unset buffers too (lut.h): every texel written,
                // each value a 16-bit code over 65535.
                for (const auto& t : r->luts) {
                    size_t bad = 0;
                    for (size_t i = 0; i < t->values.size(); ++i) {
                        uint32_t w[2];
                        std::memcpy(w, &t->values[i], 8);
                        bad += w[0] == kBufferPoison || w[1] == kBufferPoison || t->values[i] != t->code(i) / 65535.0;
                    }
                    INFO(t->name);
                    CHECK(bad == 0);
                }
            }
        }
    }
    // Above kHugeBufferBytes (the huge-page mapping): 1024 x 1032 RGB floats are 12 MiB.
    Job big = two_material_job();
    big.interpolation.mode = InterpMode::bilinear;
    big.output = {};
    big.output.width = 1024;
    big.output.height = 1032;
    big.output.stretch = true;
    big.outputs.height = true;
    auto r = bake(big, in, BakeOptions{});
    REQUIRE(r.ok());
    REQUIRE(r->refined.pixels.size() * sizeof(float) >= kHugeBufferBytes);
    CHECK(poisoned(r->refined) == 0);
    CHECK(poisoned(r->height) == 0);
}

TEST_CASE("error figures (each LUT tile, whole pixels, the accuracy estimate) are the same for 1, 2 and 7 threads",
          "[refine][determinism][lut]")
{
    Image tex = checker(16, 12);
    Job j = two_material_job();
    j.lut = LutSpec::with_size(64, 64);
    j.period = {PeriodMode::given, 4, 4};
    const Job ref = [&] {
        Job r = j;
        r.lut.reset();
        return r;
    }();
    BakeInputs in{&tex, nullptr, nullptr};
    std::vector<BakeResult> rs;
    for (int threads : {1, 2, 7}) {
        BakeOptions o;
        o.threads = threads;
        o.accuracy_reference = &ref;
        o.accuracy_pixels = 999;
        auto r = bake(j, in, o);
        REQUIRE(r.ok());
        REQUIRE(r->accuracy);
        rs.push_back(std::move(*r));
    }
    const BakeResult& one = rs[0];
    // One figure per tile, in the tiles' order, then "bake".
    REQUIRE(one.lut_errors.size() == one.luts.size() + 1);
    for (size_t k = 0; k < one.luts.size(); ++k) {
        CHECK(one.lut_errors[k].name == one.luts[k]->name);
        CHECK(one.lut_errors[k].samples == 4096);
        CHECK(one.lut_errors[k].rmse > 0);
    }
    CHECK(one.lut_errors.back().name == "bake");
    CHECK(one.accuracy->samples == 3 * 999);
    for (const BakeResult& r : rs) {
        REQUIRE(r.lut_errors.size() == one.lut_errors.size());
        for (size_t k = 0; k < r.lut_errors.size(); ++k) {
            INFO(r.lut_errors[k].name);
            CHECK(r.lut_errors[k].rmse == one.lut_errors[k].rmse);
            CHECK(r.lut_errors[k].max == one.lut_errors[k].max);
            CHECK(r.lut_errors[k].samples == one.lut_errors[k].samples);
        }
        CHECK(r.accuracy->rmse == one.accuracy->rmse);
        CHECK(r.accuracy->max == one.accuracy->max);
    }
    // The standalone estimate on 3 threads: the same numbers as the bake's.
    auto alone = estimate_error(j, in, ref, 999, LutEvaluation::tiles, 3);
    REQUIRE(alone);
    CHECK(alone->rmse == one.accuracy->rmse);
    CHECK(alone->max == one.accuracy->max);
}

TEST_CASE("rows composed across SIMD lanes equal the sample-by-sample composition bit for bit", "[refine][determinism]")
{
    // A whole bake composes each run of samples that share a cell across lanes
    // (refine_row_simd.cpp): runs of 8 at scale 8, of 64 (several vectors and a padded
    // tail) at scale 64, whole rows for a 1×1 texture. A bake of a 1-pixel-wide region
    // has rows of one sample, which go sample by sample: every column of it must match.
    // Blends uniform and non-uniform, tinted and explicit ramps, with the bump height.
    auto check = [](const Image& tex, Job j) {
        j.outputs.height = true;
        BakeInputs in{&tex, nullptr, nullptr};
        auto whole = bake(j, in, BakeOptions{});
        REQUIRE(whole.ok());
        const int W = whole->refined.width, H = whole->refined.height;
        for (int x = 0; x < W; x += std::max(1, W / 23)) {
            BakeOptions o;
            o.region = Region{x, 0, x + 1, H};
            auto col = bake(j, in, o);
            REQUIRE(col.ok());
            for (int y = 0; y < H; ++y) {
                INFO("x " << x << " y " << y << " of " << W << "x" << H);
                for (int c = 0; c < whole->refined.channels; ++c)
                    REQUIRE(col->refined.at(0, y)[c] == whole->refined.at(x, y)[c]);
                REQUIRE(col->height.at(0, y)[0] == whole->height.at(x, y)[0]);
            }
        }
    };
    Job j = two_material_job();
    Job explicit_ramps = j;
    for (auto& m : explicit_ramps.materials) {
        m.ramp.tinted = false;
        m.ramp.c0 = Rgb{0.1, 0.2, 0.05};
        m.ramp.c1 = Rgb{0.9, 0.7, 0.3};
    }
    for (int scale : {8, 64}) {
        INFO("scale " << scale);
        Image tex = checker(scale == 8 ? 7 : 3, 3);
        j.output.scale = explicit_ramps.output.scale = scale;
        j.blend.mode = BlendMode::nonuniform;
        check(tex, j);
        j.blend.mode = BlendMode::uniform;
        check(tex, j);
        check(tex, explicit_ramps);
    }
    Image one = checker(1, 1);
    j.output.scale = 40;
    check(one, j);
}

TEST_CASE("the whole-pixel LUT error is the difference of the LUT bake and the direct bake, for any region",
          "[refine][lut]")
{
    // The reference: both bakes of the whole output, their channel differences summed as
    // the stage sums them (squares per row, rows in order). The stage reads the LUT side
    // from the refine stage's rows where the region holds them whole: a whole bake, a
    // strip of rows, a single pixel (nothing reused) and a bake with heights (its refine
    // rows also computed heights) must all give these figures.
    Image tex = checker(9, 7);
    Job j = two_material_job();
    j.output.scale = 3;
    j.lut = LutSpec::with_size(16, 16);
    j.period = {PeriodMode::given, 3, 7};
    BakeInputs in{&tex, nullptr, nullptr};
    auto whole_lut = bake(j, in, BakeOptions{});
    BakeOptions d;
    d.lut_evaluation = LutEvaluation::direct;
    auto whole_direct = bake(j, in, d);
    REQUIRE(whole_lut.ok());
    REQUIRE(whole_direct.ok());
    const Image &a = whole_lut->refined, &b = whole_direct->refined;
    double sum2 = 0, max = 0;
    for (int y = 0; y < a.height; ++y) {
        double row = 0;
        for (int x = 0; x < a.width; ++x)
            for (int c = 0; c < 3; ++c) {
                const double e = std::fabs(static_cast<double>(a.at(x, y)[c]) - b.at(x, y)[c]);
                row += e * e;
                max = std::max(max, e);
            }
        sum2 += row;
    }
    const double n = 3.0 * a.width * a.height, rmse = std::sqrt(sum2 / n);
    REQUIRE(max > 0);  // the tiles are coarse: the two bakes differ
    const int W = a.width, H = a.height;
    for (Region reg : {Region{0, 0, W, H}, Region{0, 4, W, 9}, Region{5, 6, 6, 7}, Region{0, H - 1, W, H}}) {
        for (bool heights : {false, true}) {
            INFO("region x [" << reg.x0 << ", " << reg.x1 << ") y [" << reg.y0 << ", " << reg.y1 << ") heights "
                              << heights);
            Job jr = j;
            jr.outputs.height = jr.outputs.normal = heights;
            BakeOptions o;
            o.threads = 2;
            o.region = reg;
            auto r = bake(jr, in, o);
            REQUIRE(r.ok());
            REQUIRE_FALSE(r->lut_errors.empty());
            const ErrorStats& e = r->lut_errors.back();
            REQUIRE(e.name == "bake");
            CHECK(e.samples == static_cast<int64_t>(n));
            CHECK(e.max == max);
            CHECK(e.rmse == rmse);
        }
    }
}
