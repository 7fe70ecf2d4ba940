#pragma once
/// What a job's accuracy cost (issue 5), for report.json: the bake plus its error against
/// the reference, measured on sparse pixels; with an error budget (job.quality), the
/// choice of LUT size and octaves that meets it.
#include <nlohmann/json.hpp>

#include "engine/job.h"
#include "engine/plan.h"
#include "engine/refine.h"
#include "engine/status.h"

namespace procbake {

struct MeasuredBake {
    Job job;               ///< the job as baked: with a budget, its chosen lut.size and octaves
    BakeResult result;     ///< result.accuracy is set
    nlohmann::json accuracy;  ///< report.json "accuracy"
    nlohmann::json quality;   ///< report.json "quality" (null without a budget)
};

/// Bakes `job` with `opt` and measures its error on `pixels` sparse pixels against
/// reference_job(job) (engine/quality.h). With job.quality: measures the floor (direct
/// evaluation, kReferenceOctaves octaves) first and refuses a budget below it
/// (invalid_input, field "quality.max_rmse", naming the best achievable RMSE); then
/// picks the cheapest candidate the fitted model predicts within the budget, bakes,
/// measures, and on a miss rescales the model by measured/predicted and tries a more
/// accurate candidate (at most 4 bakes); never met: invalid_input with the best measured.
/// `max_lut_size`: the service's limit on lut.size. Deterministic.
Result<MeasuredBake> bake_measured(const Job& job, const BakeInputs& in, const BakeOptions& opt, int max_lut_size,
                                   int pixels = 1024);

}  // namespace procbake
