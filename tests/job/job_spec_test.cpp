// The job file: schema, JSON ⇄ Job mapping (server/job/job_spec.*); its error messages are
// in job_spec_errors_test.cpp.
#include <catch2/catch.hpp>

#include <cmath>
#include <functional>
#include <set>
#include <string>

#include <nlohmann/json.hpp>

#include "engine/color.h"
#include "engine/job.h"
#include "job/job_spec.h"
#include "job/schema_validate.h"
#include "job_text.h"

using namespace procbake;
using namespace procbake::test;
using nlohmann::json;

namespace {

Rgb linear_of_hex(int r, int g, int b)
{
    return {srgb_to_linear(r / 255.0), srgb_to_linear(g / 255.0), srgb_to_linear(b / 255.0)};
}

void require_params_equal(const FractalParams& a, const FractalParams& b)
{
    CHECK(a.octaves == b.octaves);
    CHECK(a.H == b.H);
    CHECK(a.lacunarity == b.lacunarity);
    CHECK(a.offset == b.offset);
    CHECK(a.gain == b.gain);
    CHECK(a.scale == b.scale);
    CHECK(a.basis == b.basis);
}

}  // namespace

TEST_CASE("the issue's example job lands in every field of Job", "[job_spec]")
{
    auto parsed = parse_job(kIssueExample, "");
    REQUIRE(parsed.ok());
    const Job& job = *parsed;

    CHECK(job.texture == "sample/texture.png");
    CHECK(job.heightfield.empty());
    CHECK(job.labels.empty());
    CHECK(job.colorspace == "srgb");

    CHECK(job.output.scale == 8.0);
    CHECK(job.output.width == 0);
    CHECK(job.output.height == 0);
    CHECK(job.output.samples == 1);
    CHECK(job.output.band_limit);

    CHECK(job.interpolation.mode == InterpMode::fractal);
    CHECK(job.interpolation.wrap == WrapMode::clamp);
    CHECK(job.interpolation.r_min == 0.1);
    CHECK(job.interpolation.amplitude == 1.0);
    CHECK(job.interpolation.octaves == 3.0);
    CHECK(job.interpolation.H == 0.9);
    CHECK(job.interpolation.lacunarity == 2.1);
    CHECK(job.interpolation.scale == 1.0);

    REQUIRE(job.materials.size() == 2);
    const MaterialSpec& water = job.materials[0];
    CHECK(water.function.kind == FunctionKind::water);
    require_params_equal(water.function.params, default_params(FunctionKind::water));
    CHECK(water.coef == 0.4);
    REQUIRE(water.match.has_value());
    const Rgb w = linear_of_hex(0x30, 0x50, 0xa0);
    CHECK((*water.match)[0] == w[0]);
    CHECK((*water.match)[1] == w[1]);
    CHECK((*water.match)[2] == w[2]);
    CHECK_FALSE(water.label.has_value());
    CHECK(water.ramp.tinted);
    CHECK(water.ramp.lo == 0.4);
    CHECK(water.ramp.hi == 1.6);

    const MaterialSpec& sand = job.materials[1];
    CHECK(sand.function.kind == FunctionKind::sand);
    require_params_equal(sand.function.params, default_params(FunctionKind::sand));
    CHECK(sand.coef == 0.5);
    REQUIRE(sand.match.has_value());
    CHECK((*sand.match)[0] == srgb_to_linear(0xc0 / 255.0));
    CHECK((*sand.match)[1] == srgb_to_linear(0xa8 / 255.0));
    CHECK((*sand.match)[2] == srgb_to_linear(0x70 / 255.0));
    CHECK(selection_of(job) == Selection::color_table);

    CHECK(job.blend.mode == BlendMode::nonuniform);
    CHECK(job.blend.f2.kind == FunctionKind::fbm);
    CHECK(job.blend.f2.params.octaves == 2.0);
    CHECK(job.blend.f2.params.H == 1.0);
    CHECK(job.blend.f2.params.scale == 0.25);
    CHECK(job.blend.f2.params.lacunarity == 2.0);

    REQUIRE(job.lut.has_value());
    CHECK(job.lut->size_x == 256);
    CHECK(job.lut->size_y == 256);
    CHECK(job.period.mode == PeriodMode::given);
    CHECK(job.period.x == 4.0);
    CHECK(job.period.y == 6.0);

    CHECK(job.outputs.refined);
    CHECK(job.outputs.luts);
    CHECK(job.outputs.normal);
    CHECK(job.outputs.height);
    CHECK_FALSE(job.outputs.pov);

    CHECK(job.seed == 7);
    CHECK(job.height_scale == 8.0);
    CHECK(job.normal_strength == 1.0);
}

