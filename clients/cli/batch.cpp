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
#include <set>
#include <sstream>
#include <thread>

#include "engine/util.h"
#include "job/run_job.h"
#include "job/job_spec.h"
#include "batch_server.h"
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
// The stages of cmd_batch: signals, planning, the output folder, the backend, the worker
// pool and the summary.

// SIGINT/SIGTERM go to on_interrupt from before anything runs until the workers are done.
class InterruptHandlers {
public:
    void install()
    {
        struct sigaction sa {};
        sa.sa_handler = on_interrupt;
        sigemptyset(&sa.sa_mask);
        sigaction(SIGINT, &sa, &m_old_int);
        sigaction(SIGTERM, &sa, &m_old_term);
    }

    void restore()
    {
        sigaction(SIGINT, &m_old_int, nullptr);
        sigaction(SIGTERM, &m_old_term, nullptr);
    }

private:
    struct sigaction m_old_int {
    }, m_old_term{};
};

struct Parallelism {
    int parallel = 1;  ///< assets at once, in [1, assets]
    int threads = 1;  ///< engine threads per local bake
};

Parallelism plan_parallelism(const Options& opt, const Manifest& m)
{
    const size_t n = m.assets.size();
    const int hw = int(std::max(1u, std::thread::hardware_concurrency()));
    Parallelism p;
    p.parallel = opt.jobs > 0 ? opt.jobs : (m.jobs > 0 ? m.jobs : (opt.local ? hw : 4));
    p.parallel = std::max(1, std::min<int>(p.parallel, int(n)));
    p.threads = opt.threads > 0 ? opt.threads : std::max(1, hw / p.parallel);
    return p;
}

// Creates --out and removes the leftovers of an interrupted run (partial folders are never
// reused). Returns the absolute folder, or empty after printing why it cannot be used.
fs::path prepare_out(const std::string& out_arg)
{
    std::error_code ec;
    fs::create_directories(out_arg, ec);
    if (ec || !fs::is_directory(out_arg, ec)) {
        std::fprintf(stderr, "procbake: --out \"%s\": cannot create the folder\n", out_arg.c_str());
        return {};
    }
    const fs::path out = fs::absolute(out_arg);
    for (const auto& e : fs::directory_iterator(out, ec)) {
        std::string f = e.path().filename().string();
        if (f.front() == '.' && (f.find(".partial-") != std::string::npos || f.find(".old-") != std::string::npos))
            fs::remove_all(e.path(), ec);
    }
    return out;
}

Backend local_backend(int threads)
{
    Backend backend;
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
    return backend;
}

// A backend baking through `server` (which must outlive it).
Backend server_backend(BatchServer& server)
{
    Backend backend;
    backend.bake = [&server](const std::string& key, const BatchAsset& a, const std::string& dir,
                             const std::function<void(double)>& progress, const std::atomic<bool>& stop,
                             std::string& job_id) -> Result<int> {
        return server.bake(a.doc, key, dir, progress, stop, job_id);
    };
    return backend;
}

// Every asset of a manifest through a pool of workers; Ctrl-C (g_interrupts) sets `stop`.
class BatchRun {
public:
    BatchRun(const Manifest& m, const Options& opt, fs::path out, std::string engine_version, Backend backend)
        : m_manifest(m),
          m_opt(opt),
          m_out(std::move(out)),
          m_engine_version(std::move(engine_version)),
          m_backend(std::move(backend)),
          m_runs(m.assets.size()),
          m_progress(m, m_runs, m_mutex)
    {
    }

    /// Runs `parallel` workers until every asset has finished; returns when they are joined.
    void run(int parallel)
    {
        std::vector<std::thread> pool;
        for (int k = 0; k < parallel; ++k)
            pool.emplace_back([this] { work(); });
        for (;;) {
            {
                std::lock_guard lock(m_mutex);
                bool all =
                    std::all_of(m_runs.begin(), m_runs.end(), [](const AssetRun& r) { return finished(r.state); });
                if (all)
                    break;
            }
            if (g_interrupts.load() > 0 && !m_stop.exchange(true))
                std::fprintf(stderr, "\nbatch: interrupted; canceling running jobs (Ctrl-C again to quit at once)\n");
            m_progress.tick();
            std::this_thread::sleep_for(std::chrono::milliseconds(100));
        }
        for (auto& t : pool)
            t.join();
        m_progress.end();
    }

    const std::vector<AssetRun>& runs() const { return m_runs; }

private:
    void work()
    {
        for (;;) {
            size_t i = m_next.fetch_add(1);
            if (i >= m_runs.size())
                return;
            bake_asset(i);
        }
    }

    // Runs `f` on asset i's record with the lock held.
    template <class F>
    void update(size_t i, F&& f)
    {
        std::lock_guard lock(m_mutex);
        f(m_runs[i]);
    }

