#include "engine/quality.h"

#include <algorithm>
#include <cmath>
#include <cstdio>

namespace procbake {

namespace {

// Octave weights as make_octaves() builds them (fractal.cpp): spectral λ^(−iH), the
// fractional last octave, and the band-limit fade of octaves near the pixel size.
double fade_of(double cells_per_pixel)
{
    return std::clamp((0.5 - cells_per_pixel) / 0.25, 0.0, 1.0);
}

// How far a k-octave sum is from the converged one, in units of one octave's noise:
// octave i enters a sum with coefficient w_i·fade_i / norm, where norm counts every
// requested octave, even those the band limit drops (fractal.cpp). So octaves beyond
// the band limit still change the result: they lower the contrast of the visible ones.
// Octaves being nearly uncorrelated, the rms difference is sqrt(Σ (a_i − b_i)²).
struct Weights {
    double distance = 0;  // sqrt(Σ (a_i − b_i)²), a: `octaves`, b: kReferenceOctaves
    int visible = 0;  // octaves with fade > 0 up to kReferenceOctaves
};

Weights weights_of(const FractalParams& p, double footprint, double octaves)
{
    Weights w;
    const double lac = p.lacunarity > 1.0 ? p.lacunarity : 2.0;
    double spectral[kReferenceOctaves], fade[kReferenceOctaves];
    double norm_k = 0, norm_ref = 0, freq = p.scale;
    for (int i = 0; i < kReferenceOctaves; ++i, freq *= lac) {
        spectral[i] = std::pow(lac, -static_cast<double>(i) * p.H);
        fade[i] = footprint > 0 ? fade_of(freq * footprint) : 1.0;
        norm_ref += spectral[i];
        norm_k += spectral[i] * std::clamp(octaves - i, 0.0, 1.0);
        w.visible += fade[i] > 0;
    }
    double d2 = 0;
    for (int i = 0; i < kReferenceOctaves; ++i) {
        const double a = norm_k > 0 ? spectral[i] * std::clamp(octaves - i, 0.0, 1.0) * fade[i] / norm_k : 0.0;
        const double b = spectral[i] * fade[i] / norm_ref;
        d2 += (a - b) * (a - b);
    }
    w.distance = std::sqrt(d2);
    return w;
}

template <typename F>
void for_each_function(const Job& job, const Plan& plan, F&& f)
{
    const double fp = plan.band_limit ? plan.footprint : 0.0;
    for (int m : plan.materials_used)
        f(job.materials[m].function.params, fp);
    if (plan.eval_r) {
        const InterpSpec& is = job.interpolation;
        f(FractalParams{is.octaves, is.H, is.lacunarity, 1.0, 2.0, 1.0, Basis::perlin}, fp * is.scale);
    }
}

int tile_count(const Plan& plan)
{
    return static_cast<int>(plan.materials_used.size()) + (plan.eval_f2 ? 1 : 0) + (plan.eval_r ? 1 : 0);
}

}  // namespace

Job with_octaves(Job job, double octaves)
{
    for (auto& m : job.materials)
        m.function.params.octaves = octaves;
    job.interpolation.octaves = octaves;
    return job;
}

Job reference_job(const Job& job, bool converged)
{
    Job r = converged ? with_octaves(job, kReferenceOctaves) : job;
    r.output.samples = 16;
    r.output.band_limit = true;
    r.quality.reset();
    r.precision = NoisePrecision::exact;  // the reference is the double reference
    return r;
}

double octave_tail(const Job& job, const Plan& plan, double octaves)
{
    double worst = 0;
    for_each_function(job, plan, [&](const FractalParams& p, double fp) {
        worst = std::max(worst, weights_of(p, fp, octaves).distance);
    });
    return std::clamp(worst, 0.0, 1.0);
}

int visible_octaves(const Job& job, const Plan& plan)
{
    int v = 1;
    for_each_function(job, plan,
                      [&](const FractalParams& p, double fp) { v = std::max(v, weights_of(p, fp, 0).visible); });
    return v;
}

QualityModel fitted_quality_model()
{
    // docs/accuracy.md, "Fitted model" (procbake bench accuracy, 1 Mpx outputs under the
    // period rule, 2026-12-17): lut_a, lut_b from the LUT rows' error against direct
    // evaluation, oct_c from the octave rows, upper envelopes over the three jobs.
    return QualityModel{0.01855, 1.277, 0.0736};
}

double predicted_rmse(const QualityModel& m, const Job& job, const Plan& plan, double density, double octaves,
                      double floor)
{
    const double e_lut = m.lut_a * std::pow(density, -m.lut_b);
    const double e_oct = m.oct_c * octave_tail(job, plan, octaves);
    return std::sqrt(floor * floor + e_lut * e_lut + e_oct * e_oct);
}

namespace {

double tile_texels(const Plan& plan, double density, int axis)
{
    return std::max(1.0, std::round(plan.period[axis] * density));
}

}  // namespace

double predicted_cost(const Job& job, const Plan& plan, double density, double octaves)
{
    const double evaluated = std::min(std::ceil(octaves), static_cast<double>(visible_octaves(job, plan)));
    const double samples = static_cast<double>(plan.out_w) * plan.out_h * plan.samples * plan.samples;
    return tile_texels(plan, density, 0) * tile_texels(plan, density, 1) * tile_count(plan) * std::max(1.0, evaluated) +
           samples;
}

Result<QualityChoice> choose_quality(const QualityModel& m, const Job& job, const Plan& plan, double target,
                                     double floor, int max_lut_size, const QualityChoice* better_than)
{
    QualityChoice best, most_accurate;
    bool found = false, any = false;
    const int top = std::min(max_lut_size, kMaxLutSize);
    for (double d = 0.25; d <= 1024; d *= 2) {
        const double nx = tile_texels(plan, d, 0), ny = tile_texels(plan, d, 1);
        if (nx > top || ny > top || nx * ny * std::max(1, tile_count(plan)) > static_cast<double>(kMaxLutTexels))
            break;
        for (int k = 1; k <= kMaxOctaves; ++k) {
            QualityChoice c{d, k, predicted_rmse(m, job, plan, d, k, floor), predicted_cost(job, plan, d, k)};
            if (better_than && !(c.predicted_rmse < better_than->predicted_rmse))
                continue;
            if (!any || c.predicted_rmse < most_accurate.predicted_rmse ||
                (c.predicted_rmse == most_accurate.predicted_rmse && c.cost < most_accurate.cost))
                most_accurate = c;
            any = true;
            if (c.predicted_rmse <= target && (!found || c.cost < best.cost)) {
                best = c;
                found = true;
            }
        }
    }
    if (!any)
        return invalid("quality.max_rmse", "quality.max_rmse: no LUT density with tiles up to " + std::to_string(top) +
                                               " texels per axis"
                                               " and no octave count is more accurate than " +
                                               (better_than ? to_string(*better_than) : std::string("any")));
    return found ? best : most_accurate;
}

std::string to_string(const QualityChoice& c)
{
    char buf[160];
    std::snprintf(buf, sizeof buf, "lut.density %g, octaves %d (predicted rmse %.3g)", c.density, c.octaves,
                  c.predicted_rmse);
    return buf;
}

namespace {

std::string num(double v)
{
    char buf[32];
    std::snprintf(buf, sizeof buf, "%.3g", v);
    return buf;
}

// Splits a measured miss cheaply: the same octaves evaluated directly (no tiles) give
// floor + octave error, the rest is the tiles'; each term of the model is scaled by how
// far it was off. Only scales up.
Status rescale_after_miss(QualityModel& model, const Job& job, const Plan& plan, const Job& cand,
                          const QualityChoice& c, double measured, double floor, const BakeInputs& in, const Job& ref,
                          int pixels, int threads)
{
    auto dir = estimate_error(cand, in, ref, pixels, LutEvaluation::direct, threads);
    if (!dir)
        return dir.error();
    const double f2 = floor * floor;
    const double m_oct = std::sqrt(std::max(dir->rmse * dir->rmse - f2, 0.0));
    const double m_lut = std::sqrt(std::max(measured * measured - dir->rmse * dir->rmse, 0.0));
    const double p_oct = model.oct_c * octave_tail(job, plan, c.octaves);
    const double p_lut = model.lut_a * std::pow(c.density, -model.lut_b);
    if (p_oct > 0 && m_oct > p_oct)
        model.oct_c *= m_oct / p_oct;
    if (p_lut > 0 && m_lut > p_lut)
        model.lut_a *= m_lut / p_lut;
    return {};
}

// bake_measured with an error budget (job.quality set).
Result<MeasuredBake> bake_to_budget(const Job& job, const BakeInputs& in, BakeOptions o, int max_lut_size, int pixels)
{
    // The floor first, cheaply (no tiles), so an impossible budget costs no bake.
    const double budget = job.quality->max_rmse;
    auto plan = make_plan(job, in);
    if (!plan)
        return plan.error();
    MeasuredBake out;
    out.reference = reference_job(job, true);
    out.converged = true;
    out.pixels = pixels;
    const Job& ref = out.reference;
    auto floor =
        estimate_error(with_octaves(job, kReferenceOctaves), in, ref, pixels, LutEvaluation::direct, o.threads);
    if (!floor)
        return floor.error();
    const std::string spp = std::to_string(job.output.samples);
    if (floor->rmse > budget)
        return invalid("quality.max_rmse", "quality.max_rmse " + num(budget) +
                                               ": below what this job can reach; the best is rmse " + num(floor->rmse) +
                                               " (direct evaluation, " + std::to_string(kReferenceOctaves) +
                                               " octaves, " + spp + " sample(s) per pixel, measured on " +
                                               std::to_string(pixels) + " pixels); raise max_rmse or output.samples");

    QualitySearch q;
    q.max_rmse = budget;
    q.floor_rmse = floor->rmse;
    q.model = fitted_quality_model();
    std::optional<QualityChoice> prev;
    double best_measured = 1e300;
    std::string best_text;
    constexpr int kMaxBakes = 4;
    for (int attempt = 0; attempt < kMaxBakes; ++attempt) {
        // A little headroom: the model is fitted on whole images, the check reads 1024 pixels.
        auto c = choose_quality(q.model, job, *plan, 0.9 * budget, floor->rmse, max_lut_size, prev ? &*prev : nullptr);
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
        q.attempts.push_back({c->density, c->octaves, c->predicted_rmse, measured});
        if (measured < best_measured) {
            best_measured = measured;
            char d[32];
            std::snprintf(d, sizeof d, "%g", c->density);
            best_text = std::string("lut.density ") + d + ", octaves " + std::to_string(c->octaves);
        }
        if (measured <= budget) {
            q.chosen = *c;
            q.measured_rmse = measured;
            out.job = cand;
            out.result = std::move(*r);
            out.quality = std::move(q);
            return out;
        }
        if (Status s =
                rescale_after_miss(q.model, job, *plan, cand, *c, measured, floor->rmse, in, ref, pixels, o.threads);
            !s)
            return s.error();
        // Then only more accurate candidates.
        prev = *c;
        prev->predicted_rmse = predicted_rmse(q.model, job, *plan, c->density, c->octaves, floor->rmse);
    }
    return invalid("quality.max_rmse", "quality.max_rmse " + num(budget) + ": not met; the best measured is rmse " +
                                           num(best_measured) + " (" + best_text + ", " + spp +
                                           " sample(s) per pixel; floor " + num(floor->rmse) +
                                           "); raise max_rmse or output.samples");
}

}  // namespace

Result<MeasuredBake> bake_measured(const Job& job, const BakeInputs& in, const BakeOptions& opt, int max_lut_size,
                                   int pixels)
{
    BakeOptions o = opt;
    o.accuracy_pixels = pixels;
    if (job.quality)
        return bake_to_budget(job, in, o, max_lut_size, pixels);
    MeasuredBake out;
    out.reference = reference_job(job, false);
    out.pixels = pixels;
    o.accuracy_reference = &out.reference;
    auto r = bake(job, in, o);
    if (!r)
        return r.error();
    out.job = job;
    out.result = std::move(*r);
    return out;
}

}  // namespace procbake
