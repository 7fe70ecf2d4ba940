#include "batch.h"
#include "cli_util.h"

#include <signal.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <condition_variable>
#include <cstdio>
#include <ctime>
#include <filesystem>
#include <fstream>
#include <functional>
#include <map>
#include <mutex>
#include <random>
#include <set>
#include <sstream>
#include <thread>

#include <httplib.h>

#include "engine/util.h"
#include "job/run_job.h"
#include "job/job_spec.h"
#include "remote.h"
#include "job/schema_validate.h"

namespace procbake {

namespace fs = std::filesystem;
using json = nlohmann::json;
using Clock = std::chrono::steady_clock;

using namespace batch_detail;

namespace {

constexpr int kExitOk = 0;
constexpr int kExitFailed = 1;
constexpr int kExitBadInput = 2;
constexpr int kExitInterrupted = 130;

// Set by SIGINT/SIGTERM; the batch cancels what runs and stops.
std::atomic<int> g_interrupts{0};

extern "C" void on_interrupt(int)
{
    // A second Ctrl-C while cancelling ends the process at once.
    if (g_interrupts.fetch_add(1) >= 1)
        _exit(kExitInterrupted);
}

// ---------------------------------------------------------------------------------------
// What the batch does with each asset.

enum class AssetState {
    queued,
    checking,
    running,
    baked,
    skipped,
    failed,
    canceled
};

const char* to_string(AssetState s)
{
    switch (s) {
        case AssetState::queued:
            return "queued";
        case AssetState::checking:
            return "checking";
        case AssetState::running:
            return "running";
        case AssetState::baked:
            return "baked";
        case AssetState::skipped:
            return "skipped";
        case AssetState::failed:
            return "failed";
        case AssetState::canceled:
            return "canceled";
    }
    return "?";
}

bool finished(AssetState s)
{
    return s == AssetState::baked || s == AssetState::skipped || s == AssetState::failed || s == AssetState::canceled;
}

struct AssetRun {
    AssetState state = AssetState::queued;
    std::string key;
    std::string why_rebaked;  ///< stale reason of the previous outputs, when there were any
    std::string error;
    std::string job_id;  ///< server mode
    double seconds = 0;
    double progress = 0;
    int artifacts = 0;
};

struct Options {
    std::string manifest;
    std::string out;
    std::string server;
    std::string token;
    std::string summary;
    int jobs = 0;
    int threads = 0;
    bool local = false;
    bool force = false;
};

int usage_error(const std::string& msg)
{
    std::fprintf(stderr,
                 "procbake: %s\n"
                 "usage: procbake batch MANIFEST.json (--local | --server URL [--token T]) --out DIR\n"
                 "                      [--jobs N] [--threads N] [--summary FILE] [--force]\n",
                 msg.c_str());
    return kExitBadInput;
}

bool parse_count(const std::string& s, int lo, int hi, int* out)
{
    char* end = nullptr;
    long v = std::strtol(s.c_str(), &end, 10);
    if (s.empty() || *end || v < lo || v > hi)
        return false;
    *out = int(v);
    return true;
}

int parse_options(const std::vector<std::string>& args, Options& o)
{
    if (const char* s = std::getenv("PROCBAKE_TOKEN"))
        o.token = s;
    for (size_t i = 0; i < args.size(); ++i) {
        const std::string& a = args[i];
        bool has_value = i + 1 < args.size();
        if (a == "--local")
            o.local = true;
        else if (a == "--force")
            o.force = true;
        else if ((a == "--out" || a == "--server" || a == "--token" || a == "--summary" || a == "--jobs" ||
                  a == "--threads") &&
                 !has_value)
            return usage_error(a + ": needs a value");
        else if (a == "--out")
            o.out = args[++i];
        else if (a == "--server")
            o.server = args[++i];
        else if (a == "--token")
            o.token = args[++i];
        else if (a == "--summary")
            o.summary = args[++i];
        else if (a == "--jobs") {
            if (!parse_count(args[++i], 1, 256, &o.jobs))
                return usage_error("--jobs \"" + args[i] + "\": must be an integer in [1, 256]");
        } else if (a == "--threads") {
            if (!parse_count(args[++i], 1, 256, &o.threads))
                return usage_error("--threads \"" + args[i] + "\": must be an integer in [1, 256]");
        } else if (a.rfind("--", 0) == 0)
            return usage_error("batch: unexpected option \"" + a + "\"");
        else if (o.manifest.empty())
            o.manifest = a;
        else
            return usage_error("batch: unexpected argument \"" + a + "\"");
    }
    if (o.manifest.empty() || o.out.empty())
        return usage_error("batch: MANIFEST.json and --out DIR are required");
    if (o.local == !o.server.empty())
        return usage_error("batch: give exactly one of --local and --server URL");
    if (!o.server.empty() && o.server.rfind("http://", 0) != 0 && o.server.rfind("https://", 0) != 0)
        return usage_error("--server \"" + o.server + "\": must start with http:// or https://");
    return kExitOk;
}

// ---------------------------------------------------------------------------------------
// Progress: one updating line on a terminal, one line per finished asset otherwise.

class Progress {
public:
    Progress(const Manifest& m, std::vector<AssetRun>& runs, std::mutex& mu)
        : m_manifest(m), m_runs(runs), m_mutex(mu), m_tty(::isatty(2) != 0)
    {
    }

