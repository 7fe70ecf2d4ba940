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

}  // namespace procbake::bench
