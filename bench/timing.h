#pragma once
// Timing helpers shared by the benchmarks: medians of repeated runs with the spread.
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <vector>

namespace procbake::bench {

struct Stats {
    double median = 0, min = 0, max = 0;  // seconds
};

template <typename F>
Stats time_runs(int runs, F&& f)
{
    std::vector<double> t;
    for (int i = 0; i < runs; ++i) {
        auto t0 = std::chrono::steady_clock::now();
        f();
        t.push_back(std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count());
    }
    std::sort(t.begin(), t.end());
    return {t[t.size() / 2], t.front(), t.back()};
}

// Σ v[i] in 8 independent accumulators: a serial chain of adds would cost ~1 ns per
// sample beside the fast kernel, harness time that is not the noise's.
inline double row_sum(const std::vector<double>& v)
{
    double a[8] = {};
    size_t i = 0;
    for (; i + 8 <= v.size(); i += 8)
        for (int k = 0; k < 8; ++k)
            a[k] += v[i + k];
    for (; i < v.size(); ++i)
        a[0] += v[i];
    return ((a[0] + a[1]) + (a[2] + a[3])) + ((a[4] + a[5]) + (a[6] + a[7]));
}

}  // namespace procbake::bench
