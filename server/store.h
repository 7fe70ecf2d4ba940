#pragma once
/// The job table: SQLite in WAL mode with synchronous=FULL, so a committed row survives
/// kill -9 and power loss. The only file that sees SQLite. One connection behind a mutex:
/// every call is a short statement or transaction; all methods are thread-safe.
/// JSON columns are opaque text here (routes.* and queue.* build them).
#include <cstdint>
#include <mutex>
#include <optional>
#include <string>
#include <vector>

#include "engine/status.h"

struct sqlite3;

namespace procbake {

struct StoredArtifact {
    std::string name;
    int64_t bytes = 0;
    std::string sha256;
    std::string content_type;
};

struct JobRow {
    std::string id;
    std::string tenant;
    std::string state;  ///< queued, running, succeeded, failed, canceled
    double created_at = 0, started_at = 0, finished_at = 0;  ///< unix seconds, 0: not yet
    std::string idem_key, body_sha;
    std::string job_json;  ///< the job as accepted, image paths rewritten to input/
    std::string plan_json;  ///< computed when the job was accepted
    std::string report_json;  ///< report.json, once succeeded
    std::string error_kind, error_field, error_message;
    int attempts = 0;
    bool cancel_requested = false;
};

/// What a restart found and did.
struct RecoveryReport {
    int requeued = 0;  ///< running → queued
    int failed = 0;  ///< running too many times → failed
};

class Store {
public:
    ~Store();
    /// Opens (creating) DIR/jobs.sqlite, runs PRAGMA integrity_check (refuses a damaged
    /// file), and puts running jobs back in the queue (or fails those that were running
    /// `max_attempts` times while other jobs finished, or 3 × max_attempts times in all: a job
    /// that crashes the daemon must not crash it forever, a crash loop must not fail innocent jobs).
    Status open(const std::string& path, int max_attempts, RecoveryReport* recovery);

    /// Inserts a queued job; fails with invalid_input on a duplicate (tenant, idem_key).
    Status insert(const JobRow& row);
    std::optional<JobRow> get(const std::string& id);
    std::optional<JobRow> get_by_key(const std::string& tenant, const std::string& key);
    /// Own jobs, newest first; state empty: all.
    std::vector<JobRow> list(const std::string& tenant, const std::string& state, int limit);
    std::vector<std::string> queued_ids();  ///< oldest first
    int count_active(const std::string& tenant);  ///< queued + running
    std::vector<std::pair<std::string, int64_t>> count_by_state();

    /// queued → running (attempts + 1). False when the job is not queued any more.
    bool mark_running(const std::string& id, double now);
    /// running → succeeded, with its artifacts, in one transaction.
    Status mark_succeeded(const std::string& id, double now, const std::string& report_json,
                          const std::vector<StoredArtifact>& artifacts);
    Status mark_failed(const std::string& id, double now, const std::string& kind, const std::string& field,
                       const std::string& message);
    /// queued|running → canceled. False when the job was already finished.
    bool mark_canceled(const std::string& id, double now);
    bool mark_cancel_requested(const std::string& id);
    Status requeue(const std::string& id);  ///< running → queued (shutdown)

    /// Removes a finished (succeeded, failed, canceled) job's row and its artifact rows, so
    /// the id answers 404 from now on (no tombstone). False when not finished or not there.
    bool delete_finished(const std::string& id);
    /// Finished jobs with 0 < finished_at < before (unix seconds), oldest first.
    std::vector<std::string> finished_before(double before);
    /// Sum of the recorded (durable) artifact sizes of a tenant's jobs, in bytes.
    int64_t tenant_bytes(const std::string& tenant);

    std::vector<StoredArtifact> artifacts(const std::string& id);
    std::vector<std::string> all_ids();

private:
    Status exec(const char* sql);
    /// At open: counts a death against the jobs that were running (see open()).
    Status recover_attempts();
    sqlite3* m_db = nullptr;
    std::mutex m_mutex;
};

}  // namespace procbake
