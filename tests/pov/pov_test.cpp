// POV-Ray verification (SPEC §8): the template filler, the emitted scenes (only the
// effects a job uses, numbers only), and renders with a plain `povray` diffed against the
// bakes: every interpolation × blend × wrap mode with materials chosen by colour table and
// by label map, supersampling, a non-integer magnification, direct evaluation within its
// measured bound, and the sample job.
//
// Renders need POV-Ray 3.7 (`povray` on PATH) and bubblewrap: without them the render
// cases FAIL; PROCBAKE_SKIP_POV=1 skips them deliberately (exit 77, CTest "skipped").
#include <catch2/catch.hpp>

#include <unistd.h>

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>

#include <nlohmann/json.hpp>

#include "job/run_job.h"
#include "engine/color.h"
#include "engine/image_io.h"
#include "job/job_spec.h"
#include "job/pov.h"
#include "pov_test_util.h"
#include "job/sandbox.h"

using namespace procbake;
namespace fs = std::filesystem;
using nlohmann::json;

namespace {

fs::path scratch(const std::string& name)
{
    return test::scratch("procbake_pov_", name);
}

using test::read_text;

// Fails the test case when povray or bwrap is missing (or exits 77 with PROCBAKE_SKIP_POV=1).
#define REQUIRE_POV_TOOLS()                                                                                 \
    do {                                                                                                    \
        std::string missing_ =                                                                              \
            test::pov_tools_missing(!find_executable("povray").empty(), !find_executable("bwrap").empty()); \
        if (!missing_.empty())                                                                              \
            FAIL(missing_);                                                                                 \
    } while (0)

// Region colours of the test texture, as sRGB hex (the materials' `match`).
const char* const kRegionHex[4] = {"#3050a0", "#c0a870", "#4a7a30", "#7a7068"};

Rgb hex_to_linear(const char* hex)
{
    auto byte = [&](int i) { return std::stoi(std::string(hex + 1 + 2 * i, 2), nullptr, 16) / 255.0; };
    return {srgb_to_linear(byte(0)), srgb_to_linear(byte(1)), srgb_to_linear(byte(2))};
}

// 16×16 island: water, sand, grass, rock rings, a left-right gradient (so the wrap
// modes differ at the borders) and a little per-texel noise; labels follow the rings,
// with a few texels labelled 9, a label no material names.
void write_inputs(const fs::path& dir, int n = 16)
{
    Image tex(n, n, 4, ColorSpace::linear), labels(n, n, 1, ColorSpace::data);
    for (int y = 0; y < n; ++y)
        for (int x = 0; x < n; ++x) {
            double r = std::hypot(x - 0.45 * n, y - 0.55 * n) / n * 16;
            int region = r > 6.5 ? 0 : r > 5.2 ? 1 : r > 2.8 ? 2 : 3;
            Rgb c = hex_to_linear(kRegionHex[region]);
            double jitter = ((x * 7 + y * 13) % 5) * 0.012 + 0.03 * x / n;
            float* p = tex.at(x, y);
            for (int k = 0; k < 3; ++k)
                p[k] = static_cast<float>(std::min(1.0, c[k] + jitter * (k == 0 ? 1.0 : 0.5)));
            p[3] = 1.0f;
            int label = (x + 2 * y) % 11 == 0 ? 9 : region;
            labels.at(x, y)[0] = static_cast<float>(label / 255.0);
        }
    REQUIRE(write_image((dir / "texture.png").string(), tex, FileFormat::png8, ColorSpace::srgb).ok());
    REQUIRE(write_image((dir / "labels.png").string(), labels, FileFormat::png8, ColorSpace::data).ok());
}

json materials_json(bool by_label)
{
    json mats = json::array();
    const char* fn[4] = {"water", "sand", "grass", "rock"};
    const double coef[4] = {0.4, 0.5, 0.45, 0.0};  // rock: coef 0, never evaluated
    for (int k = 0; k < 4; ++k) {
        json m = {{"function", fn[k]}, {"coef", coef[k]}};
        if (by_label)
            m["label"] = k;
        else
            m["match"] = kRegionHex[k];
        if (k == 1)
            m["ramp"] = {{"colors", {"#a08050", "#f0e0b0"}}};  // explicit ramp
        if (k == 2)
            m["ramp"] = {{"lo", 0.5}, {"hi", 1.5}};
        mats.push_back(m);
    }
    return mats;
}

struct Case {
    std::string interp, blend, wrap;
    bool by_label = false;
};

json case_job(const Case& c)
{
    json j = {{"texture", "texture.png"},
              {"colorspace", "srgb"},
              {"output", {{"scale", 8}}},
              {"interpolation", {{"mode", c.interp}, {"wrap", c.wrap}, {"r_min", 0.1}, {"octaves", 3}, {"scale", 1.0}}},
              {"period", 4},
              {"lut", {{"size", 128}}},
              {"outputs", {"refined", "pov"}},
              {"seed", 11}};
    if (c.blend != "none") {
        j["materials"] = materials_json(c.by_label);
        j["blend"] = {{"mode", c.blend}};
        if (c.by_label)
            j["labels"] = "labels.png";
    }
    return j;
}

Result<RunResult> bake_json(const json& j, const fs::path& dir, const fs::path& out, bool verify = false)
{
    auto job = parse_job(j.dump(), dir.string());
    if (!job)
        return job.error();
    RunOptions opt;
    opt.threads = 2;
    opt.verify = verify;
    return run_job(*job, out.string(), opt);
}

// Renders pov/verify.ini with a plain povray, outside our code, as a user would.
bool render_plain(const fs::path& pov_dir)
{
    std::string cmd = "cd '" + pov_dir.string() + "' && LC_ALL=C povray verify.ini > render.log 2>&1";
    return std::system(cmd.c_str()) == 0;
}

ImageDiff render_and_diff(const fs::path& out)
{
    REQUIRE(render_plain(out / "pov"));
    auto d = compare_png16((out / "pov/verify.png").string(), (out / "pov/reference.png").string());
    REQUIRE(d.ok());
    return *d;
}

}  // namespace

