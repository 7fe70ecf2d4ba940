#pragma once
/// report.json and its pieces: the plan, image differences, error statistics, accuracy
/// and an error budget's choice (issue 5), and the whole report of a run. JSON only: no
/// file is written here.
#include <vector>

#include <nlohmann/json.hpp>

#include "engine/compare.h"
#include "engine/job.h"
#include "engine/plan.h"
#include "engine/quality.h"
#include "engine/refine.h"
#include "job/durable_file.h"

namespace procbake {

/// The plan as JSON (for report.json and GET /v1/jobs/{id}).
nlohmann::json plan_to_json(const Plan& plan, const Job& job);

/// An image comparison in LSB16 (psnr_db null for identical images: JSON has no infinity).
nlohmann::json diff_json(const ImageDiff& d);

nlohmann::json error_stats_json(const ErrorStats& e);

/// "accuracy": the reference in words, pixels and values measured, rmse, max, psnr_db
/// (null when the bake equals its reference).
nlohmann::json accuracy_json(const MeasuredBake& m);

/// "quality": the budget, the chosen candidate, predicted and measured RMSE, the floor,
/// every attempt and the model; null without a budget.
nlohmann::json quality_json(const MeasuredBake& m);

/// What a run adds to its measured bake in report.json.
struct RunReportParts {
    double read_s = 0;  ///< the "read" stage
    double write_s = 0;  ///< the "write" stage
    double verify_s = 0;  ///< the "verify" stage (sandboxed POV-Ray windows), listed when has_verify
    const std::vector<ArtifactInfo>* artifacts = nullptr;  ///< in the order written
    bool has_pov = false;
    nlohmann::json pov;  ///< "pov", when has_pov
    bool has_verify = false;
    nlohmann::json verify;  ///< "verify", when has_pov and has_verify
    const nlohmann::json* extra = nullptr;  ///< top-level keys merged last (e.g. "cluster")
};

/// report.json of a run: engine, job (as baked), plan, evaluations, stages (read, the
/// bake's, write), lut_errors, accuracy, artifacts, then pov, verify, quality and extra.
nlohmann::json run_report(const MeasuredBake& m, const RunReportParts& p);

}  // namespace procbake
