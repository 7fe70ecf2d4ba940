#pragma once
// Small helpers the noise tests share.
#include <cmath>
#include <cstring>
#include <vector>

#include "engine/fractal.h"

namespace procbake::test {

/// How many values of a and b (same size) differ in their bits (memcmp per double).
inline size_t count_mismatches(const std::vector<double>& a, const std::vector<double>& b)
{
    size_t bad = 0;
    for (size_t i = 0; i < a.size(); ++i)
        bad += std::memcmp(&a[i], &b[i], sizeof(double)) != 0;
    return bad;
}

/// A = Σ|weight_i| / norm: the scale of the fast path's bound 1e-6·A (noise_batch.h).
inline double amplitude(const Octaves& t)
{
    double a = 0;
    for (int i = 0; i < t.count; ++i)
        a += std::fabs(t.weight[i]);
    return t.norm > 0 ? a / t.norm : 0.0;
}

}  // namespace procbake::test
