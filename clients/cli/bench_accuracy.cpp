// `procbake bench accuracy`: what accuracy costs in time (issue 5; rebuilt for issue 13).
//
// Three jobs of different character; every knob is swept on its own from the job's own
// settings (its "base") at Settings::size² (1 Mpx), plus one 4 Mpx pair (LUT and direct)
// on the sample. Every setting is baked Settings::runs times, interleaved (all settings
// once, then all again, …), so that a change of load on the machine touches every
// setting alike. Times are process CPU time per stage with one bake thread — fixed
// (plan, tile building) apart from per pixel (refinement) — with min and spread. The
// base also runs Settings::noise_runs times back to back: the noise row. Errors are
// measured against direct evaluation in double, band-limited, 16 samples per pixel, on
// sparse pixels (BakeOptions::accuracy_reference); bench_accuracy_report.cpp writes them.
#include "bench_accuracy.h"
#include <malloc.h>
#include <sched.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include "bench_accuracy_data.h"
#include "engine/image_io.h"
#include "engine/noise.h"
#include "engine/util.h"
#include "job/job_spec.h"

namespace procbake {

namespace fs = std::filesystem;
using namespace bench_accuracy;

namespace {

std::string num(double v)
{
    char buf[32];
    std::snprintf(buf, sizeof buf, "%g", v);
    return buf;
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
    if (!job->lut)
        return Error{ErrorKind::invalid_input, "sample", "bench: the sample job " + st.sample + " has no \"lut\""};
    Decode decode = Decode::automatic;
    parse_decode(job->colorspace, &decode);
    auto tex = read_image(job->texture, "texture", decode);
    if (!tex)
        return tex.error();
    BenchJob b;
    b.name = "sample";
    b.character = "scripts/sample/job.json: " + std::to_string(job->materials.size()) +
                  " materials by colour table, fractal weights, non-uniform blend, lut.density " +
                  num(job->lut->density) + ", default period";
    b.job = *job;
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
        "uniform blend, lut.density 8, default period";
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
    j.lut = LutSpec::with_density(8);
    j.seed = 11;
    return b;
}

// Six regions from hashed Voronoi sites, one material each, with rough, many-octave
// fractals: the label-map case with the most procedural detail per pixel.
BenchJob labels_job()
{
    BenchJob b;
    b.name = "labels";
    b.character =
        "6 materials by a generated 32x32 label map, 10 octaves (H 0.5-0.8), fractal weights with "
        "8 octaves, non-uniform blend, lut.density 8, default period";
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
    j.lut = LutSpec::with_density(8);
    j.seed = 5;
    return b;
}

// --- settings ---------------------------------------------------------------------

struct Config {
    std::string knob, value;
    Job job;
    LutEvaluation eval = LutEvaluation::tiles;
    Job reference;  // what its error is measured against
};

Job at_size(Job j, int w, int h)
{
    j.output.width = w;
    j.output.height = h;
    j.output.scale = 0;
    return j;
}

bool same_setting(const Config& c, const Job& base)
{
    const Job& j = c.job;
    if (c.knob == "interpolation")
        return j.interpolation.mode == base.interpolation.mode;
    if (c.knob == "lut")
        return c.eval == LutEvaluation::tiles && j.lut->density == base.lut->density &&
               j.lut->size_x == base.lut->size_x;
    if (c.knob == "band_limit")
        return j.output.band_limit == base.output.band_limit;
    if (c.knob == "samples")
        return j.output.samples == base.output.samples;
    return false;  // octaves: the base gives each function its own count
}

// Every knob alone from `base` (at its output size), in the cost order the knob promises
// (cheaper first; bench_accuracy_report.cpp checks that order). `four_mp`: add the 4 Mpx
// pair (the base through its tiles and directly) at `big`² pixels.
std::vector<Config> knob_configs(const Job& base, bool quick, int big)
{
    const Job ref = reference_job(base, false), conv = reference_job(base, true);
    std::vector<Config> out;
    auto add = [&](const std::string& knob, const std::string& value, Job j, const Job& r,
                   LutEvaluation e = LutEvaluation::tiles) {
        out.push_back({knob, value, std::move(j), e, r});
    };
    for (InterpMode m : {InterpMode::nearest, InterpMode::bilinear, InterpMode::fractal}) {
        Job j = base;
        j.interpolation.mode = m;
        add("interpolation", to_string(m), j, ref);
    }
    add("lut", "direct", base, ref, LutEvaluation::direct);
    for (double d : quick ? std::vector<double>{2, 8, 32} : std::vector<double>{1, 2, 4, 8, 16, 32}) {
        Job j = base;
        j.lut = LutSpec::with_density(d);
        add("lut", num(d), j, ref);
    }
    for (int k : quick ? std::vector<int>{1, 2, 4, 8, 16} : std::vector<int>{1, 2, 3, 4, 6, 8, 16})
        add("octaves", std::to_string(k), with_octaves(base, k), conv);
    for (bool on : {true, false}) {
        Job j = base;
        j.output.band_limit = on;
        add("band_limit", on ? "on" : "off", j, ref);
    }
    for (int s : {1, 4, 16}) {
        Job j = base;
        j.output.samples = s;
        add("samples", std::to_string(s), j, ref);
    }
    if (big > 0) {
        const Job b = at_size(base, big, big);
        const std::string px = std::to_string(big) + "x" + std::to_string(big);
        add("size", px + " lut " + num(base.lut->density), b, reference_job(b, false));
        add("size", px + " direct", b, reference_job(b, false), LutEvaluation::direct);
    }
    return out;
}

// --- measuring ------------------------------------------------------------------

struct Run {
    double fixed_s = 0, refine_s = 0, wall_s = 0;  // CPU, CPU, wall (plan + functions + refine)
};

// One bake of `c`, timed per stage. `measure`: also its errors into `row` (the first run).
Result<Run> run_once(const Config& c, const BakeInputs& in, const Settings& st, bool measure, Row* row,
                     Image* keep = nullptr)
{
    BakeOptions opt;
    opt.threads = st.threads;
    opt.tile_cache = false;  // every run builds its tiles: their cost is part of the bake
    opt.lut_evaluation = c.eval;
    // The LUT rows' own error against direct evaluation (report.json's figure) costs about
    // a direct bake: measured where the tables show it.
    opt.measure_lut_error = measure && (c.knob == "lut" || c.knob == "size" || c.knob == "noise");
    opt.accuracy_reference = measure ? &c.reference : nullptr;
    opt.accuracy_pixels = st.error_pixels;
    auto r = bake(c.job, in, opt);
    if (!r)
        return r.error();
    Run run;
    for (const StageTime& s : r->stages) {
        const bool fixed = s.name == "plan" || s.name == "functions" || s.name == "luts";
        if (fixed || s.name == "refine") {
            (fixed ? run.fixed_s : run.refine_s) += s.cpu_seconds;
            run.wall_s += s.seconds;
        }
    }
    if (measure) {
        row->rmse = r->accuracy->rmse;
        row->max = r->accuracy->max;
        row->psnr = row->rmse > 0 ? 20.0 * std::log10(1.0 / row->rmse) : 200.0;
        for (const ErrorStats& e : r->lut_errors)
            if (e.name == "bake") {
                row->lut_rmse = e.rmse;
                row->lut_max = e.max;
            }
    }
    if (keep)
        *keep = std::move(r->refined);
    return run;
}

Row new_row(const std::string& job, const std::string& knob, const std::string& value, const Job& j)
{
    Row r;
    r.job = job;
    r.knob = knob;
    r.value = value;
    r.width = j.output.width;
    r.height = j.output.height;
    return r;
}

void finish_row(Row& row, const std::vector<Run>& runs)
{
    std::vector<double> fixed, ns, total, wall;
    const double px = static_cast<double>(row.width) * row.height;
    for (const Run& r : runs) {
        fixed.push_back(r.fixed_s * 1e3);
        ns.push_back(r.refine_s * 1e9 / px);
        total.push_back((r.fixed_s + r.refine_s) * 1e3 / (px / 1e6));
        wall.push_back(r.wall_s * 1e3 / (px / 1e6));
    }
    row.runs = static_cast<int>(runs.size());
    row.fixed_ms = spread_of(fixed);
    row.ns_px = spread_of(ns);
    row.cpu_ms_mp = spread_of(total);
    row.wall_ms_mp = spread_of(wall).min;
}

// CPU time writing `img` as the two refined artifacts, ms per output megapixel.
double write_cost(const Image& img, const Settings& st)
{
    const fs::path dir = fs::path(st.out) / ".bench_write";
    std::error_code ec;
    fs::create_directories(dir, ec);
    const double c0 = process_cpu_seconds();
    const bool ok = write_image((dir / "refined.png").string(), img, FileFormat::png16, ColorSpace::srgb) &&
                    write_image((dir / "refined.exr").string(), img, FileFormat::exr_half, ColorSpace::linear);
    const double s = process_cpu_seconds() - c0;
    fs::remove_all(dir, ec);
    return ok ? s * 1e3 / (static_cast<double>(img.width) * img.height / 1e6) : -1;
}

void progress(const BenchJob& bj, const Config& c, int rep, const Run& r)
{
    std::fprintf(stderr, "  %-7s %-13s %-20s run %d  fixed %7.1f ms  refine %7.3f s CPU\n", bj.name.c_str(),
                 c.knob.c_str(), c.value.c_str(), rep + 1, r.fixed_s * 1e3, r.refine_s);
}

// Bakes every setting of `bj`, interleaved, then the noise row. Errors: a failed bake.
Status measure_job(BenchJob& bj, const Settings& st, JobData& d)
{
    const BakeInputs in = bj.inputs();
    bj.job = at_size(bj.job, st.size, st.size);
    auto plan = make_plan(bj.job, in);
    if (!plan)
        return plan.error();
    d.bj = &bj;
    d.plan = *plan;
    const std::vector<Config> configs = knob_configs(bj.job, st.quick, bj.name == "sample" ? 2 * st.size : 0);
    std::vector<std::vector<Run>> runs(configs.size());
    std::vector<Row> rows(configs.size());
    std::vector<bool> skip(configs.size(), false), once(configs.size(), false);
    // Tile building grows 4x per doubling of the density: one predicted over kSkipSeconds
    // is listed as skipped; a setting whose first run takes over kOnceSeconds runs once.
    constexpr double kSkipSeconds = 20, kOnceSeconds = 6;
    double last_lut_fixed = 0;
    size_t base = 0;
    for (size_t i = 0; i < configs.size(); ++i)
        if (configs[i].knob == "lut" && same_setting(configs[i], bj.job))
            base = i;
    Image base_image;
    {
        // One untimed bake first: page faults and cold caches belong to no setting.
        Row scratch;
        if (auto w = run_once(configs[base], in, st, false, &scratch); !w)
            return w.error();
    }
    // Repetition 0 runs the settings in their order, every later one in its own shuffled
    // order: a setting baked right after one that freed hundreds of MB of tiles pays fresh
    // page faults (process CPU time counts them), and with a new neighbour each time the
    // min is the setting's own cost.
    std::vector<size_t> order(configs.size());
    for (int rep = 0; rep < st.runs; ++rep) {
        for (size_t i = 0; i < order.size(); ++i)
            order[i] = i;
        if (rep > 0)
            std::sort(order.begin(), order.end(), [rep](size_t a, size_t b) {
                return hash64(static_cast<uint64_t>(rep) << 32 | a) < hash64(static_cast<uint64_t>(rep) << 32 | b);
            });
        for (size_t i : order) {
            const Config& c = configs[i];
            const bool density = c.knob == "lut" && c.eval == LutEvaluation::tiles;
            if (rep == 0) {
                rows[i] = new_row(bj.name, c.knob, c.value, c.job);
                rows[i].base = c.knob != "size" && same_setting(c, bj.job);
                if (density && 4 * last_lut_fixed > kSkipSeconds) {
                    skip[i] = true;
                    d.skipped.push_back("lut " + c.value + " (predicted " + num(std::round(4 * last_lut_fixed)) +
                                        " s of tile building per bake)");
                    last_lut_fixed *= 4;
                }
            }
            if (skip[i] || once[i])
                continue;
            auto r = run_once(c, in, st, rep == 0, &rows[i], rep == 0 && i == base ? &base_image : nullptr);
            if (!r)
                return Error{r.error().kind, r.error().field, c.knob + " " + c.value + ": " + r.error().message};
            progress(bj, c, rep, *r);
            runs[i].push_back(*r);
            if (rep == 0 && density)
                last_lut_fixed = r->fixed_s;
            once[i] = rep == 0 && !st.quick && r->fixed_s + r->refine_s > kOnceSeconds;
        }
    }
    for (size_t i = 0; i < configs.size(); ++i)
        if (!skip[i]) {
            finish_row(rows[i], runs[i]);
            d.rows.push_back(rows[i]);
        }
    // The noise row: the base setting, back to back.
    Row noise = new_row(bj.name, "noise", "base x" + std::to_string(st.noise_runs), configs[base].job);
    std::vector<Run> nr;
    for (int k = 0; k < st.noise_runs; ++k) {
        auto r = run_once(configs[base], in, st, k == 0, &noise);
        if (!r)
            return r.error();
        nr.push_back(*r);
    }
    finish_row(noise, nr);
    d.rows.push_back(noise);
    d.write_ms_mp = write_cost(base_image, st);
    mark_pareto(d.rows);
    return {};
}

// With one bake thread, the bench pins itself (and the threads it starts) to the last CPU
// it may run on: unpinned, the scheduler moved the bake between the two CPUs of this VM and
// the same bake's per-pixel time was bimodal (65 or 88 ns on the smooth job, for all 7
// runs of a setting); pinned, every setting came out unimodal. Returns that CPU, or -1.
int pin_to_one_cpu(int threads)
{
    cpu_set_t allowed;
    CPU_ZERO(&allowed);
    if (threads != 1 || sched_getaffinity(0, sizeof allowed, &allowed) != 0)
        return -1;
    int last = -1;
    for (int c = 0; c < CPU_SETSIZE; ++c)
        if (CPU_ISSET(c, &allowed))
            last = c;
    if (last < 0)
        return -1;
    cpu_set_t one;
    CPU_ZERO(&one);
    CPU_SET(last, &one);
    return sched_setaffinity(0, sizeof one, &one) == 0 ? last : -1;
}

int run_bench(Settings st)
{
    st.pinned_cpu = pin_to_one_cpu(st.threads);
    // Freed blocks below 32 MiB stay in the heap (glibc's mmap ceiling raised, never
    // trimmed): the settings' bakes then reuse pages the first one touched. Before the
    // engine's image buffers had their own allocator, whether a 12 MB output came from a
    // fresh mmap (first-touch faults, ≈ 40 % of the per-pixel time on this VM) or from
    // reused heap made the per-pixel figures bimodal. Image buffers of 4 MiB and more now
    // bypass malloc (engine/buffer.h: huge-page mappings, a few 2 MiB faults per bake);
    // tiles and the smaller buffers still come from this heap.
    mallopt(M_MMAP_THRESHOLD, 32 << 20);
    mallopt(M_TRIM_THRESHOLD, 1 << 30);
    st.load_at_start = load_average();
    const double t_all = process_cpu_seconds();
    const auto w_all = Clock::now();
    std::vector<BenchJob> jobs;
    auto s = sample_job(st);
    if (!s) {
        std::fprintf(stderr, "procbake: %s\n", s.error().message.c_str());
        return 2;
    }
    jobs.push_back(std::move(*s));
    jobs.push_back(smooth_job());
    jobs.push_back(labels_job());
    if (!st.only.empty()) {
        std::erase_if(jobs, [&](const BenchJob& j) { return j.name != st.only; });
        if (jobs.empty()) {
            std::fprintf(stderr, "procbake: bench accuracy: --job \"%s\": must be sample, smooth or labels\n",
                         st.only.c_str());
            return 2;
        }
    }
    std::vector<JobData> data(jobs.size());
    for (size_t i = 0; i < jobs.size(); ++i)
        if (Status m = measure_job(jobs[i], st, data[i]); !m) {
            std::fprintf(stderr, "procbake: bench %s: %s\n", jobs[i].name.c_str(), m.error().message.c_str());
            return 1;
        }
    Fit fit = fit_model(data);
    std::fprintf(stderr, "bench: %.0f s CPU\n", process_cpu_seconds() - t_all);
    const double total_s = seconds_since(w_all);

    std::error_code ec;
    fs::create_directories(st.out, ec);
    const fs::path out(st.out);
    for (auto [name, text] : {std::pair<const char*, std::string>{"accuracy.csv", csv_text(data)},
                              {"accuracy.md", md_text(data, fit, st, total_s)},
                              {"accuracy.svg", svg_plot(data)}}) {
        std::ofstream f(out / name, std::ios::binary | std::ios::trunc);
        f << text;
        f.close();
        if (!f) {
            std::fprintf(stderr, "procbake: bench: cannot write %s\n", (out / name).string().c_str());
            return 1;
        }
    }
    std::printf("bench accuracy: %zu jobs, %.0f s → %s/accuracy.{csv,md,svg}\n", data.size(), total_s, st.out.c_str());
    std::printf("fitted model: lut_a %.4g lut_b %.4g oct_c %.4g\n", fit.model.lut_a, fit.model.lut_b, fit.model.oct_c);
    return 0;
}

// "--NAME V": V an integer in [lo, hi] into *out; false (with a message) otherwise.
bool int_arg(const std::string& name, const std::string& v, long lo, long hi, int* out)
{
    char* end = nullptr;
    const long x = std::strtol(v.c_str(), &end, 10);
    if (v.empty() || *end != '\0' || x < lo || x > hi) {
        std::fprintf(stderr, "procbake: bench: %s \"%s\": must be an integer in [%ld, %ld]\n", name.c_str(), v.c_str(),
                     lo, hi);
        return false;
    }
    *out = static_cast<int>(x);
    return true;
}

}  // namespace

int cmd_bench(const std::vector<std::string>& args)
{
    Settings st;
#ifdef PROCBAKE_SOURCE_DIR
    st.sample = std::string(PROCBAKE_SOURCE_DIR) + "/scripts/sample/job.json";
#endif
    if (args.empty() || args[0] != "accuracy") {
        std::fprintf(stderr, "procbake: bench: the benchmarks are \"bake\", \"noise\" and \"accuracy\"\n");
        return 2;
    }
    bool size_given = false, out_given = false;
    for (size_t i = 1; i < args.size(); ++i) {
        const std::string& a = args[i];
        const bool has_value = i + 1 < args.size();
        if (a == "--quick")
            st.quick = true;
        else if (a == "--out" && has_value) {
            st.out = args[++i];
            out_given = true;
        } else if (a == "--sample" && has_value)
            st.sample = args[++i];
        else if (a == "--job" && has_value)
            st.only = args[++i];
        else if (a == "--threads" && has_value) {
            if (!int_arg(a, args[++i], 1, 256, &st.threads))
                return 2;
        } else if (a == "--size" && has_value) {
            if (!int_arg(a, args[++i], 8, 4096, &st.size))
                return 2;
            size_given = true;
        } else if (a == "--runs" && has_value) {
            if (!int_arg(a, args[++i], 1, 20, &st.runs))
                return 2;
        } else {
            std::fprintf(stderr, "procbake: bench accuracy: unexpected argument \"%s\"\n", a.c_str());
            return 2;
        }
    }
    if (!st.only.empty() && !out_given) {
        std::fprintf(stderr,
                     "procbake: bench accuracy: --job \"%s\" needs --out DIR: a one-job run must not "
                     "replace docs/accuracy.md, which wants all three jobs\n",
                     st.only.c_str());
        return 2;
    }
    if (st.quick) {
        // Tiny outputs: the quick run checks the pipeline, not timings.
        if (!size_given)
            st.size = 48;
        st.runs = 2;
        st.noise_runs = 3;
        st.error_pixels = 1024;
    }
    return run_bench(st);
}

}  // namespace procbake
