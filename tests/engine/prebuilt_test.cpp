// BakeOptions' prebuilt inputs (engine/refine.h): the strips of one streamed bake share
// the measured bake's LUT tiles and plan; what does not fit the job is ignored.
#include <catch2/catch.hpp>

#include <algorithm>
#include <cstring>
#include <memory>

#include "engine/refine.h"
#include "refine_fixtures.h"

using namespace procbake;
using namespace procbake::test;

TEST_CASE("prebuilt LUT tiles are used as they are; a list that does not fit is ignored", "[refine][lut]")
{
    Image tex = checker(16, 12);
    Job j = two_material_job();
    j.lut = LutSpec::with_size(64, 64);
    j.period = {PeriodMode::given, 4, 4};
    BakeResult whole = run(j, tex, 1);
    REQUIRE(!whole.luts.empty());
    BakeInputs in{&tex, nullptr, nullptr};
    BakeOptions o;
    o.region = Region{0, 8, whole.plan.out_w, 24};
    o.prebuilt_luts = &whole.luts;
    auto strip = bake(j, in, o);
    REQUIRE(strip);
    REQUIRE(strip->luts.size() == whole.luts.size());
    for (size_t i = 0; i < whole.luts.size(); ++i)
        CHECK(strip->luts[i].get() == whole.luts[i].get());  // the same tiles, not copies
    for (int y = 8; y < 24; ++y)
        CHECK(std::memcmp(strip->refined.at(0, y - 8), whole.refined.at(0, y),
                          sizeof(float) * whole.refined.channels * whole.plan.out_w) == 0);
    // Tiles of another size: not taken, the bake builds (or looks up) its own.
    Job other = j;
    other.lut = LutSpec::with_size(32, 32);
    other.period = {PeriodMode::given, 4, 4};
    BakeResult small = run(other, tex, 1);
    o.prebuilt_luts = &small.luts;
    auto again = bake(j, in, o);
    REQUIRE(again);
    for (size_t i = 0; i < whole.luts.size(); ++i) {
        CHECK(again->luts[i]->size_x == 64);
        CHECK(again->luts[i]->size_y == 64);
        CHECK(again->luts[i]->values == whole.luts[i]->values);
    }
    CHECK(std::memcmp(again->refined.pixels.data(), strip->refined.pixels.data(),
                      strip->refined.pixels.size() * sizeof(float)) == 0);
}

TEST_CASE("a prebuilt plan is used as it is, its texel table shared; one of another size is ignored", "[refine]")
{
    Image tex = checker(16, 12);
    const Job j = two_material_job();
    const BakeResult whole = run(j, tex, 1);
    BakeInputs in{&tex, nullptr, nullptr};
    BakeOptions o;
    o.threads = 2;
    o.region = Region{0, 8, whole.plan.out_w, 24};
    auto same_rows = [&](const BakeResult& strip) {
        for (int y = 8; y < 24; ++y)
            if (std::memcmp(strip.refined.at(0, y - 8), whole.refined.at(0, y),
                            sizeof(float) * whole.refined.channels * whole.plan.out_w) != 0)
                return false;
        return true;
    };
    // The whole bake's own plan: the strip's rows are the whole bake's, bit for bit.
    o.prebuilt_plan = &whole.plan;
    auto strip = bake(j, in, o);
    REQUIRE(strip);
    CHECK(same_rows(*strip));
    REQUIRE(whole.plan.texels);
    CHECK(strip->plan.texels == whole.plan.texels);  // the same table, not a copy
    // Taken as it is: a plan whose texels all select sand bakes sand where water was.
    Plan sand = whole.plan;
    auto all_sand = std::make_shared<Plan::Texels>(*whole.plan.texels);
    std::fill(all_sand->material.begin(), all_sand->material.end(), 1);
    std::fill(all_sand->coef.begin(), all_sand->coef.end(), j.materials[1].coef);
    sand.texels = all_sand;
    o.prebuilt_plan = &sand;
    auto forced = bake(j, in, o);
    REQUIRE(forced);
    CHECK(forced->plan.texels == sand.texels);
    CHECK_FALSE(same_rows(*forced));
    // Plans that do not fit are not taken: the bake makes its own.
    auto refused = [&](const Plan& wrong) {
        o.prebuilt_plan = &wrong;
        auto again = bake(j, in, o);
        REQUIRE(again);
        return again->plan.tex_w == 16 && again->plan.out_w == whole.plan.out_w && again->plan.texels &&
               again->plan.texels != whole.plan.texels && same_rows(*again);
    };
    Image small = checker(8, 6);
    CHECK(refused(run(j, small, 1).plan));  // another texture size
    Plan resized = whole.plan;
    resized.out_w += 1;
    CHECK(refused(resized));  // another output size
    Plan no_table = whole.plan;
    no_table.texels.reset();
    CHECK(refused(no_table));
    Plan short_coef = whole.plan;
    auto shorter = std::make_shared<Plan::Texels>(*whole.plan.texels);
    shorter->coef.pop_back();
    short_coef.texels = shorter;
    CHECK(refused(short_coef));
    Plan fewer = whole.plan;
    fewer.texels_per_material.pop_back();  // a plan of a job with another material count
    CHECK(refused(fewer));
    Plan grid = whole.plan;
    grid.sample_grid = 2;  // a plan of 4 samples a pixel
    CHECK(refused(grid));
    Plan lut = whole.plan;
    lut.use_lut = true;
    CHECK(refused(lut));
}
