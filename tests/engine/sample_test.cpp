// Sampling: wrap modes, bilinear weights (the erratum), fractal weights of eq. 2.
#include <catch2/catch.hpp>

#include <array>

#include <cmath>
#include <cstring>
#include <limits>
#include <random>
#include <vector>

#include "engine/sample.h"
#include "simd_targets_test_util.h"

using namespace procbake;
using procbake::test::on_every_simd_target;

TEST_CASE("wrap modes map indices into the grid", "[sample]")
{
    CHECK(wrap_index(-1, 4, WrapMode::repeat) == 3);
    CHECK(wrap_index(4, 4, WrapMode::repeat) == 0);
    CHECK(wrap_index(-9, 4, WrapMode::repeat) == 3);
    CHECK(wrap_index(-1, 4, WrapMode::clamp) == 0);
    CHECK(wrap_index(7, 4, WrapMode::clamp) == 3);
    // mirror: … 1 0 | 0 1 2 3 | 3 2 …
    CHECK(wrap_index(-1, 4, WrapMode::mirror) == 0);
    CHECK(wrap_index(-2, 4, WrapMode::mirror) == 1);
    CHECK(wrap_index(4, 4, WrapMode::mirror) == 3);
    CHECK(wrap_index(5, 4, WrapMode::mirror) == 2);
    CHECK(wrap_index(8, 4, WrapMode::mirror) == 0);
    for (WrapMode m : {WrapMode::repeat, WrapMode::clamp, WrapMode::mirror}) {
        CHECK(wrap_index(-5, 1, m) == 0);
        CHECK(wrap_index(1LL << 40, 3, m) >= 0);
        CHECK(wrap_index(1LL << 40, 3, m) < 3);
    }
}

TEST_CASE("bilinear weights are the opposite areas and reproduce a linear ramp", "[sample]")
{
    // At a texel centre the whole weight is on that texel (the printed eq. 1 would put
    // it on the farthest corner).
    Corners c = bilinear_corners(2.5, 1.5, 8, 8, WrapMode::clamp);
    CHECK(c.x[0] == 2);
    CHECK(c.y[0] == 1);
    CHECK(c.w[0] == 1.0);
    CHECK(c.w[1] == 0.0);
    CHECK(c.w[3] == 0.0);
    // f(i, j) = 3i − 2j + 1 sampled bilinearly equals the plane at every interior point.
    std::mt19937_64 rng(1);
    std::uniform_real_distribution<double> d(0.5, 7.5);
    for (int k = 0; k < 10000; ++k) {
        double u = d(rng), v = d(rng);
        Corners q = bilinear_corners(u, v, 8, 8, WrapMode::clamp);
        double s = 0, wsum = 0;
        for (int i = 0; i < 4; ++i) {
            s += q.w[i] * (3.0 * q.x[i] - 2.0 * q.y[i] + 1);
            wsum += q.w[i];
            REQUIRE(q.w[i] >= 0.0);
            REQUIRE(q.w[i] <= 1.0);
        }
        REQUIRE(wsum == Approx(1.0).epsilon(1e-15));
        REQUIRE(s == Approx(3.0 * (u - 0.5) - 2.0 * (v - 0.5) + 1).margin(1e-12));
    }
}

TEST_CASE("nearest picks the texel containing the point", "[sample]")
{
    auto t = nearest_texel(2.999, 0.0, 4, 4, WrapMode::clamp);
    CHECK(t[0] == 2);
    CHECK(t[1] == 0);
    t = nearest_texel(-0.1, 4.2, 4, 4, WrapMode::repeat);
    CHECK(t[0] == 3);
    CHECK(t[1] == 0);
}

TEST_CASE("fractal weights of eq. 2 are normalised, bounded and degenerate safely", "[sample][fractal]")
{
    std::mt19937_64 rng(2);
    std::uniform_real_distribution<double> d(0, 1);
    for (int k = 0; k < 100000; ++k) {
        double tx = d(rng), ty = d(rng);
        std::array<double, 4> w{(1 - tx) * (1 - ty), tx * (1 - ty), (1 - tx) * ty, tx * ty};
        std::array<double, 4> R{d(rng), d(rng), d(rng), d(rng)};
        for (double r_min : {0.0, 0.1, 0.9}) {
            auto f = fractal_weights(w, R, r_min, 1.0);
            double s = f[0] + f[1] + f[2] + f[3];
            REQUIRE(s == Approx(1.0).epsilon(1e-14));
            for (int i = 0; i < 4; ++i) {
                REQUIRE(f[i] >= 0.0);
                REQUIRE(f[i] <= 1.0 + 1e-15);
                // A corner with zero bilinear weight keeps zero weight: continuity at borders.
                if (w[i] == 0.0)
                    REQUIRE(f[i] == 0.0);
            }
        }
        // Amplitude 0 is exactly bilinear; equal R everywhere is bilinear up to rounding.
        auto a0 = fractal_weights(w, R, 0.1, 0.0);
        for (int i = 0; i < 4; ++i)
            REQUIRE(a0[i] == w[i]);
        auto eq = fractal_weights(w, {0.3, 0.3, 0.3, 0.3}, 0.1, 1.0);
        for (int i = 0; i < 4; ++i)
            REQUIRE(eq[i] == Approx(w[i]).margin(1e-15));
    }
    // The 0/0 of eq. 2: r_min = 0 and R = 0 at every corner falls back to bilinear.
    std::array<double, 4> w{0.25, 0.25, 0.25, 0.25};
    auto z = fractal_weights(w, {0, 0, 0, 0}, 0.0, 1.0);
    for (int i = 0; i < 4; ++i)
        CHECK(z[i] == w[i]);
}