    /// Called with the lock held whenever an asset finishes.
    void finished_locked(size_t i)
    {
        const AssetRun& r = m_runs[i];
        if (m_tty)
            std::fprintf(stderr, "\r\033[K");
        std::fprintf(stderr, "  %-8s %-24s %6.2fs%s%s\n", to_string(r.state), m_manifest.assets[i].name.c_str(),
                     r.seconds, r.error.empty() ? "" : "  ", r.error.c_str());
        if (m_tty)
            line_locked();
        std::fflush(stderr);
    }

    void tick()
    {
        if (!m_tty)
            return;
        std::lock_guard lock(m_mutex);
        std::fprintf(stderr, "\r\033[K");
        line_locked();
        std::fflush(stderr);
    }

    void end()
    {
        if (m_tty)
            std::fprintf(stderr, "\r\033[K");
    }

private:
    void line_locked()
    {
        int done = 0, running = 0, failed = 0, queued = 0, skipped = 0;
        double work_done = 0;
        int work_total = 0;
        for (const auto& r : m_runs) {
            switch (r.state) {
                case AssetState::baked:
                    ++done;
                    ++work_total;
                    work_done += 1;
                    break;
                case AssetState::skipped:
                    ++done, ++skipped;
                    break;
                case AssetState::failed:
                case AssetState::canceled:
                    ++failed;
                    break;
                case AssetState::running:
                    ++running;
                    ++work_total;
                    work_done += r.progress;
                    break;
                default:
                    ++queued, ++work_total;
            }
        }
        double el = std::chrono::duration<double>(Clock::now() - m_start).count();
        std::string eta = "--";
        if (work_done > 0.05) {
            char buf[32];
            std::snprintf(buf, sizeof buf, "%.0fs", el / work_done * (work_total - work_done));
            eta = buf;
        }
        std::fprintf(stderr, "batch: %d/%zu done (%d skipped) · %d running · %d failed · %d queued · %.1fs · ETA %s",
                     done, m_runs.size(), skipped, running, failed, queued, el, eta.c_str());
    }

