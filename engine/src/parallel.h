#pragma once
// The engine's one thread fan-out: every parallel loop (a bake's row blocks, the normal
// map, LUT tiles) runs through fan_out.

#include <algorithm>
#include <thread>
#include <vector>

namespace procbake {

/// Calls work(id) for every id in [0, threads) at once, id 0 on the calling thread, and
/// returns when all have returned. threads < 1 counts as 1. `work` decides what id
/// does; it must not throw.
template <typename F>
void fan_out(int threads, F&& work)
{
    threads = std::max(1, threads);
    std::vector<std::thread> pool;
    pool.reserve(static_cast<size_t>(threads - 1));
    for (int id = 1; id < threads; ++id)
        pool.emplace_back([&work, id] { work(id); });
    work(0);
    for (auto& t : pool)
        t.join();
}

/// Rows [0, rows) split by stride across `threads` threads: row(y) for every y, each
/// on one thread. For loops whose rows cost about the same and depend on nothing
/// shared that changes (the result does not depend on the split).
template <typename F>
void fan_out_rows(int rows, int threads, F&& row)
{
    const int nt = std::max(1, std::min(threads, rows));
    fan_out(nt, [&](int id) {
        for (int y = id; y < rows; y += nt)
            row(y);
    });
}

}  // namespace procbake
