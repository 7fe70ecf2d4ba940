#include "job/accuracy.h"

#include <cmath>
#include <cstdio>
#include <string>

namespace procbake {

namespace {

nlohmann::json psnr_json(double rmse)
{
    // JSON has no infinity: a bake identical to its reference has no PSNR.
    return rmse > 0 ? nlohmann::json(20.0 * std::log10(1.0 / rmse)) : nlohmann::json(nullptr);
}

std::string reference_text(const Job& ref, bool converged)
{
    std::string s = "direct evaluation in double, band-limited, 16 samples per pixel";
    if (ref.lut)
    {
        char period[32];
        std::snprintf(period, sizeof period, "%g", ref.lut->period);
        s += std::string(", of the periodic functions the LUT tiles tabulate (period ") + period + ")";
    }
    if (converged)
        s += ", " + std::to_string(kReferenceOctaves) + " octaves (converged)";
    else
        s += ", the job's own octaves";
    return s;
}

}  // namespace

nlohmann::json accuracy_json(const MeasuredBake& m)
{
    const ErrorStats& e = *m.result.accuracy;
    return {{"reference", reference_text(m.reference, m.converged)},
            {"pixels", m.pixels},
            {"values", e.samples},
            {"rmse", e.rmse},
            {"max", e.max},
            {"psnr_db", psnr_json(e.rmse)}};
}

nlohmann::json quality_json(const MeasuredBake& m)
{
    if (!m.quality)
        return nullptr;
    const QualitySearch& q = *m.quality;
    nlohmann::json attempts = nlohmann::json::array();
    for (const auto& a : q.attempts)
        attempts.push_back({{"lut_size", a.lut_size},
                            {"octaves", a.octaves},
                            {"predicted_rmse", a.predicted_rmse},
                            {"measured_rmse", a.measured_rmse}});
    return {{"max_rmse", q.max_rmse},
            {"met", true},
            {"chosen", {{"lut_size", q.chosen.lut_size}, {"octaves", q.chosen.octaves}}},
            {"predicted_rmse", q.chosen.predicted_rmse},
            {"measured_rmse", q.measured_rmse},
            {"floor_rmse", q.floor_rmse},
            {"attempts", attempts},
            {"model",
             {{"lut_a", q.model.lut_a},
              {"lut_b", q.model.lut_b},
              {"oct_c", q.model.oct_c},
              {"source", "docs/accuracy.md, Fitted model (rescaled after a miss)"}}}};
}

}  // namespace procbake
