// NoisePrecision::fast on rows: points with the same y and z and increasing x, which the
// kernel evaluates through a row's coefficient windows (engine/src/noise_fast.cpp,
// row_octave), against the exact path (|fast − exact| ≤ 1e-6 · A) and against the same
// points evaluated per lane (batches where y varies, so the row path cannot apply):
// a point's value must have the same bits whichever way, and whatever batch it is in.
// Rows cover lattice points, cell boundaries, window edges (vectors spanning exactly 15
// and 16 cells), periodic seams, negative and huge coordinates.
#include <catch2/catch.hpp>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <random>
#include <vector>

#include "engine/noise_batch.h"
#include "noise_test_util.h"

using namespace procbake;
using procbake::test::amplitude;
using procbake::test::count_mismatches;

namespace {

bool fast_available()
{
    return fast_noise_target().rfind("none", 0) != 0;
}

// Rows of `len` points: x = x0 + i·dx (i < len), y and z fixed per row. Every row is one
// case of the lists below; `count` rows in all (the list repeats with other y, z).
struct Rows {
    std::vector<double> x, y, z;
    size_t len = 0;
};

Rows make_rows(size_t len, size_t count, uint64_t seed)
{
    std::mt19937_64 rng(seed);
    std::uniform_real_distribution<double> u(-200.0, 200.0);
    // Spacings: the bench grid's 1/64, lattice steps (1 cell at scale 1: every x on a
    // lattice point), vectors spanning exactly 15 cells (1.0) and just over (1 + 2^−20),
    // 16 and more (1.0625, 2.5: the lane path at coarse octaves), tiny, and negative.
    const double dx[] = {1.0 / 64, 1.0, 1.0 + std::ldexp(1.0, -20), 1.0625, 2.5, 1e-9, -0.37, 1.0 / 3};
    // Starts: ordinary, on a lattice point, just below one, huge (1e9, 2^33: the int64
    // fixed point far from 0), negative.
    const double x0[] = {0.3, 0.0, std::nextafter(5.0, 0.0), 1e9 + 0.25, std::ldexp(1.0, 33), -77.125, -1e7};
    Rows r;
    r.len = len;
    for (size_t k = 0; k < count; ++k) {
        const double step = dx[k % 8], start = x0[(k / 8) % 7];
        // y, z: ordinary, lattice-aligned, just below an integer, huge.
        double y = u(rng), z = u(rng);
        switch (k % 5) {
            case 1:
                y = std::round(y);
                break;
            case 2:
                z = std::nextafter(std::round(z), -1e300);
                break;
            case 3:
                y = 3e9 + 0.5;
                break;
            default:
                break;
        }
        for (size_t i = 0; i < len; ++i) {
            r.x.push_back(start + static_cast<double>(i) * step);
            r.y.push_back(y);
            r.z.push_back(z);
        }
    }
    return r;
}

// The tables: aperiodic fBm (λ 2, and λ 1.97 band-limited), turbulence, periodic fBm
// (period 8 × 8: rows cross the seams every 8 units; λ 2.1, period 4 × 2.5).
struct Table {
    const char* name;
    FunctionKind kind;
    Octaves t;
};

std::vector<Table> tables()
{
    auto params = [](FunctionKind k, double octaves, double lacunarity, double H) {
        FractalParams fp = default_params(k);
        fp.octaves = octaves;
        fp.lacunarity = lacunarity;
        fp.H = H;
        return fp;
    };
    return {
        {"fbm 6 octaves", FunctionKind::fbm, make_octaves(params(FunctionKind::fbm, 6, 2.0, 1.0), 0, 0, 0.0, {0, 0})},
        {"fbm 5.5 octaves, λ 1.97, band-limited", FunctionKind::fbm,
         make_octaves(params(FunctionKind::fbm, 5.5, 1.97, 0.8), 7, 1, 0.05, {0, 0})},
        {"turbulence 4 octaves", FunctionKind::turbulence,
         make_octaves(params(FunctionKind::turbulence, 4, 2.0, 1.0), 3, 0, 0.0, {0, 0})},
        {"periodic fbm 6 octaves, 8 x 8", FunctionKind::fbm,
         make_octaves(params(FunctionKind::fbm, 6, 2.0, 1.0), 3, 2, 0.0, {8.0, 8.0})},
        {"periodic fbm 5.5 octaves, λ 2.1, 4 x 2.5", FunctionKind::fbm,
         make_octaves(params(FunctionKind::fbm, 5.5, 2.1, 1.0), 3, 2, 0.0, {4.0, 2.5})},
    };
}

// The points of `r` reordered so that consecutive points alternate between rows a and
// a + 1 (y differs between neighbours: no 16-lane vector is a row, every lane computes
// its own coefficients); back_to_rows undoes it.
std::vector<size_t> interleaving(const Rows& r)
{
    std::vector<size_t> order;
    const size_t rows = r.x.size() / r.len;
    for (size_t a = 0; a + 1 < rows; a += 2)
        for (size_t i = 0; i < r.len; ++i) {
            order.push_back(a * r.len + i);
            order.push_back((a + 1) * r.len + i);
        }
    for (size_t i = order.size(); i < r.x.size(); ++i)
        order.push_back(i);  // an odd last row stays a row
    return order;
}

}  // namespace

