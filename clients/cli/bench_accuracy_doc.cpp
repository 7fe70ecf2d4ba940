// `procbake bench accuracy`: docs/accuracy.md from the measured rows and the fit.
#include <cmath>
#include <cstdio>
#include <ctime>
#include <fstream>
#include <sstream>

#include "bench_accuracy_data.h"

namespace procbake::bench_accuracy {

namespace {


std::string first_line(const char* path, const char* prefix)
{
    std::ifstream f(path);
    std::string line;
    while (std::getline(f, line))
        if (line.rfind(prefix, 0) == 0) {
            auto p = line.find(':');
            return p == std::string::npos ? line : line.substr(p + 2);
        }
    return "";
}

const Row* find_row(const JobData& d, const std::string& knob, const std::string& value)
{
    for (const Row& r : d.rows)
        if (r.knob == knob && r.value.rfind(value, 0) == 0)
            return &r;
    return nullptr;
}

const Row* base_lut(const JobData& d)
{
    for (const Row& r : d.rows)
        if (r.knob == "lut" && r.base)
            return &r;
    return nullptr;
}

// The cheapest 1 Mpx setting of a job reaching `psnr` dB, or null.
const Row* cheapest_at(const JobData& d, double psnr)
{
    const Row* best = nullptr;
    for (const auto& r : d.rows)
        if (r.knob != "size" && r.knob != "noise" && r.psnr >= psnr && (!best || r.cpu_ms_mp.min < best->cpu_ms_mp.min))
            best = &r;
    return best;
}

void method(std::ostringstream& o, const Settings& st)
{
    o << "## Method\n\n"
      << "- **Reference**: the job baked by direct evaluation in double, band-limited, 16 samples per pixel "
         "(4x4 stratified). Under the period rule (SPEC §5) every function of a job is periodic with the job's "
         "period in the direct path and in the LUT path alike, so a LUT bake's error is its distance from the "
         "direct bake of the same job.\n"
      << "- **Error**: on " << st.error_pixels
      << " sparse output pixels (hashed positions, the same for every setting of a job; "
         "`BakeOptions::accuracy_reference`), R, G, B in linear units: RMSE, max |difference| over those pixels, "
         "PSNR = 20·log10(1/RMSE) dB. *LUT vs direct* is the figure `report.json` states for a LUT bake "
         "(`lut_errors` \"bake\": the tiles against direct evaluation at the same samples).\n"
      << "- **Knobs**, each swept alone from the job's own settings (*base*, marked in the tables): interpolation "
         "mode; LUT density (tile texels per domain unit) versus direct evaluation; octaves of every material and of "
         "the fractal weights' R (against a *converged* reference with "
      << kReferenceOctaves
      << " octaves, the engine's maximum — the other knobs are measured against the job's own octaves); band "
         "limit on/off; samples per pixel 1/4/16. Every job keeps its default period (one repeat across the "
         "texture).\n"
      << "- **Time**: process CPU time (`CLOCK_PROCESS_CPUTIME_ID`) per stage of `bake()` with " << st.threads
      << " bake thread(s), so the load of other processes disturbs it far less than wall time; with one bake thread "
         "the bench pins itself to one CPU (unpinned, the scheduler moved the bake between CPUs and the same "
         "setting's per-pixel time came out bimodal). *Fixed* = plan + "
         "functions or tile building (tiles built afresh in every run: the process-wide tile cache is off), in ms "
         "per bake; *per pixel* = refinement / output pixels, in ns; *CPU ms/MP* = the whole bake per output "
         "megapixel. Writing `refined.png` + `refined.exr` is measured once per job (table Jobs). Every setting "
         "runs "
      << st.runs
      << " times, interleaved (every setting of a job once, then all again, …; from the second round on in a "
         "shuffled order, because a bake right after one that freed hundreds of MB of tiles pays fresh page "
         "faults; and the bench keeps freed blocks below 32 MiB in its heap — `mallopt` M_MMAP_THRESHOLD 32 MiB, "
         "no trimming — so tiles and small buffers reuse pages already touched, while image buffers of 4 MiB and "
         "more are the engine's own huge-page mappings, a few 2 MiB faults per bake); the tables give the min and the "
         "spread (max − min). Settings whose "
         "first run takes over 6 s CPU run "
         "once. The *noise* row runs the base "
      << st.noise_runs
      << " times back to back. The noise level against which the ordering check below judges is the larger of "
         "that row's relative spread and the spread between the mins of the rows that bake the base setting "
         "itself: under the different knobs (marked *base*: the same bake, measured interleaved among the "
         "others) and back to back (the noise row).\n"
      << "- **Interpolation mode** changes the look, not only the accuracy: its error is the distance from the "
         "job's intended mode.\n\n";
}

void jobs_table(std::ostringstream& o, const std::vector<JobData>& data)
{
    o << "## Jobs\n\n| job | output | period | character | write refined.png + .exr (CPU ms/MP) | noise |\n"
         "|---|---|---|---|---|---|\n";
    for (const auto& d : data)
        o << "| " << d.bj->name << " | " << d.plan.out_w << "x" << d.plan.out_h << " (footprint "
          << fmt("%.3g", d.plan.footprint) << " texel/pixel) | " << fmt("%g", d.plan.period[0]) << " x "
          << fmt("%g", d.plan.period[1]) << " texels | " << d.bj->character << " | " << fmt("%.0f", d.write_ms_mp)
          << " | " << fmt("%.1f", 100 * noise_of(d)) << " % |\n";
    o << "\n";
}

// "Are LUTs faster?", with the numbers: fixed and per-pixel cost of the base LUT and of
// direct evaluation, the break-even output size, and the 4 Mpx pair.
void lut_verdict(std::ostringstream& o, const std::vector<JobData>& data)
{
    o << "## Are LUTs faster?\n\n"
      << "| job | direct: fixed ms + ns/px | LUT (base density): fixed ms + ns/px | at 1 Mpx (CPU ms) | "
         "break-even |\n|---|---|---|---|---|\n";
    int faster = 0, n = 0;
    for (const auto& d : data) {
        const Row* dr = find_row(d, "lut", "direct");
        const Row* lr = base_lut(d);
        if (!dr || !lr)
            continue;
        ++n;
        const double mp = dr->width * static_cast<double>(dr->height) / 1e6;
        const double td = dr->cpu_ms_mp.min * mp, tl = lr->cpu_ms_mp.min * mp;
        faster += tl < td;
        std::string even = "never: the LUT costs more per pixel too";
        const double dns = dr->ns_px.min - lr->ns_px.min;
        if (dns > 0)
            even = "LUT faster above " + fmt("%.2g", (lr->fixed_ms.min - dr->fixed_ms.min) * 1e6 / dns / 1e6) + " Mpx";
        o << "| " << d.bj->name << " | " << fmt("%.1f", dr->fixed_ms.min) << " + " << fmt("%.0f", dr->ns_px.min)
          << " | lut " << lr->value << ": " << fmt("%.1f", lr->fixed_ms.min) << " + " << fmt("%.0f", lr->ns_px.min)
          << " | direct " << fmt("%.0f", td) << ", LUT " << fmt("%.0f", tl) << " | " << even << " |\n";
    }
    o << "\nAt 1 Mpx the LUT bake is faster on " << faster << " of " << n << " jobs.";
    for (const auto& d : data) {
        const Row* bl = find_row(d, "size", std::to_string(2 * d.plan.out_w) + "x");
        const Row* bd = nullptr;
        for (const Row& r : d.rows)
            if (r.knob == "size" && r.value.find("direct") != std::string::npos)
                bd = &r;
        if (bl && bd)
            o << " At " << bl->width << "x" << bl->height << " (" << d.bj->name << "): LUT "
              << fmt("%.0f", bl->cpu_ms_mp.min) << " CPU ms/MP (fixed " << fmt("%.0f", bl->fixed_ms.min) << " ms, "
              << fmt("%.0f", bl->ns_px.min) << " ns/px), direct " << fmt("%.0f", bd->cpu_ms_mp.min) << " ms/MP ("
              << fmt("%.0f", bd->ns_px.min) << " ns/px).";
    }
    o << " What LUTs are for besides speed: the tiles are artifacts (16-bit PNG, EXR) from which POV-Ray and "
         "Blender rebuild the refinement at render time; their error against the direct bake is what the report "
         "states (column *LUT vs direct*).\n\n";
}

void ordering(std::ostringstream& o, const std::vector<JobData>& data)
{
    o << "## Noise and ordering\n\nA cheaper setting (fewer octaves, lower density, fewer samples, nearest before "
         "bilinear before fractal, band limit on before off) measured slower than a dearer one by more than the "
         "job's noise level would mean the timings cannot be read. ";
    std::vector<std::string> all;
    for (const auto& d : data) {
        const auto inv = inversions(d, noise_of(d));
        all.insert(all.end(), inv.begin(), inv.end());
    }
    if (all.empty())
        o << "None shows above the noise.\n\n";
    else {
        o << "Inversions above the noise:\n\n";
        for (const auto& s : all)
            o << "- " << s << "\n";
        o << "\n";
    }
}

void recommendations(std::ostringstream& o, const std::vector<JobData>& data)
{
    o << "## Recommended settings (measured)\n\n"
      << "Under the period rule every setting below keeps the job's default period, so nothing repeats inside the "
         "texture and a LUT bake is the direct bake within the error its report states. *Preview*: the cheapest "
         "measured setting at ≥ 30 dB; a preview of the tuning page is a region of the full bake with the same "
         "settings. *Production*: the cheapest at ≥ 50 dB. *Verification*: direct evaluation (no `lut`), 16 "
         "samples per pixel — the reference itself; its cost is estimated as 16 × the direct row's per-pixel "
         "cost.\n\n"
      << "| job | preview: cheapest ≥ 30 dB | production: cheapest ≥ 50 dB | verification: reference |\n"
      << "|---|---|---|---|\n";
    for (const auto& d : data) {
        auto cell = [&](const Row* r) {
            return r ? r->knob + " " + r->value + ": " + fmt("%.4g", r->cpu_ms_mp.min) + " ms/MP, " +
                           fmt("%.1f", r->psnr) + " dB"
                     : std::string("none measured");
        };
        const Row* dr = find_row(d, "lut", "direct");
        o << "| " << d.bj->name << " | " << cell(cheapest_at(d, 30)) << " | " << cell(cheapest_at(d, 50)) << " | "
          << "direct, 16 spp: ≈ " << (dr ? fmt("%.4g", 16 * dr->ns_px.min + dr->fixed_ms.min) : "?")
          << " ms/MP (estimate) |\n";
    }
    o << "\n";
}

void fitted(std::ostringstream& o, const Fit& fit)
{
    o << "## Fitted model\n\n"
      << "Used by `quality.max_rmse` (engine/quality.h, `fitted_quality_model()`): rmse² ≈ floor² + e_lut² + "
         "e_oct², with e_lut = a·density^(−b) (density = tile texels per domain unit) and e_oct = c·tail(octaves), "
         "where tail (`octave_tail`) is the rms difference between the normalised octave coefficients "
         "w_i·fade_i/Σw of the job's octave count and of the converged sum (worst function of the job; octaves the "
         "band limit drops still count in Σw) and floor the error left with direct evaluation and "
      << kReferenceOctaves << " octaves (sampling: the job's samples per pixel against 16).\n\n"
      << "| constant | value | from |\n|---|---|---|\n"
      << "| a (lut_a) | " << fmt("%.4g", fit.model.lut_a) << " | upper envelope of " << fit.lut_points
      << " LUT points: each density's *LUT vs direct* RMSE |\n"
      << "| b (lut_b) | " << fmt("%.4g", fit.model.lut_b) << " | pooled log-log slope (per job:";
    for (const auto& [job, b] : fit.lut_b_per_job)
        o << " " << job << " " << fmt("%.3g", b);
    o << ") |\n| c (oct_c) | " << fmt("%.4g", fit.model.oct_c) << " | upper envelope of " << fit.oct_points
      << " octave points with tail ≥ 0.01: (rmse(k)² − rmse(" << kReferenceOctaves << ")²)^½ / tail(k) |\n\n"
      << "The engine first measures the floor (1024 sparse pixels, no tiles) and refuses a budget below it; it "
         "then bakes the cheapest candidate the model predicts within 90 % of the budget, measures the error it "
         "got (1024 sparse pixels) and, on a miss, splits the miss into its octave and tile parts (one more "
         "sparse direct estimate), scales each constant by how far it was off and picks a more accurate "
         "candidate (at most 4 bakes). A loose fit costs time, never the budget.\n\n";
}

void measurements(std::ostringstream& o, const std::vector<JobData>& data)
{
    o << "## Measurements\n\nCSV: [accuracy.csv](accuracy.csv). P = on the job's Pareto front at 1 Mpx (no other "
         "setting is both cheaper and more accurate). Spreads are max − min over the runs.\n\n";
    for (const auto& d : data) {
        o << "### " << d.bj->name << "\n\n"
          << "| knob | value | runs | fixed ms (spread) | ns/px (spread) | CPU ms/MP (spread) | RMSE | max | PSNR dB "
             "| P | LUT vs direct rmse / max |\n"
          << "|---|---|---|---|---|---|---|---|---|---|---|\n";
        for (const auto& r : d.rows) {
            const double rel = r.cpu_ms_mp.min > 0 ? 100 * r.cpu_ms_mp.spread / r.cpu_ms_mp.min : 0;
            o << "| " << r.knob << " | " << r.value << (r.base ? " (base)" : "") << " | " << r.runs << " | "
              << fmt("%.4g", r.fixed_ms.min) << " (" << fmt("%.2g", r.fixed_ms.spread) << ") | "
              << fmt("%.4g", r.ns_px.min) << " (" << fmt("%.2g", r.ns_px.spread) << ") | "
              << fmt("%.4g", r.cpu_ms_mp.min) << " (" << fmt("%.1f", rel) << " %) | " << fmt("%.3g", r.rmse) << " | "
              << fmt("%.3g", r.max) << " | " << fmt("%.1f", r.psnr) << " | " << (r.pareto ? "P" : "") << " | "
              << (r.lut_rmse >= 0 ? fmt("%.3g", r.lut_rmse) + " / " + fmt("%.3g", r.lut_max) : std::string()) << " |\n";
        }
        if (!d.skipped.empty()) {
            o << "\nNot run (tile building only grows from there):";
            for (const auto& sk : d.skipped)
                o << " " << sk << ";";
            o << "\n";
        }
        o << "\n";
    }
}

}  // namespace

std::string load_average()
{
    std::ifstream f("/proc/loadavg");
    std::string a, b, c;
    if (!(f >> a >> b >> c))
        return "unknown";
    return a + ", " + b + ", " + c;
}

std::string md_text(const std::vector<JobData>& data, const Fit& fit, const Settings& st, double total_s)
{
    std::ostringstream o;
    std::time_t now = std::time(nullptr);
    char date[32];
    std::strftime(date, sizeof date, "%Y-%m-%d", std::gmtime(&now));
    const std::string cpu = first_line("/proc/cpuinfo", "model name");
    o << "# What accuracy costs in time\n\n"
      << "Generated by `scripts/accuracy.sh` (`procbake bench accuracy --out docs" << (st.quick ? " --quick" : "")
      << "`) on " << date << ", " << (cpu.empty() ? "unknown CPU" : cpu) << ", " << st.threads << " bake thread(s)"
      << (st.pinned_cpu >= 0 ? " pinned to CPU " + std::to_string(st.pinned_cpu) + " (sched_setaffinity)"
                             : std::string())
      << ", outputs " << st.size << "x" << st.size << " (and one " << 2 * st.size << "x" << 2 * st.size
      << " pair), total " << fmt("%.0f", total_s) << " s wall. Other load on the machine: load average (1, 5, 15 min) "
      << st.load_at_start << " at the start, " << load_average()
      << " at the end — the CPU times below are what each bake itself used. Do not edit by hand: rerun the "
         "script.\n\n"
      << "![error against time](accuracy.svg)\n\n";
    method(o, st);
    jobs_table(o, data);
    lut_verdict(o, data);
    ordering(o, data);
    recommendations(o, data);
    fitted(o, fit);
    measurements(o, data);
    return o.str();
}

}  // namespace procbake::bench_accuracy