TEST_CASE("a minimal job gets every default", "[job_spec]")
{
    auto parsed = parse_job(R"({"texture": "t.png"})", "");
    REQUIRE(parsed.ok());
    const Job& job = *parsed;
    const Job defaults;
    CHECK(job.texture == "t.png");
    CHECK(job.heightfield.empty());
    CHECK(job.colorspace == "auto");
    CHECK(job.output.scale == 4.0);
    CHECK(job.output.width == 0);
    CHECK(job.output.samples == 1);
    CHECK(job.output.band_limit);
    CHECK(job.interpolation.mode == InterpMode::bilinear);
    CHECK(job.interpolation.wrap == WrapMode::clamp);
    CHECK(job.interpolation.r_min == defaults.interpolation.r_min);
    CHECK(job.interpolation.octaves == defaults.interpolation.octaves);
    CHECK(job.materials.empty());
    CHECK(selection_of(job) == Selection::single);
    CHECK(job.blend.mode == BlendMode::uniform);
    CHECK(job.blend.f2.kind == FunctionKind::fbm);
    require_params_equal(job.blend.f2.params, defaults.blend.f2.params);
    CHECK_FALSE(job.lut.has_value());
    CHECK(job.outputs.refined);
    CHECK_FALSE(job.outputs.luts);
    CHECK_FALSE(job.outputs.normal);
    CHECK_FALSE(job.outputs.height);
    CHECK_FALSE(job.outputs.pov);
    CHECK(job.seed == 0);
    CHECK(job.height_scale == 8.0);
    CHECK(job.normal_strength == 1.0);
}

TEST_CASE("material keys override the function's defaults; ramps map to Ramp", "[job_spec]")
{
    auto parsed = parse_job(with(R"("materials": [
        {"function": "rock", "octaves": 6.5, "gain": 3, "basis": "worley",
         "ramp": {"colors": ["#000000", "#ff8000"]}}])"),
                            "");
    REQUIRE(parsed.ok());
    const MaterialSpec& m = parsed->materials.at(0);
    FractalParams want = default_params(FunctionKind::rock);
    want.octaves = 6.5;
    want.gain = 3;
    want.basis = Basis::worley;
    require_params_equal(m.function.params, want);
    CHECK(m.coef == 0.8);
    CHECK_FALSE(m.match.has_value());
    CHECK_FALSE(m.label.has_value());
    CHECK_FALSE(m.ramp.tinted);
    CHECK(m.ramp.c0 == Rgb{0, 0, 0});
    CHECK(m.ramp.c1[0] == 1.0);
    CHECK(m.ramp.c1[1] == srgb_to_linear(128 / 255.0));
    CHECK(m.ramp.c1[2] == 0.0);
    CHECK(selection_of(*parsed) == Selection::single);

    auto tinted = parse_job(with(R"("materials": [{"function": "snow", "ramp": {"lo": 0.2, "hi": 2}}])"), "");
    REQUIRE(tinted.ok());
    CHECK(tinted->materials[0].ramp.tinted);
    CHECK(tinted->materials[0].ramp.lo == 0.2);
    CHECK(tinted->materials[0].ramp.hi == 2.0);

    // f2 with another function starts from that function's defaults.
    auto f2 = parse_job(with(R"("blend": {"mode": "nonuniform", "f2": {"function": "worley_f1", "scale": 3}})"), "");
    REQUIRE(f2.ok());
    FractalParams want_f2 = default_params(FunctionKind::worley_f1);
    want_f2.scale = 3;
    CHECK(f2->blend.f2.kind == FunctionKind::worley_f1);
    require_params_equal(f2->blend.f2.params, want_f2);
}

