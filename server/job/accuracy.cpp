#include "job/accuracy.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <string>
#include <vector>

#include "engine/quality.h"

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

nlohmann::json accuracy_json(const ErrorStats& e, const Job& ref, bool converged, int pixels)
{
    return {{"reference", reference_text(ref, converged)},
            {"pixels", pixels},
            {"values", e.samples},
            {"rmse", e.rmse},
            {"max", e.max},
            {"psnr_db", psnr_json(e.rmse)}};
}

std::string num(double v)
{
    char buf[32];
    std::snprintf(buf, sizeof buf, "%.3g", v);
    return buf;
}

}  // namespace

Result<MeasuredBake> bake_measured(const Job& job, const BakeInputs& in, const BakeOptions& opt, int max_lut_size,
                                   int pixels)
{
    MeasuredBake out;
    BakeOptions o = opt;
    o.accuracy_pixels = pixels;
    if (!job.quality) {
        const Job ref = reference_job(job, false);
        o.accuracy_reference = &ref;
        auto r = bake(job, in, o);
        if (!r)
            return r.error();
        out.job = job;
        out.result = std::move(*r);
        out.accuracy = accuracy_json(*out.result.accuracy, ref, false, pixels);
        return out;
    }

    // An error budget: the floor first, cheaply (no tiles), so an impossible budget costs no bake.
    const double budget = job.quality->max_rmse;
    auto plan = make_plan(job, in);
    if (!plan)
        return plan.error();
    const Job ref = reference_job(job, true);
    auto floor = estimate_error(with_octaves(job, kReferenceOctaves), in, ref, pixels, LutEvaluation::direct,
                                opt.threads);
    if (!floor)
        return floor.error();
    const std::string spp = std::to_string(job.output.samples);
    if (floor->rmse > budget)
        return invalid("quality.max_rmse",
                       "quality.max_rmse " + num(budget) + ": below what this job can reach; the best is rmse " +
                           num(floor->rmse) + " (direct evaluation, " + std::to_string(kReferenceOctaves) +
                           " octaves, " + spp + " sample(s) per pixel, measured on " + std::to_string(pixels) +
                           " pixels); raise max_rmse or output.samples");

    QualityModel model = fitted_quality_model();
    nlohmann::json attempts = nlohmann::json::array();
    std::optional<QualityChoice> prev;
    double best_measured = 1e300;
    std::string best_text;
    constexpr int kMaxBakes = 4;
    for (int attempt = 0; attempt < kMaxBakes; ++attempt) {
        // A little headroom: the model is fitted on whole images, the check reads 1024 pixels.
        auto c = choose_quality(model, job, *plan, 0.9 * budget, floor->rmse, max_lut_size, prev ? &*prev : nullptr);
        if (!c)
            break;
        Job cand = with_octaves(job, c->octaves);
        cand.lut->density = c->density;
        cand.lut->size_x = cand.lut->size_y = 0;
        cand.lut->density_is_default = false;
        o.accuracy_reference = &ref;
        auto r = bake(cand, in, o);
        if (!r)
            return r.error();
        const double measured = r->accuracy->rmse;
        attempts.push_back({{"lut_density", c->density},
                            {"octaves", c->octaves},
                            {"predicted_rmse", c->predicted_rmse},
                            {"measured_rmse", measured}});
        if (measured < best_measured) {
            best_measured = measured;
            best_text = "lut.density " + num(c->density) + ", octaves " + std::to_string(c->octaves);
        }
        if (measured <= budget) {
            out.job = cand;
            out.result = std::move(*r);
            out.accuracy = accuracy_json(*out.result.accuracy, ref, true, pixels);
            out.quality = {{"max_rmse", budget},
                           {"met", true},
                           {"chosen", {{"lut_density", c->density}, {"octaves", c->octaves}}},
                           {"predicted_rmse", c->predicted_rmse},
                           {"measured_rmse", measured},
                           {"floor_rmse", floor->rmse},
                           {"attempts", attempts},
                           {"model",
                            {{"lut_a", model.lut_a},
                             {"lut_b", model.lut_b},
                             {"oct_c", model.oct_c},
                             {"source", "docs/accuracy.md, Fitted model (rescaled after a miss)"}}}};
            return out;
        }
        // A miss: the job errs more than the bench jobs did. Split the error cheaply:
        // the same octaves evaluated directly (no tiles) give floor + octave error, the
        // rest is the tiles'; scale each term of the model by how far it was off, then
        // look only at more accurate candidates.
        auto dir = estimate_error(cand, in, ref, pixels, LutEvaluation::direct, opt.threads);
        if (!dir)
            return dir.error();
        const double f2 = floor->rmse * floor->rmse;
        const double m_oct = std::sqrt(std::max(dir->rmse * dir->rmse - f2, 0.0));
        const double m_lut = std::sqrt(std::max(measured * measured - dir->rmse * dir->rmse, 0.0));
        const double p_oct = model.oct_c * octave_tail(job, *plan, c->octaves);
        const double p_lut = model.lut_a * std::pow(c->density, -model.lut_b);
        if (p_oct > 0 && m_oct > p_oct)
            model.oct_c *= m_oct / p_oct;
        if (p_lut > 0 && m_lut > p_lut)
            model.lut_a *= m_lut / p_lut;
        prev = *c;
        prev->predicted_rmse = predicted_rmse(model, job, *plan, c->density, c->octaves, floor->rmse);
    }
    return invalid("quality.max_rmse", "quality.max_rmse " + num(budget) + ": not met; the best measured is rmse " +
                                           num(best_measured) + " (" + best_text + ", " + spp +
                                           " sample(s) per pixel; floor " + num(floor->rmse) +
                                           "); raise max_rmse or output.samples");
}

}  // namespace procbake
