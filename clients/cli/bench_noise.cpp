// `procbake bench noise`: the cost of one function per sample, so anyone can put our
// noise beside another library's. Points form a size×size grid with spacing 1/64 (and
// z = 0.5 in 3-D), evaluated on `threads` threads with rows split evenly. `--simd on`
// (default) evaluates each row through the batch API (noise_batch.h, best instruction set
// or `--target NAME`); `--simd off` calls the scalar reference once per sample.
// One untimed warm-up run precedes the timed ones.
// `--precision fast` asks the batch API for its float32 kernel (NoisePrecision::fast;
// where it does not apply, the exact path runs, and the header line says so).
#include "bench_noise.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <string>
#include <thread>
#include <vector>

#include "../../bench/grid.h"
#include "engine/fractal.h"
#include "engine/material.h"
#include "engine/noise_batch.h"

namespace procbake {

namespace {

bool parse_long(const std::string& s, long lo, long hi, long* out)
{
    char* end = nullptr;
    long v = std::strtol(s.c_str(), &end, 10);
    if (s.empty() || *end != '\0' || v < lo || v > hi)
        return false;
    *out = v;
    return true;
}

int usage_error(const std::string& msg)
{
    std::fprintf(stderr, "procbake: %s\n", msg.c_str());
    std::fprintf(stderr,
                 "usage: procbake bench noise [--function NAME] [--octaves N] [--dims 2|3] [--size N] "
                 "[--threads N] [--runs N] [--simd on|off] [--target NAME] [--precision exact|fast]\n");
    return 2;
}

}  // namespace

int bench_noise_command(const std::vector<std::string>& args)
{
    FunctionSpec f{FunctionKind::fbm, default_params(FunctionKind::fbm)};
    long dims = 3, size = 2048, threads = 1, runs = 5;
    double octaves = 6;
    bool simd = true;
    std::string target = "best";
    NoisePrecision precision = NoisePrecision::exact;
    for (size_t i = 0; i < args.size(); ++i) {
        const std::string& a = args[i];
        if (i + 1 >= args.size())
            return usage_error("bench noise: \"" + a + "\" needs a value");
        const std::string& v = args[++i];
        if (a == "--function") {
            if (!parse_function_kind(v, &f.kind))
                return usage_error("--function \"" + v + "\": must be one of " + function_kind_names());
            f.params = default_params(f.kind);
        } else if (a == "--octaves") {
            char* end = nullptr;
            octaves = std::strtod(v.c_str(), &end);
            if (v.empty() || *end != '\0' || !(octaves >= 0 && octaves <= kMaxOctaves))
                return usage_error("--octaves \"" + v + "\": must be a number in [0, 16]");
        } else if (a == "--dims") {
            if (!parse_long(v, 2, 3, &dims))
                return usage_error("--dims \"" + v + "\": must be 2 or 3");
        } else if (a == "--size") {
            if (!parse_long(v, 1, 16384, &size))
                return usage_error("--size \"" + v + "\": must be an integer in [1, 16384]");
        } else if (a == "--threads") {
            if (!parse_long(v, 1, 256, &threads))
                return usage_error("--threads \"" + v + "\": must be an integer in [1, 256]");
        } else if (a == "--runs") {
            if (!parse_long(v, 1, 100, &runs))
                return usage_error("--runs \"" + v + "\": must be an integer in [1, 100]");
        } else if (a == "--simd") {
            if (v != "on" && v != "off")
                return usage_error("--simd \"" + v + "\": must be on or off");
            simd = v == "on";
        } else if (a == "--target") {
            target = v;
        } else if (a == "--precision") {
            if (v != "exact" && v != "fast")
                return usage_error("--precision \"" + v + "\": must be exact or fast");
            precision = v == "fast" ? NoisePrecision::fast : NoisePrecision::exact;
        } else {
            return usage_error("bench noise: unknown option \"" + a + "\"");
        }
    }
    f.params.octaves = octaves;
    if (!set_simd_target(target)) {
        std::string names;
        for (const auto& t : simd_targets())
            names += (names.empty() ? "" : ", ") + t;
        return usage_error("--target \"" + target + "\": must be best or one of " + names);
    }
    set_simd_enabled(simd);
    // H = 1, lacunarity 2: persistence 0.5, the usual peer setting.
    Pattern p = make_pattern(f, 0, 0, 0.0, {0.0, 0.0});
    const bool material = is_material(f.kind);
    std::vector<double> sums(static_cast<size_t>(threads), 0.0);
    // One set of row buffers per thread, made before timing (bench/grid.h: the grid and
    // the row loop procbake_peers times too, so both measure the same harness).
    std::vector<bench::GridBuffers> buffers(static_cast<size_t>(threads), bench::GridBuffers(size));
    const int d = static_cast<int>(dims);
    auto rows = [&](int t) {
        double s = 0;
        if (simd) {
            s = bench::grid_rows(size, t, threads, buffers[static_cast<size_t>(t)],
                                 [&](const double* x, const double* y, const double* z, size_t n, double* out) {
                                     if (material)
                                         pattern_batch(p, x, y, z, n, d, out, precision);
                                     else
                                         fractal_batch(f.kind, p.main, x, y, z, n, d, out, precision);
                                 });
        } else {
            for (long y = t; y < size; y += threads)
                for (long x = 0; x < size; ++x) {
                    const double px = bench::grid_x(x), py = bench::grid_y(y);
                    s += material ? pattern_value(p, px, py, bench::kGridZ, d)
                                  : eval_fractal(f.kind, p.main, px, py, bench::kGridZ, d);
                }
        }
        sums[static_cast<size_t>(t)] += s;
    };
    auto all_rows = [&] {
        std::vector<std::thread> pool;
        for (long t = 1; t < threads; ++t)
            pool.emplace_back(rows, static_cast<int>(t));
        rows(0);
        for (auto& th : pool)
            th.join();
    };
    // One untimed run first (the process has just started: first touch of the buffers and
    // tables, lazy binding), as procbake_peers' rows run after other work; the checksum
    // counts the timed runs only.
    all_rows();
    std::fill(sums.begin(), sums.end(), 0.0);
    bench::Stats st = bench::time_runs(static_cast<int>(runs), all_rows);
    const double n = static_cast<double>(size) * static_cast<double>(size);
    double checksum = 0;
    for (double s : sums)
        checksum += s;
    // The kernel that ran: fast only where the batch API has one for this function.
    std::string prec = "exact";
    const FunctionKind k = f.kind;
    const bool has_fast = k == FunctionKind::perlin || k == FunctionKind::fbm || k == FunctionKind::turbulence ||
                          k == FunctionKind::water || k == FunctionKind::snow || k == FunctionKind::sand ||
                          k == FunctionKind::grass;
    if (precision == NoisePrecision::fast && simd && !has_fast)
        prec = "fast (no fast kernel for this function: exact)";
    else if (precision == NoisePrecision::fast && simd)
        prec = "fast (" + fast_noise_target() + ")";
    else if (precision == NoisePrecision::fast)
        prec = "fast (none: --simd off runs the scalar reference)";
    std::printf("function %s, octaves %g, %ldD, %ldx%ld samples, %ld thread(s), %ld run(s), simd %s, precision %s\n",
                to_string(f.kind), octaves, dims, size, size, threads, runs, simd_target().c_str(), prec.c_str());
    std::printf("ns/sample  %.2f (min %.2f, max %.2f)\n", st.median / n * 1e9, st.min / n * 1e9, st.max / n * 1e9);
    std::printf("Msamples/s %.2f\n", n / st.median / 1e6);
    std::printf("checksum   %.17g\n", checksum / runs);
    return 0;
}

}  // namespace procbake
