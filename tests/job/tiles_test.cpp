// Split bakes (issue 8, server/job/tiles.h): tiles baked in any order, by any
// number of "tasks" (here: calls with different thread counts), assemble into
// artifacts byte for byte equal to run_job's; corrupt or missing tiles are
// refused; the streamed assembly grows memory by far less than the images it
// writes.
#include <unistd.h>

#include <algorithm>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <map>
#include <random>
#include <sstream>
#include <string>

#include <catch2/catch.hpp>

#include "job/run_job.h"
#include "engine/image_io.h"
#include "engine/refine.h"
#include "engine/plan.h"
#include "job/job_spec.h"
#include "job/tiles.h"

namespace fs = std::filesystem;
using namespace procbake;

namespace {

std::string slurp(const fs::path& p)
{
    std::ifstream f(p, std::ios::binary);
    std::stringstream ss;
    ss << f.rdbuf();
    return ss.str();
}

fs::path temp_dir(const std::string& stem)
{
    fs::path d = fs::temp_directory_path() / (stem + std::to_string(::getpid()));
    fs::remove_all(d);
    fs::create_directories(d);
    return d;
}

// A job folder as the Slurm backend stages it: job.json, input/, tiles.json.
TileManifest stage(const fs::path& dir, const std::string& job_json, int tile, Job* job_out)
{
    fs::create_directories(dir / "input");
    const fs::path sample = fs::path(PROCBAKE_SOURCE_DIR) / "scripts" / "sample";
    for (const char* f : {"texture.png", "height.png"})
        fs::copy_file(sample / f, dir / "input" / f, fs::copy_options::overwrite_existing);
    std::ofstream(dir / "job.json") << job_json;
    auto job = parse_job(job_json, (dir / "input").string());
    REQUIRE(job);
    *job_out = *job;
    RunOptions ro;
    auto ji = read_job_inputs(*job, ro);
    REQUIRE(ji);
    auto plan = make_plan(*job, ji->view());
    REQUIRE(plan);
    TileManifest m;
    m.job_id = "jtest";
    m.grid = {plan->out_w, plan->out_h, tile};
    REQUIRE(write_manifest(dir.string(), m));
    return m;
}

std::map<std::string, std::string> artifacts_of(const fs::path& out)
{
    std::map<std::string, std::string> files;
    for (auto& e : fs::recursive_directory_iterator(out))
        if (e.is_regular_file())
            files[fs::relative(e.path(), out).string()] = slurp(e.path());
    return files;
}

std::vector<std::string> listed(const fs::path& report)
{
    auto j = nlohmann::json::parse(slurp(report));
    std::vector<std::string> names;
    for (auto& a : j["artifacts"])
        names.push_back(a["name"].get<std::string>() + " " + a["sha256"].get<std::string>());
    return names;
}

const char* kJob = R"({
  "texture": "texture.png", "colorspace": "srgb",
  "output": { "width": 150, "height": 97, "stretch": true },
  "interpolation": { "mode": "fractal", "wrap": "clamp", "r_min": 0.1, "octaves": 3, "H": 0.9, "lacunarity": 2.1, "scale": 1.0 },
  "materials": [
    { "match": "#3050a0", "function": "water", "coef": 0.4 },
    { "match": "#c0a870", "function": "sand",  "coef": 0.5 },
    { "match": "#4a7a30", "function": "grass", "coef": 0.45 },
    { "match": "#7a7068", "function": "rock",  "coef": 0.6 } ],
  "blend": { "mode": "nonuniform", "f2": { "function": "fbm", "octaves": 2, "H": 1.0, "scale": 0.25 } },
  "period": [8, 12],
  "lut": { "size": [128, 96] },
  "outputs": [ "refined", "luts", "normal", "height" OUTPUT_POV ],
  "seed": 7 })";

std::string job_text(bool pov)
{
    std::string s = kJob;
    s.replace(s.find(" OUTPUT_POV"), 11, pov ? R"(, "pov")" : "");
    return s;
}

