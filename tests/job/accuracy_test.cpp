// Error budgets (issue 5): quality.max_rmse in the job file and in run_job.
#include <catch2/catch.hpp>

#include <unistd.h>

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <string>

#include <nlohmann/json.hpp>

#include "engine/image_io.h"
#include "engine/quality.h"
#include "job/job_spec.h"
#include "job/run_job.h"

using namespace procbake;
namespace fs = std::filesystem;

namespace {

// A 16x16 texture (two colours) written to a fresh folder; returns the folder.
fs::path make_folder(const std::string& name)
{
    fs::path dir = fs::temp_directory_path() / ("procbake_quality_" + name + "_" + std::to_string(::getpid()));
    fs::remove_all(dir);
    fs::create_directories(dir);
    Image t(16, 16, 4, ColorSpace::linear);
    for (int y = 0; y < 16; ++y)
        for (int x = 0; x < 16; ++x) {
            float* p = t.at(x, y);
            const bool water = x + y < 16;
            p[0] = water ? 0.05f : 0.5f;
            p[1] = water ? 0.1f : 0.4f;
            p[2] = water ? 0.5f : 0.2f;
            p[3] = 1.0f;
        }
    REQUIRE(write_image((dir / "t.png").string(), t, FileFormat::png16, ColorSpace::linear));
    return dir;
}

std::string exact(double v)
{
    char buf[32];
    std::snprintf(buf, sizeof buf, "%.17g", v);
    return buf;
}

std::string budget_job(double max_rmse)
{
    return R"({"texture": "t.png", "colorspace": "linear", "output": {"width": 64, "height": 64},
      "interpolation": {"mode": "fractal"},
      "materials": [{"match": "#3f5fbf", "function": "water", "coef": 0.6},
                    {"match": "#bfaf7f", "function": "rock", "coef": 0.6}],
      "quality": {"max_rmse": )" +
           exact(max_rmse) + "}, \"seed\": 9}";
}

Result<RunResult> run_budget(const fs::path& dir, double max_rmse)
{
    auto job = parse_job(budget_job(max_rmse), dir.string());
    REQUIRE(job);
    RunOptions opt;
    opt.parse_limits.max_lut_size = 1024;  // keeps the test quick
    return run_job(*job, (dir / "out").string(), opt);
}

// The reference quality.h names, built here field by field rather than by the code under
// test: direct evaluation in double, 16 samples per pixel, band limit on, every octave
// count at the engine's maximum. samples = 1: the floor no LUT or octave count removes.
Job direct_reference(Job j, int samples)
{
    j.quality.reset();
    j.lut.reset();
    for (auto& m : j.materials)
        m.function.params.octaves = kMaxOctaves;
    j.interpolation.octaves = kMaxOctaves;
    j.output.samples = samples;
    j.output.band_limit = true;
    j.precision = NoisePrecision::exact;
    return j;
}

// RMSE over every pixel's R, G, B (linear), computed here.
double full_rmse(const Image& a, const Image& b)
{
    REQUIRE(a.width == b.width);
    REQUIRE(a.height == b.height);
    double s = 0;
    for (int y = 0; y < a.height; ++y)
        for (int x = 0; x < a.width; ++x)
            for (int c = 0; c < 3; ++c) {
                const double d = static_cast<double>(a.at(x, y)[c]) - b.at(x, y)[c];
                s += d * d;
            }
    return std::sqrt(s / (3.0 * a.width * a.height));
}

struct Independent {
    Image texture, reference;
    double floor = 0;  // full-image RMSE of the 1-sample direct bake against the reference
};

Independent independent_floor(const fs::path& dir)
{
    auto job = parse_job(budget_job(0.5), dir.string());
    REQUIRE(job);
    Independent ind;
    auto tex = read_image(job->texture, "texture", Decode::linear);
    REQUIRE(tex);
    ind.texture = std::move(*tex);
    const BakeInputs in{&ind.texture, nullptr, nullptr};
    auto ref = bake(direct_reference(*job, 16), in, BakeOptions{});
    auto one = bake(direct_reference(*job, 1), in, BakeOptions{});
    REQUIRE(ref);
    REQUIRE(one);
    ind.reference = std::move(ref->refined);
    ind.floor = full_rmse(one->refined, ind.reference);
    return ind;
}

}  // namespace

TEST_CASE("quality.max_rmse parses, needs a range, and excludes lut.size", "[job_spec][quality]")
{
    auto j = parse_job(R"({"texture": "t.png", "quality": {"max_rmse": 0.01}})", "");
    REQUIRE(j);
    REQUIRE(j->quality);
    CHECK(j->quality->max_rmse == 0.01);
    REQUIRE(j->lut);  // a budget bakes through tiles whose size the engine picks
    CHECK(j->lut->density_is_default);
    CHECK(j->period.mode == PeriodMode::automatic);

    auto p = parse_job(R"({"texture": "t.png", "quality": {"max_rmse": 0.01}, "period": 8, "lut": {}})", "");
    REQUIRE(p);
    CHECK(p->period.x == 8);
    CHECK(p->period.y == 8);

    auto both = parse_job(R"({"texture": "t.png", "quality": {"max_rmse": 0.01}, "lut": {"size": 64}})", "");
    REQUIRE_FALSE(both);
    CHECK(both.error().field == "lut.size");
    CHECK(both.error().message.find("quality.max_rmse") != std::string::npos);

    for (const char* bad : {"0", "-1", "2"}) {
        auto b = parse_job(std::string(R"({"texture": "t.png", "quality": {"max_rmse": )") + bad + "}}", "");
        REQUIRE_FALSE(b);
        CHECK(b.error().field == "quality.max_rmse");
    }
    CHECK_FALSE(parse_job(R"({"texture": "t.png", "quality": {}})", ""));

    // The job as understood round-trips: the budget, the period, no size.
    nlohmann::json back = job_to_json(*p);
    CHECK(back["quality"]["max_rmse"] == 0.01);
    CHECK_FALSE(back["lut"].contains("size"));
    auto again = parse_job_value(back, "");
    REQUIRE(again);
    CHECK(again->quality->max_rmse == 0.01);
}

