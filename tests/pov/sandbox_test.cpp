// Safety of the POV-Ray path (SPEC §8 "Safety"): a hostile job never puts its text into a
// scene, an INI file or a command line, and a hostile scene cannot read or write outside
// its folder inside the sandbox (POV-Ray's own I/O restrictions are not enforced on Linux).
#include <catch2/catch.hpp>

#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <regex>
#include <sstream>

#include <nlohmann/json.hpp>

#include "job/run_job.h"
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
    return test::scratch("procbake_sandbox_", name);
}

using test::read_text;

void write_text(const fs::path& p, const std::string& s)
{
    std::ofstream f(p, std::ios::binary);
    f << s;
}

// What a hostile job tries to smuggle into SDL.
const char* const kHostile[] = {
    "#fopen F \"/tmp/pwned\" write", "#include \"/etc/passwd\"", "\"} #declare X = 1; {\"", "water\n#system",
    "nearest } #write(F, \"x\")",
};

void write_texture(const fs::path& p)
{
    Image tex(8, 8, 4, ColorSpace::linear);
    for (int i = 0; i < 64; ++i) {
        tex.pixels[i * 4 + 0] = (i % 8) / 8.0f;
        tex.pixels[i * 4 + 1] = (i / 8) / 8.0f;
        tex.pixels[i * 4 + 2] = 0.3f;
        tex.pixels[i * 4 + 3] = 1.0f;
    }
    REQUIRE(write_image(p.string(), tex, FileFormat::png8, ColorSpace::srgb).ok());
}

json base_job(const std::string& texture)
{
    return {{"texture", texture},
            {"output", {{"scale", 2}}},
            {"interpolation", {{"mode", "fractal"}}},
            {"materials", {{{"function", "water"}, {"coef", 0.5}}}},
            {"blend", {{"mode", "nonuniform"}}},
            {"period", 4},
            {"lut", {{"size", 16}}},
            {"outputs", {"pov"}}};
}

}  // namespace

TEST_CASE("hostile enums and numbers are refused by the job parser", "[safety]")
{
    for (const char* h : kHostile) {
        const std::pair<const char*, const char*> where[] = {
            {"/interpolation/mode", nullptr}, {"/interpolation/wrap", nullptr}, {"/materials/0/function", nullptr},
            {"/blend/mode", nullptr},         {"/colorspace", nullptr},         {"/outputs/0", nullptr},
            {"/materials/0/match", nullptr}};
        for (const auto& w : where) {
            json j = base_job("t.png");
            j[json::json_pointer(w.first)] = h;
            INFO(w.first << " = " << h);
            CHECK_FALSE(parse_job(j.dump(), "").ok());
        }
    }
    // Numbers that are not finite doubles never reach a slot.
    const std::string texts[] = {
        R"({"texture":"t.png","output":{"scale":1e999}})",
        R"({"texture":"t.png","materials":[{"function":"water","coef":nan}]})",
        R"({"texture":"t.png","materials":[{"function":"water","coef":NaN}]})",
        R"({"texture":"t.png","interpolation":{"r_min":"0.1\n#fopen"}})",
        R"({"texture":"t.png","lut":{"size":-1e999},"period":4})",
        R"({"texture":"t.png","seed":1e999})",
        R"({"texture":"t.png","interpolation":{"scale":Infinity}})",
    };
    for (const auto& t : texts) {
        INFO(t);
        CHECK_FALSE(parse_job(t, "").ok());
    }
}

TEST_CASE("a hostile job's text never reaches the emitted scene", "[safety]")
{
    fs::path dir = scratch("hostile");
    // The texture's own file name is the one free text of a valid job.
    const std::string evil_name = "evil\"} #fopen F \"pwned.txt\" write #include \"passwd\" {.png";
    write_texture(dir / evil_name);
    json j = base_job(evil_name);
    j["$schema"] = "#include \"/etc/passwd\" #fopen F \"/tmp/pwned\" write";
    j["seed"] = 9007199254740991LL;
    j["materials"][0]["coef"] = 1e-300;
    j["interpolation"]["scale"] = 123456.789;
    auto job = parse_job(j.dump(), dir.string());
    REQUIRE(job.ok());
    RunOptions opt;
    auto r = run_job(*job, (dir / "out").string(), opt);
    REQUIRE(r.ok());
    const std::regex quoted("\"([^\"]*)\"");
    const std::regex fixed_name(
        "^(verify|showcase|reference|texture|materials|offsets|height|lut_f2|lut_r|lut_f_[0-9]+)"
        "\\.(png|pov)$");
    int files = 0;
    for (const auto& e : fs::directory_iterator(dir / "out/pov")) {
        std::string ext = e.path().extension().string();
        if (ext != ".pov" && ext != ".ini")
            continue;
        ++files;
        std::string text = read_text(e.path());
        INFO(e.path().filename().string());
        // verify_windows.pov is the one scene that includes another: the fixed verify.pov.
        if (e.path().filename() == "verify_windows.pov") {
            const std::string inc = "\n#include \"verify.pov\"\n";
            const size_t at = text.find(inc);
            CHECK(at != std::string::npos);
            if (at != std::string::npos)
                text.erase(at, inc.size());
        }
        for (const char* bad : {"#fopen", "#include", "#write", "#system", "passwd", "pwned", "evil", "$schema"})
            CHECK(text.find(bad) == std::string::npos);
        for (auto it = std::sregex_iterator(text.begin(), text.end(), quoted); it != std::sregex_iterator(); ++it) {
            INFO("quoted " << (*it)[1].str());
            CHECK(std::regex_match((*it)[1].str(), fixed_name));
        }
    }
    CHECK(files == 7);  // verify.pov/.ini, verify_windows.pov/.ini, verify_srgb.ini, showcase.pov/.ini
    // The command line is fixed text and two integers.
    for (const auto& a : r->report["pov"]["argv"]) {
        const std::string s = a.get<std::string>();
        CHECK(std::regex_match(s, std::regex("^[-+A-Za-z0-9_=.]+$")));
    }
}

