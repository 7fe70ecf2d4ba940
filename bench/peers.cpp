// Peer benchmarks, measured one after the other in the same run (issue 6):
//  - libnoise (Debian libnoise-dev): 3-D Perlin fBm, 6 octaves, lacunarity 2,
//    persistence 0.5, over a size² grid, one thread — against our fbm with H = 1, the
//    scalar reference per point and the batch API (noise_batch.h) row by row on every
//    instruction set this CPU runs (best first), and the batch API's float32 kernel
//    (NoisePrecision::fast, AVX-512 VBMI; where this CPU lacks it the row is the exact
//    fallback and says so) — rows of equal y and z, as a bake evaluates, and the same
//    points in columns (y varying per point: what a caller without rows gets).
//  - the same fBm with periodic tables (period 32 × 32, as every job's functions are,
//    SPEC §5), exact and fast.
//  - the floor: a plain streaming write of a size² RGBA float buffer.
// Prints medians of several runs with the spread, and ratios ours/theirs.
//   procbake_peers [--quick] [--size N] [--runs N]
#include <libnoise/noise.h>

#include <algorithm>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <string>
#include <vector>

#include "engine/fractal.h"
#include "engine/noise_batch.h"
#include "grid.h"
#include "timing.h"

using namespace procbake;

namespace {

double median(std::vector<double> v)
{
    std::sort(v.begin(), v.end());
    return v[v.size() / 2];
}

struct Interleaved {
    double fast, exact, periodic_fast, periodic_exact;  // libnoise time / ours
};

// Each round times libnoise (lib()), then our four headline paths once each (rows(precision,
// table, 1 run)); the ratios are taken per round and their median returned, so load that
// comes and goes on a shared machine hits both sides of a ratio alike.
template <typename Lib, typename Rows>
Interleaved interleaved(long runs, Lib&& lib, Rows&& rows, const Octaves& t, const Octaves& tp)
{
    std::vector<double> r[4];
    for (long i = 0; i < runs; ++i) {
        const double l = bench::time_runs(1, lib).median;
        r[0].push_back(l / rows(NoisePrecision::fast, t, 1).median);
        r[1].push_back(l / rows(NoisePrecision::exact, t, 1).median);
        r[2].push_back(l / rows(NoisePrecision::fast, tp, 1).median);
        r[3].push_back(l / rows(NoisePrecision::exact, tp, 1).median);
    }
    return {median(r[0]), median(r[1]), median(r[2]), median(r[3])};
}

// --quick, --size N, --runs N; false (after a message) for anything else or out of range.
bool parse_args(int argc, char** argv, long* size, long* runs)
{
    for (int i = 1; i < argc; ++i) {
        std::string a = argv[i];
        if (a == "--quick") {
            *size = 128;
            *runs = 1;
        } else if (a == "--size" && i + 1 < argc) {
            *size = std::strtol(argv[++i], nullptr, 10);
        } else if (a == "--runs" && i + 1 < argc) {
            *runs = std::strtol(argv[++i], nullptr, 10);
        } else {
            std::fprintf(stderr, "usage: procbake_peers [--quick] [--size N] [--runs N]\n");
            return false;
        }
    }
    if (*size < 1 || *size > 16384 || *runs < 1 || *runs > 100) {
        std::fprintf(stderr, "procbake_peers: --size must be in [1, 16384] and --runs in [1, 100]\n");
        return false;
    }
    return true;
}

}  // namespace

