#pragma once
/// The daemon's configuration: one struct, filled from defaults, then an optional
/// config file (`key = value` lines, `#` comments), then the command line, which wins.
/// Every limit has a key; docs/api.md lists them. Nothing here sees HTTP or SQLite.
#include <cstdint>
#include <string>

#include "engine/image_io.h"
#include "job/job_spec.h"

namespace procbake {

struct ServerConfig {
    std::string host = "127.0.0.1";
    int port = 8080;
    std::string data_dir;  ///< required: SQLite file, job folders
    std::string config_file;
    std::string tokens_file;  ///< `token tenant` per line; reloaded on SIGHUP
    bool insecure_no_auth = false;  ///< local demo only: every caller is tenant "local"
    bool no_verify = false;  ///< skip the sandboxed POV-Ray check of jobs with `pov` output
    std::string log_level = "info";

    // Threads: HTTP connections and bakes are separate resources.
    int http_threads = 16;
    int workers = 1;  ///< jobs baked at once
    int bake_threads = 2;  ///< threads per bake

    // Request limits (SPEC §9: guard in-process against cpp-httplib 0.11.4's weaknesses).
    int64_t max_upload_bytes = int64_t(64) << 20;  ///< whole multipart body → 413
    int64_t max_job_bytes = int64_t(1) << 20;  ///< the `job` part (JSON) → 413 before it is parsed
    int max_header_count = 64;  ///< → 431
    int64_t max_header_bytes = 16384;  ///< sum of names and values → 431
    int read_timeout_s = 5;  ///< per read on a connection
    int header_timeout_s = 10;  ///< a whole request head; then the connection is shut
    int write_timeout_s = 5;
    int max_request_s = 60;  ///< a whole upload, start to end → 408
    int body_grace_s = 5;  ///< a body may start this late…
    int64_t min_body_rate = 65536;  ///< …then must arrive at this many bytes/s → 408
    int reserved_http_threads = 4;  ///< never taken by uploads: /healthz, /metrics, GETs
    int keep_alive_max = 32;  ///< requests per connection

    // Job limits.
    int max_queue = 64;  ///< queued jobs → 503 + Retry-After
    int max_jobs_per_tenant = 32;  ///< queued + running jobs of one tenant → 429
    int retry_after_s = 5;
    int max_attempts = 3;  ///< restarts a job may survive while running
    int64_t min_free_bytes = int64_t(128) << 20;  ///< free space on data_dir; below: no job starts, submits → 507
    int retain_days = 0;  ///< finished jobs removed after this many days; 0: kept
    int64_t max_tenant_bytes = 0;  ///< artifact bytes per tenant; beyond: submits → 507; 0: no quota
    ReadLimits read_limits{16384, 16384, int64_t(1) << 26};
    int64_t max_decode_pixels = int64_t(1) << 26;  ///< decoded upload pixels in flight, all requests → wait, 503
    ParseLimits parse_limits{int64_t(1) << 26, 4096, 12, 64};

    // Execution backend (backend.h, docs/cluster.md).
    std::string backend = "local";  ///< local | slurm
    std::string shared_dir;  ///< slurm: job folders every node sees (required)
    std::string slurm_partition;  ///< empty: the cluster's default
    std::string slurm_account;  ///< empty: none
    int slurm_time_limit_min = 60;  ///< per task; 0: the partition's limit
    int slurm_mem_mb = 4096;  ///< memory per task
    int slurm_cpus_per_task = 1;  ///< also the task's bake threads
    int slurm_max_tasks = 16;  ///< K of --array=…%K: tasks of one job at once
    int slurm_tile_attempts = 3;  ///< submissions of a tile before the job fails
    int slurm_poll_ms = 1000;  ///< squeue and tile checks
    std::string slurm_procbake;  ///< procbake on the nodes; empty: next to procbaked
    int tile_size = 1024;  ///< tile side in pixels

    // Preview: synchronous, small.
    int preview_max_side = 512;
    int max_previews = 2;  ///< at once → 503
    int preview_timeout_s = 20;
    /// Decoded preview inputs kept between previews (server/preview_cache.h): pixel
    /// bytes (MiB; 0: off) and images, least recently used first out.
    int preview_cache_mb = 256;
    int preview_cache_entries = 32;
    /// Whole preview answers kept for an identical request (server/preview_cache.h): PNG
    /// bytes and entries.
    int preview_response_cache_mb = 64;
    /// Function values at preview rows kept for the next slider move (engine/value_memo.h):
    /// payload MiB (0: off) and entries (a 512² preview of the sample job holds ~3,400, ~20 MiB).
    int preview_value_cache_mb = 256;
    int preview_value_cache_entries = 65536;
    int preview_response_cache_entries = 64;
};

enum class ParseOutcome {
    ok,
    help,
    error
};

/// Fills `cfg` from argv (and the file named by --config). On error, `message` names
/// the option, the value and what is allowed.
ParseOutcome parse_command_line(int argc, char** argv, ServerConfig& cfg, std::string& message);

/// The usage text, listing every option with its default.
std::string usage_text();

}  // namespace procbake