void check_identical(const fs::path& tiled, const fs::path& whole)
{
    auto a = artifacts_of(tiled), b = artifacts_of(whole);
    REQUIRE(a.size() == b.size());
    for (auto& [name, bytes] : b) {
        INFO(name);
        REQUIRE(a.count(name));
        if (name != "report.json")
            CHECK(a[name] == bytes);
    }
    CHECK(listed(tiled / "report.json") == listed(whole / "report.json"));
}

long status_kb(const char* key)
{
    std::ifstream f("/proc/self/status");
    std::string line;
    while (std::getline(f, line))
        if (line.rfind(key, 0) == 0)
            return std::atol(line.c_str() + std::strlen(key));
    return -1;
}

}  // namespace

TEST_CASE("tiled bakes in any order and any task count equal the single-process bake", "[tiles]")
{
    for (bool pov : {false, true}) {
        const std::string text = job_text(pov);
        fs::path root = temp_dir(pov ? "pb-tiles-pov-" : "pb-tiles-");
        Job job;
        TileManifest probe = stage(root / "whole", text, 1024, &job);
        RunOptions ro;
        ro.threads = 2;
        auto whole = run_job(job, (root / "whole" / "out").string(), ro);
        REQUIRE(whole);

        // 1 tile; 4×3 tiles of 40 with cut edges; 22×14 tiles of 7.
        for (int tile : {1024, 40, 7}) {
            if (pov && tile == 7)
                continue;  // the pov path is the same streamed code plus the in-memory
                    // reference
            INFO("tile " << tile << " pov " << pov);
            fs::path dir = root / ("t" + std::to_string(tile));
            Job j;
            TileManifest m = stage(dir, text, tile, &j);
            std::vector<int> order(size_t(m.grid.count()));
            for (size_t i = 0; i < order.size(); ++i)
                order[i] = int(i);
            std::mt19937 rng{static_cast<uint32_t>(tile)};
            std::shuffle(order.begin(), order.end(), rng);
            for (size_t k = 0; k < order.size(); ++k) {
                auto t = bake_tile(dir.string(), order[k], 1 + int(k % 3));
                REQUIRE(t);
            }
            // A requeued task finds its tile done and leaves it alone.
            std::string before = slurp(dir / "tiles" / "0.tile");
            REQUIRE(bake_tile(dir.string(), 0, 1));
            CHECK(slurp(dir / "tiles" / "0.tile") == before);

            AssemblyStats st;
            auto r = assemble_tiles(dir.string(), (dir / "out").string(), ro, &st);
            REQUIRE(r);
            check_identical(dir / "out", root / "whole" / "out");
            CHECK(st.tile_bytes > 0);
        }
        fs::remove_all(root);
        (void)probe;
    }
}

TEST_CASE("missing, truncated and corrupt tiles are refused", "[tiles]")
{
    fs::path root = temp_dir("pb-tiles-bad-");
    Job job;
    TileManifest m = stage(root, job_text(false), 64, &job);
    const int n = m.grid.count();
    REQUIRE(n == 6);
    for (int i = 0; i < n; ++i)
        REQUIRE(bake_tile(root.string(), i, 2));
    TilePlanes planes{3, 1, 3};
    for (int i = 0; i < n; ++i)
        CHECK(verify_tile(root.string(), m, i, planes));
    RunOptions ro;

    // Corrupt one float: the sha256 no longer matches the sidecar.
    fs::path t3 = root / "tiles" / "3.tile";
    std::string bytes = slurp(t3);
    bytes[bytes.size() / 2] ^= 0x40;
    std::ofstream(t3, std::ios::binary | std::ios::trunc) << bytes;
    auto v = verify_tile(root.string(), m, 3, planes);
    REQUIRE_FALSE(v);
    CHECK(v.error().message.find("sha256") != std::string::npos);
    auto a = assemble_tiles(root.string(), (root / "out").string(), ro);
    REQUIRE_FALSE(a);
    CHECK(a.error().message.find("tile 3") != std::string::npos);

    // Truncated: the size names what the grid needs.
    bytes.resize(bytes.size() - 4);
    std::ofstream(t3, std::ios::binary | std::ios::trunc) << bytes;
    v = verify_tile(root.string(), m, 3, planes);
    REQUIRE_FALSE(v);
    CHECK(v.error().message.find("the grid needs") != std::string::npos);

    // Missing: removed and baked again, the assembly succeeds.
    remove_tile(root.string(), 3);
    CHECK_FALSE(tile_present(root.string(), 3));
    CHECK_FALSE(assemble_tiles(root.string(), (root / "out").string(), ro));
    REQUIRE(bake_tile(root.string(), 3, 1));
    CHECK(assemble_tiles(root.string(), (root / "out").string(), ro));
    auto bad = bake_tile(root.string(), n, 1);
    REQUIRE_FALSE(bad);
    CHECK(bad.error().message.find("--tile 6") != std::string::npos);
    fs::remove_all(root);
}

