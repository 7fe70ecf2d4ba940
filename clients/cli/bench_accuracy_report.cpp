// `procbake bench accuracy`, the second half: from the measured rows to the fitted error
// model (engine/quality.h) and docs/accuracy.{csv,md,svg}.
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <sstream>

#include "bench_accuracy_data.h"

namespace procbake::bench_accuracy {

std::string fmt(const char* f, double v)
{
    char buf[64];
    std::snprintf(buf, sizeof buf, f, v);
    return buf;
}

namespace {

// Rows of the knobs the plot and the recommendations compare (one output size).
bool swept(const Row& r)
{
    return r.knob != "size" && r.knob != "noise";
}

}  // namespace

Spread spread_of(const std::vector<double>& v)
{
    if (v.empty())
        return {};
    const auto [lo, hi] = std::minmax_element(v.begin(), v.end());
    return {*lo, *hi - *lo};
}

double noise_of(const JobData& d)
{
    double noise = 0, lo = 0, hi = 0;
    for (const Row& r : d.rows) {
        if (!(r.cpu_ms_mp.min > 0))
            continue;
        if (r.knob == "noise")
            noise = std::max(noise, r.cpu_ms_mp.spread / r.cpu_ms_mp.min);
        if (r.knob == "noise" || (r.base && swept(r))) {
            // The base measured under each knob and back to back (the noise row): equal work,
            // so their mins differ by noise only.
            lo = lo > 0 ? std::min(lo, r.cpu_ms_mp.min) : r.cpu_ms_mp.min;
            hi = std::max(hi, r.cpu_ms_mp.min);
        }
    }
    return lo > 0 ? std::max(noise, (hi - lo) / lo) : noise;
}

std::vector<std::string> inversions(const JobData& d, double noise)
{
    // The order each knob promises, cheaper first (knob_configs lists them so, and the
    // band limit only drops work). Octaves the band limit already drops cost nothing, so
    // equal costs within the noise are no inversion.
    std::vector<std::string> out;
    for (const char* knob : {"interpolation", "lut", "octaves", "band_limit", "samples"}) {
        std::vector<const Row*> seq;
        for (const Row& r : d.rows)
            if (r.knob == knob && !(r.knob == std::string("lut") && r.value == "direct"))
                seq.push_back(&r);
        for (size_t i = 0; i < seq.size(); ++i)
            for (size_t j = i + 1; j < seq.size(); ++j) {
                const double a = seq[i]->cpu_ms_mp.min, b = seq[j]->cpu_ms_mp.min;
                if (a > b * (1 + noise))
                    out.push_back(d.bj->name + ": " + knob + " " + seq[i]->value + " (" + fmt("%.4g", a) +
                                  " ms/MP) slower than " + seq[j]->value + " (" + fmt("%.4g", b) + " ms/MP) by " +
                                  fmt("%.1f", 100 * (a / b - 1)) + " %");
            }
    }
    return out;
}

Fit fit_model(const std::vector<JobData>& data)
{
    Fit fit;
    // LUT: e_lut = the tiles' own error, report.json's "bake" figure against direct
    // evaluation at the same samples (against the 16-sample reference it hides under the
    // sampling floor). Slope by pooled least squares in log-log with one intercept per
    // job; the constant is the upper envelope of the points, so predictions err towards
    // accuracy.
    struct P {
        double x, y;
        size_t job;
    };
    std::vector<P> pts;
    for (size_t i = 0; i < data.size(); ++i)
        for (const Row& r : data[i].rows)
            if (r.knob == "lut" && r.lut_rmse > 3e-5)  // above the 16-bit tile quantisation
                pts.push_back({std::log(std::stod(r.value)), std::log(r.lut_rmse), i});
    double sxy = 0, sxx = 0;
    for (size_t i = 0; i < data.size(); ++i) {
        double mx = 0, my = 0;
        int n = 0;
        for (const auto& p : pts)
            if (p.job == i) {
                mx += p.x;
                my += p.y;
                ++n;
            }
        if (n < 2)
            continue;
        mx /= n;
        my /= n;
        double jxy = 0, jxx = 0;
        for (const auto& p : pts)
            if (p.job == i) {
                jxy += (p.x - mx) * (p.y - my);
                jxx += (p.x - mx) * (p.x - mx);
            }
        sxy += jxy;
        sxx += jxx;
        if (jxx > 0)
            fit.lut_b_per_job[data[i].bj->name] = -jxy / jxx;
    }
    fit.model.lut_b = sxx > 0 ? -sxy / sxx : 1.0;
    for (const auto& p : pts)
        fit.model.lut_a = std::max(fit.model.lut_a, std::exp(p.y + fit.model.lut_b * p.x));
    fit.lut_points = static_cast<int>(pts.size());

    // Octaves: e_oct² = rmse(k)² − rmse(k_max)², against the weight left out.
    for (const auto& d : data) {
        const Row* last = nullptr;
        for (const auto& r : d.rows)
            if (r.knob == "octaves")
                last = &r;
        if (!last)
            continue;
        for (const auto& r : d.rows) {
            if (r.knob != "octaves")
                continue;
            const double tail = octave_tail(d.bj->job, d.plan, std::stoi(r.value));
            const double e2 = r.rmse * r.rmse - last->rmse * last->rmse;
            if (tail < 0.01 || e2 <= 0)
                continue;
            fit.model.oct_c = std::max(fit.model.oct_c, std::sqrt(e2) / tail);
            ++fit.oct_points;
        }
    }
    return fit;
}

void mark_pareto(std::vector<Row>& rows)
{
    std::vector<size_t> idx;
    for (size_t i = 0; i < rows.size(); ++i)
        if (swept(rows[i]))
            idx.push_back(i);
    std::sort(idx.begin(), idx.end(), [&](size_t a, size_t b) {
        const double ta = rows[a].cpu_ms_mp.min, tb = rows[b].cpu_ms_mp.min;
        return ta != tb ? ta < tb : rows[a].rmse < rows[b].rmse;
    });
    double best = 1e300;
    for (size_t i : idx)
        if (rows[i].rmse < best) {
            rows[i].pareto = true;
            best = rows[i].rmse;
        }
}

std::string csv_text(const std::vector<JobData>& data)
{
    std::ostringstream o;
    o << "job,knob,value,base,width,height,runs,fixed_ms_min,fixed_ms_spread,ns_per_px_min,ns_per_px_spread,"
         "cpu_ms_per_mp_min,cpu_ms_per_mp_spread,wall_ms_per_mp_min,rmse,max,psnr_db,pareto,lut_rmse_vs_direct,"
         "lut_max_vs_direct\n";
    for (const auto& d : data)
        for (const auto& r : d.rows)
            o << r.job << "," << r.knob << "," << r.value << "," << (r.base ? 1 : 0) << "," << r.width << ","
              << r.height << "," << r.runs << "," << fmt("%.4g", r.fixed_ms.min) << ","
              << fmt("%.4g", r.fixed_ms.spread) << "," << fmt("%.4g", r.ns_px.min) << "," << fmt("%.4g", r.ns_px.spread)
              << "," << fmt("%.4g", r.cpu_ms_mp.min) << "," << fmt("%.4g", r.cpu_ms_mp.spread) << ","
              << fmt("%.4g", r.wall_ms_mp) << "," << fmt("%.6g", r.rmse) << "," << fmt("%.6g", r.max) << ","
              << fmt("%.2f", r.psnr) << "," << (r.pareto ? 1 : 0) << ","
              << (r.lut_rmse >= 0 ? fmt("%.6g", r.lut_rmse) : std::string()) << ","
              << (r.lut_max >= 0 ? fmt("%.6g", r.lut_max) : std::string()) << "\n";
    return o.str();
}

// --- the plot ---------------------------------------------------------------------

namespace {

const char* knob_colour(const std::string& knob)
{
    if (knob == "interpolation")
        return "#1f77b4";
    if (knob == "lut")
        return "#d62728";
    if (knob == "octaves")
        return "#2ca02c";
    if (knob == "band_limit")
        return "#9467bd";
    return "#ff7f0e";  // samples
}

const char* kKnobs[] = {"interpolation", "lut", "octaves", "band_limit", "samples"};

// One job's panel at x offset `ox`: log-log axes, a curve per knob, the Pareto front.
void svg_panel(std::ostringstream& o, const JobData& d, double ox, double pw, double ph)
{
    const double ml = 62, mr = 12, mt = 34, mb = 46;
    double x0 = 1e300, x1 = 0, y0 = 1e300, y1 = 0;
    for (const auto& r : d.rows)
        if (swept(r)) {
            x0 = std::min(x0, r.cpu_ms_mp.min);
            x1 = std::max(x1, r.cpu_ms_mp.min);
            y0 = std::min(y0, std::max(r.rmse, 1e-7));
            y1 = std::max(y1, std::max(r.rmse, 1e-7));
        }
    double lx0 = std::floor(std::log10(x0)), lx1 = std::ceil(std::log10(x1));
    double ly0 = std::floor(std::log10(y0)), ly1 = std::ceil(std::log10(y1));
    if (lx1 <= lx0)
        lx1 = lx0 + 1;
    if (ly1 <= ly0)
        ly1 = ly0 + 1;
    auto X = [&](double v) { return ox + ml + (std::log10(v) - lx0) / (lx1 - lx0) * (pw - ml - mr); };
    auto Y = [&](double v) { return mt + (ly1 - std::log10(std::max(v, 1e-7))) / (ly1 - ly0) * (ph - mt - mb); };
    o << "<text x=\"" << ox + pw / 2 << "\" y=\"18\" text-anchor=\"middle\" font-size=\"13\" font-weight=\"bold\">"
      << d.bj->name << "</text>\n";
    o << "<rect x=\"" << ox + ml << "\" y=\"" << mt << "\" width=\"" << pw - ml - mr << "\" height=\"" << ph - mt - mb
      << "\" fill=\"none\" stroke=\"#444\"/>\n";
    for (double e = lx0; e <= lx1; ++e) {
        const double x = X(std::pow(10, e));
        o << "<line x1=\"" << x << "\" y1=\"" << mt << "\" x2=\"" << x << "\" y2=\"" << ph - mb
          << "\" stroke=\"#ddd\"/><text x=\"" << x << "\" y=\"" << ph - mb + 14 << "\" text-anchor=\"middle\">1e" << e
          << "</text>\n";
    }
    for (double e = ly0; e <= ly1; ++e) {
        const double y = Y(std::pow(10, e));
        o << "<line x1=\"" << ox + ml << "\" y1=\"" << y << "\" x2=\"" << ox + pw - mr << "\" y2=\"" << y
          << "\" stroke=\"#ddd\"/><text x=\"" << ox + ml - 4 << "\" y=\"" << y + 4 << "\" text-anchor=\"end\">1e" << e
          << "</text>\n";
    }
    o << "<text x=\"" << ox + ml + (pw - ml - mr) / 2 << "\" y=\"" << ph - 12
      << "\" text-anchor=\"middle\">CPU ms per output megapixel (min, 1 thread)</text>\n";
    o << "<text transform=\"translate(" << ox + 14 << "," << mt + (ph - mt - mb) / 2
      << ") rotate(-90)\" text-anchor=\"middle\">RMSE vs reference (linear)</text>\n";
    for (const char* knob : kKnobs) {
        std::string pts;
        for (const auto& r : d.rows)
            if (r.knob == knob)
                pts += fmt("%.1f,", X(r.cpu_ms_mp.min)) + fmt("%.1f ", Y(r.rmse));
        o << "<polyline fill=\"none\" stroke=\"" << knob_colour(knob) << "\" stroke-width=\"1.5\" points=\"" << pts
          << "\"/>\n";
        for (const auto& r : d.rows)
            if (r.knob == knob)
                o << "<circle cx=\"" << fmt("%.1f", X(r.cpu_ms_mp.min)) << "\" cy=\"" << fmt("%.1f", Y(r.rmse))
                  << "\" r=\"2.5\" fill=\"" << knob_colour(knob) << "\"><title>" << knob << " " << r.value << ": "
                  << fmt("%.3g", r.cpu_ms_mp.min) << " ms/MP, rmse " << fmt("%.3g", r.rmse) << "</title></circle>\n";
    }
    std::vector<const Row*> front;
    for (const auto& r : d.rows)
        if (r.pareto)
            front.push_back(&r);
    std::sort(front.begin(), front.end(),
              [](const Row* a, const Row* b) { return a->cpu_ms_mp.min < b->cpu_ms_mp.min; });
    std::string pts;
    for (const Row* r : front)
        pts += fmt("%.1f,", X(r->cpu_ms_mp.min)) + fmt("%.1f ", Y(r->rmse));
    o << "<polyline fill=\"none\" stroke=\"black\" stroke-dasharray=\"4,3\" points=\"" << pts << "\"/>\n";
    for (const Row* r : front)
        o << "<circle cx=\"" << fmt("%.1f", X(r->cpu_ms_mp.min)) << "\" cy=\"" << fmt("%.1f", Y(r->rmse))
          << "\" r=\"5\" fill=\"none\" stroke=\"black\"/>\n";
}

}  // namespace

std::string svg_plot(const std::vector<JobData>& data)
{
    const double pw = 400, ph = 330;
    const double W = pw * data.size(), H = ph + 30;
    std::ostringstream o;
    o << "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"" << W << "\" height=\"" << H
      << "\" font-family=\"sans-serif\" font-size=\"11\">\n<rect width=\"100%\" height=\"100%\" fill=\"white\"/>\n";
    for (size_t p = 0; p < data.size(); ++p)
        svg_panel(o, data[p], pw * p, pw, ph);
    double lx = 10;  // the legend along the bottom
    for (const char* knob : kKnobs) {
        o << "<line x1=\"" << lx << "\" y1=\"" << H - 10 << "\" x2=\"" << lx + 18 << "\" y2=\"" << H - 10
          << "\" stroke=\"" << knob_colour(knob) << "\" stroke-width=\"2\"/><text x=\"" << lx + 22 << "\" y=\"" << H - 6
          << "\">" << knob << "</text>\n";
        lx += 120;
    }
    o << "<circle cx=\"" << lx + 6 << "\" cy=\"" << H - 10 << "\" r=\"5\" fill=\"none\" stroke=\"black\"/><text x=\""
      << lx + 16 << "\" y=\"" << H - 6 << "\">Pareto front (dashed)</text>\n</svg>\n";
    return o.str();
}

}  // namespace procbake::bench_accuracy
