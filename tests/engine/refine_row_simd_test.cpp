// compose_run (engine/src/refine_row_simd.h, internal): eq. 5 across SIMD lanes against
// the scalar composition written here from the public eq. 3/4 blends and ramp_color, in
// the order compose_sample uses, compared bit for bit (memcmp) in double: the float
// images of a bake would hide a last-bit difference.
#include <catch2/catch.hpp>

#include <cmath>
#include <cstring>
#include <limits>
#include <random>
#include <vector>

#include "../../engine/src/refine_row_simd.h"
#include "engine/material.h"
#include "engine/refine.h"
#include "simd_targets_test_util.h"

using namespace procbake;
using procbake::test::on_every_simd_target;

namespace {


void check_compose_run()
{
    std::mt19937_64 rng(31);
    std::uniform_real_distribution<double> d(0, 1);
    Ramp ramps[2];
    ramps[1].tinted = false;
    ramps[1].c0 = Rgb{0.1, 0.25, 0.05};
    ramps[1].c1 = Rgb{0.95, 0.6, 0.3};
    const double nan = std::nan(""), inf = std::numeric_limits<double>::infinity();
    for (size_t n = 1; n <= 41; ++n)
        for (int round = 0; round < 24; ++round) {
            const bool uniform = round % 2 == 0, height = round % 3 != 0, specials = round % 8 == 7;
            RunCorner corner[4];
            std::vector<double> p[4];
            for (int k = 0; k < 4; ++k) {
                RunCorner& q = corner[k];
                for (double& t : q.t)
                    t = static_cast<float>(d(rng));  // texels are floats
                q.blends = rng() % 4 != 0;
                q.c = q.blends ? d(rng) : 0.0;
                q.ramp = &ramps[rng() % 2];
                p[k].resize(n);
                for (double& v : p[k])
                    v = specials && rng() % 9 == 0 ? (rng() % 2 ? nan : inf) : d(rng);
                q.p = q.blends ? p[k].data() : nullptr;
            }
            std::vector<double> w(4 * n), f2(n);
            for (size_t j = 0; j < n; ++j) {
                const double tx = d(rng), ty = d(rng);
                const double bw[4] = {(1 - tx) * (1 - ty), tx * (1 - ty), (1 - tx) * ty, tx * ty};
                for (int k = 0; k < 4; ++k)
                    w[4 * j + k] = bw[k] == 0.0 ? 0.5 : bw[k];  // runs have no zero weight
                f2[j] = uniform ? 1.0 : d(rng);
            }
            std::vector<double> rgba(4 * n, -1.0), bump(n, -1.0);
            compose_run(corner, w.data(), f2.data(), n, uniform, rgba.data(), height ? bump.data() : nullptr);
            for (size_t j = 0; j < n; ++j) {
                double acc[4] = {0, 0, 0, 0}, b = 0;
                for (int k = 0; k < 4; ++k) {
                    const RunCorner& q = corner[k];
                    const float tf[4] = {static_cast<float>(q.t[0]), static_cast<float>(q.t[1]),
                                         static_cast<float>(q.t[2]), static_cast<float>(q.t[3])};
                    double T[3] = {q.t[0], q.t[1], q.t[2]};
                    if (q.blends) {
                        const double pv = p[k][j];
                        Rgb F = ramp_color(*q.ramp, pv, tf);
                        for (int ch = 0; ch < 3; ++ch)
                            T[ch] = uniform ? blend_uniform(q.t[ch], F[ch], q.c)
                                            : blend_nonuniform(q.t[ch], F[ch], q.c, f2[j]);
                        b += w[4 * j + k] * q.c * f2[j] * (pv - 0.5);
                    }
                    for (int ch = 0; ch < 3; ++ch)
                        acc[ch] += w[4 * j + k] * T[ch];
                    acc[3] += w[4 * j + k] * q.t[3];
                }
                INFO("n " << n << " round " << round << " sample " << j);
                REQUIRE(std::memcmp(acc, &rgba[4 * j], sizeof acc) == 0);
                if (height)
                    REQUIRE(std::memcmp(&b, &bump[j], sizeof b) == 0);
                else
                    REQUIRE(bump[j] == -1.0);
            }
        }
}

}  // namespace

TEST_CASE("compose_run equals the scalar eq. 5 composition bit for bit for every run length, on every SIMD target",
          "[refine][simd]")
{
    on_every_simd_target(check_compose_run);
}
