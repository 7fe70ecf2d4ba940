#pragma once
// Fixtures of the refinement tests (refine_test.cpp, prebuilt_test.cpp): a two-colour
// checker texture, a water + sand job selected by those colours, and a bake of them.
#include <catch2/catch.hpp>

#include <utility>

#include "engine/refine.h"

namespace procbake::test {

inline Image checker(int w, int h)
{
    Image img(w, h, 4, ColorSpace::linear);
    for (int y = 0; y < h; ++y)
        for (int x = 0; x < w; ++x) {
            float* p = img.at(x, y);
            bool water = ((x / 2 + y / 3) % 2) == 0;
            p[0] = water ? 0.03f : 0.5f;
            p[1] = water ? 0.08f : 0.4f;
            p[2] = water ? 0.35f : 0.16f;
            p[3] = 1.0f;
        }
    return img;
}

inline Job two_material_job()
{
    Job j;
    j.output.scale = 4;
    j.interpolation.mode = InterpMode::fractal;
    MaterialSpec water;
    water.function = {FunctionKind::water, default_params(FunctionKind::water)};
    water.coef = 0.4;
    water.match = Rgb{0.03, 0.08, 0.35};
    MaterialSpec sand;
    sand.function = {FunctionKind::sand, default_params(FunctionKind::sand)};
    sand.coef = 0.5;
    sand.match = Rgb{0.5, 0.4, 0.16};
    j.materials = {water, sand};
    j.blend.mode = BlendMode::nonuniform;
    j.seed = 7;
    return j;
}

inline BakeResult run(const Job& j, const Image& tex, int threads = 1)
{
    BakeInputs in{&tex, nullptr, nullptr};
    BakeOptions o;
    o.threads = threads;
    auto r = bake(j, in, o);
    REQUIRE(r.ok());
    return std::move(*r);
}

}  // namespace procbake::test
