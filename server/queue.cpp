#include "queue.h"

#include <algorithm>
#include <chrono>
#include <ctime>
#include <filesystem>

#include <nlohmann/json.hpp>
#include <spdlog/spdlog.h>

#include "engine/util.h"
#include "job/run_job.h"
#include "job/job_spec.h"

namespace procbake {

namespace fs = std::filesystem;
using json = nlohmann::json;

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

JobQueue::JobQueue(Store& store, const ServerConfig& cfg, Backend& backend, StorageWatch* storage)
    : m_store(store), m_cfg(cfg), m_backend(backend), m_storage(storage)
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
    sweep_expired(unix_now_s());
    {
        std::lock_guard lock(m_mutex);
        for (auto& id : m_store.queued_ids())
            m_queued.push_back(id);
    }
    for (int i = 0; i < m_cfg.workers; ++i)
        m_workers.emplace_back([this] { work(); });
    m_housekeeper = std::thread([this] { housekeeping(); });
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
    m_house_cv.notify_all();
    for (auto& t : m_workers)
        t.join();
    m_workers.clear();
    if (m_housekeeper.joinable())
        m_housekeeper.join();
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
            if (!storage_ready(lock) || m_queued.empty())
                continue;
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
    if (!row || row->state != "queued")
        return;
    if (!m_store.mark_running(id, unix_now_s())) {
        // Still queued: the update itself failed (a full disk under the database).
        if (auto now = m_store.get(id); now && now->state == "queued") {
            if (m_storage)
                m_storage->fault(0);
            std::lock_guard lock(m_mutex);
            m_queued.push_front(id);
        }
        return;
    }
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
        } else if (e.kind == ErrorKind::io && !cancel_asked) {
            storage_fault(id, scrub(e.message, m_cfg.data_dir));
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
    if (ec || report_sha.empty())
        return storage_fault(id, "report.json could not be read back");
    arts.push_back({"report.json", report_bytes, report_sha, "application/json"});
    bytes += uint64_t(report_bytes);
    if (Status st = m_store.mark_succeeded(id, unix_now_s(), r->report.dump(), arts); !st)
        return storage_fault(id, st.error().message);  // SQLITE_FULL: the database is on --data too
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

bool JobQueue::storage_ready(std::unique_lock<std::mutex>& lock)
{
    if (!m_storage)
        return true;
    lock.unlock();
    bool ok = m_storage->ok();
    lock.lock();
    if (!ok)
        m_cv.wait_for(lock, std::chrono::milliseconds(500), [this] { return m_stopping; });
    return ok;
}

void JobQueue::storage_fault(const std::string& id, const std::string& why)
{
    fs::path out = fs::path(job_dir(id)) / "out";
    int64_t written = 0;
    std::error_code ec;
    for (auto it = fs::recursive_directory_iterator(out, ec); !ec && it != fs::recursive_directory_iterator();
         it.increment(ec))
        if (it->is_regular_file(ec))
            written += int64_t(it->file_size(ec));
    fs::remove_all(out, ec);
    // What the job needs: twice what it had written, or 16 bytes per output pixel (an RGBA
    // float EXR), whichever is more; the failing file itself is gone by now.
    int64_t needed = 2 * written;
    if (auto row = m_store.get(id)) {
        json plan = json::parse(row->plan_json, nullptr, false);
        if (plan.is_object() && plan.contains("output") && plan["output"].is_object()) {
            int64_t w = plan["output"].value("width", int64_t(0)), h = plan["output"].value("height", int64_t(0));
            if (w > 0 && h > 0 && w < (int64_t(1) << 20) && h < (int64_t(1) << 20))
                needed = std::max(needed, w * h * 16);
        }
    }
    int faults = 0;
    {
        std::lock_guard lock(m_mutex);
        faults = ++m_storage_faults[id];
    }
    // Bounded: a write error that free space does not cure must not loop for ever.
    if (faults > 3 * m_cfg.max_attempts) {
        m_store.mark_failed(id, unix_now_s(), "io", "",
                            "writing the outputs failed " + std::to_string(faults) + " times: " + why);
        spdlog::warn("job {} state failed: writes failed {} times: {}", id, faults, why);
        return;
    }
    if (m_storage)
        m_storage->fault(needed);
    spdlog::warn(
        "job {} state queued: a write failed ({}); {} bytes of partial output removed; paused until {} bytes are free",
        id, why, written, (m_storage ? m_storage->floor() : 0) + needed);
    bool requeued = bool(m_store.requeue(id));
    {
        std::lock_guard lock(m_mutex);
        if (requeued)
            m_queued.push_front(id);
        else
            m_stuck.push_back(id);
    }
    m_cv.notify_one();
}

bool JobQueue::remove_finished(const std::string& id)
{
    if (!m_store.delete_finished(id))
        return false;
    // The row goes first: a crash now leaves a folder without a row, which the next start
    // removes (clean_data_dir in main.cpp).
    std::error_code ec;
    fs::remove_all(job_dir(id), ec);
    if (ec)
        spdlog::warn("job {}: folder not removed ({}); removed at the next start", id, ec.message());
    spdlog::info("job {} deleted", id);
    return true;
}

int JobQueue::sweep_expired(double now)
{
    if (m_cfg.retain_days <= 0)
        return 0;
    int n = 0;
    for (const auto& id : m_store.finished_before(now - double(m_cfg.retain_days) * 86400.0))
        n += remove_finished(id) ? 1 : 0;
    if (n)
        spdlog::info("retention: {} jobs finished more than {} days ago removed", n, m_cfg.retain_days);
    return n;
}

void JobQueue::housekeeping()
{
    auto next_sweep = std::chrono::steady_clock::now() + std::chrono::minutes(10);
    std::unique_lock lock(m_mutex);
    while (!m_stopping) {
        m_house_cv.wait_for(lock, std::chrono::seconds(1), [this] { return m_stopping; });
        if (m_stopping)
            break;
        if (!m_stuck.empty()) {  // jobs whose requeue hit a full database
            std::vector<std::string> stuck;
            stuck.swap(m_stuck);
            lock.unlock();
            bool ok = !m_storage || m_storage->ok();
            std::vector<std::string> ready, back;
            for (auto& id : stuck)
                (ok && m_store.requeue(id) ? ready : back).push_back(id);
            lock.lock();
            for (auto& id : ready)
                m_queued.push_front(id);
            m_stuck.insert(m_stuck.end(), back.begin(), back.end());
            m_cv.notify_all();
        }
        if (std::chrono::steady_clock::now() >= next_sweep) {
            lock.unlock();
            sweep_expired(unix_now_s());
            lock.lock();
            next_sweep = std::chrono::steady_clock::now() + std::chrono::minutes(10);
        }
    }
}

}  // namespace procbake