TEST_CASE("label selection, width/height output and every enum value parse", "[job_spec]")
{
    auto parsed = parse_job(with(R"("labels": "labels.png", "colorspace": "data",
        "output": {"width": 640, "height": 480, "samples": 16, "band_limit": false},
        "interpolation": {"mode": "nearest", "wrap": "mirror", "amplitude": 0},
        "materials": [{"function": "grass", "label": 3}, {"function": "wood", "label": 0}],
        "blend": {"mode": "uniform"},
        "outputs": ["pov", "height"], "seed": 9007199254740991, "height_scale": 0.5,
        "normal_strength": 0)"),
                            "");
    REQUIRE(parsed.ok());
    const Job& job = *parsed;
    CHECK(job.labels == "labels.png");
    CHECK(job.colorspace == "data");
    CHECK(job.output.width == 640);
    CHECK(job.output.height == 480);
    CHECK(job.output.scale == 0.0);
    CHECK(job.output.samples == 16);
    CHECK_FALSE(job.output.band_limit);
    CHECK(job.interpolation.mode == InterpMode::nearest);
    CHECK(job.interpolation.wrap == WrapMode::mirror);
    CHECK(job.interpolation.amplitude == 0.0);
    CHECK(job.materials[0].label == 3);
    CHECK(job.materials[1].label == 0);
    CHECK(selection_of(job) == Selection::label_map);
    CHECK(job.blend.mode == BlendMode::uniform);
    CHECK_FALSE(job.outputs.refined);
    CHECK(job.outputs.pov);
    CHECK(job.outputs.height);
    CHECK(job.seed == 9007199254740991ull);
    CHECK(job.height_scale == 0.5);
    CHECK(job.normal_strength == 0.0);
}

TEST_CASE("integer fields accept 2.0 and refuse 1.5", "[job_spec]")
{
    auto parsed =
        parse_job(with(R"("output": {"width": 64.0, "height": 32}, "seed": 2.0, "lut": {"size": 512.0})"), "");
    REQUIRE(parsed.ok());
    CHECK(parsed->output.width == 64);
    CHECK(parsed->seed == 2);
    CHECK(parsed->lut->size_x == 512);

    CHECK(error_of(with(R"("output": {"width": 1.5, "height": 32})")) == "output.width 1.5: must be an integer");
    CHECK(error_of(with(R"("seed": 1.5)")) == "seed 1.5: must be an integer");
    CHECK(error_of(with(R"("materials": [{"function": "sand", "label": 2.5}], "labels": "l.png")")) ==
          "materials[0].label 2.5: must be an integer");
    CHECK(error_of(with(R"("output": {"samples": 4.5})")) == "output.samples 4.5: must be an integer");
}

TEST_CASE("check_output_size computes W' = max(1, round(W*scale))", "[job_spec]")
{
    Job job;
    ParseLimits exact;
    // The limit is met exactly at W'·H' and missed one pixel below, which pins W' and H'.
    const auto size_is = [&](int tw, int th, int64_t w, int64_t h) {
        exact.max_output_pixels = w * h;
        CHECK(check_output_size(job, tw, th, exact).ok());
        exact.max_output_pixels = w * h - 1;
        CHECK_FALSE(check_output_size(job, tw, th, exact).ok());
    };
    job.output.scale = 4;
    size_is(100, 50, 400, 200);
    job.output.scale = 0.001;
    size_is(100, 50, 1, 1);
    job.output.scale = 2.5;
    size_is(3, 1, 8, 3);  // 7.5 rounds away from zero
    CHECK(check_output_size(job, 3, 1).ok());
    exact.max_output_pixels = 0;
    CHECK(check_output_size(job, 3, 1, exact).error().message ==
          "output 8x3 (texture 3x1 at scale 2.5): 24 pixels exceed the limit of 0");

    job.output.scale = 256;
    Status s = check_output_size(job, 1024, 1024);
    REQUIRE_FALSE(s.ok());
    CHECK(s.error().kind == ErrorKind::too_large);
    CHECK(s.error().field == "output");
    CHECK(s.error().message ==
          "output 262144x262144 (texture 1024x1024 at scale 256): each side must be at most 65536 pixels");

    job.output.scale = 64;
    s = check_output_size(job, 600, 600);
    REQUIRE_FALSE(s.ok());
    CHECK(s.error().message ==
          "output 38400x38400 (texture 600x600 at scale 64): 1474560000 pixels exceed the limit of 1073741824");
    CHECK(check_output_size(job, 500, 500).ok());

    job.output.width = 100;
    job.output.height = 100;
    CHECK(check_output_size(job, 100000, 100000).ok());  // explicit size ignores the texture
    ParseLimits tiny;
    tiny.max_output_pixels = 9999;
    CHECK(check_output_size(job, 1, 1, tiny).error().message ==
          "output 100x100: 10000 pixels exceed the limit of 9999");
}

