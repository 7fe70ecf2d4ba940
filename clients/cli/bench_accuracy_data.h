#pragma once
// `procbake bench accuracy` internals shared by its two files: bench_accuracy.cpp
// measures (jobs, settings, interleaved CPU-timed bakes), bench_accuracy_report.cpp
// turns the rows into the fitted model and docs/accuracy.{csv,md,svg}.
#include <map>
#include <string>
#include <vector>

#include "engine/image.h"
#include "engine/plan.h"
#include "engine/quality.h"
#include "engine/refine.h"

namespace procbake::bench_accuracy {

struct BenchJob {
    std::string name;
    std::string character;  // one line for the doc
    Job job;
    Image texture;
    Image labels;  // empty: none
    BakeInputs inputs() const { return {&texture, nullptr, labels.empty() ? nullptr : &labels}; }
};

/// Min and spread (max − min) of repeated measurements.
struct Spread {
    double min = 0, spread = 0;
};

Spread spread_of(const std::vector<double>& v);

/// One setting of one job, measured. Times are process CPU time with 1 bake thread.
struct Row {
    std::string job, knob, value;
    bool base = false;  // the job's own setting
    int width = 0, height = 0;
    int runs = 0;
    Spread fixed_ms;  // plan + functions or tile building, ms per bake
    Spread ns_px;  // refinement, ns per output pixel
    Spread cpu_ms_mp;  // the whole bake (fixed + refinement), ms per output megapixel
    double wall_ms_mp = 0;  // wall time of the fastest run, ms per output megapixel
    double rmse = 0, max = 0, psnr = 0;  // against the reference, on sparse pixels
    double lut_rmse = -1, lut_max = -1;  // LUT rows: report.json's "bake" figure against direct evaluation
    bool pareto = false;
};

struct Settings {
    bool quick = false;
    int threads = 1;
    int size = 1024;  // output pixels per axis of every row but the 4 Mpx ones
    int runs = 7;  // interleaved repetitions of every setting
    int noise_runs = 8;  // back-to-back runs of the base setting (the noise row)
    int error_pixels = 16384;  // sparse pixels of every error figure
    std::string out = "docs";
    std::string sample;
    std::string only;  // --job NAME: measure that job alone (experiments; the doc wants all three)
    std::string load_at_start;  // load_average() when the run began
    int pinned_cpu = -1;  // the CPU the bench pinned itself to (1 bake thread), -1: not pinned
};

/// /proc/loadavg's 1, 5 and 15 minute figures, "unknown" where it cannot be read.
std::string load_average();

/// printf-style formatting of one number (the tables' cells).
std::string fmt(const char* f, double v);

struct JobData {
    BenchJob* bj = nullptr;
    Plan plan;  // of the base at Settings::size
    std::vector<Row> rows;
    double write_ms_mp = 0;  // CPU time writing refined.png (16-bit) and refined.exr (half)
    std::vector<std::string> skipped;
};

struct Fit {
    QualityModel model;
    int lut_points = 0, oct_points = 0;
    std::map<std::string, double> lut_b_per_job;
};

/// Cost order the knobs promise (a cheaper setting first) measured against itself: pairs
/// whose cheaper setting took more CPU than the dearer one by more than `noise` (relative).
std::vector<std::string> inversions(const JobData& d, double noise);

/// The job's noise level, relative: the larger of the noise row's spread (max − min) / min
/// (back to back) and the spread between the rows that measure the base setting itself
/// under different knobs (the same bake, interleaved among the others); 0 when neither.
double noise_of(const JobData& d);

Fit fit_model(const std::vector<JobData>& data);
void mark_pareto(std::vector<Row>& rows);
std::string csv_text(const std::vector<JobData>& data);
std::string md_text(const std::vector<JobData>& data, const Fit& fit, const Settings& st, double total_s);
std::string svg_plot(const std::vector<JobData>& data);

}  // namespace procbake::bench_accuracy
