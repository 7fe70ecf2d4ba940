// procbake: the command-line client.
//   procbake bake JOB.json --out DIR [--threads N] [--verify] [--strip-pixels N]
//   procbake eval FUNCTION X Y [Z] [--param KEY=VALUE ...] [--seed N]
//   procbake explain JOB.json
//   procbake submit|status|fetch|cancel|delete …  (remote mode, clients/cli/remote.h)
//   procbake batch MANIFEST.json (--local | --server URL) --out DIR  (clients/cli/batch.h)
// Exit codes: 0 ok, 2 bad input, 1 internal failure.
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "job/run_job.h"
#include "bake_tile.h"
#include "bench_noise.h"
#include "batch.h"
#include "bench_accuracy.h"
#include "engine/compare.h"
#include "engine/image_io.h"
#include "engine/material.h"
#include "engine/plan.h"
#include "job/job_spec.h"
#include "job/schema_validate.h"
#include "remote.h"

namespace fs = std::filesystem;
using namespace procbake;

namespace {

constexpr int kExitOk = 0;
constexpr int kExitInternal = 1;
constexpr int kExitBadInput = 2;

std::string usage_text()
{
    char buf[8192];
    std::snprintf(
        buf, sizeof buf,
        "usage:\n"
        "  procbake bake JOB.json --out DIR [--threads N] [--verify] [--strip-pixels N]\n"
        "      (--strip-pixels: pixels per streamed strip, default 1048576; 0 = one strip, the\n"
        "       whole output baked before any writing: the bake stage measured alone)\n"
        "  procbake explain JOB.json\n"
        "  procbake bake-tile JOB_DIR --tile INDEX [--threads N]   (one tile of a split bake, docs/cluster.md)\n"
        "  procbake batch MANIFEST.json (--local | --server URL [--token T]) --out DIR [--jobs N] [--force]\n"
        "  procbake compare A.png B.png [--tolerance LSB16]   (exit 1 when max exceeds it)\n"
        "  procbake bench noise [--function fbm] [--octaves 6] [--dims 3] [--size 2048] [--threads 1]\n"
        "  procbake bench bake JOB.json [--threads N] [--runs K] [--strip-pixels N] [--json FILE]\n"
        "      (the bake stages alone: the same strips as bake, each dropped once baked, no file written)\n"
        "  procbake bench accuracy [--quick] [--out DIR] [--threads N] [--size PIXELS] [--sample JOB.json] [--job "
        "sample|smooth|labels]\n"
        "  procbake eval FUNCTION X Y [Z] [--param KEY=VALUE ...] [--seed N]\n"
        "  procbake eval FUNCTION --stdin [...]     (points as lines \"X Y [Z]\", one value per line)\n"
        "      KEY: octaves, H, lacunarity, offset, gain, scale, basis (perlin|worley)\n"
        "      FUNCTION: %s\n"
        "%s",
        function_kind_names().c_str(), remote_usage());
    return std::string(buf) +
           "  procbake --version | COMMAND --help   (the usage of one command, on stdout)\n"
           "Exit codes: 0 ok, 2 bad input, 1 failure.\n";
}

void usage(FILE* out)
{
    std::fputs(usage_text().c_str(), out);
}

const char* const kCommands[] = {"bake",  "bake-tile", "eval",   "explain", "submit",  "status",
                                 "fetch", "cancel",    "delete", "batch",   "compare", "bench"};

// The usage lines of one command: its "  procbake CMD …" lines with their continuations.
std::string command_usage(const std::string& cmd)
{
    std::istringstream in(usage_text());
    std::string out, line;
    bool mine = false;
    const std::string head = "  procbake " + cmd + " ";
    while (std::getline(in, line)) {
        if (line.rfind("  procbake ", 0) == 0)
            mine = line.rfind(head, 0) == 0;
        else if (line.rfind("    ", 0) != 0)
            mine = false;
        if (mine)
            out += line + "\n";
    }
    return "usage:\n" + out;
}

std::string g_command;  // the command being run, for the pointer to its --help

int exit_code_of(const Error& e)
{
    switch (e.kind) {
        case ErrorKind::invalid_input:
        case ErrorKind::too_large:
            return kExitBadInput;
        case ErrorKind::io:
            return e.field.empty() ? kExitInternal : kExitBadInput;
        default:
            return kExitInternal;
    }
}

int fail(const Error& e)
{
    std::fprintf(stderr, "procbake: %s\n", e.message.c_str());
    return exit_code_of(e);
}

// A short error and where the usage is; the usage itself only on --help.
int bad_usage(const std::string& msg)
{
    std::fprintf(stderr, "procbake: %s\n(see procbake %s--help)\n", msg.c_str(),
                 g_command.empty() ? "" : (g_command + " ").c_str());
    return kExitBadInput;
}

// A path as the user can find it: absolute, "." and ".." folded, symlinks kept.
std::string resolved(const std::string& path)
{
    std::error_code ec;
    fs::path p = fs::absolute(path, ec);
    return (ec ? fs::path(path) : p).lexically_normal().string();
}

// The job's image files exist and are readable, else an error naming the resolved path
// (the engine's own message leaves paths out: the daemon must not echo its folders).
Status check_job_files(const Job& job)
{
    const std::pair<const char*, const std::string*> files[] = {
        {"texture", &job.texture}, {"heightfield", &job.heightfield}, {"labels", &job.labels}};
    for (const auto& [field, path] : files) {
        if (path->empty())
            continue;
        std::error_code ec;
        std::ifstream f(*path, std::ios::binary);
        if (!f || !fs::is_regular_file(*path, ec))
            return Error{ErrorKind::io, field,
                         std::string(field) + ": cannot open " + resolved(*path) +
                             (fs::exists(*path, ec) ? " (not a readable file)" : " (no such file)") +
                             "; relative names are resolved from the job file's folder"};
    }
    return {};
}

bool parse_number(const std::string& s, double* out)
{
    if (s.empty())
        return false;
    char* end = nullptr;
    double v = std::strtod(s.c_str(), &end);
    if (*end != '\0' || !std::isfinite(v))
        return false;
    *out = v;
    return true;
}

bool parse_int(const std::string& s, long long lo, long long hi, long long* out)
{
    double v;
    if (!parse_number(s, &v) || v != std::floor(v) || v < lo || v > hi)
        return false;
    *out = static_cast<long long>(v);
    return true;
}

Result<Job> load_job(const std::string& path)
{
    std::ifstream f(path, std::ios::binary);
    if (!f)
        return Error{ErrorKind::io, "job", "job: cannot read " + resolved(path)};
    std::stringstream ss;
    ss << f.rdbuf();
    std::string base = fs::path(path).parent_path().string();
    return parse_job(ss.str(), base);
}

// A progress bar on a terminal; silent otherwise.
struct ProgressBar {
    bool tty = ::isatty(2) != 0;
    std::chrono::steady_clock::time_point start = std::chrono::steady_clock::now();
    int last = -1;
    bool operator()(double p)
    {
        if (!tty)
            return true;
        int pct = static_cast<int>(p * 100);
        if (pct == last)
            return true;
        last = pct;
        double el = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
        int bars = pct / 4;
        std::fprintf(stderr, "\r[%.*s%*s] %3d%% %.1fs", bars, "=========================", 25 - bars, "", pct, el);
        if (pct >= 100)
            std::fprintf(stderr, "\n");
        std::fflush(stderr);
        return true;
    }
};

// The job file parsed and its image files readable (check_job_files).
Result<Job> load_checked_job(const std::string& path)
{
    auto job = load_job(path);
    if (!job)
        return job.error();
    if (Status s = check_job_files(*job); !s)
        return s.error();
    return job;
}

// bake's and bench bake's --threads and --strip-pixels (0: the whole output in one strip).
RunOptions run_options(long long threads, long long strip_pixels)
{
    RunOptions opt;
    opt.threads = static_cast<int>(threads);
    opt.stream_strip_pixels = strip_pixels == 0 ? (int64_t(1) << 40) : strip_pixels;
    return opt;
}

int cmd_bake(const std::vector<std::string>& args)
{
    std::string job_path, out;
    bool verify = false;
    long long threads = std::max(1u, std::thread::hardware_concurrency());
    long long strip_pixels = RunOptions{}.stream_strip_pixels;
    for (size_t i = 0; i < args.size(); ++i) {
        if (args[i] == "--out" && i + 1 < args.size())
            out = args[++i];
        else if (args[i] == "--verify")
            verify = true;
        else if (args[i] == "--threads" && i + 1 < args.size()) {
            if (!parse_int(args[++i], 1, 256, &threads))
                return bad_usage("--threads \"" + args[i] + "\": must be an integer in [1, 256]");
        } else if (args[i] == "--strip-pixels" && i + 1 < args.size()) {
            if (!parse_int(args[++i], 0, int64_t(1) << 32, &strip_pixels))
                return bad_usage("--strip-pixels \"" + args[i] + "\": must be an integer in [0, 4294967296]");
        } else if (job_path.empty() && args[i].rfind("--", 0) != 0)
            job_path = args[i];
        else
            return bad_usage("bake: unexpected argument \"" + args[i] + "\"");
    }
    if (job_path.empty() || out.empty())
        return bad_usage("bake: JOB.json and --out DIR are required");
    auto job = load_checked_job(job_path);
    if (!job)
        return fail(job.error());
    RunOptions opt = run_options(threads, strip_pixels);
    opt.verify = verify;
    ProgressBar bar;
    opt.progress = [&bar](double p) { return bar(p); };
    auto r = run_job(*job, out, opt);
    if (!r)
        return fail(r.error());
    std::printf("baked %s → %s\n", job_path.c_str(), out.c_str());
    for (const auto& a : r->artifacts)
        std::printf("  %-28s %10lld bytes  sha256 %.16s…\n", a.name.c_str(), static_cast<long long>(a.bytes),
                    a.sha256.c_str());
    std::printf("  %-28s\n", "report.json");
    for (const auto& s : r->report["stages"])
        std::printf("  stage %-10s %.3f s\n", s["name"].get<std::string>().c_str(), s["seconds"].get<double>());
    for (const auto& e : r->report["lut_errors"])
        std::printf("  lut error %-22s rmse %.3g max %.3g (against the direct bake)\n",
                    e["name"].get<std::string>().c_str(), e["rmse"].get<double>(), e["max"].get<double>());
    const auto& period = r->report["plan"]["period"];
    if (period.contains("output_pixels"))
        std::printf("  period %g x %g output pixels, %.4g x %.4g repeat(s) inside the texture\n",
                    period["output_pixels"][0].get<double>(), period["output_pixels"][1].get<double>(),
                    period["repeats"][0].get<double>(), period["repeats"][1].get<double>());
    if (period.contains("warning"))
        std::fprintf(stderr, "warning: %s\n", period["warning"].get<std::string>().c_str());
    if (r->report.contains("verify")) {
        const auto& v = r->report["verify"];
        std::printf("  verify %s", v["status"].get<std::string>().c_str());
        if (v.contains("max_lsb16"))
            std::printf(": max %lld LSB16 (tolerance %lld), rmse %.4g LSB16", v["max_lsb16"].get<long long>(),
                        v["tolerance_max_lsb16"].get<long long>(), v["rmse_lsb16"].get<double>());
        else if (v.contains("message"))
            std::printf(": %s", v["message"].get<std::string>().c_str());
        std::printf("\n");
    }
    return kExitOk;
}

// procbake bench bake: run_job's bake stages alone (bake_strips_only), `runs` times in
// this process (run 1 on fresh pages, later runs on the buffers earlier strips freed, as
// a daemon's next job), one line of stage times per run; --json FILE keeps them.
int cmd_bench_bake(const std::vector<std::string>& args)
{
    std::string job_path, json_out;
    long long threads = std::max(1u, std::thread::hardware_concurrency()), runs = 1;
    long long strip_pixels = RunOptions{}.stream_strip_pixels;
    for (size_t i = 0; i < args.size(); ++i) {
        const bool has_value = i + 1 < args.size();
        if (args[i] == "--threads" && has_value) {
            if (!parse_int(args[++i], 1, 256, &threads))
                return bad_usage("--threads \"" + args[i] + "\": must be an integer in [1, 256]");
        } else if (args[i] == "--runs" && has_value) {
            if (!parse_int(args[++i], 1, 100, &runs))
                return bad_usage("--runs \"" + args[i] + "\": must be an integer in [1, 100]");
        } else if (args[i] == "--strip-pixels" && has_value) {
            if (!parse_int(args[++i], 0, int64_t(1) << 32, &strip_pixels))
                return bad_usage("--strip-pixels \"" + args[i] + "\": must be an integer in [0, 4294967296]");
        } else if (args[i] == "--json" && has_value)
            json_out = args[++i];
        else if (job_path.empty() && args[i].rfind("--", 0) != 0)
            job_path = args[i];
        else
            return bad_usage("bench bake: unexpected argument \"" + args[i] + "\"");
    }
    if (job_path.empty())
        return bad_usage("bench bake: JOB.json is required");
    auto job = load_checked_job(job_path);
    if (!job)
        return fail(job.error());
    const RunOptions opt = run_options(threads, strip_pixels);
    nlohmann::json doc = {{"job", job_path}, {"threads", threads}, {"runs", nlohmann::json::array()}};
    for (long long k = 0; k < runs; ++k) {
        auto r = bake_strips_only(*job, opt);
        if (!r)
            return fail(r.error());
        double total = 0, total_cpu = 0;
        nlohmann::json stages = nlohmann::json::object(), cpu = nlohmann::json::object();
        std::printf("run %lld:", k + 1);
        for (const auto& st : r->stages) {
            stages[st.name] = st.seconds;
            cpu[st.name] = st.cpu_seconds;
            std::printf(" %s %.3f s", st.name.c_str(), st.seconds);
            if (st.name != "plan") {
                total += st.seconds;
                total_cpu += st.cpu_seconds;
            }
        }
        std::printf("; bake stages %.3f s (%d strip(s) of %d rows, no file written)\n", total, r->strips, r->rows);
        const EvalCounts& c = r->counts;
        doc["runs"].push_back(
            {{"stages", stages},
             {"stages_cpu", cpu},
             {"bake_stages_seconds", total},
             {"bake_stages_cpu_seconds", total_cpu},
             {"strips", r->strips},
             {"strip_rows", r->rows},
             {"evaluations", {{"samples", c.samples}, {"f2", c.f2}, {"r", c.r}, {"lut_samples", c.lut_samples}}}});
    }
    if (!json_out.empty()) {
        std::ofstream f(json_out, std::ios::binary);
        f << doc.dump(2) << "\n";
        if (!f)
            return fail(Error{ErrorKind::io, "--json", "--json: cannot write " + resolved(json_out)});
    }
    return kExitOk;
}

int cmd_explain(const std::vector<std::string>& args)
{
    if (args.size() != 1)
        return bad_usage("explain: exactly one JOB.json is required");
    auto job = load_job(args[0]);
    if (!job)
        return fail(job.error());
    if (Status s = check_job_files(*job); !s)
        return fail(s.error());
    Decode decode = Decode::automatic;
    parse_decode(job->colorspace, &decode);
    auto tex = read_image(job->texture, "texture", decode);
    if (!tex)
        return fail(tex.error());
    if (Status s = check_output_size(*job, tex->width, tex->height); !s)
        return fail(s.error());
    std::optional<Image> labels, height;
    if (!job->labels.empty()) {
        auto l = read_image(job->labels, "labels", Decode::data);
        if (!l)
            return fail(l.error());
        labels = std::move(*l);
    }
    if (!job->heightfield.empty()) {
        auto h = read_image(job->heightfield, "heightfield", Decode::data);
        if (!h)
            return fail(h.error());
        height = std::move(*h);
    }
    BakeInputs in{&*tex, height ? &*height : nullptr, labels ? &*labels : nullptr};
    auto plan = make_plan(*job, in);
    if (!plan)
        return fail(plan.error());
    std::fputs(to_string(*plan, *job).c_str(), stdout);
    return kExitOk;
}

int cmd_eval(const std::vector<std::string>& args)
{
    std::vector<std::string> pos;
    FunctionSpec f;
    std::vector<std::pair<std::string, std::string>> params;
    long long seed = 0;
    bool from_stdin = false;
    for (size_t i = 0; i < args.size(); ++i) {
        if (args[i] == "--stdin") {
            from_stdin = true;
        } else if (args[i] == "--param" && i + 1 < args.size()) {
            std::string kv = args[++i];
            auto eq = kv.find('=');
            if (eq == std::string::npos)
                return bad_usage("--param \"" + kv + "\": must be KEY=VALUE");
            params.emplace_back(kv.substr(0, eq), kv.substr(eq + 1));
        } else if (args[i] == "--seed" && i + 1 < args.size()) {
            if (!parse_int(args[++i], 0, 9007199254740991LL, &seed))
                return bad_usage("--seed \"" + args[i] + "\": must be an integer in [0, 9007199254740991]");
        } else {
            pos.push_back(args[i]);
        }
    }
    if (from_stdin ? pos.size() != 1 : (pos.size() < 3 || pos.size() > 4))
        return bad_usage(from_stdin ? "eval --stdin: FUNCTION only; points come as lines \"X Y [Z]\""
                                    : "eval: FUNCTION X Y [Z] is required");
    if (!parse_function_kind(pos[0], &f.kind)) {
        std::vector<std::string> kinds;
        std::istringstream names(function_kind_names());
        for (std::string n; std::getline(names, n, ',');)
            kinds.push_back(n.substr(n.find_first_not_of(' ')));
        const std::string hint = closest_name(pos[0], kinds);
        return bad_usage("eval: function \"" + pos[0] +
                         "\": " + (hint.empty() ? "" : "did you mean \"" + hint + "\"? ") + "must be one of " +
                         function_kind_names());
    }
    f.params = default_params(f.kind);
    double p[3] = {0, 0, 0};
    const char* names[3] = {"X", "Y", "Z"};
    for (size_t i = 1; i < pos.size(); ++i)
        if (!parse_number(pos[i], &p[i - 1]))
            return bad_usage(std::string("eval: ") + names[i - 1] + " \"" + pos[i] + "\": must be a finite number");
    for (const auto& [k, v] : params) {
        if (k == "basis") {
            if (v == "perlin")
                f.params.basis = Basis::perlin;
            else if (v == "worley")
                f.params.basis = Basis::worley;
            else
                return bad_usage("--param basis \"" + v + "\": must be one of perlin, worley");
            continue;
        }
        double x;
        if (!parse_number(v, &x))
            return bad_usage("--param " + k + " \"" + v + "\": must be a finite number");
        // Same ranges as the job schema.
        struct Range {
            const char* key;
            double lo, hi;
            bool lo_open;
            double* dst;
        } ranges[] = {{"octaves", 0, kMaxOctaves, false, &f.params.octaves},
                      {"H", 0, 3, false, &f.params.H},
                      {"lacunarity", 1, 16, true, &f.params.lacunarity},
                      {"offset", -10, 10, false, &f.params.offset},
                      {"gain", 0, 10, false, &f.params.gain},
                      {"scale", 0, 1e6, true, &f.params.scale}};
        bool found = false;
        for (auto& r : ranges)
            if (k == r.key) {
                found = true;
                if ((r.lo_open ? x <= r.lo : x < r.lo) || x > r.hi) {
                    char buf[160];
                    std::snprintf(buf, sizeof buf, "--param %s %s: must be in %s%g, %g]", k.c_str(), v.c_str(),
                                  r.lo_open ? "(" : "[", r.lo, r.hi);
                    return bad_usage(buf);
                }
                *r.dst = x;
            }
        if (!found) {
            const std::string hint =
                closest_name(k, {"octaves", "H", "lacunarity", "offset", "gain", "scale", "basis"});
            return bad_usage("--param " + k + ": unknown key; " +
                             (hint.empty() ? "" : "did you mean \"" + hint + "\"? ") +
                             "allowed: octaves, H, lacunarity, offset, gain, scale, basis");
        }
    }
    if (!from_stdin) {
        int dims = pos.size() == 4 ? 3 : 2;
        std::printf("%.17g\n", eval_function(f, static_cast<uint64_t>(seed), p[0], p[1], p[2], dims));
        return kExitOk;
    }
    // One point per line, "X Y" (2-D) or "X Y Z" (3-D); one value per line out.
    char line[512];
    for (long n = 1; std::fgets(line, sizeof line, stdin); ++n) {
        std::istringstream in(line);
        std::vector<std::string> words;
        for (std::string w; in >> w;)
            words.push_back(w);
        if (words.empty())
            continue;
        double q[3] = {0, 0, 0};
        bool ok = words.size() == 2 || words.size() == 3;
        for (size_t i = 0; ok && i < words.size(); ++i)
            ok = parse_number(words[i], &q[i]);
        if (!ok)
            return bad_usage("eval --stdin: line " + std::to_string(n) + ": must be 2 or 3 finite numbers \"X Y [Z]\"");
        std::printf("%.17g\n",
                    eval_function(f, static_cast<uint64_t>(seed), q[0], q[1], q[2], static_cast<int>(words.size())));
    }
    return kExitOk;
}

int cmd_compare(const std::vector<std::string>& args)
{
    std::vector<std::string> files;
    long long tol = 1;
    for (size_t i = 0; i < args.size(); ++i) {
        if (args[i] == "--tolerance" && i + 1 < args.size()) {
            if (!parse_int(args[++i], 0, 65535, &tol))
                return bad_usage("--tolerance \"" + args[i] + "\": must be an integer in [0, 65535]");
        } else {
            files.push_back(args[i]);
        }
    }
    if (files.size() != 2)
        return bad_usage("compare: exactly two images are required");
    auto a = read_image(files[0], "A", Decode::data);
    if (!a)
        return fail(a.error());
    auto b = read_image(files[1], "B", Decode::data);
    if (!b)
        return fail(b.error());
    auto d = compare_images(*a, *b, tol, 3);
    if (!d)
        return fail(d.error());
    bool ok = d->max_lsb <= tol;
    std::printf("%s: %s (tolerance %lld LSB16)\n", ok ? "MATCH" : "MISMATCH", to_string(*d).c_str(), tol);
    return ok ? kExitOk : kExitInternal;
}

}  // namespace

