// Error budgets (issue 5): quality.max_rmse in the job file and in run_job.
#include <catch2/catch.hpp>

#include <unistd.h>

#include <cstdio>
#include <filesystem>
#include <fstream>
#include <string>

#include <nlohmann/json.hpp>

#include "job/run_job.h"
#include "engine/image_io.h"
#include "job/job_spec.h"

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

}  // namespace

TEST_CASE("quality.max_rmse parses, needs a range, and excludes lut.size", "[job_spec][quality]")
{
    auto j = parse_job(R"({"texture": "t.png", "quality": {"max_rmse": 0.01}})", "");
    REQUIRE(j);
    REQUIRE(j->quality);
    CHECK(j->quality->max_rmse == 0.01);
    REQUIRE(j->lut);  // a budget bakes through tiles whose size the engine picks
    CHECK(j->lut->period == LutSpec{}.period);

    auto p = parse_job(R"({"texture": "t.png", "quality": {"max_rmse": 0.01}, "lut": {"period": 8}})", "");
    REQUIRE(p);
    CHECK(p->lut->period == 8);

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
      "materials": [{"function": "water", "coef": 0.5}], "lut": {"size": 16, "period": 4}})",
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

    // Tight: a little above what this job can reach at 1 sample per pixel.
    const double floor = lq["floor_rmse"].get<double>();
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
    const int ln = lq["chosen"]["lut_size"], lk = lq["chosen"]["octaves"];
    const int tn = tq["chosen"]["lut_size"], tk = tq["chosen"]["octaves"];
    CHECK(tn >= ln);
    CHECK(tk >= lk);
    CHECK((tn > ln || tk > lk));
    // The report's job is the job as baked: the chosen octaves, the budget, no size.
    CHECK(strict->report["job"]["quality"]["max_rmse"].get<double>() == Approx(tight));
    CHECK(strict->report["job"]["materials"][0]["octaves"].get<double>() == tk);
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
