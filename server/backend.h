#pragma once
/// Execution backends (docs/cluster.md): where a job's bake runs. The daemon
/// stays the API and the source of truth (store.h); a backend only turns a
/// running job into a folder of artifacts, the same bytes whichever backend
/// ran it.
///   local: run_job in the daemon's worker threads (the default).
///   slurm: an array job of `procbake bake-tile` tasks on shared storage,
///          assembled by the daemon (slurm_backend.h).
#include <functional>
#include <memory>
#include <string>

#include "job/run_job.h"
#include "config.h"

namespace procbake {

/// What the queue answers a backend that reports progress.
enum class BackendSignal {
    go,  ///< keep going
    cancel,  ///< the user canceled: stop and clean up (Slurm: scancel)
    stop,  ///< the daemon is stopping: stop here, leave cluster work running
        ///< for the restart
};

struct BackendJob {
    std::string id;  ///< the daemon's job id (letters, digits, '-', '_' only)
    std::string job_json;  ///< the job as submitted
    const Job* job = nullptr;  ///< parsed against input_dir
    std::string input_dir;  ///< the uploads
    std::string out_dir;  ///< where the artifacts go
    RunOptions opt;  ///< opt.progress is ignored: use poll
    /// Progress in [0, 1]; called often, from the thread that runs the job.
    std::function<BackendSignal(double)> poll;
};

class Backend {
public:
    virtual ~Backend() = default;
    virtual const char* name() const = 0;
    /// Once at start-up: whether the backend can run at all (tools found, folders
    /// writable).
    virtual Status check() { return {}; }
    /// Runs the job to its artifacts. Errors as run_job's; ErrorKind::canceled
    /// after a cancel or stop signal.
    virtual Result<RunResult> run(const BackendJob& job) = 0;
};

/// The backend `cfg.backend` names (config.cpp checked the name).
std::unique_ptr<Backend> make_backend(const ServerConfig& cfg);

}  // namespace procbake
