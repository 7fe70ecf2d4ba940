// refine_row (engine/src/refine_row.cpp, internal) over a whole row against the same
// samples refined one at a time (a row of one: no runs shared between samples, every
// corner looked up afresh, every function evaluated for that sample alone), compared bit
// for bit (memcmp) in double, with the evaluation counts. The row's shortcuts (runs of
// samples in one cell found as the samples are placed, the needs listed per run, R's batch
// ordered corner by corner, runs composed across lanes) must not change a bit, for exact
// and fast precision alike (a point's value may not depend on its batch).
#include <catch2/catch.hpp>

#include <cmath>
#include <cstring>
#include <random>
#include <vector>

#include "../../engine/src/refine_internal.h"
#include "engine/refine.h"
#include "simd_targets_test_util.h"

using namespace procbake;

namespace {

// A w×h texture of two colours (the materials' match colours) in blocks of 2×3 texels,
// with alpha varying by texel; `height` gets a heightfield in [0, 1] when not null.
Image two_colour_texture(int w, int h, Image* height)
{
    Image img(w, h, 4, ColorSpace::linear);
    if (height)
        *height = Image(w, h, 1, ColorSpace::data);
    for (int y = 0; y < h; ++y)
        for (int x = 0; x < w; ++x) {
            float* p = img.at(x, y);
            const bool water = ((x / 2 + y / 3) % 2) == 0;
            p[0] = water ? 0.03f : 0.5f;
            p[1] = water ? 0.08f : 0.4f;
            p[2] = water ? 0.35f : 0.16f;
            p[3] = 0.5f + 0.5f * static_cast<float>((x * 7 + y * 3) % 5) / 4.0f;
            if (height)
                height->at(x, y)[0] = static_cast<float>((x * 5 + y * 11) % 9) / 8.0f;
        }
    return img;
}

Job base_job()
{
    Job j;
    MaterialSpec water;
    water.function = {FunctionKind::water, default_params(FunctionKind::water)};
    water.coef = 0.4;
    water.match = Rgb{0.03, 0.08, 0.35};
    MaterialSpec sand;
    sand.function = {FunctionKind::fbm, default_params(FunctionKind::fbm)};
    sand.coef = 0.5;
    sand.match = Rgb{0.5, 0.4, 0.16};
    sand.ramp.tinted = false;
    sand.ramp.c0 = Rgb{0.1, 0.2, 0.05};
    sand.ramp.c1 = Rgb{0.9, 0.7, 0.3};
    j.materials = {water, sand};
    j.blend.mode = BlendMode::nonuniform;
    j.seed = 11;
    return j;
}

// Bake row y's sample positions (SPEC §1: pixel x's sub-sample (a, b) at
// (x + (a + 0.5)/n, y + (b + 0.5)/n) output pixels), written here from the spec.
void bake_row_points(const Plan& plan, int y, std::vector<double>& us, std::vector<double>& vs)
{
    const int n = plan.sample_grid;
    const double sx = static_cast<double>(plan.tex_w) / plan.out_w, sy = static_cast<double>(plan.tex_h) / plan.out_h;
    for (int x = 0; x < plan.out_w; ++x)
        for (int b = 0; b < n; ++b)
            for (int a = 0; a < n; ++a) {
                us.push_back((x + (a + 0.5) / n) * sx);
                vs.push_back((y + (b + 0.5) / n) * sy);
            }
}

// Points no bake row has: texel centres (zero weights), cell edges, outside the texture
// (wrapped or clamped onto the edge texels), runs broken by one sample elsewhere.
void odd_points(const Plan& plan, std::vector<double>& us, std::vector<double>& vs)
{
    std::mt19937_64 rng(5);
    std::uniform_real_distribution<double> d(-2.0, plan.tex_w + 2.0), e(-2.0, plan.tex_h + 2.0);
    for (int i = 0; i < 200; ++i) {
        double u = d(rng), v = e(rng);
        if (i % 5 == 0)
            u = std::floor(u) + 0.5;  // a texel centre: tx = 0
        if (i % 7 == 0)
            v = std::floor(v) + 0.5;
        if (i % 11 == 0)
            u = -1.75;  // left of the texture
        for (int r = 0; r < 1 + i % 4; ++r) {  // short runs in one cell
            us.push_back(u + 0.01 * r);
            vs.push_back(v);
        }
    }
}


// Every test point refined as one row and one sample at a time: the same bits and counts.
void check_row_against_singles(const Job& job, const Image& tex, const Image* height)
{
    BakeInputs in{&tex, height, nullptr};
    auto plan = make_plan(job, in);
    REQUIRE(plan.ok());
    const Sources src = make_sources(job, *plan);
    const Context cx = make_context(job, *plan, in, nullptr);
    const bool want_height = plan->eval_height;
    std::vector<std::vector<double>> rows_u, rows_v;
    for (int y : {0, plan->out_h / 2, plan->out_h - 1}) {
        rows_u.emplace_back();
        rows_v.emplace_back();
        bake_row_points(*plan, y, rows_u.back(), rows_v.back());
    }
    rows_u.emplace_back();
    rows_v.emplace_back();
    odd_points(*plan, rows_u.back(), rows_v.back());
    RowScratch rs_row, rs_one;
    for (size_t r = 0; r < rows_u.size(); ++r) {
        const auto& us = rows_u[r];
        const auto& vs = rows_v[r];
        Counters c_row = EvalCounts{}, c_one = EvalCounts{};
        c_row.material.assign(job.materials.size(), 0);
        c_one.material.assign(job.materials.size(), 0);
        const size_t n = us.size();
        std::vector<double> row(4 * n), one(4 * n), row_h(n), one_h(n);
        refine_row(cx, src, c_row, us.data(), vs.data(), n, want_height, job.precision, rs_row,
                   {row.data(), row_h.data()});
        for (size_t i = 0; i < n; ++i)
            refine_row(cx, src, c_one, &us[i], &vs[i], 1, want_height, job.precision, rs_one, {&one[4 * i], &one_h[i]});
        for (size_t i = 0; i < n; ++i) {
            INFO("row " << r << " sample " << i << " at (" << us[i] << ", " << vs[i] << ")");
            REQUIRE(std::memcmp(&row[4 * i], &one[4 * i], 4 * sizeof(double)) == 0);
            if (want_height)
                REQUIRE(std::memcmp(&row_h[i], &one_h[i], sizeof(double)) == 0);
        }
        REQUIRE(c_row.material == c_one.material);
        REQUIRE(c_row.f2 == c_one.f2);
        REQUIRE(c_row.r == c_one.r);
        REQUIRE(c_row.samples == c_one.samples);
    }
}

void check_rows()
{
    // Textures 1×1, 5×3 and 9×4 (odd widths); magnifications 1, 64 and non-integer (rows
    // crossing texel edges at 2.37 and 0.6 pixels per texel); 1 and 16 samples per pixel;
    // the three interpolations, the three wraps, uniform and non-uniform blends; exact and
    // fast precision; with a heightfield (3-D domain, bump height) and without.
    struct Size {
        int tw, th, ow, oh, samples;
    };
    const Size sizes[] = {{1, 1, 3, 2, 1}, {5, 3, 5, 3, 1}, {5, 3, 320, 3, 1}, {9, 4, 21, 9, 16}, {9, 4, 5, 3, 4}};
    for (const Size& sz : sizes)
        for (InterpMode mode : {InterpMode::nearest, InterpMode::bilinear, InterpMode::fractal})
            for (WrapMode wrap : {WrapMode::clamp, WrapMode::repeat, WrapMode::mirror})
                for (int variant = 0; variant < 4; ++variant) {
                    Job j = base_job();
                    j.output.width = sz.ow;
                    j.output.height = sz.oh;
                    j.output.stretch = true;
                    j.output.samples = sz.samples;
                    j.interpolation.mode = mode;
                    j.interpolation.wrap = wrap;
                    j.blend.mode = variant % 2 ? BlendMode::uniform : BlendMode::nonuniform;
                    j.precision = variant >= 2 ? NoisePrecision::fast : NoisePrecision::exact;
                    const bool with_height = variant == 1 || variant == 2;
                    j.outputs.height = with_height;
                    INFO(sz.tw << "x" << sz.th << " -> " << sz.ow << "x" << sz.oh << " samples " << sz.samples
                               << " mode " << static_cast<int>(mode) << " wrap " << static_cast<int>(wrap)
                               << " variant " << variant);
                    Image hf;
                    const Image tex = two_colour_texture(sz.tw, sz.th, with_height ? &hf : nullptr);
                    check_row_against_singles(j, tex, with_height ? &hf : nullptr);
                }
}

}  // namespace

