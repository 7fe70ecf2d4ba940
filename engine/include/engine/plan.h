#pragma once
/// The plan (SPEC §4, "simulate only what the job calls for"): resolved from the job
/// and its images before any pixel is computed. It says which functions a bake will
/// evaluate and which it skips, and why; `refine` evaluates nothing outside it.
#include <array>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "engine/image.h"
#include "engine/job.h"
#include "engine/status.h"

namespace procbake {

class SelectionMemo;  // engine/selection_memo.h

struct BakeInputs {
    const Image* texture = nullptr;  ///< required, 4 channels, linear
    const Image* heightfield = nullptr;  ///< optional, channel 0 is the height (data)
    const Image* labels = nullptr;  ///< optional, channel 0 holds label/255 (data)
    /// Optional: selection by colour is looked up there first (the same plan either way),
    /// among the entries of `selection_scope` (the tenant; null: the empty scope).
    SelectionMemo* selection_memo = nullptr;
    const std::string* selection_scope = nullptr;
};

struct Plan {
    int tex_w = 0, tex_h = 0;
    int out_w = 0, out_h = 0;
    double footprint = 0;  ///< texels per output pixel (max of x, y); band limit input
    int dims = 2;  ///< 3 when a heightfield lifts P to (x, y, height) (direct only)
    InterpMode interp = InterpMode::bilinear;
    WrapMode wrap = WrapMode::clamp;
    Selection selection = Selection::single;
    BlendMode blend = BlendMode::uniform;
    bool use_lut = false;
    int samples = 1;  ///< samples per pixel: 1, 4 or 16
    int sample_grid = 1;  ///< side of the stratified grid: 1, 2 or 4 (samples = grid²)
    bool band_limit = true;
    bool has_alpha = false;  ///< some texel has alpha ≠ 1
    /// Per texel (tex_w × tex_h, row by row): the material it selects and its coef.
    struct Texels {
        std::vector<int> material;  ///< material index, −1 for none
        std::vector<double> coef;  ///< coef of its material (0 for none)
    };
    /// Shared, never changed once made: copies of a plan (the strips of one streamed bake,
    /// BakeOptions::prebuilt_plan) hold one table, not 12 bytes a texel each. Set by
    /// make_plan; null in a default Plan.
    std::shared_ptr<const Texels> texels;
    std::vector<int64_t> texels_per_material;
    std::vector<int> materials_used;  ///< materials some texel uses with coef > 0
    bool eval_f2 = false;  ///< non-uniform blend with some material in use
    bool eval_r = false;  ///< fractal interpolation with amplitude > 0
    bool eval_height = false, eval_normal = false;
    /// SPEC §5: the period (P_x, P_y) of every function, in domain units (texels);
    /// {0, 0}: aperiodic (period "none").
    std::array<double, 2> period{};
    std::array<double, 2> period_pixels{};  ///< the period in output pixels per axis (0: none)
    std::array<double, 2> repeats{};  ///< texture extent / period per axis (0: none)
    bool repeats_inside = false;  ///< some axis repeats more than once inside the texture
    /// LUT bakes: every tile is lut_nx × lut_ny texels over its function's period;
    /// lut_density = the texels per domain unit it came from (0 with explicit sizes).
    int lut_nx = 0, lut_ny = 0;
    double lut_density = 0;
    int lut_tiles = 0;  ///< tiles the plan builds
    std::vector<std::string> notes;  ///< what was skipped and why, ties, fallbacks
};

/// The side of the stratified sample grid for `samples` requested per pixel: 4 from 16 up,
/// 2 from 4 up, else 1 (Plan::sample_grid).
inline int sample_grid_of(int samples)
{
    return samples >= 16 ? 4 : (samples >= 4 ? 2 : 1);
}

/// Resolves the plan. Errors: missing texture, label selection without a label map,
/// a label map whose size differs from the texture's, `lut` with period none or with a
/// heightfield (a 3-D domain cannot be tabulated), LUT tiles over kMaxLutSize per axis or
/// kMaxLutTexels in all (a default density is lowered to fit instead, with a note).
Result<Plan> make_plan(const Job& job, const BakeInputs& in);

/// Human-readable plan, one effect per line (`procbake explain`).
std::string to_string(const Plan& p, const Job& job);

/// Output size of a job for a texture of w×h: width/height, or max(1, round(w·scale)).
void output_size(const Job& job, int w, int h, int* out_w, int* out_h);

}  // namespace procbake