TEST_CASE("the streamed assembly does not hold the image in memory", "[.memory]")
{
    // Run alone in a fresh process (ctest cluster_tiles_memory): the tiles are
    // baked by `procbake bake-tile` processes, so this process's memory is the
    // assembly's only. 1024² with refined RGB + height + normal: 7 floats a
    // pixel, 28 MiB as whole planes. The assembly holds one scanline of each
    // plane and the encoders' own line buffers.
    const std::string text = R"({ "texture": "texture.png", "colorspace": "srgb",
      "output": { "width": 1024, "height": 1024 },
      "interpolation": { "mode": "bilinear", "wrap": "clamp" },
      "materials": [ { "match": "#3050a0", "function": "water", "coef": 0.4 } ],
      "outputs": [ "refined", "height", "normal" ], "seed": 3 })";
    fs::path root = temp_dir("pb-tiles-mem-");
    Job job;
    TileManifest m = stage(root, text, 256, &job);
    for (int i = 0; i < m.grid.count(); ++i) {
        std::string cmd = std::string(PROCBAKE_CLI) + " bake-tile " + root.string() + " --tile " + std::to_string(i) +
                          " --threads 2 > /dev/null";
        REQUIRE(std::system(cmd.c_str()) == 0);
    }
    const int64_t planes_bytes = int64_t(1024) * 1024 * 7 * 4;
    std::ofstream("/proc/self/clear_refs") << "5";  // resets VmHWM to the current RSS
    const long rss0 = status_kb("VmRSS:");
    AssemblyStats st;
    RunOptions ro;
    auto r = assemble_tiles(root.string(), (root / "out").string(), ro, &st);
    REQUIRE(r);
    const long growth_kb = status_kb("VmHWM:") - rss0;
    std::printf(
        "streamed assembly of 1024x1024 (7 float planes, %lld MiB "
        "whole): peak RSS growth %.1f MiB, "
        "scanline buffers %lld KiB\n",
        static_cast<long long>(planes_bytes >> 20), growth_kb / 1024.0,
        static_cast<long long>(st.peak_buffer_bytes / 1024));
    CHECK(st.peak_buffer_bytes < 64 * 1024);
    CHECK(int64_t(growth_kb) * 1024 < planes_bytes / 2);

    // And the bytes are run_job's.
    ro.threads = 2;
    Job whole_job;
    stage(root / "whole", text, 1024, &whole_job);
    REQUIRE(run_job(whole_job, (root / "whole" / "out").string(), ro));
    check_identical(root / "out", root / "whole" / "out");
    fs::remove_all(root);
}

namespace {

// The report's lut_errors are `whole`'s, bit for bit, ending in the whole-pixel "bake"
// figure over `channel_values` values.
void check_lut_errors(const nlohmann::json& report, const BakeResult& whole, int64_t channel_values)
{
    const auto& errs = report["lut_errors"];
    REQUIRE(errs.size() == whole.lut_errors.size());
    REQUIRE(whole.lut_errors.back().name == "bake");
    CHECK(whole.lut_errors.back().samples == channel_values);
    for (size_t k = 0; k < errs.size(); ++k) {
        const ErrorStats& e = whole.lut_errors[k];
        INFO(e.name);
        CHECK(errs[k]["name"] == e.name);
        CHECK(errs[k]["samples"] == e.samples);
        CHECK(errs[k]["rmse"].get<double>() == e.rmse);
        CHECK(errs[k]["max"].get<double>() == e.max);
    }
}

}  // namespace