TEST_CASE("template slots hold numbers and fixed keywords only", "[template]")
{
    PovScope root;
    root.slots["a"] = PovValue::number(0.1);
    root.slots["n"] = PovValue::integer(-42);
    root.slots["k"] = PovValue::keyword(PovKeyword::mirror);
    root.flags["on"] = true;
    root.flags["off"] = false;
    PovScope i1, i2;
    i1.slots["v"] = PovValue::number(1.0 / 3.0);
    i2.slots["v"] = PovValue::number(1e-300);
    root.lists["items"] = {i1, i2};
    auto r = render_pov_template(
        "a={{a}} n={{n}} k={{k}}\n{{#on}}\nON\n{{/on}}\n{{^off}}OFF{{/off}}"
        "{{#off}}never{{/off}} [{{#items}}{{v}}/{{a}};{{/items}}]",
        root);
    REQUIRE(r.ok());
    CHECK(*r ==
          "a=0.10000000000000001 n=-42 k=mirror\nON\nOFF [0.33333333333333331/0.10000000000000001;1e-300/"
          "0.10000000000000001;]");
    // %.17g round-trips every double.
    for (double v : {0.1, 1.0 / 3.0, 6.02214076e23, -2.5e-310, 0.4}) {
        PovScope s;
        s.slots["v"] = PovValue::number(v);
        auto t = render_pov_template("{{v}}", s);
        REQUIRE(t.ok());
        CHECK(std::strtod(t->c_str(), nullptr) == v);
    }
    PovScope bad;
    bad.slots["v"] = PovValue::number(std::nan(""));
    CHECK_FALSE(render_pov_template("{{v}}", bad).ok());
    bad.slots["v"] = PovValue::number(HUGE_VAL);
    CHECK_FALSE(render_pov_template("{{v}}", bad).ok());
    CHECK_FALSE(render_pov_template("{{missing}}", root).ok());
    CHECK_FALSE(render_pov_template("{{#on}}unclosed", root).ok());
    CHECK_FALSE(render_pov_template("{{/on}}", root).ok());
    CHECK_FALSE(render_pov_template("{{A\"}}", root).ok());
    for (const char* t : {"verify.pov.in", "verify.ini.in", "verify_srgb.ini.in", "showcase.pov.in", "showcase.ini.in",
                          "functions.inc.in"})
        CHECK_FALSE(pov_template_source(t).empty());
}

