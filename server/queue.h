#pragma once
/// The job queue and its worker pool (separate from the HTTP threads). The store is the
/// source of truth; the queue holds ids of queued jobs in submission order, the progress
/// of running ones and the cancel flags. A job becomes `succeeded` only after run_job has
/// written every artifact (temp → fsync → rename → fsync(dir)) and report.json.
#include <atomic>
#include <condition_variable>
#include <cstdint>
#include <deque>
#include <map>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include "backend.h"
#include "config.h"
#include "storage.h"
#include "store.h"

namespace procbake {

/// Bake durations, for /metrics (Prometheus histogram, seconds).
struct BakeStats {
    static constexpr double kBuckets[] = {0.1, 0.5, 1, 2, 5, 10, 30, 60, 300, 1800};
    uint64_t counts[std::size(kBuckets) + 1] = {};  ///< last: +Inf
    double sum = 0;
    uint64_t total = 0;
    uint64_t bytes_written = 0;
};

enum class CancelOutcome {
    canceled,
    canceling,
    already_finished,
    not_found
};

class JobQueue {
public:
    /// Jobs run on `backend` (backend.h): the local worker pool or Slurm.
    /// `storage` (optional): no job starts while it reports low; a job whose writes fail goes
    /// back to queued, its attempt not counted, its partial out/ removed (issue 15, D4).
    JobQueue(Store& store, const ServerConfig& cfg, Backend& backend, StorageWatch* storage = nullptr);
    ~JobQueue();
    /// Loads the queued jobs and starts the workers.
    void start();
    /// Stops the workers: running bakes stop at the next row block and go back to queued.
    void stop();

    /// Under the admission lock (call through admit()): whether one more job fits.
    size_t depth() const;
    void push(const std::string& id);
    CancelOutcome cancel(const std::string& id);
    /// Progress of a running job in [0, 1]; -1 when not running here.
    double progress(const std::string& id) const;
    BakeStats stats() const;
    /// Serialises admission (queue depth, idempotency keys) across HTTP threads.
    std::mutex& admission_mutex() { return m_admission; }

    /// Removes a finished job: its row and artifact rows, then DATA/jobs/<id> (artifacts and
    /// inputs). False when the job is not finished (or not there).
    bool remove_finished(const std::string& id);
    /// Removes every job finished more than cfg.retain_days days before `now` (unix s);
    /// the number removed. start() runs it, then a housekeeping thread every 10 minutes.
    int sweep_expired(double now);

    /// DATA/jobs/<id>: input/ holds the uploads, out/ the artifacts.
    std::string job_dir(const std::string& id) const;

private:
    void work();
    void run_one(const std::string& id);
    /// A running job's write failed: partial out/ removed, back to queued (attempt given
    /// back), storage paused; failed after 3 × max-attempts such faults in one run.
    void storage_fault(const std::string& id, const std::string& why);
    /// While storage is low: false after a bounded wait (the caller loops).
    bool storage_ready(std::unique_lock<std::mutex>& lock);
    void housekeeping();

    Store& m_store;
    const ServerConfig& m_cfg;
    Backend& m_backend;
    mutable std::mutex m_mutex;
    std::condition_variable m_cv;
    std::condition_variable m_house_cv;
    std::deque<std::string> m_queued;
    std::map<std::string, double> m_progress;  ///< running jobs
    std::map<std::string, bool> m_cancel;  ///< running jobs: cancel asked
    std::vector<std::thread> m_workers;
    std::thread m_housekeeper;
    StorageWatch* m_storage = nullptr;
    std::map<std::string, int> m_storage_faults;  ///< per job, this run
    std::vector<std::string> m_stuck;  ///< requeue failed (database full): retried on resume
    bool m_stopping = false;
    BakeStats m_stats;
    std::mutex m_admission;
};

}  // namespace procbake