TEST_CASE(
    "run_job streams strips: the same bytes for any strip size, and "
    "those of one whole bake written by write_image",
    "[stream]")
{
    fs::path root = temp_dir("pb-stream-");
    Job job;
    stage(root, job_text(false), 1024, &job);
    RunOptions ro;
    ro.threads = 2;
    ro.stream_strip_pixels = 1;  // 16-row strips: 97 rows in 7 strips
    auto a = run_job(job, (root / "a").string(), ro);
    REQUIRE(a);
    CHECK(a->report["streaming"]["strips"] == 7);
    CHECK(a->report["streaming"]["strip_rows"] == 16);
    ro.threads = 1;
    ro.stream_strip_pixels = int64_t(1) << 30;  // one strip
    auto b = run_job(job, (root / "b").string(), ro);
    REQUIRE(b);
    CHECK(b->report["streaming"]["strips"] == 1);
    check_identical(root / "a", root / "b");

    // The reference: one bake() of the whole output, each image written whole.
    auto ji = read_job_inputs(job, ro);
    REQUIRE(ji);
    auto whole = bake(job, ji->view(), BakeOptions{});
    REQUIRE(whole);
    // The LUT error: the strips measure their own rows (no pixel baked twice with the
    // tiles); summed in row order it is the whole bake's figure, bit for bit, whatever
    // the strips.
    auto same_errors = [&](const nlohmann::json& report) { check_lut_errors(report, *whole, 150 * 97 * 3); };
    same_errors(a->report);
    same_errors(b->report);
    struct Want {
        const char* name;
        const Image* img;
        FileFormat f;
        ColorSpace cs;
    };
    const Want wants[] = {{"refined.exr", &whole->refined, FileFormat::exr_half, ColorSpace::linear},
                          {"refined.png", &whole->refined, FileFormat::png16, ColorSpace::srgb},
                          {"height.exr", &whole->height, FileFormat::exr_float, ColorSpace::data},
                          {"height.png", &whole->height, FileFormat::png16, ColorSpace::data},
                          {"normal.png", &whole->normal, FileFormat::png16, ColorSpace::data},
                          {"normal.exr", &whole->normal, FileFormat::exr_half, ColorSpace::data}};
    for (const Want& w : wants) {
        INFO(w.name);
        const fs::path ref = root / (std::string("whole-") + w.name);
        REQUIRE(write_image(ref.string(), *w.img, w.f, w.cs));
        CHECK(slurp(ref) == slurp(root / "a" / w.name));
    }
    // One strip does the whole bake's work; 7 strips also re-evaluate the
    // one-row height apron above and below each inner strip boundary (normals).
    CHECK(b->report["evaluations"]["samples"] == whole->counts.samples);
    CHECK(b->report["evaluations"]["r"] == whole->counts.r);
    CHECK(b->report["evaluations"]["f2"] == whole->counts.f2);
    const uint64_t apron = 2 * 6 * 150;
    CHECK(a->report["evaluations"]["samples"] == whole->counts.samples + apron);
    CHECK(a->report["evaluations"]["r"] == whole->counts.r + 4 * apron);

    // Progress goes from 0 to 1 once, never backwards (the one-pixel bake that
    // comes first reports none), and 0.5 is passed on the way.
    {
        std::vector<double> seen;
        RunOptions po = ro;
        po.stream_strip_pixels = 1;
        po.progress = [&](double p) {
            seen.push_back(p);
            return true;
        };
        REQUIRE(run_job(job, (root / "progress").string(), po));
        REQUIRE(!seen.empty());
        CHECK(std::is_sorted(seen.begin(), seen.end()));
        CHECK(seen.back() == Approx(1.0));
        CHECK(std::any_of(seen.begin(), seen.end(), [](double p) { return p > 0.3 && p < 0.7; }));
    }
    // Nothing to write but the LUTs: no strip is baked at all.
    {
        Job luts_only = job;
        luts_only.outputs = OutputSet{};
        luts_only.outputs.refined = false;
        luts_only.outputs.luts = true;
        auto l = run_job(luts_only, (root / "luts_only").string(), ro);
        REQUIRE(l);
        CHECK(l->report["streaming"]["strips"] == 0);
        CHECK(l->report["evaluations"]["samples"] == 1);
        same_errors(l->report);  // measured by one more one-pixel bake
        CHECK(fs::exists(root / "luts_only" / "luts" / "lut_r.png"));
        CHECK_FALSE(fs::exists(root / "luts_only" / "refined.exr"));
    }

    // output.formats: only what is asked for (LUT tiles keep both).
    for (unsigned formats : {unsigned(kFormatExr), unsigned(kFormatPng)}) {
        Job j = job;
        j.output.formats = formats;
        const fs::path out = root / (formats == kFormatExr ? "exr" : "png");
        auto r = run_job(j, out.string(), ro);
        REQUIRE(r);
        for (const char* name : {"refined", "height", "normal"}) {
            INFO(name);
            CHECK(fs::exists(out / (std::string(name) + ".exr")) == (formats == kFormatExr));
            CHECK(fs::exists(out / (std::string(name) + ".png")) == (formats == kFormatPng));
        }
        CHECK(fs::exists(out / "luts" / "lut_r.png"));
        CHECK(fs::exists(out / "luts" / "lut_r.exr"));
        const auto names = listed(out / "report.json");
        CHECK(std::none_of(names.begin(), names.end(), [&](const std::string& n) {
            return n.rfind(formats == kFormatExr ? "refined.png" : "refined.exr", 0) == 0;
        }));
    }
    fs::remove_all(root);
}

