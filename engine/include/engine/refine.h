#pragma once
/// The refinement (paper eq. 5, SPEC §4):
///   C(P) = Σ_i ŵ_i(P)·[Tex(U_i)·(1 − c_i·f2(P)) + f_{m_i}(P)·c_i·f2(P)]
/// with ŵ_i the bilinear or fractal weights (eq. 2), m_i corner i's material, c_i its
/// coef, f2 ≡ 1 for a uniform blend (eq. 3) and a procedural function for a
/// non-uniform one (eq. 4). Nearest interpolation uses the one texel containing P.
///
/// Determinism: every output pixel is a function of the job and inputs alone, so the
/// result is bit-identical for any thread count and tile order.
/// Evaluation: only the plan's effects; each material at most once per sample point,
/// f2 only for a non-uniform blend and only where some corner has c > 0.
#include <array>
#include <cstdint>
#include <functional>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "engine/image.h"
#include "engine/job.h"
#include "engine/lut.h"
#include "engine/material.h"
#include "engine/plan.h"
#include "engine/status.h"
#include "engine/value_memo.h"

namespace procbake {

/// Uniform blend, eq. 3: T = tex·(1 − c) + f·c.
inline double blend_uniform(double tex, double f, double c)
{
    return tex * (1 - c) + f * c;
}
/// Non-uniform blend, eq. 4: T = tex·(1 − c·f2) + f·c·f2.
inline double blend_nonuniform(double tex, double f, double c, double f2)
{
    return tex * (1 - c * f2) + f * c * f2;
}

/// How a job with a `lut` is evaluated. `tiles`: through its N_x × N_y tiles (a LUT
/// bake). `direct`: the job's functions evaluated in double at every sample without
/// tiles — exactly the direct bake of the same job without `lut` (SPEC §5: the functions
/// are periodic with the job's period on both paths), the reference a LUT bake is
/// measured against. Jobs without `lut` are always evaluated directly.
enum class LutEvaluation {
    tiles,
    direct
};

/// A rectangle of output pixels, [x0, x1) × [y0, y1).
struct Region {
    int x0 = 0, y0 = 0, x1 = 0, y1 = 0;
    int width() const { return x1 - x0; }
    int height() const { return y1 - y0; }
    bool operator==(const Region&) const = default;
};

struct BakeOptions {
    int threads = 1;
    /// Bake only these output pixels (tiles of a split bake). Each pixel is bit-identical
    /// to the same pixel of a whole bake, normals included (their height neighbours are
    /// computed too). Unset: the whole output.
    std::optional<Region> region;
    /// Called with progress in [0, 1] from worker threads (serialised); return false
    /// to cancel: the bake stops at the next row block and returns ErrorKind::canceled.
    std::function<bool(double)> progress;
    bool measure_lut_error = true;  ///< LUT bakes: compare with direct evaluation
    /// LUT bakes with measure_lut_error, outputs up to kExhaustiveErrorPixels: how the
    /// whole-pixel error ("bake" in BakeResult::lut_errors, every pixel of the output
    /// against its direct bake) is made.
    ///  - whole (default): by this bake, for every row of the output (the region's rows
    ///    read from its own refined image, the other rows baked both ways).
    ///  - region_rows: only the region's rows (a region as wide as the output), left
    ///    unsummed in BakeResult::lut_error_rows, one per row; lut_errors stays empty.
    ///    The strips of a streamed bake each pass this, and whole_pixel_error_of() of all
    ///    their rows in row order is the `whole` figure bit for bit: no pixel is baked
    ///    with the tiles twice.
    ///  - deferred: none here (the tiles' figures only); the caller's strips measure.
    /// Above kExhaustiveErrorPixels the sparse check runs under whole and deferred alike.
    enum class WholePixelError {
        whole,
        region_rows,
        deferred
    };
    WholePixelError whole_pixel_error = WholePixelError::whole;
    LutEvaluation lut_evaluation = LutEvaluation::tiles;
    /// When set: after the bake, estimate its error against this reference job on
    /// `accuracy_pixels` sparse pixels (see estimate_error), reusing the bake's own
    /// functions and tiles. The result lands in BakeResult::accuracy.
    const Job* accuracy_reference = nullptr;
    int accuracy_pixels = 1024;
    /// LUT bakes: the tiles of an earlier bake of the same job and inputs (its
    /// BakeResult::luts), used instead of building or looking them up again — the strips
    /// of one streamed bake share one set, whatever the tile cache holds. A list that
    /// does not match the plan's tiles (count, names, N_x, N_y, periods) is ignored.
    const std::vector<std::shared_ptr<const LutTile>>* prebuilt_luts = nullptr;
    /// The plan of an earlier bake of the same job and inputs (its BakeResult::plan),
    /// used instead of making it again: the strips of one streamed bake share the measured
    /// bake's plan. Making one classifies every texel (~90 ns a texel: 0.3-0.4 ms for the
    /// sample's 64² texture, per strip, serial while the other threads wait); the copy in
    /// BakeResult::plan shares its per-texel table (Plan::texels). A plan whose texture or
    /// output size is not what this job and these inputs give is ignored (the plan is made).
    const Plan* prebuilt_plan = nullptr;
    /// false: every tile is built afresh, not looked up in (or added to) the process-wide
    /// tile cache, so the "luts" stage shows the full build cost (benchmarks).
    bool tile_cache = true;
    /// Previews (server/routes.cpp): the refine stage looks each function's values at a
    /// row's points up here and keeps what it evaluates (engine/value_memo.h), so what a
    /// slider move leaves unchanged is not evaluated again; the pixels are bit-identical
    /// to a bake without it. Scoped by value_memo_scope (the tenant). Null: not used.
    /// Ignored with prebuilt_luts. EvalCounts stay what the samples need (material, f2,
    /// r), except lut_samples: the tile look-ups actually made.
    ValueMemo* value_memo = nullptr;
    std::string value_memo_scope;
};

struct EvalCounts {
    std::vector<uint64_t> material;  ///< pattern evaluations per material index
    uint64_t f2 = 0;
    uint64_t r = 0;  ///< R evaluations (4 per fractal sample)
    uint64_t lut_samples = 0;  ///< bilinear tile look-ups (LUT bakes)
    uint64_t samples = 0;  ///< sample points computed
};

struct StageTime {
    std::string name;
    double seconds = 0;  ///< wall time
    /// process CPU time over the stage: every thread of the process, so in a streamed bake
    /// also the writer encoding the previous strip (and in the daemon, other jobs)
    double cpu_seconds = 0;
};

struct ErrorStats {
    std::string name;
    int64_t samples = 0;
    double rmse = 0;
    double max = 0;
};

struct BakeResult {
    Plan plan;
    Region region;  ///< the output pixels baked (the whole output unless BakeOptions::region)
    Image refined;  ///< region-sized (out_w × out_h by default), RGBA (RGB without alpha), linear
    Image height;  ///< 1 channel data, when asked
    Image normal;  ///< 3 channels data, tangent space, OpenGL (+Y up), when asked
    Image offsets;  ///< fractal: tex_w × tex_h, 2 channels, the o(U) integers k (o = k/256)
    /// The tiles, shared with the process-wide tile cache (a strip or a preview that
    /// reuses a tile copies nothing); immutable.
    std::vector<std::shared_ptr<const LutTile>> luts;
    EvalCounts counts;
    std::vector<StageTime> stages;
    std::vector<ErrorStats> lut_errors;  ///< per tile vs direct, and "bake" for whole pixels
    /// BakeOptions::WholePixelError::region_rows: the region's rows' unfinished sums
    /// (rmse holds the sum of squares), top to bottom.
    std::vector<ErrorStats> lut_error_rows;
    std::optional<ErrorStats> accuracy;  ///< "accuracy": vs BakeOptions::accuracy_reference
};

/// Outputs up to this many pixels get the exhaustive whole-pixel LUT error; larger ones
/// a sparse one (BakeOptions::whole_pixel_error).
constexpr int64_t kExhaustiveErrorPixels = int64_t(4) << 20;

/// The "bake" figure from per-row sums (BakeResult::lut_error_rows of every strip, in
/// row order): sums added top to bottom, then the root mean square.
ErrorStats whole_pixel_error_of(const std::vector<ErrorStats>& rows);

/// into += c, field by field and material by material (into grows to c's materials).
void add_counts(EvalCounts& into, const EvalCounts& c);

/// Runs the whole bake. Errors: invalid inputs (named), canceled.
Result<BakeResult> bake(const Job& job, const BakeInputs& in, const BakeOptions& opt);

/// Starts the pooled threads a bake on `threads` threads will use, if they are not
/// running yet, without waiting for them (bake() does it too, before it plans): a caller
/// with other work before its first bake (reading the inputs) calls it first, so their
/// start overlaps that work. Never throws.
void prepare_bake_threads(int threads) noexcept;

/// Estimated error of `job` against `reference` on `pixels` sparse output pixels
/// (fixed hashed positions, the same for both; each pixel averaged over its own job's
/// output.samples), RGB channels in linear units: rmse over all channel values, max of
/// |difference|. `job` is evaluated as `job_evaluation` says (tiles: its tiles are built
/// first, at their full cost); the reference always directly (LutEvaluation::direct).
/// Both jobs must give the same output size; errors: as bake(), or invalid_input when
/// the sizes differ. Deterministic; `pixels` in [1, 1e6]. Cost ≈ pixels·(spp_job +
/// spp_ref) samples, plus the job's tiles.
Result<ErrorStats> estimate_error(const Job& job, const BakeInputs& in, const Job& reference, int pixels,
                                  LutEvaluation job_evaluation = LutEvaluation::tiles, int threads = 1);

/// The procedural functions a bake of `job` evaluates, built exactly as bake() builds
/// them (seed, salts, band limit, the job's period, SPEC §5). For independent re-implementations (the POV-Ray scene, server/job/pov.h),
/// which must recompute these very tables. Only the plan's functions are built; domains:
/// material m at (u, v) + material_offset[m] (and z with a heightfield), f2 at
/// (u, v) + f2_offset, R at P·s_r + o(U) in 2-D.
struct PlanFunctions {
    std::vector<Pattern> material;  ///< by material index (unused ones left default)
    Pattern f2, r;
    std::vector<std::array<double, 2>> material_offset;
    std::array<double, 2> f2_offset{};
};
PlanFunctions plan_functions(const Job& job, const Plan& plan);

/// Test-only fault injection (never set in production): when the environment variable
/// PROCBAKE_TEST_MUTATE_OCTAVE_FREQ holds a number k, bake() multiplies the frequency of
/// octave 1 (the second) of every pattern it evaluates directly by k, while
/// plan_functions() keeps the true tables. A verification that recomputes the functions
/// must then report `failed` (tests/pov). Read once per bake, here only.
double test_mutate_octave_freq();

/// Domain offset of material i's pattern (and f2: i = −1): non-integer, so patterns
/// never sample raw lattice points. Multiples of 1/256 + 1/512 in [0, 256).
std::array<double, 2> pattern_offset(uint64_t seed, int material);

}  // namespace procbake