TEST_CASE("a row refines every sample to the bits of that sample refined alone, on every SIMD target", "[refine][row]")
{
    procbake::test::on_every_simd_target(check_rows);
}

TEST_CASE("a bake's refined and height images are the same baked whole and as a region with an apron", "[refine][row]")
{
    // With one sample a pixel and no apron (the whole image), bake_row writes a row's
    // values straight into the outputs; a region inside the image has the normals'
    // one-pixel apron of heights and takes the general per-pixel sums.
    for (int samples : {1, 4}) {
        Job j = base_job();
        j.output.scale = 7.5;
        j.output.samples = samples;
        j.interpolation.mode = InterpMode::fractal;
        j.outputs.height = true;
        j.outputs.normal = true;
        Image hf;
        const Image tex = two_colour_texture(9, 5, &hf);
        BakeInputs in{&tex, &hf, nullptr};
        auto whole = bake(j, in, BakeOptions{});
        REQUIRE(whole.ok());
        const int W = whole->refined.width, H = whole->refined.height;
        BakeOptions o;
        o.region = Region{1, 1, W - 1, H - 1};
        auto part = bake(j, in, o);
        REQUIRE(part.ok());
        for (int y = 1; y < H - 1; ++y)
            for (int x = 1; x < W - 1; ++x) {
                INFO("samples " << samples << " pixel " << x << ", " << y);
                REQUIRE(std::memcmp(whole->refined.at(x, y), part->refined.at(x - 1, y - 1),
                                    static_cast<size_t>(whole->refined.channels) * sizeof(float)) == 0);
                REQUIRE(std::memcmp(whole->height.at(x, y), part->height.at(x - 1, y - 1), sizeof(float)) == 0);
            }
    }
}