TEST_CASE("every bake reports its accuracy against the reference", "[quality][report]")
{
    fs::path dir = make_folder("report");
    auto job = parse_job(R"({"texture": "t.png", "colorspace": "linear", "output": {"width": 64, "height": 64},
      "materials": [{"function": "water", "coef": 0.5}], "period": 4, "lut": {"size": 16}})",
                         dir.string());
    REQUIRE(job);
    auto r = run_job(*job, (dir / "out").string(), RunOptions{});
    REQUIRE(r);
    const auto& a = r->report["accuracy"];
    CHECK(a["pixels"] == 1024);
    CHECK(a["rmse"].get<double>() > 0);
    CHECK(a["max"].get<double>() >= a["rmse"].get<double>());
    CHECK(a["reference"].get<std::string>().find("16 samples per pixel") != std::string::npos);
    CHECK_FALSE(r->report.contains("quality"));
    fs::remove_all(dir);
}

TEST_CASE("a loose budget picks a cheap setting, a tight one a more accurate one; both are met", "[quality][budget]")
{
    fs::path dir = make_folder("budget");
    auto loose = run_budget(dir, 0.02);
    REQUIRE(loose);
    const auto& lq = loose->report["quality"];
    INFO(lq.dump());
    CHECK(lq["met"] == true);
    CHECK(lq["measured_rmse"].get<double>() <= 0.02);
    CHECK(loose->report["accuracy"]["rmse"] == lq["measured_rmse"]);

    // Tight: a little above what this job can reach at 1 sample per pixel, that floor
    // measured here over every pixel (not the engine's own sparse floor_rmse).
    const double floor = independent_floor(dir).floor;
    REQUIRE(floor > 0);
    const double tight = 1.5 * floor;
    REQUIRE(tight < 0.02);
    auto strict = run_budget(dir, tight);
    INFO((strict ? std::string() : strict.error().message));
    REQUIRE(strict);
    const auto& tq = strict->report["quality"];
    INFO(tq.dump());
    CHECK(tq["met"] == true);
    CHECK(tq["measured_rmse"].get<double>() <= tight);
    const double ln = lq["chosen"]["lut_density"], tn = tq["chosen"]["lut_density"];
    const int lk = lq["chosen"]["octaves"], tk = tq["chosen"]["octaves"];
    CHECK(tn >= ln);
    CHECK(tk >= lk);
    CHECK((tn > ln || tk > lk));
    // The report's job is the job as baked: the chosen octaves, the budget, no size.
    CHECK(strict->report["job"]["quality"]["max_rmse"].get<double>() == Approx(tight));
    CHECK(strict->report["job"]["materials"][0]["octaves"].get<double>() == tk);
    fs::remove_all(dir);
}

TEST_CASE("a met budget holds over every pixel against direct evaluation computed here", "[quality][budget]")
{
    fs::path dir = make_folder("every_pixel");
    const Independent ind = independent_floor(dir);
    REQUIRE(ind.floor > 0);
    for (double budget : {0.02, 1.5 * ind.floor}) {
        auto job = parse_job(budget_job(budget), dir.string());
        REQUIRE(job);
        auto m = bake_measured(*job, BakeInputs{&ind.texture, nullptr, nullptr}, BakeOptions{}, 1024);
        REQUIRE(m);
        REQUIRE(m->quality);
        const double got = full_rmse(m->result.refined, ind.reference);
        INFO("budget " << budget << ", floor " << ind.floor << ", " << to_string(m->quality->chosen) << ", engine's "
                       << m->quality->measured_rmse << ", every pixel " << got);
        CHECK(got <= budget);
        CHECK(m->job.lut);  // baked through tiles, so the LUT error is inside what was checked
    }
    fs::remove_all(dir);
}

TEST_CASE("an impossible budget fails and says the best achievable", "[quality][budget]")
{
    fs::path dir = make_folder("impossible");
    auto r = run_budget(dir, 1e-9);
    REQUIRE_FALSE(r);
    CHECK(r.error().kind == ErrorKind::invalid_input);
    CHECK(r.error().field == "quality.max_rmse");
    INFO(r.error().message);
    CHECK(r.error().message.find("the best is rmse") != std::string::npos);
    CHECK_FALSE(fs::exists(dir / "out" / "report.json"));
    fs::remove_all(dir);
}