TEST_CASE("paths resolve against the job file's folder", "[job_spec]")
{
    const std::string text = R"({"texture": "sample/t.png", "heightfield": "/abs/h.png", "labels": "../l.png",
                                 "materials": [{"function": "sand", "label": 1}]})";
    auto in_dir = parse_job(text, "/data/jobs");
    REQUIRE(in_dir.ok());
    CHECK(in_dir->texture == "/data/jobs/sample/t.png");
    CHECK(in_dir->heightfield == "/abs/h.png");
    CHECK(in_dir->labels == "/data/l.png");
    auto trailing = parse_job(text, "/data/jobs/");
    REQUIRE(trailing.ok());
    CHECK(trailing->texture == "/data/jobs/sample/t.png");
    auto relative = parse_job(text, "jobs");
    REQUIRE(relative.ok());
    CHECK(relative->texture == "jobs/sample/t.png");
    auto unchanged = parse_job(text, "");
    REQUIRE(unchanged.ok());
    CHECK(unchanged->texture == "sample/t.png");
    CHECK(unchanged->labels == "../l.png");

    // job_to_json keeps only file names: a report never shows the server's folders.
    const json j = job_to_json(*in_dir);
    CHECK(j["texture"] == "t.png");
    CHECK(j["heightfield"] == "h.png");
    CHECK(j["labels"] == "l.png");
}

TEST_CASE("job_to_json is the job as understood and round-trips", "[job_spec]")
{
    const std::vector<std::string> jobs = {
        kIssueExample,
        R"({"texture": "t.png"})",
        with(R"("labels": "l.png", "output": {"width": 7, "height": 9, "samples": 4},
                "materials": [{"function": "marble", "label": 7, "ramp": {"colors": ["#102030", "#fedcba"]}},
                              {"function": "ridged_multifractal", "label": 8, "gain": 0.5, "coef": 0}],
                "blend": {"mode": "nonuniform", "f2": {"function": "worley_f2_f1", "basis": "worley"}},
                "outputs": ["pov"], "seed": 123456789012345)"),
    };
    for (const std::string& text : jobs) {
        auto first = parse_job(text, "/some/dir");
        REQUIRE(first.ok());
        const json j1 = job_to_json(*first);
        INFO(j1.dump(2));
        // The emitted document is itself a valid job...
        CHECK(validate_job_value(j1).empty());
        auto second = parse_job(j1.dump(), "");
        REQUIRE(second.ok());
        // ...that reads back to the same job.
        CHECK(job_to_json(*second) == j1);
    }

    auto parsed = parse_job(kIssueExample, "");
    REQUIRE(parsed.ok());
    const json j = job_to_json(*parsed);
    CHECK(j["materials"][0]["match"] == "#3050a0");
    CHECK(j["materials"][1]["match"] == "#c0a870");
    CHECK(j["materials"][0]["octaves"] == default_params(FunctionKind::water).octaves);
    CHECK(j["output"] == json{{"scale", 8.0}, {"samples", 1}, {"band_limit", true}});
    CHECK(j["outputs"] == json{"refined", "luts", "normal", "height"});
    CHECK(j["lut"] == json{{"size", {256, 256}}});
    CHECK(j["period"] == json{4.0, 6.0});
    CHECK(j["interpolation"]["wrap"] == "clamp");
    CHECK(j["blend"]["f2"]["lacunarity"] == 2.0);
    CHECK(j["seed"] == 7);
    CHECK_FALSE(job_to_json(Job{}).contains("lut"));
    CHECK(job_to_json(Job{})["output"]["scale"] == 4.0);  // the engine reads scale 0 as 4
}

