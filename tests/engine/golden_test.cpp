// Golden images: small bakes compared with checked-in 16-bit PNGs in tests/golden/.
// The input texture is written below as ASCII. To accept a deliberate change, run
//   PROCBAKE_UPDATE_GOLDEN=1 build/tests/engine_tests "[golden]"
// and look at the new images before committing them.
#include <catch2/catch.hpp>

#include <cstdlib>
#include <filesystem>
#include <string>

#include "engine/compare.h"
#include "engine/image_io.h"
#include "engine/refine.h"

using namespace procbake;

namespace {

// W water, S sand, G grass, R rock.
const char* const kMap[8] = {
    "WWWWWWWW", "WWWSSWWW", "WWSSGGSW", "WSSGGRGS", "WSGGRRGS", "WWSGGGSW", "WWWSSSWW", "WWWWWWWW",
};

Rgb color_of(char c)
{
    switch (c) {
        case 'W':
            return {0.03, 0.08, 0.35};
        case 'S':
            return {0.52, 0.40, 0.16};
        case 'G':
            return {0.07, 0.20, 0.03};
        default:
            return {0.19, 0.16, 0.14};
    }
}

Image ascii_texture()
{
    Image img(8, 8, 4);
    for (int y = 0; y < 8; ++y)
        for (int x = 0; x < 8; ++x) {
            Rgb c = color_of(kMap[y][x]);
            float* p = img.at(x, y);
            p[0] = static_cast<float>(c[0]);
            p[1] = static_cast<float>(c[1]);
            p[2] = static_cast<float>(c[2]);
            p[3] = 1;
        }
    return img;
}

Job golden_job(InterpMode mode, BlendMode blend, bool lut)
{
    Job j;
    j.output.scale = 8;
    j.interpolation.mode = mode;
    const FunctionKind kinds[4] = {FunctionKind::water, FunctionKind::sand, FunctionKind::grass, FunctionKind::rock};
    const char letters[4] = {'W', 'S', 'G', 'R'};
    for (int i = 0; i < 4; ++i) {
        MaterialSpec m;
        m.function = {kinds[i], default_params(kinds[i])};
        m.coef = 0.5;
        m.match = color_of(letters[i]);
        j.materials.push_back(m);
    }
    j.blend.mode = blend;
    if (lut)
        j.lut = LutSpec::with_size(128, 128);
    j.period = {PeriodMode::given, 4, 4};
    j.seed = 3;
    return j;
}

void check_golden(const std::string& name, const Job& job)
{
    Image tex = ascii_texture();
    BakeInputs in{&tex, nullptr, nullptr};
    auto r = bake(job, in, BakeOptions{});
    REQUIRE(r.ok());
    const std::string path = std::string(PROCBAKE_TEST_DIR) + "/golden/" + name + ".png";
    if (std::getenv("PROCBAKE_UPDATE_GOLDEN")) {
        REQUIRE(write_image(path, r->refined, FileFormat::png16, ColorSpace::data).ok());
        WARN("updated " << path);
        return;
    }
    auto golden = read_image(path, "golden", Decode::data);
    REQUIRE(golden.ok());
    auto d = compare_images(r->refined, *golden, 0, 3);
    REQUIRE(d.ok());
    INFO(name << ": " << to_string(*d));
    CHECK(d->max_lsb == 0);
}

}  // namespace

TEST_CASE("golden: nearest", "[golden]")
{
    check_golden("nearest", golden_job(InterpMode::nearest, BlendMode::uniform, false));
}

TEST_CASE("golden: bilinear, uniform blend", "[golden]")
{
    check_golden("bilinear_uniform", golden_job(InterpMode::bilinear, BlendMode::uniform, false));
}

TEST_CASE("golden: fractal, non-uniform blend, direct", "[golden]")
{
    check_golden("fractal_nonuniform", golden_job(InterpMode::fractal, BlendMode::nonuniform, false));
}

TEST_CASE("golden: fractal, non-uniform blend, LUT", "[golden]")
{
    check_golden("fractal_nonuniform_lut", golden_job(InterpMode::fractal, BlendMode::nonuniform, true));
}
