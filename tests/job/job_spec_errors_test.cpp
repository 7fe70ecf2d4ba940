// The job file's error messages: strict reading, schema keywords, cross-field rules and
// limits, each naming the field, the value and what is allowed (server/job/job_spec.*,
// job_rules.*, schema_validate.*, strict_json.*, messages.*).
#include <catch2/catch.hpp>

#include <cmath>
#include <limits>
#include <set>
#include <string>

#include <nlohmann/json.hpp>

#include "engine/job.h"
#include "job/job_spec.h"
#include "job/schema_validate.h"
#include "job_text.h"

using namespace procbake;
using namespace procbake::test;
using nlohmann::json;

TEST_CASE("malformed JSON names the byte", "[job_spec][errors]")
{
    const std::string msg = error_of(R"({"texture": "t.png",})");
    CHECK_THAT(msg, Catch::StartsWith("job: malformed JSON at byte 21"));
    CHECK_THAT(msg, Catch::Contains("line 1, column 21"));
    CHECK_THAT(error_of(""), Catch::StartsWith("job: malformed JSON at byte"));
    CHECK_THAT(error_of(R"({"texture": "t.png"} trailing)"), Catch::StartsWith("job: malformed JSON"));
    CHECK_THAT(error_of("{\"texture\": \"t.png\" // comment\n}"), Catch::StartsWith("job: malformed JSON"));
    auto job = parse_job("[", "");
    REQUIRE_FALSE(job.ok());
    CHECK(job.error().kind == ErrorKind::invalid_input);
}

TEST_CASE("duplicate keys and deep nesting are refused while reading", "[job_spec][errors]")
{
    CHECK(error_of(R"({"texture": "a.png", "output": {"scale": 2, "scale": 3}})") == "output.scale: duplicate key");
    CHECK(error_of(R"({"texture": "a.png", "texture": "b.png"})") == "texture: duplicate key");
    const std::string deep = with(R"("x": )" + std::string(100, '[') + std::string(100, ']'));
    CHECK_THAT(error_of(deep), Catch::Contains("nesting deeper than 64 levels"));
}

TEST_CASE("unknown keys name the allowed keys", "[job_spec][errors]")
{
    CHECK(error_of(with(R"("output": {"scale": 2, "foo": 1})")) ==
          "output.foo: unknown key; allowed keys: scale, width, height, samples, band_limit, formats, stretch");
    CHECK_THAT(
        error_of(with(R"("colour": "srgb")")),
        Catch::StartsWith(
            "colour: unknown key; allowed keys: texture, heightfield, labels, colorspace, "
            "output, interpolation, materials, blend, period, lut, outputs, verify, precision, seed, height_scale, "
            "normal_strength"));
    CHECK_THAT(error_of(with(R"("materials": [{"function": "sand", "colour": 1}])")),
               Catch::StartsWith("materials[0].colour: unknown key; allowed keys: function, coef, match, label"));
    CHECK_THAT(error_of(with(R"("blend": {"f2": {"function": "fbm", "seed": 1}})")),
               Catch::StartsWith("blend.f2.seed: unknown key; allowed keys: function, octaves"));
}

TEST_CASE("missing and wrongly typed values", "[job_spec][errors]")
{
    CHECK(error_of("{}") == "texture: required key is missing");
    CHECK(error_of("[]") == "job []: must be an object");
    CHECK(error_of(with(R"("materials": [{"coef": 0.3}])")) == "materials[0].function: required key is missing");
    CHECK(error_of(with(R"("lut": {"size": "big"})")) == R"(lut.size "big": must be an integer or an array)");
    CHECK(error_of(R"({"texture": 5})") == "texture 5: must be a string");
    CHECK(error_of(R"({"texture": null})") == "texture null: must be a string");
    CHECK(error_of(with(R"("interpolation": {"r_min": "0.1"})")) == R"(interpolation.r_min "0.1": must be a number)");
    CHECK(error_of(with(R"("output": [4])")) == "output [4]: must be an object");
    CHECK(error_of(with(R"("output": {"band_limit": 1})")) == "output.band_limit 1: must be a boolean");
    CHECK(error_of(with(R"("materials": {"function": "sand"})")) ==
          R"(materials {"function": "sand"}: must be an array)");
    CHECK(error_of(R"({"texture": ""})") == R"(texture "": must not be empty)");
}