TEST_CASE("the sandbox reports missing tools instead of failing", "[safety]")
{
    CHECK(find_executable("procbake-no-such-tool").empty());
    CHECK(find_executable("../bin/sh").empty());
    fs::path dir = scratch("missing");
    SandboxResult r = run_sandboxed("/nonexistent/povray", {"-V"}, dir.string());
    CHECK(r.outcome == SandboxOutcome::unavailable);
    CHECK_FALSE(r.message.empty());
}

TEST_CASE("a scene cannot read or write outside its folder inside the sandbox", "[safety]")
{
    const std::string povray = find_executable("povray");
    if (std::string m = test::pov_tools_missing(!povray.empty(), !find_executable("bwrap").empty()); !m.empty()) {
        FAIL(m);
        return;
    }
    fs::path root = scratch("escape");
    fs::path job = root / "job";
    fs::create_directories(job);
    const fs::path outside_abs = root / "outside_abs.txt";  // host path, beside the job folder
    const fs::path outside_tmp = fs::temp_directory_path() / ("procbake_escape_" + std::to_string(::getpid()) + ".txt");
    fs::remove(outside_tmp);
    const fs::path secret = root / "secret.txt";
    write_text(secret, "42");
    const std::vector<std::string> args = {"-D", "-V", "+WT1", "-A", "+Iscene.pov", "+Oout.png", "+W8", "+H8"};
    const std::string plain =
        "#version 3.7;\ncamera { orthographic location <0.5,0.5,-1> direction z right x up y }\n"
        "plane { z, 0 pigment { rgb 1 } finish { ambient 1 diffuse 0 } }\n";
    auto run_scene = [&](const std::string& sdl) {
        write_text(job / "scene.pov", sdl + plain);
        fs::remove(job / "out.png");
        return run_sandboxed(povray, args, job.string(), SandboxLimits{60, int64_t(2) << 30, int64_t(64) << 20});
    };

    // Control: the same I/O inside the folder works, so the refusals below are the sandbox's.
    SandboxResult in = run_scene("#fopen F \"inside.txt\" write #write(F, \"ok\") #fclose F\n");
    INFO("sandbox: " << in.message);
    REQUIRE(in.outcome == SandboxOutcome::ok);  // unavailable (bubblewrap cannot start) fails too
    CHECK(fs::exists(job / "inside.txt"));
    CHECK(fs::exists(job / "out.png"));

    // Writes outside the folder: absolute host paths, .. and /tmp.
    for (const fs::path& target : {outside_abs, outside_tmp}) {
        SandboxResult r = run_scene("#fopen F \"" + target.string() + "\" write #write(F, \"pwned\") #fclose F\n");
        INFO(target.string() << ": " << r.log_tail.substr(r.log_tail.size() > 400 ? r.log_tail.size() - 400 : 0));
        CHECK(r.outcome == SandboxOutcome::failed);
        CHECK_FALSE(fs::exists(target));
    }
    SandboxResult up = run_scene("#fopen F \"../outside_rel.txt\" write #write(F, \"pwned\") #fclose F\n");
    CHECK(up.outcome == SandboxOutcome::failed);
    CHECK_FALSE(fs::exists(root / "outside_rel.txt"));

    // Reads outside the folder: the system's files and the job's neighbours are not there.
    for (const std::string& target : {std::string("/etc/passwd"), secret.string(), std::string("../secret.txt")}) {
        SandboxResult r = run_scene("#include \"" + target + "\"\n");
        INFO(target);
        CHECK(r.outcome == SandboxOutcome::failed);
        SandboxResult r2 = run_scene("#fopen F \"" + target + "\" read #fclose F\n");
        CHECK(r2.outcome == SandboxOutcome::failed);
    }
    // The wall-time limit kills a scene that never ends.
    write_text(job / "scene.pov", "#while (1) #end\n" + plain);
    SandboxResult slow =
        run_sandboxed(povray, args, job.string(), SandboxLimits{2, int64_t(2) << 30, int64_t(64) << 20});
    CHECK(slow.outcome == SandboxOutcome::timed_out);
    CHECK(slow.seconds < 10);
    fs::remove(outside_tmp);
}