TEST_CASE("the schema is valid JSON and documents every property", "[job_spec][schema]")
{
    const std::string text = job_schema_text();
    REQUIRE_NOTHROW(json::parse(text));
    const json schema = json::parse(text);
    CHECK(schema["$schema"] == "https://json-schema.org/draft/2020-12/schema");
    REQUIRE(SchemaValidator::compile(text).ok());

    // Every property, at any depth, carries a description; every object is closed.
    int properties = 0;
    std::function<void(const json&, const std::string&)> walk = [&](const json& node, const std::string& where) {
        REQUIRE(node.is_object());
        if (node.contains("type") && node["type"] == "object") {
            INFO(where);
            CHECK(node.value("additionalProperties", true) == false);
        }
        if (node.contains("properties"))
            for (auto it = node["properties"].begin(); it != node["properties"].end(); ++it) {
                ++properties;
                INFO(where + "/" + it.key());
                CHECK(it->contains("description"));
                CHECK_FALSE(it->value("description", "").empty());
                walk(*it, where + "/" + it.key());
            }
        if (node.contains("items"))
            walk(node["items"], where + "/items");
        if (node.contains("$defs"))
            for (auto it = node["$defs"].begin(); it != node["$defs"].end(); ++it)
                walk(*it, where + "/$defs/" + it.key());
    };
    walk(schema, "#");
    CHECK(properties > 50);

    // The function names are exactly the engine's.
    const json& names = schema["$defs"]["function"]["enum"];
    CHECK(names.size() == static_cast<std::size_t>(kFunctionKindCount));
    std::string joined;
    for (const json& n : names) {
        FunctionKind k{};
        INFO(n);
        CHECK(parse_function_kind(n.get<std::string>(), &k));
        joined += (joined.empty() ? "" : ", ") + n.get<std::string>();
    }
    CHECK(joined == function_kind_names());
}

TEST_CASE("the schema's defaults are the ones the parser fills in", "[job_spec][schema]")
{
    const json schema = json::parse(job_schema_text());
    auto minimal = parse_job(with(R"("lut": {}, "blend": {"f2": {}})"), "");
    REQUIRE(minimal.ok());
    const json filled = job_to_json(*minimal);
    // Walk the schema's objects alongside the filled document (materials' defaults
    // depend on their function and are checked against default_params above).
    int compared = 0;
    std::function<void(const json&, const json&, const std::string&)> walk = [&](const json& node, const json& doc,
                                                                                 const std::string& where) {
        if (!node.contains("properties"))
            return;
        for (auto it = node["properties"].begin(); it != node["properties"].end(); ++it) {
            if (it.key() == "materials")
                continue;
            if (!doc.contains(it.key()))
                continue;
            const json& value = doc[it.key()];
            if (it->contains("default") && !value.is_object()) {
                INFO(where + "/" + it.key());
                CHECK((*it)["default"] == value);
                ++compared;
            }
            if (value.is_object())
                walk(*it, value, where + "/" + it.key());
        }
    };
    walk(schema, filled, "#");
    CHECK(compared >= 25);
    CHECK(schema["properties"]["output"]["default"] == json{{"scale", 4}});
    CHECK(schema["properties"]["materials"]["items"]["properties"]["coef"]["default"] == MaterialSpec{}.coef);
    CHECK(schema["properties"]["materials"]["items"]["properties"]["ramp"]["properties"]["lo"]["default"] == Ramp{}.lo);
    CHECK(schema["properties"]["materials"]["items"]["properties"]["ramp"]["properties"]["hi"]["default"] == Ramp{}.hi);
}

