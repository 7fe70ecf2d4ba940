#pragma once
// The pieces of bake() shared by refine.cpp (the stages), refine_row.cpp (eq. 5 over a
// row of samples), refine_functions.cpp (the patterns and tiles a plan needs) and
// refine_estimate.cpp (the sparse error estimates).
// Internal to the engine; the public contract is engine/refine.h.

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <memory>
#include <vector>

#include "engine/job.h"
#include "engine/lut.h"
#include "engine/material.h"
#include "engine/plan.h"
#include "engine/refine.h"

namespace procbake {

/// Where the pattern values of a sample come from: direct evaluation or LUT tiles.
struct Sources {
    bool lut = false;
    std::vector<Pattern> material;  // by material index (only used ones are built)
    Pattern f2, r;
    std::vector<const LutTile*> material_lut;
    const LutTile* f2_lut = nullptr;
    const LutTile* r_lut = nullptr;
    std::vector<std::array<double, 2>> material_offset;
    std::array<double, 2> f2_offset{};
};

/// Evaluation counts of one thread (summed with add_counts at the end of a bake).
using Counters = EvalCounts;

struct MemoUse;  // value_memo_keys.h

struct Context {
    const Job* job;
    const Plan* plan;
    const Image* tex;
    const Image* height;  // may be null
    std::vector<std::array<int, 2>> texel_offset;  // o(U) integers per texel (fractal)
    const MemoUse* memo = nullptr;  // BakeOptions::value_memo's (the bake's rows only)
};

/// Fixed, quasi-random sample positions for error measurements (deterministic): point i
/// of `seed`, in [0, w) × [0, h).
std::array<double, 2> sample_point(uint64_t seed, int i, double w, double h);

/// The sparse accuracy estimate's pixel i (BakeOptions::accuracy_reference) for a
/// reference job of seed `reference_seed` and an output of w × h pixels.
inline std::array<int, 2> accuracy_pixel(uint64_t reference_seed, int i, int w, int h)
{
    const auto q = sample_point(reference_seed ^ 0xacc0ull, i, w, h);
    return {std::min(w - 1, static_cast<int>(q[0])), std::min(h - 1, static_cast<int>(q[1]))};
}

/// Where refine_row writes sample i: rgba[4i + ch] (linear RGBA) and height[i] (only
/// when asked; may be null otherwise).
struct RowOut {
    double* rgba;
    double* height;
};

/// Per-sample state and batch buffers of refine_row, reused across calls (one per
/// thread) so that a row does not allocate.
struct RowScratch {
    struct Sample {
        double u, v, z;
        double h;  // the heightfield at (u, v) (only with one): z's and the bump's base
    };
    /// A run of consecutive samples [begin, next run's begin) in one cell: the same
    /// corner texels (so the same materials, texels and coefficients; their weights
    /// differ). Found once per row as the samples are placed.
    struct Run {
        size_t begin;
        int nc;
        std::array<int64_t, 4> kx, ky;
    };
    std::vector<Sample> s;
    std::vector<Run> runs;  // in sample order, covering every sample
    std::vector<double> w;  // ŵ_i, corner k of sample i at 4i + k (fractal_weights_row)
    std::vector<double> fx, fy;  // ⌊u − 0.5⌋, ⌊v − 0.5⌋ per sample (bilinear_row)
    std::vector<double> qx, qy, qz, val;  // batch inputs and outputs
    std::vector<double> R;  // 4 per sample (fractal)
    std::vector<double> f2;  // per sample (1 where not needed)
    std::vector<std::vector<double>> mat;  // per material, per sample
    std::vector<std::vector<uint32_t>> who;  // per material: samples that need it
    std::vector<uint32_t> f2_who;
    std::vector<double> bump;  // compose_run's bump heights, 1 per sample of a run
};

/// Eq. 5 at the `count` texture-space points (us[i], vs[i]) into `out`: the one
/// composition every path uses (a bake's rows, the sparse error estimates; a single
/// sample is a row of one). Each function is evaluated for all the samples that need it
/// in one batch call (noise_batch.h, sample_lut_batch), each material at most once per
/// sample and f2 only where a material blends, which is what `cnt` counts. `precision`
/// applies to direct evaluation (exact: bit-identical to pattern_value). out.height
/// is written only when `want_height`. Deterministic; thread-safe for distinct `cnt`/`rs`.
void refine_row(const Context& cx, const Sources& src, Counters& cnt, const double* us, const double* vs, size_t count,
                bool want_height, NoisePrecision precision, RowScratch& rs, RowOut out);

/// The patterns the plan needs, periodic with the job's period (plan.period, SPEC §5:
/// the direct bake and the tiles evaluate the same functions)
/// or not (0); nothing the plan skips is built.
Sources make_sources(const Job& job, const Plan& plan);
/// R's period in its own domain q = P·s_r + o: the job's period scaled by s_r, so
/// R(P·s_r + o) repeats with the job's period in P.
std::array<double, 2> r_period_of(const Job& job, const Plan& plan);
/// Test-only fault injection of refine.h's test_mutate_octave_freq (no-op when unset).
void apply_test_mutation(Sources& s);

/// Tabulates the periodic patterns into `luts` and points `lut` at them (`lut` may be
/// `periodic` itself). `luts` must not be resized afterwards. `prebuilt`: see
/// BakeOptions::prebuilt_luts. `use_cache`: BakeOptions::tile_cache.
void build_tiles(const Job& job, const Plan& plan, const Sources& periodic, int threads,
                 std::vector<std::shared_ptr<const LutTile>>& luts, Sources& lut,
                 const std::vector<std::shared_ptr<const LutTile>>* prebuilt = nullptr, bool use_cache = true);

/// The per-texel corner offsets o(U) of eq. 2 (fractal only); `offsets` (may be null)
/// receives them as an image for the offset-map artifact.
Context make_context(const Job& job, const Plan& plan, const BakeInputs& in, Image* offsets);

// ---- Shared by the stages (refine.cpp) and the estimates (refine_estimate.cpp) ----

/// A difference into e: d² summed into rmse until finish_error() takes the root, |d| into max.
inline void add_error(ErrorStats& e, double d)
{
    d = std::fabs(d);
    e.rmse += d * d;
    e.max = std::max(e.max, d);
    ++e.samples;
}

/// rmse from the sum of squares add_error() left there.
inline void finish_error(ErrorStats& e)
{
    e.rmse = e.samples > 0 ? std::sqrt(e.rmse / e.samples) : 0.0;
}

inline Counters zero_counters(size_t materials)
{
    Counters c;
    c.material.assign(materials, 0);
    return c;
}

/// The texture-space positions of the sub-samples of output pixels [x0, x1) of row y,
/// pixel by pixel in (b, a) order, into (us, vs) (n² per pixel): every path accumulates
/// a pixel's samples in this order.
inline void pixel_samples(const Plan& plan, int x0, int x1, int y, double* us, double* vs)
{
    const int n = plan.sample_grid;
    const double sx = static_cast<double>(plan.tex_w) / plan.out_w, sy = static_cast<double>(plan.tex_h) / plan.out_h;
    double off[4];  // (a + 0.5) / n once per a: sample_grid is 1, 2 or 4 (plan.h)
    for (int a = 0; a < n; ++a)
        off[a] = (a + 0.5) / n;
    for (int x = x0; x < x1; ++x)
        for (int b = 0; b < n; ++b) {
            const double v = (y + off[b]) * sy;
            for (int a = 0; a < n; ++a) {
                *us++ = (x + off[a]) * sx;
                *vs++ = v;
            }
        }
}

/// The mean of one pixel's n² samples, as a bake writes it (float, n = 1 unscaled).
inline float pixel_mean(double sum, int n)
{
    return static_cast<float>(n == 1 ? sum : sum * (1.0 / (n * n)));
}

/// The error of the job behind (cx, src) against `reference` (evaluated directly) on
/// `pixels` sparse pixels (BakeOptions::accuracy_reference; refine_estimate.cpp).
Result<ErrorStats> estimate_against(const Context& cx, const Sources& src, const Job& reference, const BakeInputs& in,
                                    int pixels, int threads);

}  // namespace procbake
