// `procbake bench accuracy`: what accuracy costs in time (issue 5, part 1).
//
// For three jobs of different character, every knob is swept on its own from the job's
// own settings (its "base"); each setting is baked whole, timed (median of several
// runs, min/max shown) and compared pixel by pixel with a reference bake: direct
// evaluation in double, band-limited, 16 samples per pixel. Output: accuracy.csv,
// accuracy.md (tables, the fitted error model, recommendations) and accuracy.svg
// (error against time, one curve per knob, the Pareto front marked).
#include "bench_accuracy.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <ctime>
#include <filesystem>
#include <fstream>
#include <functional>
#include <map>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "engine/color.h"
#include "engine/image_io.h"
#include "engine/noise.h"
#include "engine/quality.h"
#include "engine/refine.h"
#include "job/job_spec.h"

namespace procbake {

namespace fs = std::filesystem;

namespace {

using Clock = std::chrono::steady_clock;

struct BenchJob {
    std::string name;
    std::string character;  // one line for the doc
    Job job;
    Image texture;
    Image labels;  // empty: none
    BakeInputs inputs() const { return {&texture, nullptr, labels.empty() ? nullptr : &labels}; }
};

struct Row {
    std::string job, knob, value;
    bool base = false;  // the job's own setting
    int runs = 0;
    double ms_mp = 0, ms_mp_min = 0, ms_mp_max = 0;  // milliseconds per output megapixel
    double rmse = 0, max = 0, psnr = 0;
    double lut_rmse = -1;  // LUT rows: against direct evaluation at the same samples (the tiles' own error)
    bool pareto = false;
};

struct Config {
    std::string knob, value;
    Job job;
    LutEvaluation eval = LutEvaluation::tiles;
    bool converged_reference = false;  // octaves knob: against the converged function
};

struct Settings {
    bool quick = false;
    int threads = 1;
    int size = 256;
    std::string out = "docs";
    std::string sample;
};

double psnr_of(double rmse)
{
    return rmse > 0 ? 20.0 * std::log10(1.0 / rmse) : 200.0;
}

// RMSE and max |difference| over the RGB values of two bakes of one size.
void image_error(const Image& a, const Image& b, double* rmse, double* max)
{
    double s = 0, m = 0;
    int64_t n = 0;
    for (int y = 0; y < a.height; ++y)
        for (int x = 0; x < a.width; ++x)
            for (int c = 0; c < 3; ++c) {
                double d = std::fabs(static_cast<double>(a.at(x, y)[c]) - b.at(x, y)[c]);
                s += d * d;
                m = std::max(m, d);
                ++n;
            }
    *rmse = n > 0 ? std::sqrt(s / n) : 0;
    *max = m;
}

// --- the three jobs -------------------------------------------------------------

Result<BenchJob> sample_job(const Settings& st)
{
    std::ifstream f(st.sample, std::ios::binary);
    if (!f)
        return Error{ErrorKind::io, "sample", "bench: cannot read the sample job " + st.sample};
    std::stringstream ss;
    ss << f.rdbuf();
    auto job = parse_job(ss.str(), fs::path(st.sample).parent_path().string());
    if (!job)
        return job.error();
    Decode decode = Decode::automatic;
    parse_decode(job->colorspace, &decode);
    auto tex = read_image(job->texture, "texture", decode);
    if (!tex)
        return tex.error();
    BenchJob b;
    b.name = "sample";
    // LUT tiles are 2-D, so the sample's LUT bake ignores its heightfield for the
    // pattern domain; the bench drops it so direct and LUT bakes evaluate one function.
    b.character =
        "scripts/sample/job.json: 4 materials by colour table, fractal weights, non-uniform blend, "
        "LUT 512 / period 8, heightfield dropped (LUT tiles are 2-D)";
    b.job = *job;
    b.job.heightfield.clear();
    b.job.outputs = OutputSet{true, false, false, false, false};
    b.texture = std::move(*tex);
    return b;
}

// A smooth colour ramp: nothing for the weights to sharpen, one soft material.
BenchJob smooth_job()
{
    BenchJob b;
    b.name = "smooth";
    b.character =
        "one fbm material (H 1.5, 6 octaves, 0.25 cycles/texel) over a smooth 32x32 ramp, bilinear, "
        "uniform blend, LUT 256 / period 8";
    const int n = 32;
    b.texture = Image(n, n, 4, ColorSpace::linear);
    for (int y = 0; y < n; ++y)
        for (int x = 0; x < n; ++x) {
            float* p = b.texture.at(x, y);
            p[0] = static_cast<float>(0.2 + 0.6 * x / (n - 1.0));
            p[1] = static_cast<float>(0.3 + 0.4 * y / (n - 1.0));
            p[2] = 0.5f;
            p[3] = 1.0f;
        }
    Job& j = b.job;
    j.interpolation.mode = InterpMode::bilinear;
    MaterialSpec m;
    m.function.kind = FunctionKind::fbm;
    m.function.params = default_params(FunctionKind::fbm);
    m.function.params.H = 1.5;
    m.function.params.octaves = 6;
    m.function.params.scale = 0.25;
    m.coef = 0.5;
    j.materials.push_back(m);
    j.lut = LutSpec::with_size(256, 256);
    j.period = {PeriodMode::given, 8, 8};
    j.seed = 11;
    return b;
}

// Eight regions from hashed Voronoi sites, one material each, with rough, many-octave
// fractals: the label-map case with the most procedural detail per pixel.
BenchJob labels_job()
{
    BenchJob b;
    b.name = "labels";
    b.character =
        "6 materials by a generated 32x32 label map, 10 octaves (H 0.5-0.8), fractal weights with "
        "8 octaves, non-uniform blend, LUT 256 / period 8";
    const int n = 32, regions = 6;
    double sx[regions], sy[regions];
    for (int r = 0; r < regions; ++r) {
        uint64_t h = hash64(0xbe7c4ull + static_cast<uint64_t>(r));
        sx[r] = hash_to_unit(h) * n;
        sy[r] = hash_to_unit(hash64(h)) * n;
    }
    const double palette[regions][3] = {{0.05, 0.12, 0.40}, {0.55, 0.45, 0.25}, {0.10, 0.35, 0.08},
                                        {0.30, 0.28, 0.26}, {0.35, 0.22, 0.12}, {0.85, 0.88, 0.90}};
    b.texture = Image(n, n, 4, ColorSpace::linear);
    b.labels = Image(n, n, 1, ColorSpace::data);
    for (int y = 0; y < n; ++y)
        for (int x = 0; x < n; ++x) {
            int best = 0;
            double bd = 1e30;
            for (int r = 0; r < regions; ++r) {
                double d = (x + 0.5 - sx[r]) * (x + 0.5 - sx[r]) + (y + 0.5 - sy[r]) * (y + 0.5 - sy[r]);
                if (d < bd) {
                    bd = d;
                    best = r;
                }
            }
            float* p = b.texture.at(x, y);
            for (int c = 0; c < 3; ++c)
                p[c] = static_cast<float>(palette[best][c]);
            p[3] = 1.0f;
            b.labels.at(x, y)[0] = static_cast<float>(best / 255.0);
        }
    Job& j = b.job;
    j.interpolation.mode = InterpMode::fractal;
    j.interpolation.octaves = 8;
    j.interpolation.H = 0.7;
    j.blend.mode = BlendMode::nonuniform;
    const FunctionKind kinds[regions] = {FunctionKind::water, FunctionKind::sand,           FunctionKind::grass,
                                         FunctionKind::rock,  FunctionKind::hetero_terrain, FunctionKind::snow};
    for (int r = 0; r < regions; ++r) {
        MaterialSpec m;
        m.function.kind = kinds[r];
        m.function.params = default_params(kinds[r]);
        m.function.params.octaves = 10;
        m.function.params.H = 0.5 + 0.06 * r;
        m.function.params.scale = 0.1;
        m.coef = 0.6;
        m.label = r;
        j.materials.push_back(m);
    }
    j.lut = LutSpec::with_size(256, 256);
    j.period = {PeriodMode::given, 8, 8};
    j.seed = 5;
    return b;
}

// --- sweeps ---------------------------------------------------------------------

std::vector<Config> knob_configs(const Job& base, bool quick)
{
    std::vector<Config> out;
    auto add = [&](const std::string& knob, const std::string& value, Job j, LutEvaluation e = LutEvaluation::tiles,
                   bool converged = false) {
        out.push_back({knob, value, std::move(j), e, converged});
    };
    for (InterpMode m : {InterpMode::nearest, InterpMode::bilinear, InterpMode::fractal}) {
        Job j = base;
        j.interpolation.mode = m;
        add("interpolation", to_string(m), j);
    }
    add("lut", "direct", base, LutEvaluation::direct);
    std::vector<int> sizes =
        quick ? std::vector<int>{16, 64, 256} : std::vector<int>{16, 32, 64, 128, 256, 512, 1024, 2048, 4096};
    for (int n : sizes) {
        Job j = base;
        j.lut->size_x = j.lut->size_y = n;
        add("lut", std::to_string(n), j);
    }
    std::vector<int> octs =
        quick ? std::vector<int>{1, 2, 4, 8, 12} : std::vector<int>{1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12};
    for (int k : octs)
        add("octaves", std::to_string(k), with_octaves(base, k), LutEvaluation::tiles, true);
    for (bool on : {true, false}) {
        Job j = base;
        j.output.band_limit = on;
        add("band_limit", on ? "on" : "off", j);
    }
    for (int s : {1, 4, 16}) {
        Job j = base;
        j.output.samples = s;
        add("samples", std::to_string(s), j);
    }
    return out;
}

bool same_setting(const Config& c, const Job& base)
{
    const Job& j = c.job;
    if (c.knob == "interpolation")
        return j.interpolation.mode == base.interpolation.mode;
    if (c.knob == "lut")
        return c.eval == LutEvaluation::tiles && j.lut->size_x == base.lut->size_x;
    if (c.knob == "band_limit")
        return j.output.band_limit == base.output.band_limit;
    if (c.knob == "samples")
        return j.output.samples == base.output.samples;
    return false;  // octaves: the base gives each function its own count
}

Result<Image> bake_image(const Job& job, const BakeInputs& in, LutEvaluation e, int threads, double* seconds)
{
    BakeOptions opt;
    opt.threads = threads;
    opt.measure_lut_error = false;
    opt.lut_evaluation = e;
    auto t0 = Clock::now();
    auto r = bake(job, in, opt);
    *seconds = std::chrono::duration<double>(Clock::now() - t0).count();
    if (!r)
        return r.error();
    return std::move(r->refined);
}

// --- the model fit (engine/quality.h) ---------------------------------------------

struct Fit {
    QualityModel model;
    int lut_points = 0, oct_points = 0;
    std::map<std::string, double> lut_b_per_job;
};

struct JobData {
    BenchJob* bj;
    Plan plan;
    std::vector<Row> rows;
    std::vector<Config> configs;
    double ref_ms_mp = 0;  // the reference bake's own cost
    std::vector<std::string> skipped;
};

Fit fit_model(const std::vector<JobData>& data)
{
    Fit fit;
    // LUT: e_lut = the tiles' own error (against direct evaluation at the same samples;
    // against the 16-sample reference it hides under the sampling floor). Slope by pooled least squares in log-log with one intercept per job; the constant
    // is the upper envelope of the points, so predictions err towards accuracy.
    struct P {
        double x, y;
        size_t job;
    };
    std::vector<P> pts;
    for (size_t i = 0; i < data.size(); ++i) {
        const double L = data[i].bj->job.period.x;
        for (const Row& r : data[i].rows)
            if (r.knob == "lut" && r.lut_rmse > 3e-5)  // above the 16-bit tile quantisation
                pts.push_back({std::log(std::stoi(r.value) / L), std::log(r.lut_rmse), i});
    }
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
            double tail = octave_tail(d.bj->job, d.plan, std::stoi(r.value));
            double e2 = r.rmse * r.rmse - last->rmse * last->rmse;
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
    std::vector<size_t> idx(rows.size());
    for (size_t i = 0; i < idx.size(); ++i)
        idx[i] = i;
    std::sort(idx.begin(), idx.end(), [&](size_t a, size_t b) {
        return rows[a].ms_mp != rows[b].ms_mp ? rows[a].ms_mp < rows[b].ms_mp : rows[a].rmse < rows[b].rmse;
    });
    double best = 1e300;
    for (size_t i : idx)
        if (rows[i].rmse < best) {
            rows[i].pareto = true;
            best = rows[i].rmse;
        }
}

// --- output ----------------------------------------------------------------------

std::string fmt(const char* f, double v)
{
    char buf[64];
    std::snprintf(buf, sizeof buf, f, v);
    return buf;
}

std::string cpu_name()
{
    std::ifstream f("/proc/cpuinfo");
    std::string line;
    while (std::getline(f, line))
        if (line.rfind("model name", 0) == 0) {
            auto p = line.find(':');
            return p == std::string::npos ? line : line.substr(p + 2);
        }
    return "unknown CPU";
}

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

std::string svg_plot(const std::vector<JobData>& data)
{
    const double pw = 400, ph = 330, ml = 62, mr = 12, mt = 34, mb = 46;
    const double W = pw * data.size(), H = ph + 30;
    std::ostringstream o;
    o << "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"" << W << "\" height=\"" << H
      << "\" font-family=\"sans-serif\" font-size=\"11\">\n<rect width=\"100%\" height=\"100%\" fill=\"white\"/>\n";
    for (size_t p = 0; p < data.size(); ++p) {
        const auto& rows = data[p].rows;
        double x0 = 1e300, x1 = 0, y0 = 1e300, y1 = 0;
        for (const auto& r : rows) {
            x0 = std::min(x0, r.ms_mp);
            x1 = std::max(x1, r.ms_mp);
            y0 = std::min(y0, std::max(r.rmse, 1e-7));
            y1 = std::max(y1, std::max(r.rmse, 1e-7));
        }
        double lx0 = std::floor(std::log10(x0)), lx1 = std::ceil(std::log10(x1));
        double ly0 = std::floor(std::log10(y0)), ly1 = std::ceil(std::log10(y1));
        if (lx1 <= lx0)
            lx1 = lx0 + 1;
        if (ly1 <= ly0)
            ly1 = ly0 + 1;
        const double ox = pw * p;
        auto X = [&](double v) { return ox + ml + (std::log10(v) - lx0) / (lx1 - lx0) * (pw - ml - mr); };
        auto Y = [&](double v) { return mt + (ly1 - std::log10(std::max(v, 1e-7))) / (ly1 - ly0) * (ph - mt - mb); };
        o << "<text x=\"" << ox + pw / 2 << "\" y=\"18\" text-anchor=\"middle\" font-size=\"13\" font-weight=\"bold\">"
          << data[p].bj->name << "</text>\n";
        o << "<rect x=\"" << ox + ml << "\" y=\"" << mt << "\" width=\"" << pw - ml - mr << "\" height=\""
          << ph - mt - mb << "\" fill=\"none\" stroke=\"#444\"/>\n";
        for (double e = lx0; e <= lx1; ++e) {
            double x = X(std::pow(10, e));
            o << "<line x1=\"" << x << "\" y1=\"" << mt << "\" x2=\"" << x << "\" y2=\"" << ph - mb
              << "\" stroke=\"#ddd\"/><text x=\"" << x << "\" y=\"" << ph - mb + 14 << "\" text-anchor=\"middle\">1e"
              << e << "</text>\n";
        }
        for (double e = ly0; e <= ly1; ++e) {
            double y = Y(std::pow(10, e));
            o << "<line x1=\"" << ox + ml << "\" y1=\"" << y << "\" x2=\"" << ox + pw - mr << "\" y2=\"" << y
              << "\" stroke=\"#ddd\"/><text x=\"" << ox + ml - 4 << "\" y=\"" << y + 4 << "\" text-anchor=\"end\">1e"
              << e << "</text>\n";
        }
        o << "<text x=\"" << ox + ml + (pw - ml - mr) / 2 << "\" y=\"" << ph - 12
          << "\" text-anchor=\"middle\">time, ms per output megapixel (median)</text>\n";
        o << "<text transform=\"translate(" << ox + 14 << "," << mt + (ph - mt - mb) / 2
          << ") rotate(-90)\" text-anchor=\"middle\">RMSE vs reference (linear)</text>\n";
        for (const char* knob : kKnobs) {
            std::string pts;
            for (const auto& r : rows)
                if (r.knob == knob)
                    pts += fmt("%.1f,", X(r.ms_mp)) + fmt("%.1f ", Y(r.rmse));
            o << "<polyline fill=\"none\" stroke=\"" << knob_colour(knob) << "\" stroke-width=\"1.5\" points=\"" << pts
              << "\"/>\n";
            for (const auto& r : rows)
                if (r.knob == knob)
                    o << "<circle cx=\"" << fmt("%.1f", X(r.ms_mp)) << "\" cy=\"" << fmt("%.1f", Y(r.rmse))
                      << "\" r=\"2.5\" fill=\"" << knob_colour(knob) << "\"><title>" << knob << " " << r.value << ": "
                      << fmt("%.3g", r.ms_mp) << " ms/MP, rmse " << fmt("%.3g", r.rmse) << "</title></circle>\n";
        }
        std::vector<const Row*> front;
        for (const auto& r : rows)
            if (r.pareto)
                front.push_back(&r);
        std::sort(front.begin(), front.end(), [](const Row* a, const Row* b) { return a->ms_mp < b->ms_mp; });
        std::string pts;
        for (const Row* r : front)
            pts += fmt("%.1f,", X(r->ms_mp)) + fmt("%.1f ", Y(r->rmse));
        o << "<polyline fill=\"none\" stroke=\"black\" stroke-dasharray=\"4,3\" points=\"" << pts << "\"/>\n";
        for (const Row* r : front)
            o << "<circle cx=\"" << fmt("%.1f", X(r->ms_mp)) << "\" cy=\"" << fmt("%.1f", Y(r->rmse))
              << "\" r=\"5\" fill=\"none\" stroke=\"black\"/>\n";
    }
    // Legend along the bottom.
    double lx = 10;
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

std::string csv_text(const std::vector<JobData>& data)
{
    std::ostringstream o;
    o << "job,knob,value,base,runs,ms_per_mp_median,ms_per_mp_min,ms_per_mp_max,rmse,max,psnr_db,pareto,"
         "lut_rmse_vs_direct\n";
    for (const auto& d : data)
        for (const auto& r : d.rows)
            o << r.job << "," << r.knob << "," << r.value << "," << (r.base ? 1 : 0) << "," << r.runs << ","
              << fmt("%.4g", r.ms_mp) << "," << fmt("%.4g", r.ms_mp_min) << "," << fmt("%.4g", r.ms_mp_max) << ","
              << fmt("%.6g", r.rmse) << "," << fmt("%.6g", r.max) << "," << fmt("%.2f", r.psnr) << ","
              << (r.pareto ? 1 : 0) << "," << (r.lut_rmse >= 0 ? fmt("%.6g", r.lut_rmse) : std::string()) << "\n";
    return o.str();
}

// The cheapest measured setting of a job reaching `psnr` dB, or null.
const Row* cheapest_at(const JobData& d, double psnr)
{
    const Row* best = nullptr;
    for (const auto& r : d.rows)
        if (r.psnr >= psnr && (!best || r.ms_mp < best->ms_mp))
            best = &r;
    return best;
}

std::string md_text(const std::vector<JobData>& data, const Fit& fit, const Settings& st, double total_s)
{
    std::ostringstream o;
    std::time_t now = std::time(nullptr);
    char date[32];
    std::strftime(date, sizeof date, "%Y-%m-%d", std::gmtime(&now));
    o << "# What accuracy costs in time\n\n"
      << "Generated by `scripts/accuracy.sh` (`procbake bench accuracy --out docs`" << (st.quick ? " --quick" : "")
      << ") on " << date << ", " << cpu_name() << ", " << st.threads << " thread(s), outputs " << st.size << "x"
      << st.size << ", total " << fmt("%.0f", total_s) << " s. Do not edit by hand: rerun the script.\n\n"
      << "![error against time](accuracy.svg)\n\n"
      << "## Method\n\n"
      << "- **Reference**: the job baked by direct evaluation in double, band-limited, 16 samples per pixel "
         "(4x4 stratified). A job with `lut` is a job on *periodic* functions (the ones its tiles tabulate), so its "
         "reference evaluates those periodic functions directly (`LutEvaluation::direct`); a non-periodic direct "
         "bake is another realisation of the noise, not a reference.\n"
      << "- **Knobs**, each swept alone from the job's own settings (*base*, marked in the tables): interpolation "
         "mode; LUT size N versus direct evaluation of the same functions; octaves of every material and of the "
         "fractal weights' R (against a *converged* reference with "
      << kReferenceOctaves
      << " octaves, the engine's maximum — the other knobs are measured against the job's own octaves); band "
         "limit on/off; samples per pixel 1/4/16.\n"
      << "- **Float versus double**: the engine has only a double path today (every pattern, weight and blend is "
         "computed in double; images are stored as float). There is nothing to sweep; a float path would be "
         "measured here against the same reference.\n"
      << "- **Error**: over the R, G, B values of every output pixel, linear units: RMSE, max |difference| and "
         "PSNR = 20·log10(1/RMSE) dB.\n"
      << "- **Time**: wall-clock of the whole `bake()` call (plan, functions or tile building, refinement), per "
         "output megapixel; the median of "
      << (st.quick ? 1 : 3)
      << " runs, min–max shown; settings whose first run takes over 2 s run once. LUT tiles are built per bake, "
         "so at these output sizes large N is dominated by tile building.\n"
      << "- **Interpolation mode** changes the look, not only the accuracy: its error is the distance from the "
         "job's intended mode.\n\n";
    o << "## Jobs\n\n| job | output | character | reference cost (ms/MP) |\n|---|---|---|---|\n";
    for (const auto& d : data)
        o << "| " << d.bj->name << " | " << d.plan.out_w << "x" << d.plan.out_h << " (footprint "
          << fmt("%.3g", d.plan.footprint) << " texel/pixel) | " << d.bj->character << " | " << fmt("%.0f", d.ref_ms_mp)
          << " |\n";
    o << "\n## Recommended settings (measured)\n\n"
      << "| job | preview: cheapest ≥ 30 dB | production: cheapest ≥ 50 dB | verification: reference |\n"
      << "|---|---|---|---|\n";
    for (const auto& d : data) {
        auto cell = [&](const Row* r) {
            return r ? r->knob + " " + r->value + ": " + fmt("%.3g", r->ms_mp) + " ms/MP, " + fmt("%.1f", r->psnr) +
                           " dB"
                     : std::string("none measured");
        };
        o << "| " << d.bj->name << " | " << cell(cheapest_at(d, 30)) << " | " << cell(cheapest_at(d, 50)) << " | "
          << "direct, 16 spp: " << fmt("%.3g", d.ref_ms_mp) << " ms/MP |\n";
    }
    o << "\n## Fitted model\n\n"
      << "Used by `quality.max_rmse` (engine/quality.h, `fitted_quality_model()`): rmse² ≈ floor² + e_lut² + "
         "e_oct², with e_lut = a·(N/L)^(−b) and e_oct = c·tail(octaves), where tail (`octave_tail`) is the "
         "rms difference between the normalised octave coefficients w_i·fade_i/Σw of the job's octave count and "
         "of the converged sum (worst function of the job; octaves the band limit drops still count in Σw, so they "
         "still lower the visible octaves' contrast) and floor the error left with direct evaluation and "
      << kReferenceOctaves << " octaves (sampling: the job's samples per pixel against 16).\n\n"
      << "| constant | value | from |\n|---|---|---|\n"
      << "| a (lut_a) | " << fmt("%.4g", fit.model.lut_a) << " | upper envelope of " << fit.lut_points
      << " LUT points: each tile size against direct evaluation of the same functions at 1 sample/pixel "
         "(column lut_rmse_vs_direct) |\n"
      << "| b (lut_b) | " << fmt("%.4g", fit.model.lut_b) << " | pooled log-log slope (per job:";
    for (const auto& [job, b] : fit.lut_b_per_job)
        o << " " << job << " " << fmt("%.3g", b);
    o << ") |\n| c (oct_c) | " << fmt("%.4g", fit.model.oct_c) << " | upper envelope of " << fit.oct_points
      << " octave points with tail ≥ 0.01: (rmse(k)² − rmse(12)²)^½ / tail(k) |\n\n";
    o << "The engine first measures the floor (1024 sparse pixels, no tiles) and refuses a budget below it; it "
         "then bakes the cheapest candidate the model predicts within 90 % of the budget, measures the error it "
         "got (1024 sparse pixels) and, on a miss, splits the miss into its octave and tile parts (one more "
         "sparse direct estimate), scales each constant by how far it was off and picks a more accurate "
         "candidate (at most 4 bakes). A loose fit costs time, never the budget.\n\n";
    o << "## Measurements\n\nCSV: [accuracy.csv](accuracy.csv). P = on the job's Pareto front (no other setting is "
         "both faster and more accurate).\n\n";
    for (const auto& d : data) {
        o << "### " << d.bj->name << "\n\n"
          << "| knob | value | runs | ms/MP median | min–max | RMSE | max | PSNR dB | P | LUT vs direct |\n"
          << "|---|---|---|---|---|---|---|---|---|---|\n";
        for (const auto& r : d.rows)
            o << "| " << r.knob << " | " << r.value << (r.base ? " (base)" : "") << " | " << r.runs << " | "
              << fmt("%.4g", r.ms_mp) << " | " << fmt("%.4g", r.ms_mp_min) << "–" << fmt("%.4g", r.ms_mp_max) << " | "
              << fmt("%.3g", r.rmse) << " | " << fmt("%.3g", r.max) << " | " << fmt("%.1f", r.psnr) << " | "
              << (r.pareto ? "P" : "") << " | " << (r.lut_rmse >= 0 ? fmt("%.3g", r.lut_rmse) : std::string())
              << " |\n";
        if (!d.skipped.empty()) {
            o << "\nNot run (tile building only grows from there, and the error had long reached its floor):";
            for (const auto& sk : d.skipped)
                o << " " << sk << ";";
            o << "\n";
        }
        o << "\n";
    }
    return o.str();
}

Status write_text(const fs::path& p, const std::string& text)
{
    std::ofstream f(p, std::ios::binary | std::ios::trunc);
    f << text;
    f.close();
    if (!f)
        return Error{ErrorKind::io, "out", "bench: cannot write " + p.string()};
    return {};
}

int run_bench(const Settings& st)
{
    auto t_all = Clock::now();
    std::vector<BenchJob> jobs;
    auto s = sample_job(st);
    if (!s) {
        std::fprintf(stderr, "procbake: %s\n", s.error().message.c_str());
        return 2;
    }
    jobs.push_back(std::move(*s));
    jobs.push_back(smooth_job());
    jobs.push_back(labels_job());

    const int runs = st.quick ? 1 : 3;
    std::vector<JobData> data;
    for (auto& bj : jobs) {
        // One output size for every setting of a job, so errors compare pixel by pixel.
        bj.job.output.width = st.size;
        bj.job.output.height = st.size;
        bj.job.output.scale = 0;
        const BakeInputs in = bj.inputs();
        JobData d{&bj, {}, {}, knob_configs(bj.job, st.quick), 0, {}};
        auto plan = make_plan(bj.job, in);
        if (!plan) {
            std::fprintf(stderr, "procbake: %s: %s\n", bj.name.c_str(), plan.error().message.c_str());
            return 1;
        }
        d.plan = *plan;
        const double mp = static_cast<double>(st.size) * st.size / 1e6;
        Image refs[2];
        for (int conv = 0; conv < 2; ++conv) {
            double sec = 0;
            auto r = bake_image(reference_job(bj.job, conv == 1), in, LutEvaluation::direct, st.threads, &sec);
            if (!r) {
                std::fprintf(stderr, "procbake: %s reference: %s\n", bj.name.c_str(), r.error().message.c_str());
                return 1;
            }
            refs[conv] = std::move(*r);
            if (conv == 0)
                d.ref_ms_mp = sec * 1e3 / mp;
        }
        Image direct;  // the "lut direct" setting, for the tiles' own error
        double last_lut_s = 0;
        for (const auto& c : d.configs) {
            Row row{bj.name, c.knob, c.value, same_setting(c, bj.job)};
            // Tile building grows 4x per doubling of N: a size predicted over kSkipSeconds
            // is listed as skipped instead of stretching the run past a few minutes.
            constexpr double kSkipSeconds = 25;
            if (c.knob == "lut" && c.eval == LutEvaluation::tiles && 4 * last_lut_s > kSkipSeconds) {
                d.skipped.push_back("lut " + c.value + " (predicted " + fmt("%.0f", 4 * last_lut_s) + " s per bake)");
                last_lut_s *= 4;
                continue;
            }
            std::vector<double> times;
            Image img;
            for (int i = 0; i < runs; ++i) {
                double sec = 0;
                auto r = bake_image(c.job, in, c.eval, st.threads, &sec);
                if (!r) {
                    std::fprintf(stderr, "procbake: %s %s %s: %s\n", bj.name.c_str(), c.knob.c_str(), c.value.c_str(),
                                 r.error().message.c_str());
                    return 1;
                }
                times.push_back(sec * 1e3 / mp);
                img = std::move(*r);
                if (sec > 2.0)
                    break;  // slow settings: one run keeps the whole bench within minutes
            }
            std::sort(times.begin(), times.end());
            if (c.knob == "lut" && c.eval == LutEvaluation::tiles)
                last_lut_s = times.front() * mp / 1e3;
            row.runs = static_cast<int>(times.size());
            row.ms_mp = times[times.size() / 2];
            row.ms_mp_min = times.front();
            row.ms_mp_max = times.back();
            image_error(img, refs[c.converged_reference ? 1 : 0], &row.rmse, &row.max);
            row.psnr = psnr_of(row.rmse);
            if (c.knob == "lut" && c.eval == LutEvaluation::direct)
                direct = img;
            else if (c.knob == "lut" && !direct.empty()) {
                double m;
                image_error(img, direct, &row.lut_rmse, &m);
            }
            std::fprintf(stderr, "  %-7s %-13s %-8s %9.4g ms/MP  rmse %.3g  %.1f dB\n", bj.name.c_str(), c.knob.c_str(),
                         c.value.c_str(), row.ms_mp, row.rmse, row.psnr);
            d.rows.push_back(row);
        }
        mark_pareto(d.rows);
        data.push_back(std::move(d));
    }
    Fit fit = fit_model(data);
    const double total_s = std::chrono::duration<double>(Clock::now() - t_all).count();

    std::error_code ec;
    fs::create_directories(st.out, ec);
    const fs::path out(st.out);
    for (auto [name, text] : {std::pair<const char*, std::string>{"accuracy.csv", csv_text(data)},
                              {"accuracy.md", md_text(data, fit, st, total_s)},
                              {"accuracy.svg", svg_plot(data)}})
        if (Status w = write_text(out / name, text); !w) {
            std::fprintf(stderr, "procbake: %s\n", w.error().message.c_str());
            return 1;
        }
    std::printf("bench accuracy: %zu jobs, %.0f s → %s/accuracy.{csv,md,svg}\n", data.size(), total_s, st.out.c_str());
    std::printf("fitted model: lut_a %.4g lut_b %.4g oct_c %.4g\n", fit.model.lut_a, fit.model.lut_b, fit.model.oct_c);
    return 0;
}

}  // namespace

int cmd_bench(const std::vector<std::string>& args)
{
    Settings st;
#ifdef PROCBAKE_SOURCE_DIR
    st.sample = std::string(PROCBAKE_SOURCE_DIR) + "/scripts/sample/job.json";
#endif
    if (args.empty() || args[0] != "accuracy") {
        std::fprintf(stderr, "procbake: bench: the only benchmark is \"accuracy\"\n");
        return 2;
    }
    bool size_given = false;
    for (size_t i = 1; i < args.size(); ++i) {
        const std::string& a = args[i];
        if (a == "--quick")
            st.quick = true;
        else if (a == "--out" && i + 1 < args.size())
            st.out = args[++i];
        else if (a == "--sample" && i + 1 < args.size())
            st.sample = args[++i];
        else if ((a == "--threads" || a == "--size") && i + 1 < args.size()) {
            char* end = nullptr;
            long v = std::strtol(args[++i].c_str(), &end, 10);
            const bool threads = a == "--threads";
            if (*end != '\0' || v < (threads ? 1 : 8) || v > (threads ? 256 : 4096)) {
                std::fprintf(stderr, "procbake: bench: %s \"%s\": must be an integer in [%d, %d]\n", a.c_str(),
                             args[i].c_str(), threads ? 1 : 8, threads ? 256 : 4096);
                return 2;
            }
            (threads ? st.threads : st.size) = static_cast<int>(v);
            size_given |= !threads;
        } else {
            std::fprintf(stderr, "procbake: bench accuracy: unexpected argument \"%s\"\n", a.c_str());
            return 2;
        }
    }
    if (st.quick && !size_given)
        st.size = 48;  // tiny outputs: the quick run checks the pipeline, not timings
    return run_bench(st);
}

}  // namespace procbake