TEST_CASE("non-finite numbers are refused, written as the user wrote them", "[job_spec][errors]")
{
    CHECK(error_of(with(R"("period": 1e999)")) == "period 1e999: must be a finite number");
    CHECK(error_of(with(R"("materials": [{"function": "sand"}, {"function": "rock", "coef": -1E400}])")) ==
          "materials[1].coef -1E400: must be a finite number");
    CHECK(error_of(with(R"("outputs": ["refined", 1e999])")) == "outputs[1] 1e999: must be a finite number");

    // A document built in code can hold inf/NaN directly.
    json doc = json::parse(with(""));
    doc["seed"] = std::numeric_limits<double>::infinity();
    auto job = parse_job_value(doc, "");
    REQUIRE_FALSE(job.ok());
    CHECK(job.error().message == "seed inf: must be a finite number");
    doc["seed"] = std::nan("");
    CHECK_THAT(parse_job_value(doc, "").error().message, Catch::EndsWith(": must be a finite number"));
}

TEST_CASE("out-of-range values name the range", "[job_spec][errors]")
{
    CHECK(error_of(with(R"("materials": [{"function": "sand", "coef": 0.5}, {"function": "rock", "coef": 1.5}])")) ==
          "materials[1].coef 1.5: must be in [0, 1]");
    CHECK(error_of(with(R"("interpolation": {"r_min": -0.1})")) == "interpolation.r_min -0.1: must be in [0, 1]");
    CHECK(error_of(with(R"("output": {"scale": 0})")) == "output.scale 0: must be in (0, 256]");
    CHECK(error_of(with(R"("output": {"scale": 256.5})")) == "output.scale 256.5: must be in (0, 256]");
    CHECK(error_of(with(R"("interpolation": {"lacunarity": 1})")) == "interpolation.lacunarity 1: must be in (1, 16]");
    CHECK(error_of(with(R"("interpolation": {"octaves": 17})")) == "interpolation.octaves 17: must be in [0, 16]");
    CHECK(error_of(with(R"("seed": -1)")) == "seed -1: must be in [0, 9007199254740991]");
    CHECK(error_of(with(R"("seed": 9007199254740992)")) == "seed 9007199254740992: must be in [0, 9007199254740991]");
    CHECK(error_of(with(R"("height_scale": 0)")) == "height_scale 0: must be in (0, 1000000]");
    CHECK(error_of(with(R"("output": {"width": 0, "height": 10})")) == "output.width 0: must be in [1, 65536]");
    CHECK(error_of(with(R"("lut": {"size": 0})")) == "lut.size 0: must be in [1, 8192]");
    CHECK(error_of(with(R"("lut": {"size": [64, 9000]})")) == "lut.size[1] 9000: must be in [1, 8192]");
    CHECK(error_of(with(R"("lut": {"density": 0})")) == "lut.density 0: must be in (0, 1024]");
    CHECK(error_of(with(R"("period": 0.5)")) == "period 0.5: must be in [1, 1048576]");
    CHECK(error_of(with(R"("period": [64, 0])")) == "period[1] 0: must be in [1, 1048576]");
    CHECK(error_of(with(R"("period": [64])")).find("period") == 0);
    CHECK(error_of(with(R"("materials": [{"function": "rock", "offset": -11}])")) ==
          "materials[0].offset -11: must be in [-10, 10]");
}

