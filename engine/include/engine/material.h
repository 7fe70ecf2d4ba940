#pragma once
/// Patterns and materials (paper §4, SPEC §4).
///
/// A Pattern is a FunctionSpec compiled for one bake: its octave tables are built
/// once (with the bake's band limit, seed and the job's period), then
/// `pattern_value` maps a domain point to [0, 1]. Every FunctionKind has a pattern:
///  - perlin, fbm: 0.5 + v, clamped (noise's σ ≈ 0.2: ±2.5σ fills [0, 1]);  turbulence: v, clamped;
///  - multifractals: (v − lo)/(hi − lo) with fractal_range's bounds, clamped;
///  - worley_f1/f2/f2_f1: the distance, divided by 1, 1.5, 1, clamped;
///  - materials: their own recipe below, in [0, 1] by construction.
/// Domain units are texels; a pattern never reads raw integer points because every
/// octave after the first has its own offset and each material's domain is shifted
/// by a non-integer per-material offset (see refine.h).
#include <array>
#include <string>

#include "engine/fractal.h"
#include "engine/job.h"

namespace procbake {

struct Pattern {
    FunctionKind kind = FunctionKind::fbm;
    Octaves main;  ///< the function's own table
    Octaves aux;  ///< second table (sand grain, grass clumps), unused otherwise
    std::array<double, 2> range{0, 1};
};

/// `footprint`: domain units per output pixel (≤ 0: no band limit); `period`: the job's
/// period (P_x, P_y) in domain units (an axis ≤ 0: aperiodic). `salt` decorrelates
/// patterns that share a seed.
Pattern make_pattern(const FunctionSpec& f, uint64_t seed, uint64_t salt, double footprint,
                     std::array<double, 2> period);

/// Pattern value in [0, 1]. Deterministic, thread-safe; continuous in P for every
/// kind (worley distances are continuous too).
double pattern_value(const Pattern& p, double x, double y, double z, int dims);

/// Raw value of any FunctionKind at a point, with default band limit off and no
/// per-material offset: fractal kinds give eval_fractal's raw value (perlin with seed 0
/// is Perlin's reference), materials give their pattern in [0, 1]. For `procbake eval`.
double eval_function(const FunctionSpec& f, uint64_t seed, double x, double y, double z, int dims);

/// A material's colour for pattern value p at a corner whose texel colour is `tex`
/// (linear RGB): tinted ramps scale the texel colour, explicit ramps interpolate c0→c1.
inline Rgb ramp_color(const Ramp& r, double p, const float* tex)
{
    if (r.tinted) {
        double k = r.lo + (r.hi - r.lo) * p;
        return {tex[0] * k, tex[1] * k, tex[2] * k};
    }
    return {r.c0[0] + (r.c1[0] - r.c0[0]) * p, r.c0[1] + (r.c1[1] - r.c0[1]) * p, r.c0[2] + (r.c1[2] - r.c0[2]) * p};
}

}  // namespace procbake
