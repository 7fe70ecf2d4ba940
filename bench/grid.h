#pragma once
// The noise benchmarks' sample grid and the loop that feeds it to a batch function, one
// copy shared by procbake_peers and `procbake bench noise`, so both time the same harness
// around the same kernel: points (x, y, z) = (i/64 + 0.3, j/64 + 0.7, 0.5) for i, j < size.
#include <algorithm>
#include <vector>

#include "timing.h"

namespace procbake::bench {

inline double grid_x(long i)
{
    return static_cast<double>(i) / 64.0 + 0.3;
}
inline double grid_y(long j)
{
    return static_cast<double>(j) / 64.0 + 0.7;
}
constexpr double kGridZ = 0.5;

// Buffers of one caller (one thread): reused across runs, so a run times no allocation.
struct GridBuffers {
    std::vector<double> a, b, z, out;
    explicit GridBuffers(long size) : a(static_cast<size_t>(size)), b(a.size()), z(a.size(), kGridZ), out(a.size()) {}
};

// Rows j = first, first + step, … < size, each one batch of `size` points with x varying and
// y, z the same (what a bake row is): eval(x, y, z, n, out) per row. Returns Σ outputs
// (row_sum per row). x is the same in every row, so it is filled once per call.
template <typename Eval>
double grid_rows(long size, long first, long step, GridBuffers& g, Eval&& eval)
{
    for (long i = 0; i < size; ++i)
        g.a[static_cast<size_t>(i)] = grid_x(i);
    double s = 0;
    for (long j = first; j < size; j += step) {
        std::fill(g.b.begin(), g.b.end(), grid_y(j));
        eval(g.a.data(), g.b.data(), g.z.data(), g.a.size(), g.out.data());
        s += row_sum(g.out);
    }
    return s;
}

// The same points as grid_rows, each batch a column (x the same, y varying per point): a
// caller whose points share no y, so no row structure applies. Returns Σ outputs.
template <typename Eval>
double grid_columns(long size, GridBuffers& g, Eval&& eval)
{
    for (long j = 0; j < size; ++j)
        g.b[static_cast<size_t>(j)] = grid_y(j);
    double s = 0;
    for (long i = 0; i < size; ++i) {
        std::fill(g.a.begin(), g.a.end(), grid_x(i));
        eval(g.a.data(), g.b.data(), g.z.data(), g.a.size(), g.out.data());
        s += row_sum(g.out);
    }
    return s;
}

}  // namespace procbake::bench