TEST_CASE("corner offsets are multiples of 1/256 in [0, 64), fixed per corner", "[sample][fractal]")
{
    int kx, ky, kx2, ky2;
    corner_offset(7, 3, 4, &kx, &ky);
    corner_offset(7, 3, 4, &kx2, &ky2);
    CHECK(kx == kx2);
    CHECK(ky == ky2);
    corner_offset(8, 3, 4, &kx2, &ky2);
    CHECK((kx != kx2 || ky != ky2));
    for (int i = 0; i < 1000; ++i) {
        corner_offset(1, i, -i, &kx, &ky);
        REQUIRE(kx >= 0);
        REQUIRE(kx < 16384);
        REQUIRE(ky >= 0);
        REQUIRE(ky < 16384);
    }
}

TEST_CASE("r_min sets the floor of every fractal weight: hand-computed eq. 2 at 0.1 and 0.9", "[sample][fractal]")
{
    // w = (0.4, 0.3, 0.2, 0.1), R = (0, 0.5, 1, 0.25), amplitude 1:
    // r_i = r_min + (1 − r_min)·R_i, ŵ_i = w_i·r_i / Σ w_j·r_j (SPEC §2).
    const std::array<double, 4> w{0.4, 0.3, 0.2, 0.1}, R{0.0, 0.5, 1.0, 0.25};
    // r_min 0.1: r = (0.1, 0.55, 1, 0.325), w·r = (0.04, 0.165, 0.2, 0.0325), Σ = 0.4375.
    const double lo[4] = {0.04 / 0.4375, 0.165 / 0.4375, 0.2 / 0.4375, 0.0325 / 0.4375};
    // r_min 0.9: r = (0.9, 0.95, 1, 0.925), w·r = (0.36, 0.285, 0.2, 0.0925), Σ = 0.9375.
    const double hi[4] = {0.36 / 0.9375, 0.285 / 0.9375, 0.2 / 0.9375, 0.0925 / 0.9375};
    auto a = fractal_weights(w, R, 0.1, 1.0);
    auto b = fractal_weights(w, R, 0.9, 1.0);
    for (int i = 0; i < 4; ++i) {
        CHECK(a[i] == Approx(lo[i]).epsilon(1e-13));
        CHECK(b[i] == Approx(hi[i]).epsilon(1e-13));
    }
    // Amplitude 0.5 at r_min 0.1: r_i = 0.1 + 0.9·(0.5 + 0.5·R_i).
    auto c = fractal_weights(w, R, 0.1, 0.5);
    double rr[4], sum = 0;
    for (int i = 0; i < 4; ++i)
        sum += w[i] * (rr[i] = 0.1 + 0.9 * (0.5 + 0.5 * R[i]));
    for (int i = 0; i < 4; ++i)
        CHECK(c[i] == Approx(w[i] * rr[i] / sum).epsilon(1e-13));
}

namespace {


void check_fractal_weights_row()
{
    // Rows of 0..41 samples cover the vector body and the scalar tail of every lane
    // count; the special values land in both. Compared as bits (memcmp), so NaN = NaN and
    // −0 ≠ +0.
    std::mt19937_64 rng(23);
    std::uniform_real_distribution<double> d(0, 1);
    const double inf = std::numeric_limits<double>::infinity(), nan = std::nan("");
    const double specials[] = {0.0, -0.0, 1.0, inf, -inf, nan, 1e-300, 1e300};
    const double params[][2] = {{0.1, 1.0}, {0.0, 1.0}, {0.9, 0.5}, {0.0, 0.0}, {0.1, 0.0}, {0.3, -2.0}};
    for (size_t count = 0; count <= 41; ++count)
        for (const auto& p : params)
            for (int round = 0; round < 4; ++round) {
                std::vector<double> w(4 * count), R(4 * count);
                for (size_t i = 0; i < count; ++i) {
                    double tx = d(rng), ty = d(rng);
                    if (rng() % 5 == 0)
                        tx = 0.0;  // on a lattice line: two weights exactly 0
                    const double bw[4] = {(1 - tx) * (1 - ty), tx * (1 - ty), (1 - tx) * ty, tx * ty};
                    for (int k = 0; k < 4; ++k) {
                        w[4 * i + k] = bw[k];
                        R[4 * i + k] = round == 1 ? 0.0 : d(rng);  // round 1: the 0/0 guard with r_min 0
                        if (round == 3 && rng() % 7 == 0)
                            R[4 * i + k] = specials[rng() % 8];
                        if (round == 3 && rng() % 11 == 0)
                            w[4 * i + k] = specials[rng() % 8];
                    }
                }
                std::vector<double> row = w;
                fractal_weights_row(row.data(), R.data(), count, p[0], p[1]);
                for (size_t i = 0; i < count; ++i) {
                    std::array<double, 4> wi{w[4 * i], w[4 * i + 1], w[4 * i + 2], w[4 * i + 3]};
                    std::array<double, 4> Ri{R[4 * i], R[4 * i + 1], R[4 * i + 2], R[4 * i + 3]};
                    const auto ref = fractal_weights(wi, Ri, p[0], p[1]);
                    INFO("count " << count << " sample " << i << " r_min " << p[0] << " amplitude " << p[1]);
                    REQUIRE(std::memcmp(&row[4 * i], ref.data(), sizeof(double) * 4) == 0);
                }
            }
}

}  // namespace

TEST_CASE(
    "fractal_weights_row equals fractal_weights bit for bit at every row length, NaN, Inf and 0/0 included, "
    "on every SIMD target",
    "[sample][fractal]")
{
    on_every_simd_target(check_fractal_weights_row);
}