TEST_CASE("a streamed run_job does not hold the output in memory", "[.stream_memory]")
{
    // Run alone in a fresh process (ctest stream_memory). Refined RGB + height +
    // normal: 7 floats a pixel, 28 MiB at 2048x512 and 112 MiB at 2048x2048 as
    // whole planes. With 64 Ki-pixel strips the bake and the writer hold two
    // strips (a few MiB) whatever the size: memory is flat in the output size.
    const std::string text = R"({ "texture": "texture.png", "colorspace": "srgb",
      "output": { "width": 2048, "height": 512, "stretch": true },
      "interpolation": { "mode": "bilinear", "wrap": "clamp" },
      "materials": [ { "match": "#3050a0", "function": "water", "coef": 0.4 } ],
      "outputs": [ "refined", "height", "normal" ], "seed": 3 })";
    fs::path root = temp_dir("pb-stream-mem-");
    Job job;
    stage(root, text, 1024, &job);
    RunOptions ro;
    ro.threads = 2;
    ro.stream_strip_pixels = int64_t(1) << 16;
    // Warm up OIIO's plugins, thread pools and malloc arenas on a small job.
    Job small = job;
    small.output.height = 64;
    REQUIRE(run_job(small, (root / "warm").string(), ro));
    long growth_kb[2] = {0, 0};
    const int heights[2] = {512, 2048};
    for (int i = 0; i < 2; ++i) {
        Job j = job;
        j.output.height = heights[i];
        std::ofstream("/proc/self/clear_refs") << "5";  // VmHWM := current RSS
        const long rss0 = status_kb("VmRSS:");
        auto r = run_job(j, (root / ("out" + std::to_string(i))).string(), ro);
        REQUIRE(r);
        growth_kb[i] = status_kb("VmHWM:") - rss0;
        const int64_t planes_bytes = int64_t(2048) * heights[i] * 7 * 4;
        std::printf(
            "streamed run_job of 2048x%d (7 float planes, %lld MiB "
            "whole), %d strips: peak RSS growth %.1f MiB\n",
            heights[i], static_cast<long long>(planes_bytes >> 20), r->report["streaming"]["strips"].get<int>(),
            growth_kb[i] / 1024.0);
        CHECK(r->report["streaming"]["strips"] == heights[i] / 32);
    }
    // 4x the pixels: at most 8 MiB more, and far below the 112 MiB of planes.
    CHECK(growth_kb[1] < growth_kb[0] + 8 * 1024);
    CHECK(int64_t(growth_kb[1]) * 1024 < int64_t(2048) * 2048 * 7 * 4 / 4);
    fs::remove_all(root);
}