TEST_CASE("the validator refuses schemas it cannot honour", "[job_spec][schema]")
{
    CHECK_FALSE(SchemaValidator::compile(R"({"oneOf": []})").ok());
    CHECK_FALSE(SchemaValidator::compile(R"({"properties": {"a": {"$ref": "#/$defs/missing"}}})").ok());
    CHECK_FALSE(SchemaValidator::compile(R"({"pattern": "("})").ok());
    CHECK_FALSE(SchemaValidator::compile(R"({"additionalProperties": {"type": "string"}})").ok());
    CHECK_FALSE(SchemaValidator::compile("{").ok());
    auto small = SchemaValidator::compile(R"({"type": ["string", "null"], "const": "x"})");
    REQUIRE(small.ok());
    CHECK(small->validate(json("x")).empty());
    CHECK(small->validate(json(nullptr)).size() == 1);  // right type, wrong const
    CHECK(small->validate(json(3)).at(0).message == "job 3: must be a string or null");
}

TEST_CASE("output.formats: explicit sets, the auto rule at 4096², bad values named", "[job_spec]")
{
    auto f = [](const std::string& formats) {
        auto job = parse_job(with(R"("output": {"width": 64, "height": 64, "formats": )" + formats + "}"), "");
        REQUIRE(job);
        return job->output.formats;
    };
    CHECK(f(R"(["exr"])") == kFormatExr);
    CHECK(f(R"(["png"])") == kFormatPng);
    CHECK(f(R"(["png", "exr"])") == (kFormatExr | kFormatPng));
    auto plain = parse_job(with(""), "");
    REQUIRE(plain);
    CHECK(plain->output.formats == 0u);
    // Auto: both up to 4096 x 4096 pixels, EXR alone beyond; explicit sets always win.
    OutputSpec o;
    CHECK(resolved_formats(o, 4096, 4096) == (kFormatExr | kFormatPng));
    CHECK(resolved_formats(o, 4097, 4096) == kFormatExr);
    CHECK(resolved_formats(o, 1, 16777216) == (kFormatExr | kFormatPng));
    CHECK(resolved_formats(o, 32768, 32768) == kFormatExr);
    o.formats = kFormatExr | kFormatPng;
    CHECK(resolved_formats(o, 32768, 32768) == (kFormatExr | kFormatPng));
    // Round trip: given formats come back, auto stays absent.
    auto job = parse_job(with(R"("output": {"width": 8, "height": 8, "formats": ["png"]})"), "");
    REQUIRE(job);
    CHECK(job_to_json(*job)["output"]["formats"] == json::array({"png"}));
    CHECK_FALSE(job_to_json(*plain)["output"].contains("formats"));
    // Errors name the field, the value and what is allowed.
    std::string e = error_of(with(R"("output": {"scale": 2, "formats": ["tiff"]})"));
    CHECK(e.find("output.formats[0]") != std::string::npos);
    CHECK(e.find("tiff") != std::string::npos);
    CHECK(e.find("exr") != std::string::npos);
    CHECK(error_of(with(R"("output": {"scale": 2, "formats": []})")).find("output.formats") != std::string::npos);
    CHECK(error_of(with(R"("output": {"scale": 2, "formats": ["exr", "exr"]})")).find("output.formats") !=
          std::string::npos);
}

TEST_CASE("precision: exact by default, fast when asked, anything else named", "[job_spec]")
{
    auto plain = parse_job(with(""), "");
    REQUIRE(plain);
    CHECK(plain->precision == NoisePrecision::exact);
    auto fast = parse_job(with(R"("precision": "fast")"), "");
    REQUIRE(fast);
    CHECK(fast->precision == NoisePrecision::fast);
    CHECK(job_to_json(*fast)["precision"] == "fast");
    CHECK(job_to_json(*plain)["precision"] == "exact");
    std::string e = error_of(with(R"("precision": "float")"));
    CHECK(e.find("precision") != std::string::npos);
    CHECK(e.find("float") != std::string::npos);
    CHECK(e.find("exact") != std::string::npos);
}

TEST_CASE("period: a number, [Px, Py] or \"none\"; lut.period is refused naming its replacement", "[job_spec][period]")
{
    auto def = parse_job(with(""), "");
    REQUIRE(def);
    CHECK(def->period.mode == PeriodMode::automatic);
    auto one = parse_job(with(R"("period": 48)"), "");
    REQUIRE(one);
    CHECK(one->period.mode == PeriodMode::given);
    CHECK(one->period.x == 48);
    CHECK(one->period.y == 48);
    auto two = parse_job(with(R"("period": [96, 40.5])"), "");
    REQUIRE(two);
    CHECK(two->period.x == 96);
    CHECK(two->period.y == 40.5);
    auto none = parse_job(with(R"("period": "none")"), "");
    REQUIRE(none);
    CHECK(none->period.mode == PeriodMode::none);
    CHECK(error_of(with(R"("period": "never")")).find("period \"never\"") == 0);

    // No silent reinterpretation of an old job's LUT period.
    const std::string old = error_of(with(R"("lut": {"size": 256, "period": 4})"));
    CHECK(old.find("lut.period 4: removed") == 0);
    CHECK(old.find("top-level \"period\"") != std::string::npos);
    // A LUT needs a period, and a 2-D domain.
    const std::string aperiodic = error_of(with(R"("period": "none", "lut": {})"));
    CHECK(aperiodic.find("lut") == 0);
    CHECK(aperiodic.find("aperiodic") != std::string::npos);
    const std::string height = error_of(with(R"("heightfield": "h.png", "lut": {})"));
    CHECK(height.find("lut: not possible with heightfield") == 0);
    CHECK(height.find("drop lut (direct evaluation) or heightfield") != std::string::npos);
    // The period survives a round trip through job_to_json.
    for (const char* m : {R"("period": [96, 40.5])", R"("period": "none")", ""}) {
        auto j = parse_job(with(m), "");
        REQUIRE(j);
        auto back = parse_job_value(job_to_json(*j), "");
        REQUIRE(back);
        CHECK(back->period.mode == j->period.mode);
        CHECK(back->period.x == j->period.x);
        CHECK(back->period.y == j->period.y);
    }
}