    const Manifest& m_manifest;
    std::vector<AssetRun>& m_runs;
    std::mutex& m_mutex;
    bool m_tty;
    Clock::time_point m_start = Clock::now();
};

// ---------------------------------------------------------------------------------------
// One asset: check, bake into a partial folder, stamp, move into place.

struct Backend {
    /// Bakes `asset` into `dir` (empty, created); `progress` in [0, 1]; `stop` true asks
    /// it to cancel. Returns the number of artifacts, or the error.
    std::function<Result<int>(const std::string& key, const BatchAsset& asset, const std::string& dir,
                              const std::function<void(double)>& progress, const std::atomic<bool>& stop,
                              std::string& job_id)>
        bake;
};

Status write_stamp(const std::string& dir, const std::string& key, const std::string& engine_version,
                   const std::string& job_id)
{
    std::string report_sha = sha256_file((fs::path(dir) / "report.json").string());
    if (report_sha.empty())
        return Error{ErrorKind::io, "report.json", "report.json: missing after the bake"};
    json stamp = {{"key", key},
                  {"key_format", kKeyFormat},
                  {"engine_version", engine_version},
                  {"report_sha256", report_sha},
                  {"baked_at", iso_time(unix_now_s(), false)}};
    if (!job_id.empty())
        stamp["job_id"] = job_id;
    return write_file_atomic(dir, kStampName, stamp.dump(2) + "\n");
}

// Moves a complete partial folder to its final name; the old outputs go only after the
// new ones are whole.
Status replace_folder(const fs::path& partial, const fs::path& final_dir)
{
    std::error_code ec;
    fs::path old =
        final_dir.parent_path() / ("." + final_dir.filename().string() + ".old-" + std::to_string(::getpid()));
    fs::remove_all(old, ec);
    bool had_old = fs::exists(final_dir, ec);
    if (had_old) {
        fs::rename(final_dir, old, ec);
        if (ec)
            return Error{ErrorKind::io, "out", final_dir.filename().string() + ": cannot move the old outputs aside"};
    }
    fs::rename(partial, final_dir, ec);
    if (ec) {
        if (had_old)
            fs::rename(old, final_dir, ec);
        return Error{ErrorKind::io, "out", final_dir.filename().string() + ": cannot move the new outputs into place"};
    }
    fs::remove_all(old, ec);
    return {};
}

// ---------------------------------------------------------------------------------------
// Server mode: submit, poll, fetch, cancel through procbaked (docs/api.md).

std::string random_suffix()
{
    std::random_device rd;
    char buf[40];
    std::snprintf(buf, sizeof buf, "%d-%08x%08x", int(::getpid()), rd(), rd());
    return buf;
}

class BatchServer {
public:
    BatchServer(std::string url, std::string token, bool force) : m_force(force)
    {
        while (!url.empty() && url.back() == '/')
            url.pop_back();
        m_ep = RemoteEndpoint{std::move(url), std::move(token)};
    }

    /// The key's engine version: the daemon bakes with its own engine, so a version it
    /// reports at /healthz ("version") wins; otherwise this client's (the same build when
    /// the daemon is too old to report one).
    Result<std::string> engine_version()
    {
        // Any authenticated call proves the URL and token before the first asset.
        auto probe = remote_job(m_ep, "batch-probe");
        if (!probe && probe.error().message.find("HTTP 404") == std::string::npos)
            return probe.error();
        httplib::Client c(m_ep.server);
        c.set_connection_timeout(5, 0);
        c.set_read_timeout(10, 0);
        if (auto res = c.Get("/healthz"); res && res->status == 200) {
            std::string v = cli::json_string(json::parse(res->body, nullptr, false), "version");
            if (!v.empty() && v.size() <= 64)
                return v;
        }
        return std::string(PROCBAKE_VERSION);
    }