TEST_CASE("fast rows (the row path) stay within 1e-6 of exact, over 10^6 points", "[noise_fast]")
{
    if (!fast_available()) {
        WARN("this CPU has no AVX-512 VBMI: NoisePrecision::fast falls back to exact");
        return;
    }
    const Rows r = make_rows(1000, 1000, 31);  // 10^6 points
    const size_t n = r.x.size();
    for (const Table& tb : tables())
        for (int dims : {2, 3}) {
            std::vector<double> exact(n), fast(n);
            fractal_batch(tb.kind, tb.t, r.x.data(), r.y.data(), r.z.data(), n, dims, exact.data());
            fractal_batch(tb.kind, tb.t, r.x.data(), r.y.data(), r.z.data(), n, dims, fast.data(),
                          NoisePrecision::fast);
            const double bound = 1e-6 * amplitude(tb.t);
            double worst = 0;
            size_t beyond = 0, first = n;
            for (size_t i = 0; i < n; ++i) {
                const double e = std::fabs(fast[i] - exact[i]);
                if (!(e <= bound) && beyond++ == 0)
                    first = i;
                worst = std::max(worst, e);
            }
            std::printf("noise_fast rows: %s, %dD: max |fast - exact| = %.3g (bound %.3g)\n", tb.name, dims, worst,
                        bound);
            INFO(tb.name << ", dims " << dims << ": max error " << worst << ", first beyond at "
                         << (first < n ? r.x[first] : 0.0) << ", " << (first < n ? r.y[first] : 0.0));
            CHECK(beyond == 0);
            CHECK(worst > 0);  // the fast kernel ran (exact would be 0)
        }
}

TEST_CASE("a fast point has the same bits in a row, in a scattered batch and in any batch split", "[noise_fast]")
{
    if (!fast_available()) {
        WARN("this CPU has no AVX-512 VBMI: NoisePrecision::fast falls back to exact");
        return;
    }
    const Rows r = make_rows(300, 113, 32);  // odd row count: the last row stays a row
    const size_t n = r.x.size();
    const std::vector<size_t> order = interleaving(r);
    std::vector<double> sx(n), sy(n), sz(n);
    for (size_t i = 0; i < n; ++i) {
        sx[i] = r.x[order[i]];
        sy[i] = r.y[order[i]];
        sz[i] = r.z[order[i]];
    }
    for (const Table& tb : tables())
        for (int dims : {2, 3}) {
            INFO(tb.name << ", dims " << dims);
            std::vector<double> rows(n), scattered(n), back(n), split(n), alone(n);
            fractal_batch(tb.kind, tb.t, r.x.data(), r.y.data(), r.z.data(), n, dims, rows.data(),
                          NoisePrecision::fast);
            // Per lane: neighbours alternate between two rows.
            fractal_batch(tb.kind, tb.t, sx.data(), sy.data(), sz.data(), n, dims, scattered.data(),
                          NoisePrecision::fast);
            for (size_t i = 0; i < n; ++i)
                back[order[i]] = scattered[i];
            CHECK(count_mismatches(rows, back) == 0);
            // Batches of odd sizes: windows start at other cells, vectors straddle rows.
            const size_t sizes[] = {1, 15, 17, 16, 31, 33, 7, 1000, 250};
            for (size_t i = 0, k = 0; i < n; ++k) {
                const size_t m = std::min(sizes[k % 9], n - i);
                fractal_batch(tb.kind, tb.t, r.x.data() + i, r.y.data() + i, r.z.data() + i, m, dims, split.data() + i,
                              NoisePrecision::fast);
                i += m;
            }
            CHECK(count_mismatches(rows, split) == 0);
            // Every 7th point alone (a batch of 1: the lane path, 15 masked lanes).
            size_t lone_bad = 0;
            for (size_t i = 0; i < n; i += 7) {
                fractal_batch(tb.kind, tb.t, r.x.data() + i, r.y.data() + i, r.z.data() + i, 1, dims, &alone[i],
                              NoisePrecision::fast);
                lone_bad += std::memcmp(&alone[i], &rows[i], sizeof(double)) != 0;
            }
            CHECK(lone_bad == 0);
        }
}

TEST_CASE("fast rows reversed and backwards give the same bits as forwards", "[noise_fast]")
{
    if (!fast_available())
        return;
    // x decreasing: each vector's lowest cell starts a window that the next vector leaves.
    const Rows r = make_rows(257, 40, 33);
    const size_t n = r.x.size();
    std::vector<double> rx(r.x.rbegin(), r.x.rend()), ry(r.y.rbegin(), r.y.rend()), rz(r.z.rbegin(), r.z.rend());
    for (const Table& tb : tables()) {
        std::vector<double> fwd(n), rev(n);
        fractal_batch(tb.kind, tb.t, r.x.data(), r.y.data(), r.z.data(), n, 3, fwd.data(), NoisePrecision::fast);
        fractal_batch(tb.kind, tb.t, rx.data(), ry.data(), rz.data(), n, 3, rev.data(), NoisePrecision::fast);
        std::reverse(rev.begin(), rev.end());
        INFO(tb.name);
        CHECK(count_mismatches(fwd, rev) == 0);
    }
}
