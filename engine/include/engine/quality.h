#pragma once
/// Accuracy against cost (SPEC §5, issue 5): the reference a bake is measured against,
/// the error model fitted by `procbake bench accuracy` (docs/accuracy.md), and the
/// choice of the cheapest LUT size and octave count that meets an error budget.
///
/// Rules shared by every function below: errors are RMSE over the RGB values of the
/// refined bake in linear units; the reference is direct evaluation in double,
/// band-limited, 16 samples per pixel, of the same functions (periodic with the job's
/// period, SPEC §5), so a LUT bake is measured against the direct bake of the same job.
/// Everything is deterministic.
#include <optional>
#include <string>
#include <vector>

#include "engine/job.h"
#include "engine/plan.h"
#include "engine/refine.h"
#include "engine/status.h"

namespace procbake {

/// Octave count of the converged reference: the engine's hard maximum. With the band
/// limit on, octaves finer than the output pixel are dropped anyway, so this is the
/// limit the fractals converge to at the output's resolution.
constexpr int kReferenceOctaves = kMaxOctaves;

/// The "octaves" knob: every material's octave count and the octaves of the fractal
/// weights' R become `octaves`. f2 is a low-frequency mask chosen for its look and is
/// left as the job gives it.
Job with_octaves(Job job, double octaves);

/// The reference for `job`: the same job, band-limited, 16 samples per pixel (to be
/// evaluated with LutEvaluation::direct). `converged`: octaves at kReferenceOctaves
/// (the reference for the octaves knob and for an error budget); otherwise the job's
/// own octaves (the reference for its approximations: tiles, sampling, band limit).
Job reference_job(const Job& job, bool converged);

/// How far `octaves` octaves are from the converged kReferenceOctaves, for the worst
/// function the plan evaluates (materials in use and R): the rms difference of the
/// normalised octave coefficients w_i·fade_i/Σw, in units of one octave's noise. Octaves
/// the band limit drops still count in Σw (fractal.cpp), so they still lower the
/// visible octaves' contrast. Range [0, 1]; 0 at kReferenceOctaves; decreasing.
double octave_tail(const Job& job, const Plan& plan, double octaves);

/// Octaves the band limit keeps for the finest function of the plan (≥ 1).
int visible_octaves(const Job& job, const Plan& plan);

/// Error model: rmse² ≈ floor² + e_lut² + e_oct², with
///   e_lut = lut_a · density^(−lut_b)   (tile texels per domain unit, N/P; bilinear tiles)
///   e_oct = oct_c · octave_tail(octaves)
/// floor: the error that no LUT size or octave count removes (the job's samples per
/// pixel against the reference's 16). Constants: docs/accuracy.md, "Fitted model".
struct QualityModel {
    double lut_a = 0;
    double lut_b = 0;
    double oct_c = 0;
};

/// The constants fitted to the measurements in docs/accuracy.md (upper envelope over
/// the three bench jobs, so the prediction errs on the safe side).
QualityModel fitted_quality_model();

double predicted_rmse(const QualityModel& m, const Job& job, const Plan& plan, double density, double octaves,
                      double floor);

/// Relative cost of a LUT bake: tile texels (P_x·P_y·density² per tile) · evaluated
/// octaves plus one unit per output sample.
double predicted_cost(const Job& job, const Plan& plan, double density, double octaves);

struct QualityChoice {
    double density = 0;  ///< lut.density, texels per domain unit
    int octaves = 0;
    double predicted_rmse = 0;
    double cost = 0;
};

/// The cheapest (density, octaves) with density a power of two in [1/4, 1024] whose
/// tiles fit (≤ max_lut_size texels per axis, ≤ kMaxLutTexels in all)
/// and octaves in [1, kMaxOctaves] whose prediction is at most `target`; when none is,
/// the most accurate candidate. `better_than`: only candidates predicted strictly more
/// accurate than that one (for a retry after a measured miss); none left: invalid_input.
Result<QualityChoice> choose_quality(const QualityModel& m, const Job& job, const Plan& plan, double target,
                                     double floor, int max_lut_size, const QualityChoice* better_than = nullptr);

std::string to_string(const QualityChoice& c);

/// One bake of an error budget's search: the candidate, what the model predicted for it
/// and what was measured.
struct QualityAttempt {
    double density = 0;
    int octaves = 0;
    double predicted_rmse = 0;
    double measured_rmse = 0;
};

/// How an error budget (job.quality) was met.
struct QualitySearch {
    double max_rmse = 0;  ///< the budget
    QualityChoice chosen;  ///< the candidate baked last; its predicted_rmse as predicted then
    double measured_rmse = 0;
    double floor_rmse = 0;  ///< direct evaluation at kReferenceOctaves against the reference
    std::vector<QualityAttempt> attempts;  ///< in order, the last one is `chosen`
    QualityModel model;  ///< the model after any rescaling
};

/// A bake together with its error against its reference (sparse pixels).
struct MeasuredBake {
    Job job;  ///< the job as baked: with a budget, its chosen lut.size and octaves
    BakeResult result;  ///< result.accuracy is set
    Job reference;  ///< reference_job(job, converged)
    bool converged = false;  ///< the reference has kReferenceOctaves (with a budget)
    int pixels = 0;  ///< sparse pixels measured
    std::optional<QualitySearch> quality;  ///< with a budget only
};

/// Bakes `job` with `opt` and measures its error on `pixels` sparse pixels against
/// reference_job(job). With job.quality: measures the floor (direct evaluation,
/// kReferenceOctaves octaves) first and refuses a budget below it (invalid_input, field
/// "quality.max_rmse", naming the best achievable RMSE); then picks the cheapest
/// candidate the fitted model predicts within the budget, bakes, measures, and on a miss
/// rescales the model by measured/predicted and tries a more accurate candidate (at most
/// 4 bakes); never met: invalid_input with the best measured. `max_lut_size`: the
/// caller's limit on lut.size. Errors: as bake(). Deterministic.
Result<MeasuredBake> bake_measured(const Job& job, const BakeInputs& in, const BakeOptions& opt, int max_lut_size,
                                   int pixels = 1024);

}  // namespace procbake