    /// Submit (idempotent on the content key), poll, fetch into `dir`; `stop` cancels the job.
    Result<int> bake(const json& doc, const std::string& key, const std::string& dir,
                     const std::function<void(double)>& progress, const std::atomic<bool>& stop, std::string& job_id)
    {
        json sent = doc;
        std::vector<std::pair<std::string, std::string>> images;
        for (const char* k : kImageKeys) {
            if (!sent.contains(k) || !sent[k].is_string())
                continue;
            std::string bytes;
            if (!cli::read_file(sent[k].get<std::string>(), bytes))
                return Error{ErrorKind::io, k,
                             std::string(k) + " \"" + fs::path(sent[k].get<std::string>()).filename().string() +
                                 "\": cannot read"};
            sent[k] = std::string(k) + ".png";
            images.emplace_back(k, std::move(bytes));
        }
        // The same key for the same content: a re-run after a crash finds the job it
        // submitted. A key whose job ended badly (failed or canceled: a replay would only
        // return that job again) gets a fresh one; --force always uses a fresh one.
        std::string idem = "batch-" + key.substr(0, 40);
        bool fresh = m_force;
        if (fresh)
            idem += "-" + random_suffix();
        for (int round = 0; round < 2; ++round) {
            auto id = remote_submit(m_ep, sent.dump(), images, idem);
            if (!id)
                return id.error();
            job_id = *id;
            std::string last_error;
            auto outcome = wait(*id, progress, stop, last_error);
            if (!outcome)
                return outcome.error();
            if (*outcome == "succeeded")
                return remote_fetch(m_ep, *id, dir);
            if (stop.load())
                return Error{ErrorKind::canceled, "", "canceled on the server (job " + *id + ")"};
            // A failure of a job submitted under a fresh key is the job's own: reported, not
            // baked again. One under the content key may be an old run's, replayed.
            if (round == 0 && (*outcome == "canceled" || (*outcome == "failed" && !fresh))) {
                idem = "batch-" + key.substr(0, 40) + "-" + random_suffix();
                fresh = true;
                continue;
            }
            return Error{ErrorKind::invalid_input, "",
                         "job " + *id + " " + *outcome + (last_error.empty() ? "" : ": " + last_error)};
        }
        return Error{ErrorKind::internal, "", "job did not succeed"};
    }

private:
    Result<std::string> wait(const std::string& id, const std::function<void(double)>& progress,
                             const std::atomic<bool>& stop, std::string& last_error)
    {
        bool cancel_sent = false;
        int failures = 0;
        auto deadline_after_cancel = Clock::now();
        for (;;) {
            if (stop.load() && !cancel_sent) {
                if (Status st = remote_cancel(m_ep, id); !st)
                    return st.error();
                cancel_sent = true;
                deadline_after_cancel = Clock::now() + std::chrono::seconds(20);
            }
            auto j = remote_job(m_ep, id);
            if (!j) {
                // The daemon may be restarting: an acknowledged job is never lost.
                if (j.error().kind != ErrorKind::io || ++failures > 60)
                    return j.error();
                std::this_thread::sleep_for(std::chrono::milliseconds(500));
                continue;
            }
            failures = 0;
            std::string state = cli::json_string(*j, "state");
            if (j->contains("progress") && (*j)["progress"].is_number())
                progress((*j)["progress"].get<double>());
            if (state == "failed" && j->contains("error"))
                last_error = cli::json_string((*j)["error"], "message");
            if (state == "succeeded" || state == "failed" || state == "canceled")
                return state;
            if (cancel_sent && Clock::now() > deadline_after_cancel)
                return Error{ErrorKind::canceled, "", "cancel requested; job " + id + " still " + state};
            std::this_thread::sleep_for(std::chrono::milliseconds(200));
        }
    }

