#include "job/report.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <string>

#include "job/job_spec.h"

namespace procbake {

namespace {

nlohmann::json psnr_json(double rmse)
{
    // JSON has no infinity: a bake identical to its reference has no PSNR.
    return rmse > 0 ? nlohmann::json(20.0 * std::log10(1.0 / rmse)) : nlohmann::json(nullptr);
}

std::string reference_text(const Job& ref, bool converged)
{
    std::string s = "direct evaluation in double, band-limited, 16 samples per pixel, of the same job's functions";
    if (ref.period.mode == PeriodMode::none)
        s += " (aperiodic)";
    else
        s += " (periodic with the job's period, as its direct bake)";
    if (converged)
        s += ", " + std::to_string(kReferenceOctaves) + " octaves (converged)";
    else
        s += ", the job's own octaves";
    return s;
}

}  // namespace

nlohmann::json period_to_json(const Plan& p, const Job& job)
{
    // SPEC §5: the functions' period, where it falls in the output, and how often it
    // repeats inside the texture (more than once: a visible repetition, warned about).
    nlohmann::json j = {{"mode", to_string(job.period.mode)}};
    if (p.period[0] > 0 || p.period[1] > 0) {
        j["texels"] = {p.period[0], p.period[1]};
        j["output_pixels"] = {p.period_pixels[0], p.period_pixels[1]};
        j["repeats"] = {p.repeats[0], p.repeats[1]};
    } else {
        j["texels"] = "none";
    }
    if (p.repeats_inside) {
        char buf[320];
        std::snprintf(buf, sizeof buf,
                      "period %g x %g texels (%g x %g output pixels) repeats %.4g x %.4g times inside the texture: "
                      "the pattern shows as wallpaper; leave period out for the default (no repetition)",
                      p.period[0], p.period[1], p.period_pixels[0], p.period_pixels[1], p.repeats[0], p.repeats[1]);
        j["warning"] = buf;
    }
    if (p.use_lut)
        j["lut"] = {{"texels", {p.lut_nx, p.lut_ny}},
                    {"tiles", p.lut_tiles},
                    {"density", p.lut_density > 0 ? nlohmann::json(p.lut_density) : nlohmann::json(nullptr)}};
    return j;
}

nlohmann::json plan_to_json(const Plan& p, const Job& job)
{
    nlohmann::json mats = nlohmann::json::array();
    for (size_t m = 0; m < job.materials.size(); ++m) {
        bool used =
            std::find(p.materials_used.begin(), p.materials_used.end(), static_cast<int>(m)) != p.materials_used.end();
        mats.push_back({{"index", m},
                        {"function", to_string(job.materials[m].function.kind)},
                        {"texels", p.texels_per_material[m]},
                        {"evaluated", used}});
    }
    return {{"texture", {{"width", p.tex_w}, {"height", p.tex_h}}},
            {"output", {{"width", p.out_w}, {"height", p.out_h}, {"samples_per_pixel", p.samples}}},
            {"footprint_texels_per_pixel", p.footprint},
            {"interpolation", to_string(p.interp)},
            {"wrap", to_string(p.wrap)},
            {"selection", to_string(p.selection)},
            {"blend", to_string(p.blend)},
            {"evaluation", p.use_lut ? "lut" : "direct"},
            {"domain_dims", p.dims},
            {"band_limit", p.band_limit},
            {"materials", mats},
            {"f2", p.eval_f2},
            {"r", p.eval_r},
            {"height", p.eval_height},
            {"normal", p.eval_normal},
            {"period", period_to_json(p, job)},
            {"notes", p.notes}};
}

nlohmann::json diff_json(const ImageDiff& d)
{
    nlohmann::json j = {
        {"max_lsb16", d.max_lsb}, {"rmse_lsb16", d.rmse_lsb}, {"values_over_1_lsb16", d.over}, {"values", d.values}};
    // JSON has no infinity: identical images have no PSNR.
    j["psnr_db"] = std::isfinite(d.psnr_db) ? nlohmann::json(d.psnr_db) : nlohmann::json(nullptr);
    return j;
}

nlohmann::json error_stats_json(const ErrorStats& e)
{
    return {{"name", e.name}, {"samples", e.samples}, {"rmse", e.rmse}, {"max", e.max}};
}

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
        attempts.push_back({{"lut_density", a.density},
                            {"octaves", a.octaves},
                            {"predicted_rmse", a.predicted_rmse},
                            {"measured_rmse", a.measured_rmse}});
    return {{"max_rmse", q.max_rmse},
            {"met", true},
            {"chosen", {{"lut_density", q.chosen.density}, {"octaves", q.chosen.octaves}}},
            {"predicted_rmse", q.chosen.predicted_rmse},
            {"measured_rmse", q.measured_rmse},
            {"floor_rmse", q.floor_rmse},
            {"attempts", attempts},
            {"model",
             {{"lut_a", q.model.lut_a},
              {"lut_b", q.model.lut_b},
              {"oct_c", q.model.oct_c},
              // The constants are rescaled only after a measured miss, i.e. a second attempt.
              {"source", q.attempts.size() > 1 ? "docs/accuracy.md, Fitted model (rescaled after a miss)"
                                               : "docs/accuracy.md, Fitted model"}}}};
}

