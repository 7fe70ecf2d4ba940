#pragma once
/// The Slurm backend (docs/cluster.md): a job becomes one array job named
/// procbake-<job id>, task i baking tile i (tiles.h) with `procbake bake-tile`
/// on shared storage. The daemon polls squeue, verifies each tile (size +
/// sha256), submits again the tiles whose task ended without one (a killed or
/// failed task), and assembles the artifacts when every tile is there. Cancel:
/// scancel by name. Stop: the array job keeps running, and the restarted daemon
/// adopts it by name instead of submitting again. No user text reaches sbatch's
/// argv or the batch script: the job id is the daemon's, numbers are printed as
/// numbers, names and paths come from the daemon's config.
#include <map>
#include <set>
#include <string>
#include <vector>

#include "backend.h"
#include "job/tiles.h"

namespace procbake {

/// A command's outcome: exit status (-1: could not run or timed out), stdout,
/// stderr.
struct CommandResult {
    int status = -1;
    std::string out, err;
};

/// Runs argv without a shell, with a wall-time limit.
CommandResult run_command(const std::vector<std::string>& argv, int timeout_s = 30);

/// "0-3,5,7-9" for sbatch --array.
std::string array_ranges(const std::vector<int>& sorted_indices);

class SlurmBackend final : public Backend {
public:
    explicit SlurmBackend(const ServerConfig& cfg);
    const char* name() const override { return "slurm"; }
    Status check() override;
    Result<RunResult> run(const BackendJob& job) override;

private:
    struct Tasks {
        bool ok = false;  ///< squeue answered
        std::map<int, std::string> state;  ///< array index → state, tasks not finished
        std::set<std::string> array_ids;
    };
    Tasks query(const std::string& slurm_name) const;
    Result<std::string> submit(const std::string& id, const std::string& dir, const std::vector<int>& indices) const;
    void cancel_all(const std::string& slurm_name) const;
    std::string task_detail(const std::string& array_id, int index) const;

    // The stages of run(): stage the job and its tile grid in the shared folder, poll
    // Slurm and the tiles (collecting the verified ones, submitting the lost ones)
    // until every tile is there; run() then assembles them.
    struct Watch;
    Result<TileManifest> stage_job(const BackendJob& j, const std::string& sdir) const;
    Status wait_for_tiles(const BackendJob& j, const std::string& slurm_name, const std::string& sdir,
                          const TileManifest& manifest, Watch& w) const;
    void collect_tiles(const BackendJob& j, const std::string& sdir, const TileManifest& manifest, const Tasks& tasks,
                       Watch& w) const;
    Status submit_lost(const BackendJob& j, const std::string& slurm_name, const std::string& sdir, const Tasks& tasks,
                       Watch& w) const;

    const ServerConfig& m_cfg;
    std::string m_procbake;
    int64_t m_max_array = 1001;
};

}  // namespace procbake