TEST_CASE("the verify scene holds only the effects the job uses", "[template]")
{
    fs::path dir = scratch("effects");
    write_inputs(dir);
    struct Expect {
        Case c;
        std::vector<std::string> present, absent;
    };
    const Expect cases[] = {
        {{"bilinear", "none", "clamp"},
         {"PB_Mix_red", "min(max(i, 0), n - 1)"},
         {"PB_TileR", "\"lut_f2.png\"", "\"materials.png\"", "PB_Tile1", "PB_Mirror", "PB_F2"}},
        {{"nearest", "uniform", "mirror"},
         {"PB_Mirror", "\"lut_f_0.png\"", "\"lut_f_2.png\"", "\"materials.png\""},
         {"PB_Mix_red", "\"lut_f2.png\"", "\"lut_r.png\"", "\"lut_f_3.png\"", "PB_F2"}},
        {{"fractal", "nonuniform", "repeat", true},
         {"\"lut_r.png\"", "\"lut_f2.png\"", "\"offsets.png\"", "floor(i / n)", "PB_F2(su, sv)"},
         {"\"lut_f_3.png\"", "PB_Mirror"}},
    };
    for (const auto& e : cases) {
        fs::path out = dir / (e.c.interp + "_" + e.c.blend);
        auto r = bake_json(case_job(e.c), dir, out);
        REQUIRE(r.ok());
        std::string scene = read_text(out / "pov/verify.pov");
        for (const auto& s : e.present) {
            INFO(e.c.interp << "/" << e.c.blend << " needs " << s);
            CHECK(scene.find(s) != std::string::npos);
        }
        for (const auto& s : e.absent) {
            INFO(e.c.interp << "/" << e.c.blend << " must not hold " << s);
            CHECK(scene.find(s) == std::string::npos);
        }
        CHECK(scene.find("{{") == std::string::npos);
        const auto& rep = r->report["pov"];
        CHECK(rep["command"] == povray_verify_command(128, 128));
        CHECK(rep["tolerance"]["max_lsb16"] == 1);
        CHECK(fs::exists(out / "pov/reference.png"));
        CHECK(fs::exists(out / "pov/showcase.pov"));
    }
}

TEST_CASE("verify renders match LUT bakes within 1 LSB16 in every mode", "[matrix]")
{
    REQUIRE_POV_TOOLS();
    fs::path dir = scratch("matrix");
    write_inputs(dir);
    int k = 0;
    for (const char* interp : {"nearest", "bilinear", "fractal"})
        for (const char* blend : {"none", "uniform", "nonuniform"})
            for (const char* wrap : {"repeat", "clamp", "mirror"}) {
                Case c{interp, blend, wrap, (k++ % 2) == 1};
                fs::path out = dir / (std::string(interp) + "_" + blend + "_" + wrap);
                auto r = bake_json(case_job(c), dir, out);
                REQUIRE(r.ok());
                ImageDiff d = render_and_diff(out);
                std::printf("pov %-8s %-10s %-6s %-6s max %lld LSB16  rmse %.4f LSB16  >1: %lld of %lld\n", interp,
                            blend, wrap,
                            c.blend == "none" ? "-"
                            : c.by_label      ? "label"
                                              : "colour",
                            static_cast<long long>(d.max_lsb), d.rmse_lsb, static_cast<long long>(d.over),
                            static_cast<long long>(d.values));
                INFO(interp << "/" << blend << "/" << wrap << (c.by_label ? " label map" : " colour table"));
                CHECK(d.max_lsb <= 1);
            }
}

TEST_CASE("supersampling, odd sizes and other LUT layouts render within 1 LSB16", "[matrix]")
{
    REQUIRE_POV_TOOLS();
    fs::path dir = scratch("odd");
    write_inputs(dir);
    struct Variant {
        const char* name;
        json output;
        json lut;
        json period;
        json interp_extra;
    };
    const Variant variants[] = {
        {"samples 4, 100x72",
         {{"width", 100}, {"height", 72}, {"samples", 4}, {"stretch", true}},
         {{"size", 64}},
         4,
         json::object()},
        {"scale 5.5, L 8 N 256, r_min 0",
         {{"scale", 5.5}},
         {{"size", 256}},
         8,
         {{"r_min", 0.0}, {"amplitude", 0.7}, {"scale", 0.6}}},
        {"scale 3, no band limit", {{"scale", 3}, {"band_limit", false}}, {{"size", 128}}, 2, json::object()},
        // Non-square, non-power-of-two tiles over a non-square period (issue 13).
        {"period 8 x 5, tiles 96 x 50", {{"scale", 4}}, {{"size", {96, 50}}}, {8, 5}, json::object()},
        {"default period, density 3", {{"scale", 4}}, {{"density", 3}}, nullptr, json::object()},
    };
    for (const auto& v : variants) {
        json j = case_job({"fractal", "nonuniform", "repeat", false});
        j["output"] = v.output;
        j["lut"] = v.lut;
        if (v.period.is_null())
            j.erase("period");
        else
            j["period"] = v.period;
        for (auto it = v.interp_extra.begin(); it != v.interp_extra.end(); ++it)
            j["interpolation"][it.key()] = it.value();
        fs::path out = dir / std::to_string(&v - variants);
        auto r = bake_json(j, dir, out);
        INFO(v.name << ": " << (r.ok() ? std::string() : r.error().message));
        REQUIRE(r.ok());
        ImageDiff d = render_and_diff(out);
        std::printf("pov fractal nonuniform repeat (%s): max %lld LSB16  rmse %.4f LSB16\n", v.name,
                    static_cast<long long>(d.max_lsb), d.rmse_lsb);
        INFO(v.name);
        CHECK(d.max_lsb <= 1);
    }
}