nlohmann::json run_report(const MeasuredBake& m, const RunReportParts& p)
{
    const Job& job = m.job;
    const BakeResult& r = m.result;
    nlohmann::json stages = nlohmann::json::array();
    stages.push_back({{"name", "read"}, {"seconds", p.read_s}});
    for (const auto& s : r.stages)
        stages.push_back({{"name", s.name}, {"seconds", s.seconds}});
    stages.push_back({{"name", "write"}, {"seconds", p.write_s}});
    if (p.has_pov && p.has_verify)
        stages.push_back({{"name", "verify"}, {"seconds", p.verify_s}});

    nlohmann::json mats = nlohmann::json::array();
    for (size_t i = 0; i < r.counts.material.size(); ++i)
        mats.push_back({{"index", i},
                        {"function", to_string(job.materials[i].function.kind)},
                        {"evaluations", r.counts.material[i]}});
    nlohmann::json errs = nlohmann::json::array();
    for (const auto& e : r.lut_errors)
        errs.push_back(error_stats_json(e));
    nlohmann::json arts = nlohmann::json::array();
    if (p.artifacts)
        for (const auto& a : *p.artifacts) {
            nlohmann::json j = {
                {"name", a.name}, {"bytes", a.bytes}, {"sha256", a.sha256}, {"content_type", a.content_type}};
            if (!a.colorspace.empty())
                j["colorspace"] = a.colorspace;
            arts.push_back(j);
        }
    nlohmann::json report = {{"engine", {{"name", "procbake"}, {"version", PROCBAKE_VERSION}}},
                             {"job", job_to_json(job)},
                             {"plan", plan_to_json(r.plan, job)},
                             {"evaluations",
                              {{"samples", r.counts.samples},
                               {"materials", mats},
                               {"f2", r.counts.f2},
                               {"r", r.counts.r},
                               {"lut_samples", r.counts.lut_samples}}},
                             {"stages", stages},
                             {"lut_errors", errs},
                             {"accuracy", accuracy_json(m)},  // issue 5
                             {"artifacts", arts}};
    if (p.has_pov) {
        report["pov"] = p.pov;
        if (p.has_verify)
            report["verify"] = p.verify;
    }
    if (m.quality)
        report["quality"] = quality_json(m);  // issue 5: the error budget's choice
    if (p.extra)
        for (const auto& [key, value] : p.extra->items())
            report[key] = value;  // e.g. "cluster" from the Slurm backend
    return report;
}

}  // namespace procbake
