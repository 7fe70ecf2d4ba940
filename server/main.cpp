// procbaked: the procbake daemon (SPEC §9, docs/api.md).
//   procbaked --listen HOST:PORT --data DIR [--config FILE] [--tokens FILE | --insecure-no-auth]
// One process: HTTP threads (routes.*), a worker pool (queue.*), SQLite (store.*).
// SIGTERM/SIGINT: stop accepting, requeue running bakes, exit 0. SIGHUP: reload tokens.
#include <malloc.h>
#include <signal.h>
#include <sys/stat.h>

#include <atomic>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <set>
#include <thread>

#include <spdlog/sinks/stdout_color_sinks.h>
#include <spdlog/spdlog.h>

#include "auth.h"
#include "backend.h"
#include "config.h"
#include "queue.h"
#include "routes.h"
#include "store.h"

namespace fs = std::filesystem;
using namespace procbake;

namespace {

// After a crash: temporary files (".NAME.tmp-…") never reached their final name, and a
// job folder without a row belongs to a submit that was never acknowledged.
void clean_data_dir(const std::string& data_dir, Store& store)
{
    std::error_code ec;
    int temps = 0, orphans = 0;
    fs::remove_all(fs::path(data_dir) / "tmp", ec);
    fs::path jobs = fs::path(data_dir) / "jobs";
    fs::create_directories(jobs, ec);
    for (auto it = fs::recursive_directory_iterator(jobs, ec); !ec && it != fs::recursive_directory_iterator();
         it.increment(ec)) {
        std::string name = it->path().filename().string();
        if (name.size() > 1 && name[0] == '.' && name.find(".tmp-") != std::string::npos && it->is_regular_file()) {
            std::error_code rm;
            fs::remove(it->path(), rm);
            ++temps;
        }
    }
    auto ids = store.all_ids();
    std::set<std::string> known(ids.begin(), ids.end());
    for (const auto& d : fs::directory_iterator(jobs, ec))
        if (!known.count(d.path().filename().string())) {
            std::error_code rm;
            fs::remove_all(d.path(), rm);
            ++orphans;
        }
    if (temps || orphans)
        spdlog::info("removed {} temporary files and {} unacknowledged uploads", temps, orphans);
}

}  // namespace

int main(int argc, char** argv)
{
    // glibc malloc (issue 15, D1): a fixed mmap threshold turns off its dynamic one, which
    // after the first large free sends buffers of up to 32 MiB to the per-thread arenas,
    // where freed memory stays resident; buffers of 1 MiB or more are now mapped and
    // unmapped. Fewer arenas than glibc's 8 per core bound what idle HTTP threads hold.
    // The HTTP logger trims the heap after large requests (http_guard.h).
    mallopt(M_MMAP_THRESHOLD, 1 << 20);
    mallopt(M_ARENA_MAX, 4);
    ServerConfig cfg;
    std::string msg;
    switch (parse_command_line(argc, argv, cfg, msg)) {
        case ParseOutcome::help:
            std::fputs(usage_text().c_str(), stdout);
            return 0;
        case ParseOutcome::error:
            std::fprintf(stderr, "procbaked: %s\n", msg.c_str());
            return 2;
        case ParseOutcome::ok:
            break;
    }
    spdlog::set_default_logger(spdlog::stderr_color_mt("procbaked"));
    spdlog::set_level(spdlog::level::from_str(cfg.log_level));
    spdlog::set_pattern("%Y-%m-%dT%H:%M:%S.%e %^%l%$ %v");

    // Signals are taken by one thread with sigwait, so handlers never run inside a bake.
    sigset_t sigs;
    sigemptyset(&sigs);
    for (int s : {SIGTERM, SIGINT, SIGHUP})
        sigaddset(&sigs, s);
    pthread_sigmask(SIG_BLOCK, &sigs, nullptr);
    signal(SIGPIPE, SIG_IGN);

    // Uploads and artifacts are tenants' data: readable by this user only.
    umask(077);
    std::error_code ec;
    fs::create_directories(cfg.data_dir, ec);
    cfg.data_dir = fs::absolute(cfg.data_dir).lexically_normal().string();
    while (cfg.data_dir.size() > 1 && cfg.data_dir.back() == '/')
        cfg.data_dir.pop_back();

    TokenStore tokens;
    if (cfg.insecure_no_auth) {
        spdlog::warn(
            "*** --insecure-no-auth: NO AUTHENTICATION. Every caller is tenant \"local\". "
            "Use this only for a local demo on 127.0.0.1. ***");
    } else if (Status st = tokens.load(cfg.tokens_file); !st) {
        std::fprintf(stderr, "procbaked: %s\n", st.error().message.c_str());
        return 2;
    }

    Store store;
    RecoveryReport rec;
    if (Status st = store.open((fs::path(cfg.data_dir) / "jobs.sqlite").string(), cfg.max_attempts, &rec); !st) {
        std::fprintf(stderr, "procbaked: %s\n", st.error().message.c_str());
        return 1;
    }
    if (rec.requeued || rec.failed)
        spdlog::info("recovery: {} running jobs queued again, {} failed after too many attempts", rec.requeued,
                     rec.failed);
    clean_data_dir(cfg.data_dir, store);

    std::unique_ptr<Backend> backend = make_backend(cfg);
    if (Status st = backend->check(); !st) {
        std::fprintf(stderr, "procbaked: backend %s: %s\n", backend->name(), st.error().message.c_str());
        return 1;
    }
    StorageWatch storage(cfg.data_dir, cfg.min_free_bytes);
    JobQueue queue(store, cfg, *backend, &storage);
    HttpService http(ServiceContext{cfg, store, queue, tokens, storage});
    if (!http.bind(msg)) {
        std::fprintf(stderr, "procbaked: %s\n", msg.c_str());
        return 1;
    }
    queue.start();

    std::atomic<bool> stopped{false};
    std::atomic<bool> run_returned{false};
    std::thread signals([&] {
        for (;;) {
            int sig = 0;
            sigwait(&sigs, &sig);
            if (sig == SIGHUP) {
                if (cfg.insecure_no_auth)
                    continue;
                if (Status st = tokens.reload(); st)
                    spdlog::info("SIGHUP: {} tokens loaded", tokens.size());
                else
                    spdlog::error("SIGHUP: kept the old tokens: {}", st.error().message);
                continue;
            }
            if (!stopped.exchange(true))
                spdlog::info("signal {}: stopping", sig);
            // httplib's stop() does nothing until the server runs: a signal that came
            // during start-up recovery would be lost, so keep asking until run() returns.
            while (!run_returned.load()) {
                http.stop();
                std::this_thread::sleep_for(std::chrono::milliseconds(50));
            }
            return;
        }
    });
    spdlog::info("procbaked listening on http://{}:{} data {} workers {} http-threads {} backend {}", cfg.host,
                 http.port(), cfg.data_dir, cfg.workers, cfg.http_threads, backend->name());
    http.run();
    run_returned = true;
    if (!stopped.exchange(true))
        pthread_kill(signals.native_handle(), SIGTERM);  // wakes the sigwait thread
    // Running bakes stop at their next row block and go back to queued.
    queue.stop();
    signals.join();
    spdlog::info("stopped");
    return 0;
}
