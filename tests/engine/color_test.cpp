// Colour conversions against published values (IEC 61966-2-1 closed forms, CIELAB
// values of the sRGB primaries as tabulated e.g. by B. Lindbloom's calculator).
#include <catch2/catch.hpp>

#include <cmath>
#include <limits>

#include "engine/color.h"

using namespace procbake;

namespace {

bool near(double a, double b, double tol)
{
    return std::fabs(a - b) <= tol;
}

}  // namespace

TEST_CASE("srgb_to_linear matches the IEC 61966-2-1 closed form", "[color]")
{
    CHECK(srgb_to_linear(0.0) == 0.0);
    CHECK(near(srgb_to_linear(1.0), 1.0, 1e-15));
    // ((0.5 + 0.055) / 1.055)^2.4
    CHECK(near(srgb_to_linear(0.5), 0.214041140482232, 1e-14));
    // Linear segment: v / 12.92.
    CHECK(near(srgb_to_linear(0.02), 0.02 / 12.92, 1e-17));
    CHECK(near(srgb_to_linear(0.04045), 0.0031308049535603713, 1e-17));
    // 8-bit code 128, a value quoted everywhere (≈ 0.2158605).
    CHECK(near(srgb_to_linear(128.0 / 255.0), 0.21586050011389923, 1e-12));
}

TEST_CASE("linear_to_srgb matches the IEC 61966-2-1 closed form", "[color]")
{
    CHECK(linear_to_srgb(0.0) == 0.0);
    CHECK(near(linear_to_srgb(1.0), 1.0, 1e-15));
    // 18% grey encodes to ≈ 0.4614 (1.055 · 0.18^(1/2.4) − 0.055).
    CHECK(near(linear_to_srgb(0.18), 0.46135612950044164, 1e-14));
    CHECK(near(linear_to_srgb(0.001), 0.01292, 1e-17));
    CHECK(near(linear_to_srgb(0.214041140482232), 0.5, 1e-13));
}

TEST_CASE("sRGB curves are continuous at the IEC thresholds", "[color]")
{
    // The IEC thresholds are rounded, so each curve has a tiny jump there; published
    // analyses put it at ~2.3e-9 (decode) and ~2.9e-8 (encode). A wrong threshold or
    // constant makes it orders of magnitude larger.
    const double d0 = 0.04045;
    const double jump_decode = srgb_to_linear(std::nextafter(d0, 1.0)) - srgb_to_linear(d0);
    CHECK(std::fabs(jump_decode) < 1e-8);
    const double e0 = 0.0031308;
    const double jump_encode = linear_to_srgb(std::nextafter(e0, 1.0)) - linear_to_srgb(e0);
    CHECK(std::fabs(jump_encode) < 5e-8);
    // Just below and above each threshold follow the two different formulas.
    CHECK(near(srgb_to_linear(0.04), 0.04 / 12.92, 1e-17));
    CHECK(near(srgb_to_linear(0.05), std::pow((0.05 + 0.055) / 1.055, 2.4), 1e-17));
}

TEST_CASE("sRGB round trip over all 65536 16-bit codes, monotonic", "[color]")
{
    double prev = -1.0;
    int worst_code_error = 0;
    for (int k = 0; k <= 65535; ++k) {
        const double v = k / 65535.0;
        const double lin = srgb_to_linear(v);
        REQUIRE(lin > prev);
        prev = lin;
        const double back = linear_to_srgb(lin);
        REQUIRE(near(back, v, 1e-12));
        const int code = static_cast<int>(std::floor(back * 65535.0 + 0.5));
        worst_code_error = std::max(worst_code_error, std::abs(code - k));
    }
    CHECK(worst_code_error == 0);
}

TEST_CASE("sRGB curves keep the sign and extend above 1", "[color]")
{
    CHECK(srgb_to_linear(-0.5) == -srgb_to_linear(0.5));
    CHECK(linear_to_srgb(-0.18) == -linear_to_srgb(0.18));
    CHECK(near(srgb_to_linear(2.0), std::pow(2.055 / 1.055, 2.4), 1e-14));
    CHECK(near(linear_to_srgb(srgb_to_linear(3.0)), 3.0, 1e-12));
    CHECK(near(srgb_to_linear(linear_to_srgb(-7.5)), -7.5, 1e-12));
}

TEST_CASE("CIELAB of white, black and grey", "[color]")
{
    const Lab white = linear_rgb_to_lab({1.0, 1.0, 1.0});
    CHECK(near(white[0], 100.0, 1e-6));
    CHECK(near(white[1], 0.0, 1e-6));
    CHECK(near(white[2], 0.0, 1e-6));
    const Lab black = linear_rgb_to_lab({0.0, 0.0, 0.0});
    CHECK(near(black[0], 0.0, 1e-12));
    CHECK(near(black[1], 0.0, 1e-12));
    CHECK(near(black[2], 0.0, 1e-12));
    // Neutral grey Y = 0.5: L* = 116 · 0.5^(1/3) − 16, a* = b* = 0.
    const Lab grey = linear_rgb_to_lab({0.5, 0.5, 0.5});
    CHECK(near(grey[0], 76.06926101415557, 1e-6));
    CHECK(near(grey[1], 0.0, 1e-6));
    CHECK(near(grey[2], 0.0, 1e-6));
    // Dark grey in the linear part of f: L* = 903.2963 · Y (CIE κ = (29/3)^3).
    const Lab dark = linear_rgb_to_lab({0.005, 0.005, 0.005});
    CHECK(near(dark[0], 0.005 * 24389.0 / 27.0, 1e-9));
}

TEST_CASE("CIELAB of the sRGB primaries matches published values", "[color]")
{
    // Published (D65, sRGB): red (53.2408, 80.0925, 67.2032),
    // green (87.7347, -86.1827, 83.1793), blue (32.2970, 79.1875, -107.8602).
    const Lab r = linear_rgb_to_lab({1.0, 0.0, 0.0});
    CHECK(near(r[0], 53.2408, 1e-3));
    CHECK(near(r[1], 80.0925, 1e-3));
    CHECK(near(r[2], 67.2032, 1e-3));
    const Lab g = linear_rgb_to_lab({0.0, 1.0, 0.0});
    CHECK(near(g[0], 87.7347, 1e-3));
    CHECK(near(g[1], -86.1827, 1e-3));
    CHECK(near(g[2], 83.1793, 1e-3));
    const Lab b = linear_rgb_to_lab({0.0, 0.0, 1.0});
    CHECK(near(b[0], 32.2970, 1e-3));
    CHECK(near(b[1], 79.1875, 1e-3));
    CHECK(near(b[2], -107.8602, 1e-3));
}

TEST_CASE("lab_distance2 is the squared Euclidean distance", "[color]")
{
    CHECK(lab_distance2({0, 0, 0}, {3, 4, 12}) == 169.0);
    CHECK(lab_distance2({50, -10, 20}, {50, -10, 20}) == 0.0);
    CHECK(lab_distance2({1, 2, 3}, {4, 6, 3}) == lab_distance2({4, 6, 3}, {1, 2, 3}));
    const Lab red = linear_rgb_to_lab({1, 0, 0});
    const Lab white = linear_rgb_to_lab({1, 1, 1});
    CHECK(lab_distance2(red, white) > 100.0 * 100.0);
}