int main(int argc, char** argv)
{
    if (argc < 2) {
        usage(stderr);
        return kExitBadInput;
    }
    std::string cmd = argv[1];
    std::vector<std::string> args(argv + 2, argv + argc);
    if (cmd == "-h" || cmd == "--help" || cmd == "help") {
        if (!args.empty() && std::find(std::begin(kCommands), std::end(kCommands), args[0]) != std::end(kCommands))
            std::fputs(command_usage(args[0]).c_str(), stdout);
        else
            usage(stdout);
        return kExitOk;
    }
    if (cmd == "--version" || cmd == "-V" || cmd == "version") {
        std::printf("procbake %s\n", PROCBAKE_VERSION);
        return kExitOk;
    }
    if (std::find(std::begin(kCommands), std::end(kCommands), cmd) == std::end(kCommands)) {
        const std::string hint =
            closest_name(cmd, std::vector<std::string>(std::begin(kCommands), std::end(kCommands)));
        return bad_usage("unknown command \"" + cmd + "\"" + (hint.empty() ? "" : "; did you mean \"" + hint + "\"?"));
    }
    g_command = cmd;
    // COMMAND --help / -h anywhere: that command's usage on stdout, exit 0.
    for (const auto& a : args)
        if (a == "--help" || a == "-h") {
            std::fputs(command_usage(cmd).c_str(), stdout);
            return kExitOk;
        }
    if (cmd == "bake")
        return cmd_bake(args);
    if (cmd == "bake-tile")
        return bake_tile_main(args);
    if (cmd == "eval")
        return cmd_eval(args);
    if (cmd == "explain")
        return cmd_explain(args);
    if (cmd == "submit")
        return cmd_submit(args);
    if (cmd == "status")
        return cmd_status(args);
    if (cmd == "fetch")
        return cmd_fetch(args);
    if (cmd == "cancel")
        return cmd_cancel(args);
    if (cmd == "delete")
        return cmd_delete(args);
    if (cmd == "batch")
        return cmd_batch(args);
    if (cmd == "compare")
        return cmd_compare(args);
    if (cmd == "bench" && !args.empty() && args[0] == "bake")
        return cmd_bench_bake(std::vector<std::string>(args.begin() + 1, args.end()));
    if (cmd == "bench" && !args.empty() && args[0] == "noise")
        return bench_noise_command(std::vector<std::string>(args.begin() + 1, args.end()));
    if (cmd == "bench")
        return procbake::cmd_bench(args);
    return bad_usage("unknown command \"" + cmd + "\"");
}