// Four functions on the four labels of write_inputs' label map.
json label_materials(const std::vector<std::string>& fn, const json& extra = json::object())
{
    json mats = json::array();
    for (size_t k = 0; k < fn.size(); ++k) {
        json m = {{"function", fn[k]}, {"coef", 0.3 + 0.15 * k}, {"label", k}};
        if (k == 1)
            m["ramp"] = {{"colors", {"#302010", "#f0f0e0"}}};
        for (auto it = extra.begin(); it != extra.end(); ++it)
            m[it.key()] = it.value();
        if (extra.contains("octaves"))
            m["octaves"] = extra["octaves"].get<double>() + 0.5 * k;
        mats.push_back(m);
    }
    return mats;
}

const json& verify_of(const RunResult& r)
{
    const json& v = r.report["verify"];
    INFO(v.dump(1).substr(0, 2000));
    REQUIRE(v["status"] != "unavailable");
    return v;
}

TEST_CASE("a direct bake's scene recomputes every function and matches within 1 LSB16", "[direct]")
{
    REQUIRE_POV_TOOLS();
    fs::path dir = scratch("direct");
    write_inputs(dir);
    struct Variant {
        const char* name;
        json job;
    };
    json base = case_job({"fractal", "nonuniform", "clamp", false});
    base.erase("lut");
    base["materials"][3]["coef"] = 0.6;  // rock evaluated too
    std::vector<Variant> vs;
    vs.push_back({"fractal nonuniform clamp, water sand grass rock, f2", base});
    {
        json j = base;
        j["interpolation"]["mode"] = "bilinear";
        j["interpolation"]["wrap"] = "mirror";
        j["blend"] = {{"mode", "uniform"}};
        j["seed"] = 0;  // Perlin's own permutation
        vs.push_back({"bilinear uniform mirror, seed 0", j});
    }
    {
        // Every material but grass, by label map, with a heightfield (3-D domain), repeat.
        json j = base;
        j["labels"] = "labels.png";
        j["heightfield"] = "labels.png";
        j["height_scale"] = 40;
        j["interpolation"]["wrap"] = "repeat";
        j["materials"] = label_materials({"water", "sand", "rock", "earth"});
        vs.push_back({"water sand rock earth, heightfield, labels, repeat", j});
        j["materials"] = label_materials({"marble", "wood", "snow", "water"});
        j["output"] = {{"width", 100}, {"height", 72}, {"samples", 4}, {"stretch", true}};
        vs.push_back({"marble wood snow water, heightfield, 100x72, 4 spp", j});
    }
    {
        // The fractal kinds as patterns: fractional octaves, lacunarity 2.1, band limit.
        json j = base;
        j["labels"] = "labels.png";
        const json extra = {{"octaves", 2.5}, {"scale", 0.75}, {"H", 0.8}, {"lacunarity", 2.1}};
        j["materials"] = label_materials({"perlin", "fbm", "turbulence", "multifractal"}, extra);
        j["verify"] = {{"windows", 6}};
        vs.push_back({"perlin fbm turbulence multifractal", j});
        j["materials"] =
            label_materials({"hetero_terrain", "hybrid_multifractal", "ridged_multifractal", "fbm"}, extra);
        vs.push_back({"hetero hybrid ridged fbm", j});
        // Worley: F1, F2, F2 − F1 and fBm over the Worley basis, 2-D and then 3-D.
        j["materials"] = label_materials({"worley_f1", "worley_f2", "worley_f2_f1", "fbm"}, {{"scale", 1.5}});
        j["materials"][3]["basis"] = "worley";
        j["materials"][3]["octaves"] = 2.5;
        vs.push_back({"worley f1 f2 f2-f1, fbm on the worley basis", j});
        j["heightfield"] = "labels.png";
        j["height_scale"] = 40;
        j["materials"][0]["function"] = "grass";
        vs.push_back({"grass f2 f2-f1 worley-fbm, heightfield (3-D Worley)", j});
    }
    for (const auto& v : vs) {
        fs::path out = dir / std::to_string(&v - vs.data());
        auto r = bake_json(v.job, dir, out, true);
        INFO(v.name);
        if (!r.ok())
            FAIL(r.error().message);
        const json& rep = r->report["pov"];
        CHECK(rep["tolerance"]["max_lsb16"] == 1);
        CHECK(rep["evaluation"].get<std::string>().rfind("direct", 0) == 0);
        CHECK(!rep.contains("unsupported"));
        const json& ver = verify_of(*r);
        std::printf("pov direct (%s): %s, max %lld LSB16 rmse %.4f LSB16 over %lld values in %zu windows\n", v.name,
                    ver["status"].get<std::string>().c_str(), static_cast<long long>(ver.value("max_lsb16", -1)),
                    ver.value("rmse_lsb16", -1.0), static_cast<long long>(ver.value("values", 0)),
                    ver["windows"].size());
        CHECK(ver["status"] == "passed");
        CHECK(ver["max_lsb16"].get<int64_t>() <= 1);
        CHECK(ver["windows"].size() == rep["windows"].size());
        // Every window is in the report with its own figures.
        for (const json& w : ver["windows"])
            CHECK(w["diff"]["max_lsb16"].get<int64_t>() <= 1);
        // The time is its own stage.
        bool stage = false;
        for (const json& s : r->report["stages"])
            stage = stage || s["name"] == "verify";
        CHECK(stage);
    }
}