TEST_CASE("bad enum values list the allowed names", "[job_spec][errors]")
{
    CHECK(error_of(with(R"("interpolation": {"mode": "cubic"})")) ==
          R"(interpolation.mode "cubic": must be one of nearest, bilinear, fractal)");
    CHECK(error_of(with(R"("colorspace": "rec2020")")) ==
          R"(colorspace "rec2020": must be one of auto, srgb, linear, data)");
    CHECK(error_of(with(R"("output": {"samples": 2})")) == "output.samples 2: must be one of 1, 4, 16");
    CHECK(error_of(with(R"("materials": [{"function": "lava"}])")) ==
          R"(materials[0].function "lava": must be one of )" + function_kind_names());
    CHECK(error_of(with(R"("outputs": ["refined", "gif"])")) ==
          R"(outputs[1] "gif": must be one of refined, luts, normal, height, pov)");
    CHECK(error_of(with(R"("outputs": ["refined", "normal", "refined"])")) ==
          R"(outputs[2] "refined": duplicate of outputs[0])");
    CHECK(error_of(with(R"("outputs": [])")) == "outputs: must have at least 1 item (has 0)");
}

TEST_CASE("bad hex colours are refused", "[job_spec][errors]")
{
    const std::string want = R"(: must match ^#[0-9a-fA-F]{6}$, e.g. "#3050a0")";
    CHECK(error_of(with(R"("materials": [{"function": "sand", "match": "#3050a"}])")) ==
          R"(materials[0].match "#3050a")" + want);
    CHECK(error_of(with(R"("materials": [{"function": "sand", "match": "3050a0"}])")) ==
          R"(materials[0].match "3050a0")" + want);
    CHECK(error_of(with(R"("materials": [{"function": "sand", "match": "#3050g0"}])")) ==
          R"(materials[0].match "#3050g0")" + want);
    CHECK(error_of(with(R"("materials": [{"function": "sand", "match": "#3050a0 "}])")) ==
          R"(materials[0].match "#3050a0 ")" + want);
    CHECK(error_of(with(R"("materials": [{"function": "sand", "ramp": {"colors": ["#000000", "red"]}}])")) ==
          R"(materials[0].ramp.colors[1] "red")" + want);
    CHECK(error_of(with(R"("materials": [{"function": "sand", "ramp": {"colors": ["#000000"]}}])")) ==
          "materials[0].ramp.colors: must have exactly 2 items (has 1)");
    CHECK(error_of(with(R"("materials": [{"function": "sand", "match": "#3050A0"}])")).empty());
}

TEST_CASE("cross-field rules", "[job_spec][errors]")
{
    SECTION("lut.size may be any size, square or not")
    {
        CHECK(error_of(with(R"("lut": {"size": 100})")).empty());
        CHECK(error_of(with(R"("lut": {"size": [96, 7]})")).empty());
    }
    SECTION("output takes scale or width and height")
    {
        CHECK(error_of(with(R"("output": {"scale": 2, "width": 100})")) ==
              "output: give either scale or width and height, not both");
        CHECK_THAT(error_of(with(R"("output": {"width": 100})")), Catch::StartsWith("output.height: required key"));
        CHECK_THAT(error_of(with(R"("output": {"height": 100})")), Catch::StartsWith("output.width: required key"));
        auto samples_only = parse_job(with(R"("output": {"samples": 4})"), "");
        REQUIRE(samples_only.ok());
        CHECK(samples_only->output.scale == 4.0);
    }
    SECTION("materials select all the same way")
    {
        CHECK(
            error_of(with(R"("labels": "l.png", "materials": [{"function": "sand", "match": "#102030"},
                                                                {"function": "rock", "label": 2}])")) ==
            R"(materials[1]: needs "match" like materials[0] (all materials must select the same way: by colour table))");
        CHECK(
            error_of(with(R"("materials": [{"function": "sand", "match": "#102030"}, {"function": "rock"}])")) ==
            R"(materials[1]: needs "match" like materials[0] (all materials must select the same way: by colour table))");
        CHECK(
            error_of(
                with(R"("labels": "l.png", "materials": [{"function": "sand"}, {"function": "rock", "label": 1}])")) ==
            R"(materials[0]: needs "label" like materials[1] (all materials must select the same way: by label map))");
        CHECK_THAT(error_of(with(R"("materials": [{"function": "sand"}, {"function": "rock"}])")),
                   Catch::StartsWith(R"(materials[1]: a second material needs "match" or "label")"));
        CHECK(error_of(
                  with(R"("labels": "l.png", "materials": [{"function": "sand", "label": 1, "match": "#102030"}])")) ==
              R"(materials[0]: give "match" or "label", not both)");
    }
    SECTION("match colours and labels are unique")
    {
        CHECK(error_of(with(R"("materials": [{"function": "sand", "match": "#3050a0"},
                                             {"function": "rock", "match": "#3050A0"}])")) ==
              R"(materials[1].match "#3050A0": same colour as materials[0])");
        CHECK(error_of(with(R"("labels": "l.png", "materials": [{"function": "sand", "label": 4},
                                                                {"function": "rock", "label": 5},
                                                                {"function": "snow", "label": 4}])")) ==
              "materials[2].label 4: same label as materials[0]");
    }
    SECTION("label selection needs a label map, and a label map needs label selection")
    {
        CHECK(error_of(with(R"("materials": [{"function": "sand", "label": 1}])")) ==
              "labels: required key is missing (materials select by label, from materials[0])");
        CHECK(error_of(with(R"("labels": "l.png", "materials": [{"function": "sand", "match": "#000000"}])")) ==
              R"(labels: given, but no material selects by "label")");
        CHECK(error_of(with(R"("labels": "l.png")")) == R"(labels: given, but no material selects by "label")");
    }
    SECTION("a ramp is tinted or explicit")
    {
        CHECK(error_of(with(
                  R"("materials": [{"function": "sand", "ramp": {"lo": 0.5, "colors": ["#000000", "#ffffff"]}}])")) ==
              "materials[0].ramp: give lo/hi (tinted ramp) or colors (explicit ramp), not both");
    }
    SECTION("the luts output needs LUT evaluation")
    {
        CHECK_THAT(error_of(with(R"("outputs": ["refined", "luts"])")),
                   Catch::StartsWith(R"(outputs[1] "luts": needs the "lut" key)"));
        CHECK(error_of(with(R"("outputs": ["refined", "luts"], "lut": {})")).empty());
    }
    SECTION("paths hold no control characters")
    {
        CHECK(error_of(R"({"texture": "a\u0000.png"})") ==
              R"(texture "a\u0000.png": must not contain control characters)");
    }
}

TEST_CASE("limits give too_large or a tighter range", "[job_spec][errors]")
{
    auto big = parse_job(with(R"("output": {"width": 65536, "height": 65536})"), "");
    REQUIRE_FALSE(big.ok());
    CHECK(big.error().kind == ErrorKind::too_large);
    CHECK(big.error().field == "output");
    CHECK(big.error().message == "output 65536x65536: 4294967296 pixels exceed the limit of 1073741824");
    CHECK(parse_job(with(R"("output": {"width": 32768, "height": 32768})"), "").ok());

    ParseLimits tight;
    tight.max_lut_size = 1024;
    tight.max_octaves = 8;
    tight.max_materials = 1;
    tight.max_output_pixels = 1000;
    auto lut = parse_job(with(R"("lut": {"size": 2048})"), "", tight);
    REQUIRE_FALSE(lut.ok());
    CHECK(lut.error().kind == ErrorKind::too_large);
    CHECK(lut.error().message == "lut.size 2048: exceeds this service's limit of 1024 texels per axis");
    CHECK(error_of(with(R"("interpolation": {"octaves": 9})"), tight) ==
          "interpolation.octaves 9: must be in [0, 8] (this service's limit)");
    CHECK(error_of(with(R"("blend": {"f2": {"octaves": 8.5}})"), tight) ==
          "blend.f2.octaves 8.5: must be in [0, 8] (this service's limit)");
    CHECK(error_of(with(R"("materials": [{"function": "sand", "match": "#000000"},
                                         {"function": "rock", "match": "#ffffff"}])"),
                   tight) == "materials: 2 materials exceed this service's limit of 1");
    CHECK(error_of(with(R"("output": {"width": 40, "height": 30})"), tight) ==
          "output 40x30: 1200 pixels exceed the limit of 1000");
    CHECK(error_of(with(R"("materials": [{"function": "sand", "octaves": 16}])")).empty());
}

TEST_CASE("messages are bounded and escape what a client must not see raw", "[job_spec][errors]")
{
    const std::string long_name(500, 'x');
    const std::string msg = error_of(with(R"("colorspace": ")" + long_name + R"(")"));
    CHECK(msg.size() < 200);
    CHECK_THAT(msg, Catch::StartsWith("colorspace \"xxxxxxxx"));
    CHECK_THAT(msg, Catch::Contains("...\": must be one of"));

    // Control characters and bidi overrides come back escaped; UTF-8 is never cut.
    const std::string ctl = error_of(with(R"("colorspace": "a\nb\u001b[31m\u202e")"));
    CHECK(ctl == R"(colorspace "a\nb\u001b[31m\u202e": must be one of auto, srgb, linear, data)");
    const std::string accents = error_of(with("\"colorspace\": \"" + std::string(100, 'a') + "\xc3\xa9\xc3\xa9\""));
    CHECK_NOTHROW(json(accents).dump());  // valid UTF-8, or dump() would throw
    std::string many;
    for (int i = 0; i < 70; ++i)
        many += "\xc3\xa9";
    CHECK_NOTHROW(json(error_of(with("\"colorspace\": \"" + many + "\""))).dump());

    // Unknown keys are escaped too.
    CHECK_THAT(error_of(with(R"("a\u0007": 1)")), Catch::StartsWith(R"(a\u0007: unknown key)"));
    // Invalid UTF-8 in the input is a JSON error whose text is still valid UTF-8.
    CHECK_NOTHROW(json(error_of("{\"texture\": \"\xff\xfe\"}")).dump());

    CHECK(quote_for_message("ab\xff") == R"("ab\xff")");
    CHECK(describe_value(json::parse(R"([1, 2.5, "x", {"k": null}])")) == R"([1, 2.5, "x", {"k": null}])");
    CHECK(format_number(1e6) == "1000000");
    CHECK(format_number(0.1) == "0.1");
    CHECK(format_number(-std::numeric_limits<double>::infinity()) == "-inf");
}

TEST_CASE("validate_job_json returns every error", "[job_spec][errors]")
{
    const auto errors = validate_job_json(with(R"("output": {"scale": -1, "foo": 2}, "seed": "x",
                                                   "interpolation": {"mode": "cubic"})"));
    REQUIRE(errors.size() == 4);
    std::set<std::string> fields;
    for (const Error& e : errors) {
        fields.insert(e.field);
        CHECK(e.kind == ErrorKind::invalid_input);
    }
    CHECK(fields == std::set<std::string>{"output.foo", "output.scale", "seed", "interpolation.mode"});
    // parse_job reports the first of them.
    CHECK(error_of(with(R"("output": {"scale": -1, "foo": 2}, "seed": "x", "interpolation": {"mode": "cubic"})")) ==
          errors.front().message);

    std::string flood = R"({"texture": "t.png")";
    for (int i = 0; i < 50; ++i)
        flood += ", \"k" + std::to_string(i) + "\": 0";
    flood += "}";
    CHECK(validate_job_json(flood).size() == 20);
    CHECK(validate_job_json(kIssueExample).empty());
    CHECK(validate_job_json("{").size() == 1);
}
