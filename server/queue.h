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
    JobQueue(Store& store, const ServerConfig& cfg, Backend& backend);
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

    /// DATA/jobs/<id>: input/ holds the uploads, out/ the artifacts.
    std::string job_dir(const std::string& id) const;

private:
    void work();
    void run_one(const std::string& id);

    Store& m_store;
    const ServerConfig& m_cfg;
    Backend& m_backend;
    mutable std::mutex m_mutex;
    std::condition_variable m_cv;
    std::deque<std::string> m_queued;
    std::map<std::string, double> m_progress;  ///< running jobs
    std::map<std::string, bool> m_cancel;  ///< running jobs: cancel asked
    std::vector<std::thread> m_workers;
    bool m_stopping = false;
    BakeStats m_stats;
    std::mutex m_admission;
};

}  // namespace procbake
