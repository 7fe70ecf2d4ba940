#include "queue.h"

#include <algorithm>
#include <chrono>
#include <ctime>
#include <filesystem>

#include <spdlog/spdlog.h>

#include "engine/util.h"
#include "job/run_job.h"
#include "job/job_spec.h"

namespace procbake {

namespace fs = std::filesystem;

namespace {

const char* kind_name(ErrorKind k)
{
    switch (k) {
        case ErrorKind::invalid_input:
            return "invalid_input";
        case ErrorKind::too_large:
            return "too_large";
        case ErrorKind::io:
            return "io";
        case ErrorKind::canceled:
            return "canceled";
        default:
            return "internal";
    }
}

// Never let a server path reach a client: messages keep only what follows DATA/.
std::string scrub(std::string msg, const std::string& data_dir)
{
    for (size_t p; !data_dir.empty() && (p = msg.find(data_dir)) != std::string::npos;)
        msg.replace(p, data_dir.size(), "");
    return msg;
}

}  // namespace

JobQueue::JobQueue(Store& store, const ServerConfig& cfg, Backend& backend)
    : m_store(store), m_cfg(cfg), m_backend(backend)
{
}

JobQueue::~JobQueue()
{
    stop();
}

std::string JobQueue::job_dir(const std::string& id) const
{
    return (fs::path(m_cfg.data_dir) / "jobs" / id).string();
}

void JobQueue::start()
{
    {
        std::lock_guard lock(m_mutex);
        for (auto& id : m_store.queued_ids())
            m_queued.push_back(id);
    }
    for (int i = 0; i < m_cfg.workers; ++i)
        m_workers.emplace_back([this] { work(); });
}

void JobQueue::stop()
{
    {
        std::lock_guard lock(m_mutex);
        if (m_stopping)
            return;
        m_stopping = true;
    }
    m_cv.notify_all();
    for (auto& t : m_workers)
        t.join();
    m_workers.clear();
}

size_t JobQueue::depth() const
{
    std::lock_guard lock(m_mutex);
    return m_queued.size();
}

void JobQueue::push(const std::string& id)
{
    {
        std::lock_guard lock(m_mutex);
        m_queued.push_back(id);
    }
    m_cv.notify_one();
}

CancelOutcome JobQueue::cancel(const std::string& id)
{
    std::unique_lock lock(m_mutex);
    if (auto it = m_cancel.find(id); it != m_cancel.end()) {
        it->second = true;
        lock.unlock();
        m_store.mark_cancel_requested(id);
        return CancelOutcome::canceling;
    }
    auto q = std::find(m_queued.begin(), m_queued.end(), id);
    if (q != m_queued.end())
        m_queued.erase(q);
    // Not running here: queued (or just popped and not yet marked running; the worker's
    // mark_running then fails and it skips the job).
    if (m_store.mark_canceled(id, unix_now_s())) {
        spdlog::info("job {} state canceled", id);
        return CancelOutcome::canceled;
    }
    return m_store.get(id) ? CancelOutcome::already_finished : CancelOutcome::not_found;
}

double JobQueue::progress(const std::string& id) const
{
    std::lock_guard lock(m_mutex);
    auto it = m_progress.find(id);
    return it == m_progress.end() ? -1.0 : it->second;
}

BakeStats JobQueue::stats() const
{
    std::lock_guard lock(m_mutex);
    return m_stats;
}

void JobQueue::work()
{
    for (;;) {
        std::string id;
        {
            std::unique_lock lock(m_mutex);
            m_cv.wait(lock, [this] { return m_stopping || !m_queued.empty(); });
            if (m_stopping)
                return;
            id = m_queued.front();
            m_queued.pop_front();
            // Registered before mark_running, so a cancel from now on reaches the bake.
            m_progress[id] = 0.0;
            m_cancel[id] = false;
        }
        run_one(id);
        std::lock_guard lock(m_mutex);
        m_progress.erase(id);
        m_cancel.erase(id);
    }
}

void JobQueue::run_one(const std::string& id)
{
    auto row = m_store.get(id);
    if (!row || row->state != "queued" || !m_store.mark_running(id, unix_now_s()))
        return;
    if (row->cancel_requested) {
        m_store.mark_canceled(id, unix_now_s());
        return;
    }
    spdlog::info("job {} state running tenant {} attempt {}", id, row->tenant, row->attempts + 1);
    auto t0 = std::chrono::steady_clock::now();
    std::string dir = job_dir(id);
    auto job = parse_job(row->job_json, (fs::path(dir) / "input").string(), m_cfg.parse_limits);
    if (!job) {
        m_store.mark_failed(id, unix_now_s(), kind_name(job.error().kind), job.error().field,
                            scrub(job.error().message, m_cfg.data_dir));
        spdlog::warn("job {} state failed: {}", id, job.error().message);
        return;
    }
    RunOptions opt;
    opt.threads = m_cfg.bake_threads;
    opt.verify = !m_cfg.no_verify;  // only acts on jobs whose outputs include "pov"
    opt.read_limits = m_cfg.read_limits;
    opt.parse_limits = m_cfg.parse_limits;
    BackendJob bj{
        id,
        row->job_json,
        &*job,
        (fs::path(dir) / "input").string(),
        (fs::path(dir) / "out").string(),
        opt,
        [this, &id](double p) {
            std::lock_guard lock(m_mutex);
            m_progress[id] = p;
            return m_cancel[id] ? BackendSignal::cancel : m_stopping ? BackendSignal::stop : BackendSignal::go;
        }};
    const std::string& out_dir = bj.out_dir;
    auto r = m_backend.run(bj);
    double secs = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    bool stopping, cancel_asked;
    {
        std::lock_guard lock(m_mutex);
        stopping = m_stopping;
        cancel_asked = m_cancel[id];
    }
    if (!r) {
        const Error& e = r.error();
        if (e.kind == ErrorKind::canceled && !cancel_asked && stopping) {
            m_store.requeue(id);
            spdlog::info("job {} state queued (daemon stopping)", id);
        } else if (e.kind == ErrorKind::canceled) {
            m_store.mark_canceled(id, unix_now_s());
            spdlog::info("job {} state canceled after {:.2f} s", id, secs);
        } else {
            m_store.mark_failed(id, unix_now_s(), kind_name(e.kind), e.field, scrub(e.message, m_cfg.data_dir));
            spdlog::warn("job {} state failed after {:.2f} s: {}", id, secs, scrub(e.message, m_cfg.data_dir));
        }
        return;
    }
    std::vector<StoredArtifact> arts;
    uint64_t bytes = 0;
    for (const auto& a : r->artifacts) {
        arts.push_back({a.name, a.bytes, a.sha256, a.content_type});
        bytes += uint64_t(a.bytes);
    }
    // report.json is written last by run_job and is an artifact like the others.
    std::string report_path = (fs::path(out_dir) / "report.json").string();
    std::error_code ec;
    int64_t report_bytes = int64_t(fs::file_size(report_path, ec));
    std::string report_sha = sha256_file(report_path);
    if (ec || report_sha.empty()) {
        m_store.mark_failed(id, unix_now_s(), "io", "", "report.json could not be read back");
        return;
    }
    arts.push_back({"report.json", report_bytes, report_sha, "application/json"});
    bytes += uint64_t(report_bytes);
    if (Status st = m_store.mark_succeeded(id, unix_now_s(), r->report.dump(), arts); !st) {
        spdlog::error("job {}: {}", id, st.error().message);
        return;
    }
    std::lock_guard lock(m_mutex);
    size_t b = 0;
    while (b < std::size(BakeStats::kBuckets) && secs > BakeStats::kBuckets[b])
        ++b;
    m_stats.counts[b]++;
    m_stats.sum += secs;
    m_stats.total++;
    m_stats.bytes_written += bytes;
    spdlog::info("job {} state succeeded in {:.2f} s, {} artifacts, {} bytes", id, secs, arts.size(), bytes);
}

}  // namespace procbake