int main(int argc, char** argv)
{
    long size = 2048, runs = 5;
    if (!parse_args(argc, argv, &size, &runs))
        return 2;
    const double n = static_cast<double>(size) * size;
    double sink = 0;

    noise::module::Perlin peer;
    peer.SetOctaveCount(6);
    peer.SetFrequency(1.0);
    peer.SetLacunarity(2.0);
    peer.SetPersistence(0.5);
    peer.SetNoiseQuality(noise::QUALITY_STD);
    auto lib_grid = [&] {
        for (long y = 0; y < size; ++y)
            for (long x = 0; x < size; ++x)
                sink += peer.GetValue(bench::grid_x(x), bench::grid_y(y), bench::kGridZ);
    };
    auto theirs = bench::time_runs(static_cast<int>(runs), lib_grid);

    FractalParams p{6, 1.0, 2.0, 1.0, 2.0, 1.0, Basis::perlin};
    Octaves t = make_octaves(p, 0, 0, 0.0, {0.0, 0.0});
    auto ours = bench::time_runs(static_cast<int>(runs), [&] {
        for (long y = 0; y < size; ++y)
            for (long x = 0; x < size; ++x)
                sink += fbm(t, bench::grid_x(x), bench::grid_y(y), bench::kGridZ, 3);
    });

    // The batch API row by row, the same harness for every batch row (exact and fast) and
    // for `procbake bench noise` (bench/grid.h): each row fills y, evaluates and adds its
    // outputs to the checksum (row_sum: independent accumulators, so the harness is not a
    // serial chain of adds beside the kernel).
    bench::GridBuffers grid(size);
    auto batch_rows = [&](NoisePrecision precision, const Octaves& t, long rounds = 0) {
        return bench::time_runs(static_cast<int>(rounds > 0 ? rounds : runs), [&] {
            sink += bench::grid_rows(size, 0, 1, grid,
                                     [&](const double* x, const double* y, const double* z, size_t m, double* out) {
                                         fbm_batch(t, x, y, z, m, 3, out, precision);
                                     });
        });
    };
    std::vector<std::pair<std::string, bench::Stats>> simd;
    for (const std::string& target : simd_targets()) {
        if (target == "SSSE3" || target == "SCALAR" || target == "EMU128")
            continue;  // superseded emulations; the test suite still checks them
        set_simd_target(target);
        simd.push_back({target, batch_rows(NoisePrecision::exact, t)});
    }
    set_simd_target("best");

    // The fast float32 path (|fast − exact| ≤ 1e-6, noise_batch.h), same grid and loop.
    const bool fast_on = fast_noise_target().rfind("none", 0) != 0;
    const std::string fast_name = fast_on ? "fast float32 (AVX-512 VBMI)" : "fast float32 (exact fallback)";
    const bench::Stats fast = batch_rows(NoisePrecision::fast, t);
    // The same points column by column (y varies per point): what a caller without rows
    // of equal y and z gets from the fast kernel (no shared per-cell coefficients).
    const bench::Stats fast_scattered = bench::time_runs(static_cast<int>(runs), [&] {
        sink += bench::grid_columns(size, grid,
                                    [&](const double* x, const double* y, const double* z, size_t m, double* out) {
                                        fbm_batch(t, x, y, z, m, 3, out, NoisePrecision::fast);
                                    });
    });
    // The same fBm periodic (SPEC §5: every job's functions are), period 32 x 32 = the
    // grid's extent (size/64 at the default size), x and y lattices periodic, z not.
    const Octaves tp = make_octaves(p, 0, 0, 0.0, {32.0, 32.0});
    const bench::Stats per_exact = batch_rows(NoisePrecision::exact, tp);
    const bench::Stats per_fast = batch_rows(NoisePrecision::fast, tp);

    std::vector<float> buf(static_cast<size_t>(n) * 4);
    auto floor = bench::time_runs(static_cast<int>(runs), [&] {
        float v = static_cast<float>(sink != 0 ? 0.5 : 0.25);
        for (size_t i = 0; i < buf.size(); ++i)
            buf[i] = v;
        sink += buf[buf.size() / 2];
    });

    const Interleaved il = interleaved(runs, lib_grid, batch_rows, t, tp);

    auto row = [&](const char* name, const bench::Stats& s) {
        std::printf("| %-34s | %9.2f | %9.2f | %9.2f |\n", name, s.median / n * 1e9, s.min / n * 1e9, s.max / n * 1e9);
    };
    std::printf("grid %ldx%ld, %ld run(s), one thread\n\n", size, size, runs);
    std::printf("| %-34s | %9s | %9s | %9s |\n", "work", "ns/sample", "min", "max");
    std::printf("|%s|%s|%s|%s|\n", std::string(36, '-').c_str(), std::string(11, '-').c_str(),
                std::string(11, '-').c_str(), std::string(11, '-').c_str());
    row("libnoise Perlin fBm, 6 octaves, 3-D", theirs);
    row("procbake fbm, 6 octaves, 3-D, scalar", ours);
    for (const auto& [name, st] : simd)
        row(("procbake fbm, 6 octaves, 3-D, " + name).c_str(), st);
    row(("procbake fbm, 6 octaves, 3-D, " + fast_name).c_str(), fast);
    row(("procbake fbm, 6 octaves, 3-D, scattered (columns), " + fast_name).c_str(), fast_scattered);
    row(("procbake fbm, periodic 32x32, " + (simd.empty() ? std::string("exact") : simd.front().first)).c_str(),
        per_exact);
    row(("procbake fbm, periodic 32x32, " + fast_name).c_str(), per_fast);
    row("floor: streaming RGBA float write", floor);
    std::printf("\nthroughput ratio procbake/libnoise: scalar %.2fx", theirs.median / ours.median);
    for (const auto& [name, st] : simd)
        std::printf(", %s %.2fx", name.c_str(), theirs.median / st.median);
    std::printf(", %s %.2fx", fast_name.c_str(), theirs.median / fast.median);
    std::printf(" (target 25x)\n");
    if (!simd.empty())
        std::printf("best SIMD ratio procbake/libnoise: %.2fx (%s)\n", theirs.median / simd.front().second.median,
                    simd.front().first.c_str());
    std::printf("fast float32 ratio procbake/libnoise: %.2fx (%s, exact AVX-512 path %.2fx)\n",
                theirs.median / fast.median, fast_name.c_str(),
                simd.empty() ? 0.0 : theirs.median / simd.front().second.median);
    std::printf("periodic fbm ratio procbake/libnoise: exact %.2fx, fast %.2fx\n", theirs.median / per_exact.median,
                theirs.median / per_fast.median);
    std::printf("scattered fast ratio procbake/libnoise: %.2fx (points in columns, y varying: no row path)\n",
                theirs.median / fast_scattered.median);
    std::printf(
        "interleaved ratio procbake/libnoise (median of %ld rounds): fast %.2fx, exact %.2fx, periodic fast "
        "%.2fx, periodic exact %.2fx\n",
        runs, il.fast, il.exact, il.periodic_fast, il.periodic_exact);
    std::printf("procbake fbm per sample as a multiple of the write floor: %.1fx\n", ours.median / floor.median);
    std::printf("(checksum %.6g)\n", sink);
    return 0;
}
