#include "backend.h"

#include "slurm_backend.h"

namespace procbake {

namespace {

// Today's worker pool: the bake runs in the calling worker thread.
class LocalBackend final : public Backend {
public:
    const char* name() const override { return "local"; }
    Result<RunResult> run(const BackendJob& j) override
    {
        RunOptions opt = j.opt;
        opt.progress = [&j](double p) { return j.poll(p) == BackendSignal::go; };
        return run_job(*j.job, j.out_dir, opt);
    }
};

}  // namespace

std::unique_ptr<Backend> make_backend(const ServerConfig& cfg)
{
    if (cfg.backend == "slurm")
        return std::make_unique<SlurmBackend>(cfg);
    return std::make_unique<LocalBackend>();
}

}  // namespace procbake
