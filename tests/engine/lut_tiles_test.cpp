// LUT tiles as bake() builds them (engine/src/refine_functions.cpp build_tiles: the rows
// of all of a plan's tiles handed out to one pool of threads, a few rows at a time) against
// an independent evaluation: every texel is quantize16 of pattern_value at its centre
// ((a + 0.5)·P_x/N_x, (b + 0.5)·P_y/N_y), one point at a time through the scalar
// reference, for any thread count and for tile sizes that are not a multiple of the rows
// handed out at once.
#include <catch2/catch.hpp>

#include <string>

#include "engine/image_io.h"
#include "engine/refine.h"

using namespace procbake;

namespace {

// A w×h texture of the three materials' match colours in vertical bands.
Image three_band_texture(int w, int h)
{
    Image img(w, h, 4, ColorSpace::linear);
    const float c[3][3] = {{0.03f, 0.08f, 0.35f}, {0.5f, 0.4f, 0.16f}, {0.07f, 0.3f, 0.05f}};
    for (int y = 0; y < h; ++y)
        for (int x = 0; x < w; ++x) {
            float* p = img.at(x, y);
            const int m = (x * 3) / w;
            p[0] = c[m][0];
            p[1] = c[m][1];
            p[2] = c[m][2];
            p[3] = 1.0f;
        }
    return img;
}

Job three_material_job(int nx, int ny)
{
    Job j;
    j.output.scale = 2;
    j.interpolation.mode = InterpMode::fractal;
    const FunctionKind kinds[3] = {FunctionKind::water, FunctionKind::sand, FunctionKind::grass};
    const Rgb match[3] = {{0.03, 0.08, 0.35}, {0.5, 0.4, 0.16}, {0.07, 0.3, 0.05}};
    for (int m = 0; m < 3; ++m) {
        MaterialSpec s;
        s.function = {kinds[m], default_params(kinds[m])};
        s.coef = 0.5;
        s.match = match[m];
        j.materials.push_back(s);
    }
    j.blend.mode = BlendMode::nonuniform;
    j.lut = LutSpec::with_size(nx, ny);
    j.period = {PeriodMode::given, 4, 3};
    j.seed = 11;
    return j;
}

// The pattern a tile of this name tabulates.
const Pattern& pattern_of(const PlanFunctions& f, const std::string& name)
{
    if (name == "lut_f2")
        return f.f2;
    if (name == "lut_r")
        return f.r;
    REQUIRE(name.rfind("lut_f_", 0) == 0);
    return f.material.at(static_cast<size_t>(std::stoi(name.substr(6))));
}

}  // namespace

TEST_CASE("LUT tiles built on a shared pool of threads are each texel's pattern value, for any thread count",
          "[refine][lut][determinism]")
{
    const Image tex = three_band_texture(9, 6);
    BakeInputs in{&tex, nullptr, nullptr};
    // 37 × 23: rows not a multiple of the block handed out, columns not a power of two.
    for (auto [nx, ny] : {std::pair{37, 23}, std::pair{16, 1}, std::pair{1, 5}}) {
        const Job j = three_material_job(nx, ny);
        for (int threads : {1, 2, 3, 8}) {
            INFO("tile " << nx << "x" << ny << ", threads " << threads);
            BakeOptions o;
            o.threads = threads;
            o.tile_cache = false;  // every tile built by this bake
            auto r = bake(j, in, o);
            REQUIRE(r.ok());
            // Three materials, f2 and R.
            REQUIRE(r->luts.size() == 5);
            const PlanFunctions f = plan_functions(j, r->plan);
            for (const auto& t : r->luts) {
                INFO(t->name);
                REQUIRE(t->size_x == nx);
                REQUIRE(t->size_y == ny);
                const Pattern& p = pattern_of(f, t->name);
                size_t wrong = 0;
                for (int b = 0; b < ny; ++b)
                    for (int a = 0; a < nx; ++a) {
                        const double x = (a + 0.5) * (t->period_x / nx), y = (b + 0.5) * (t->period_y / ny);
                        const uint16_t want = quantize16(pattern_value(p, x, y, 0.0, 2));
                        const size_t i = static_cast<size_t>(b) * nx + a;
                        wrong += t->code(i) != want || t->values[i] != want / 65535.0;
                    }
                CHECK(wrong == 0);
            }
        }
    }
}

TEST_CASE("a bake that finds some of its tiles in the cache builds the others and places each where it belongs",
          "[refine][lut]")
{
    const Image tex = three_band_texture(9, 6);
    BakeInputs in{&tex, nullptr, nullptr};
    Job a = three_material_job(24, 20);
    a.seed = 29;  // tiles no other test caches
    BakeOptions cached;
    cached.threads = 2;
    auto ra = bake(a, in, cached);  // a's five tiles now cached
    REQUIRE(ra.ok());
    // b bakes rock where a baked sand: that tile is built, the four others come from the cache.
    Job b = a;
    b.materials[1].function = {FunctionKind::rock, default_params(FunctionKind::rock)};
    auto r = bake(b, in, cached);
    REQUIRE(r.ok());
    BakeOptions fresh = cached;
    fresh.tile_cache = false;
    auto want = bake(b, in, fresh);
    REQUIRE(want.ok());
    REQUIRE(r->luts.size() == 5);
    REQUIRE(want->luts.size() == 5);
    for (size_t k = 0; k < r->luts.size(); ++k) {
        INFO(want->luts[k]->name);
        CHECK(r->luts[k]->name == want->luts[k]->name);
        CHECK(r->luts[k]->values == want->luts[k]->values);
        // The unchanged tiles are a's own objects, shared; rock's is new.
        CHECK((r->luts[k] == ra->luts[k]) == (k != 1));
    }
    CHECK(r->luts[1]->name == "lut_f_1_rock");
    CHECK(r->refined.pixels == want->refined.pixels);
}

TEST_CASE("a tile's code(i) gives back every 16-bit code its value was made from", "[lut]")
{
    LutTile t = lut_tile_shell("t", 256, 256, {1.0, 1.0});
    REQUIRE(t.values.size() == 65536);
    for (size_t k = 0; k < t.values.size(); ++k)
        t.values[k] = static_cast<double>(65535 - k) / 65535.0;
    size_t wrong = 0;
    for (size_t k = 0; k < t.values.size(); ++k)
        wrong += t.code(k) != 65535 - k;
    CHECK(wrong == 0);
}