TEST_CASE("an engine whose octave frequency is off fails verification", "[direct]")
{
    REQUIRE_POV_TOOLS();
    fs::path dir = scratch("mutant");
    write_inputs(dir);
    json j = case_job({"fractal", "nonuniform", "clamp", false});
    j.erase("lut");
    j.erase("period");
    // Octave 1 of every directly evaluated function ×1.001 in the engine only (refine.h).
    ::setenv("PROCBAKE_TEST_MUTATE_OCTAVE_FREQ", "1.001", 1);
    auto r = bake_json(j, dir, dir / "out", true);
    ::unsetenv("PROCBAKE_TEST_MUTATE_OCTAVE_FREQ");
    REQUIRE(r.ok());
    const json& v = verify_of(*r);
    std::printf("pov direct, mutated engine: %s, max %lld LSB16\n", v["status"].get<std::string>().c_str(),
                static_cast<long long>(v.value("max_lsb16", -1)));
    CHECK(v["status"] == "failed");
    CHECK(v["max_lsb16"].get<int64_t>() > 1);
    // The same job unmutated passes.
    auto ok = bake_json(j, dir, dir / "ok", true);
    REQUIRE(ok.ok());
    CHECK(verify_of(*ok)["status"] == "passed");
}

TEST_CASE("verify renders deterministic windows, or everything when asked", "[template]")
{
    fs::path dir = scratch("windows");
    write_inputs(dir);
    json j = case_job({"bilinear", "uniform", "clamp", false});
    auto job = parse_job(j.dump(), dir.string());
    REQUIRE(job.ok());
    auto r = bake_json(j, dir, dir / "out");
    REQUIRE(r.ok());
    const json& w = r->report["pov"]["windows"];
    REQUIRE(w.size() == 4);
    CHECK(w[0]["role"] == "corner");
    CHECK(w[0]["x0"] == 0);
    CHECK(w[0]["y0"] == 0);
    CHECK(w[1]["role"] == "seam");
    CHECK(w[2]["role"] == "random");
    // The budget rule (pov.h): side = floor(sqrt(W'·H' / (4·1000))) in [8, 32], by hand:
    // 128² → sqrt(4.1) → 8 (the floor); 1280×800 → sqrt(256) = 16; 1600×1000 → sqrt(400)
    // = 20; 4096² → 64 → 32 (the cap).
    CHECK(verify_window_side(128, 128) == 8);
    CHECK(verify_window_side(1280, 800) == 16);
    CHECK(verify_window_side(1600, 1000) == 20);
    CHECK(verify_window_side(4096, 4096) == 32);
    int mosaic_x = 0;
    for (const json& x : w) {
        CHECK(x["x1"].get<int>() - x["x0"].get<int>() == 8);
        CHECK(x["y1"].get<int>() - x["y0"].get<int>() == 8);
        // Side by side in the mosaic that one run renders.
        CHECK(x["mosaic_x0"] == mosaic_x);
        mosaic_x += 8;
        CHECK(x["x0"].get<int>() >= 0);
        CHECK(x["y1"].get<int>() <= 128);
        // 1-based inclusive partial-render options.
        const std::string cmd = x["command"];
        CHECK(cmd.find("+SC" + std::to_string(x["x0"].get<int>() + 1) + " ") != std::string::npos);
        CHECK(cmd.find("+ER" + std::to_string(x["y1"].get<int>())) != std::string::npos);
    }
    CHECK(r->report["pov"]["windows_command"].get<std::string>().find(
              "+Iverify_windows.pov +Overify_windows.png +W32 +H8") != std::string::npos);
    // Deterministic: the same job gives the same windows.
    auto r2 = bake_json(j, dir, dir / "out2");
    REQUIRE(r2.ok());
    CHECK(r2->report["pov"]["windows"] == w);
    j["verify"] = {{"full", true}};
    auto rf = bake_json(j, dir, dir / "full");
    REQUIRE(rf.ok());
    REQUIRE(rf->report["pov"]["windows"].size() == 1);
    CHECK(rf->report["pov"]["windows"][0]["role"] == "full");
    CHECK(rf->report["pov"]["windows"][0]["x1"] == 128);
    j["verify"] = {{"windows", 0}};
    CHECK_FALSE(parse_job(j.dump(), dir.string()).ok());
}