    // One asset: check its key against its outputs, bake into a partial folder, stamp,
    // move into place.
    void bake_asset(size_t i)
    {
        const BatchAsset& a = m_manifest.assets[i];
        auto start = Clock::now();
        auto finish = [&](AssetState s, std::string error) {
            std::lock_guard lock(m_mutex);
            m_runs[i].state = s;
            m_runs[i].error = std::move(error);
            m_runs[i].seconds = std::chrono::duration<double>(Clock::now() - start).count();
            m_progress.finished_locked(i);
        };
        if (m_stop.load())
            return finish(AssetState::canceled, "interrupted before it started");
        update(i, [](AssetRun& r) { r.state = AssetState::checking; });
        auto key = asset_key(a, m_engine_version);
        if (!key)
            return finish(AssetState::failed, key.error().message);
        fs::path final_dir = m_out / a.name;
        std::string stale = m_opt.force ? "--force" : outputs_stale_reason(final_dir.string(), *key);
        update(i, [&](AssetRun& r) {
            r.key = *key;
            r.why_rebaked = stale;
        });
        if (stale.empty())
            return finish(AssetState::skipped, "");
        update(i, [](AssetRun& r) { r.state = AssetState::running; });
        fs::path partial = m_out / ("." + a.name + ".partial-" + std::to_string(::getpid()));
        std::error_code e2;
        fs::remove_all(partial, e2);
        fs::create_directories(partial, e2);
        std::string job_id;
        auto on_progress = [&](double p) { update(i, [p](AssetRun& r) { r.progress = p; }); };
        auto r = m_backend.bake(*key, a, partial.string(), on_progress, m_stop, job_id);
        update(i, [&](AssetRun& run) { run.job_id = job_id; });
        Status st;
        if (r)
            st = write_stamp(partial.string(), *key, m_engine_version, job_id);
        if (r && st)
            st = replace_folder(partial, final_dir);
        if (!r || !st) {
            fs::remove_all(partial, e2);
            const Error& err = !r ? r.error() : st.error();
            return finish(err.kind == ErrorKind::canceled ? AssetState::canceled : AssetState::failed, err.message);
        }
        update(i, [&](AssetRun& run) { run.artifacts = *r; });
        finish(AssetState::baked, "");
    }

    const Manifest& m_manifest;
    const Options& m_opt;
    const fs::path m_out;
    const std::string m_engine_version;
    Backend m_backend;
    std::vector<AssetRun> m_runs;
    std::mutex m_mutex;
    Progress m_progress;
    std::atomic<bool> m_stop{false};
    std::atomic<size_t> m_next{0};
};

// The per-asset table on stdout; returns the assets' JSON list and counts by state.
json print_asset_table(const Manifest& m, const std::vector<AssetRun>& runs, const fs::path& out,
                       std::map<std::string, int>& counts)
{
    json list = json::array();
    std::printf("%-24s %-8s %8s %9s  %s\n", "asset", "state", "seconds", "artifacts", "note");
    for (size_t i = 0; i < runs.size(); ++i) {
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
    return list;
}

// Summary: the table and totals on stdout and a JSON file. Returns the exit code.
int write_summary(const Options& opt, const Manifest& m, const std::vector<AssetRun>& runs, const fs::path& out,
                  const std::string& engine_version, int parallel, double total_s)
{
    const size_t n = runs.size();
    std::map<std::string, int> counts;
    json list = print_asset_table(m, runs, out, counts);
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

}  // namespace

int cmd_batch(const std::vector<std::string>& args)
{
    // Ctrl-C from the start: nothing is written before the workers run, and they cancel.
    InterruptHandlers handlers;
    handlers.install();
    Options opt;
    if (int rc = parse_options(args, opt); rc != kExitOk)
        return rc;
    auto manifest = load_manifest(opt.manifest);
    if (!manifest) {
        std::fprintf(stderr, "procbake: %s\n", manifest.error().message.c_str());
        return kExitBadInput;
    }
    const Manifest& m = *manifest;
    const Parallelism par = plan_parallelism(opt, m);
    const fs::path out = prepare_out(opt.out);
    if (out.empty())
        return kExitBadInput;

    std::string engine_version = PROCBAKE_VERSION;
    std::unique_ptr<BatchServer> server;
    Backend backend;
    if (opt.local) {
        backend = local_backend(par.threads);
    } else {
        server = std::make_unique<BatchServer>(opt.server, opt.token, opt.force);
        auto v = server->engine_version();
        if (!v) {
            std::fprintf(stderr, "procbake: --server %s: %s\n", opt.server.c_str(), v.error().message.c_str());
            return kExitFailed;
        }
        engine_version = *v;
        backend = server_backend(*server);
    }

    BatchRun batch(m, opt, out, engine_version, std::move(backend));
    auto t0 = Clock::now();
    std::fprintf(stderr, "batch: %zu assets from %s → %s (%s, %d at once%s)\n", m.assets.size(), opt.manifest.c_str(),
                 out.string().c_str(), opt.local ? "local" : opt.server.c_str(), par.parallel,
                 opt.local ? (", " + std::to_string(par.threads) + " threads each").c_str() : "");
    batch.run(par.parallel);
    handlers.restore();
    double total_s = std::chrono::duration<double>(Clock::now() - t0).count();
    return write_summary(opt, m, batch.runs(), out, engine_version, par.parallel, total_s);
}

}  // namespace procbake
