#pragma once
/// procbake bake-tile JOB_DIR --tile INDEX [--threads N]: one tile of a split
/// bake (server/job/tiles.h, docs/cluster.md), as a Slurm array task runs it.
#include <string>
#include <vector>

namespace procbake {

/// Exit codes: 0 the tile is written (or was already there and verified), 2 bad
/// arguments or job, 1 other failures. --threads defaults to
/// $SLURM_CPUS_PER_TASK, else 1.
int bake_tile_main(const std::vector<std::string>& args);

}  // namespace procbake