TEST_CASE("the sample job's scene matches its bake, standalone and through verify", "[sample]")
{
    fs::path dir = scratch("sample");
    json j = json::parse(read_text(fs::path(PROCBAKE_SOURCE_DIR) / "scripts/sample/job.json"));
    j["outputs"] = {"refined", "luts", "pov"};
    fs::path base = fs::path(PROCBAKE_SOURCE_DIR) / "scripts/sample";
    auto r = bake_json(j, base, dir / "out", true);
    REQUIRE(r.ok());
    REQUIRE_POV_TOOLS();
    const json& v = verify_of(*r);
    std::printf("pov sample (sandboxed verify, %zu windows): %s, max %lld LSB16 rmse %.4f LSB16\n", v["windows"].size(),
                v["status"].get<std::string>().c_str(), static_cast<long long>(v.value("max_lsb16", int64_t(-1))),
                v.value("rmse_lsb16", -1.0));
    CHECK(v["status"] == "passed");
    CHECK(v["max_lsb16"].get<int64_t>() <= 1);
    // A copy of pov/ elsewhere renders on its own: `cd pov && povray verify.ini`.
    fs::path copy = dir / "copy";
    fs::copy(dir / "out/pov", copy, fs::copy_options::recursive);
    fs::remove(copy / "verify.png");
    REQUIRE(render_plain(copy));
    auto d = compare_png16((copy / "verify.png").string(), (copy / "reference.png").string());
    REQUIRE(d.ok());
    CHECK(d->max_lsb <= 1);  // the whole image; the sandboxed verify rendered windows
    // verify_srgb.ini writes the same render sRGB-encoded: it matches refined.png.
    std::string cmd = "cd '" + copy.string() + "' && LC_ALL=C povray verify_srgb.ini > render_srgb.log 2>&1";
    REQUIRE(std::system(cmd.c_str()) == 0);
    auto ds = compare_png16((copy / "verify_srgb.png").string(), (dir / "out/refined.png").string());
    REQUIRE(ds.ok());
    std::printf("pov sample: verify_srgb.png vs refined.png max %lld LSB16 rmse %.4f LSB16\n",
                static_cast<long long>(ds->max_lsb), ds->rmse_lsb);
    CHECK(ds->max_lsb <= 1);
    // reference.png is the bake: refined.exr (half) agrees to half precision.
    auto ref = read_image((dir / "out/pov/reference.png").string(), "ref", Decode::data);
    auto exr = read_image((dir / "out/refined.exr").string(), "exr", Decode::data);
    REQUIRE((ref.ok() && exr.ok()));
    auto dh = compare_images(*ref, *exr, 1, 3);
    REQUIRE(dh.ok());
    CHECK(dh->max_lsb <= 40);  // half has 11 significant bits
}