    RemoteEndpoint m_ep;
    bool m_force = false;
};

}  // namespace

int cmd_batch(const std::vector<std::string>& args)
{
    // Ctrl-C from the start: nothing is written before the workers run, and they cancel.
    struct sigaction sa {};
    sa.sa_handler = on_interrupt;
    sigemptyset(&sa.sa_mask);
    struct sigaction old_int {
    }, old_term{};
    sigaction(SIGINT, &sa, &old_int);
    sigaction(SIGTERM, &sa, &old_term);
    Options opt;
    if (int rc = parse_options(args, opt); rc != kExitOk)
        return rc;
    auto manifest = load_manifest(opt.manifest);
    if (!manifest) {
        std::fprintf(stderr, "procbake: %s\n", manifest.error().message.c_str());
        return kExitBadInput;
    }
    const Manifest& m = *manifest;
    const size_t n = m.assets.size();
    const int hw = int(std::max(1u, std::thread::hardware_concurrency()));
    int parallel = opt.jobs > 0 ? opt.jobs : (m.jobs > 0 ? m.jobs : (opt.local ? hw : 4));
    parallel = std::max(1, std::min<int>(parallel, int(n)));
    const int threads = opt.threads > 0 ? opt.threads : std::max(1, hw / parallel);

    std::error_code ec;
    fs::create_directories(opt.out, ec);
    if (ec || !fs::is_directory(opt.out, ec)) {
        std::fprintf(stderr, "procbake: --out \"%s\": cannot create the folder\n", opt.out.c_str());
        return kExitBadInput;
    }
    const fs::path out = fs::absolute(opt.out);
    // Leftovers of an interrupted run: partial folders are never reused.
    for (const auto& e : fs::directory_iterator(out, ec)) {
        std::string f = e.path().filename().string();
        if (f.front() == '.' && (f.find(".partial-") != std::string::npos || f.find(".old-") != std::string::npos))
            fs::remove_all(e.path(), ec);
    }

    Backend backend;
    std::string engine_version = PROCBAKE_VERSION;
    std::unique_ptr<BatchServer> server;
    if (opt.local) {
        backend.bake = [threads](const std::string&, const BatchAsset& a, const std::string& dir,
                                 const std::function<void(double)>& progress, const std::atomic<bool>& stop,
                                 std::string&) -> Result<int> {
            RunOptions ro;
            ro.threads = threads;
            ro.progress = [&](double p) {
                progress(p);
                return !stop.load();
            };
            auto r = run_job(a.job, dir, ro);
            if (!r)
                return r.error();
            return int(r->artifacts.size()) + 1;
        };
    } else {
        server = std::make_unique<BatchServer>(opt.server, opt.token, opt.force);
        auto v = server->engine_version();
        if (!v) {
            std::fprintf(stderr, "procbake: --server %s: %s\n", opt.server.c_str(), v.error().message.c_str());
            return kExitFailed;
        }
        engine_version = *v;
        backend.bake = [&server](const std::string& key, const BatchAsset& a, const std::string& dir,
                                 const std::function<void(double)>& progress, const std::atomic<bool>& stop,
                                 std::string& job_id) -> Result<int> {
            return server->bake(a.doc, key, dir, progress, stop, job_id);
        };
    }

    std::vector<AssetRun> runs(n);
    std::mutex mu;
    Progress progress(m, runs, mu);
    std::atomic<bool> stop{false};
    std::atomic<size_t> next{0};
    auto t0 = Clock::now();

    auto work = [&] {
        for (;;) {
            size_t i = next.fetch_add(1);
            if (i >= n)
                return;
            const BatchAsset& a = m.assets[i];
            auto start = Clock::now();
            auto finish = [&](AssetState s, std::string error) {
                std::lock_guard lock(mu);
                runs[i].state = s;
                runs[i].error = std::move(error);
                runs[i].seconds = std::chrono::duration<double>(Clock::now() - start).count();
                progress.finished_locked(i);
            };
            if (stop.load()) {
                finish(AssetState::canceled, "interrupted before it started");
                continue;
            }
            {
                std::lock_guard lock(mu);
                runs[i].state = AssetState::checking;
            }
            auto key = asset_key(a, engine_version);
            if (!key) {
                finish(AssetState::failed, key.error().message);
                continue;
            }
            fs::path final_dir = out / a.name;
            std::string stale = opt.force ? "--force" : outputs_stale_reason(final_dir.string(), *key);
            {
                std::lock_guard lock(mu);
                runs[i].key = *key;
                runs[i].why_rebaked = stale;
            }
            if (stale.empty()) {
                finish(AssetState::skipped, "");
                continue;
            }
            {
                std::lock_guard lock(mu);
                runs[i].state = AssetState::running;
            }
            fs::path partial = out / ("." + a.name + ".partial-" + std::to_string(::getpid()));
            std::error_code e2;
            fs::remove_all(partial, e2);
            fs::create_directories(partial, e2);
            std::string job_id;
            auto on_progress = [&](double p) {
                std::lock_guard lock(mu);
                runs[i].progress = p;
            };
            auto r = backend.bake(*key, a, partial.string(), on_progress, stop, job_id);
            {
                std::lock_guard lock(mu);
                runs[i].job_id = job_id;
            }
            Status st;
            if (r)
                st = write_stamp(partial.string(), *key, engine_version, job_id);
            if (r && st)
                st = replace_folder(partial, final_dir);
            if (!r || !st) {
                fs::remove_all(partial, e2);
                const Error& err = !r ? r.error() : st.error();
                finish(err.kind == ErrorKind::canceled ? AssetState::canceled : AssetState::failed, err.message);
                continue;
            }
            {
                std::lock_guard lock(mu);
                runs[i].artifacts = *r;
            }
            finish(AssetState::baked, "");
        }
    };

    std::fprintf(stderr, "batch: %zu assets from %s → %s (%s, %d at once%s)\n", n, opt.manifest.c_str(),
                 out.string().c_str(), opt.local ? "local" : opt.server.c_str(), parallel,
                 opt.local ? (", " + std::to_string(threads) + " threads each").c_str() : "");
    std::vector<std::thread> pool;
    for (int k = 0; k < parallel; ++k)
        pool.emplace_back(work);
    for (;;) {
        {
            std::lock_guard lock(mu);
            bool all = std::all_of(runs.begin(), runs.end(), [](const AssetRun& r) { return finished(r.state); });
            if (all)
                break;
        }
        if (g_interrupts.load() > 0 && !stop.exchange(true))
            std::fprintf(stderr, "\nbatch: interrupted; canceling running jobs (Ctrl-C again to quit at once)\n");
        progress.tick();
        std::this_thread::sleep_for(std::chrono::milliseconds(100));
    }
    for (auto& t : pool)
        t.join();
    progress.end();
    sigaction(SIGINT, &old_int, nullptr);
    sigaction(SIGTERM, &old_term, nullptr);
    double total_s = std::chrono::duration<double>(Clock::now() - t0).count();

    // Summary: a table on stdout and a JSON file.
    std::map<std::string, int> counts;
    json list = json::array();
    std::printf("%-24s %-8s %8s %9s  %s\n", "asset", "state", "seconds", "artifacts", "note");
    for (size_t i = 0; i < n; ++i) {
        const AssetRun& r = runs[i];
        counts[to_string(r.state)]++;
        std::string note = r.error;
        if (note.empty() && r.state == AssetState::baked)
            note = r.why_rebaked;
        if (!r.job_id.empty())
            note = "job " + r.job_id + (note.empty() ? "" : "; " + note);
        std::printf("%-24s %-8s %8.2f %9d  %s\n", m.assets[i].name.c_str(), to_string(r.state), r.seconds, r.artifacts,
                    note.c_str());
        json a = {{"name", m.assets[i].name},
                  {"state", to_string(r.state)},
                  {"key", r.key},
                  {"seconds", r.seconds},
                  {"out", (out / m.assets[i].name).string()}};
        if (r.state == AssetState::baked) {
            a["artifacts"] = r.artifacts;
            a["reason"] = r.why_rebaked;
        }
        if (!r.error.empty())
            a["error"] = r.error;
        if (!r.job_id.empty())
            a["job_id"] = r.job_id;
        list.push_back(a);
    }
    bool ok = counts["failed"] == 0 && counts["canceled"] == 0;
    int rc = g_interrupts.load() > 0 ? kExitInterrupted : (ok ? kExitOk : kExitFailed);
    std::printf("%zu assets: %d baked, %d skipped, %d failed, %d canceled in %.2f s\n", n, counts["baked"],
                counts["skipped"], counts["failed"], counts["canceled"], total_s);
    json summary = {{"manifest", fs::absolute(opt.manifest).string()},
                    {"mode", opt.local ? "local" : "server"},
                    {"server", opt.server},
                    {"engine_version", engine_version},
                    {"finished_at", iso_time(unix_now_s(), false)},
                    {"seconds", total_s},
                    {"parallel", parallel},
                    {"ok", ok && rc == kExitOk},
                    {"exit_code", rc},
                    {"counts",
                     {{"total", n},
                      {"baked", counts["baked"]},
                      {"skipped", counts["skipped"]},
                      {"failed", counts["failed"]},
                      {"canceled", counts["canceled"]}}},
                    {"assets", list}};
    fs::path summary_path = opt.summary.empty() ? out / "batch-summary.json" : fs::absolute(opt.summary);
    if (Status st = write_file_atomic(summary_path.parent_path().string(), summary_path.filename().string(),
                                      summary.dump(2) + "\n");
        !st) {
        std::fprintf(stderr, "procbake: summary: %s\n", st.error().message.c_str());
        return kExitFailed;
    }
    std::printf("summary: %s\n", summary_path.string().c_str());
    return rc;
}

}  // namespace procbake
