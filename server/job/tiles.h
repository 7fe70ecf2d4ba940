#pragma once
/// Split bakes (docs/cluster.md): a job's output cut into a grid of exact
/// tiles, each baked by its own process (`procbake bake-tile`, one Slurm array
/// task each), and the streamed assembly of the tiles into the artifacts
/// run_job would have written.
///
/// Rules shared by every function here:
/// - A job folder on shared storage holds job.json (the job as submitted),
///   input/ (its images), tiles.json (the grid and limits, written by the
///   daemon) and tiles/.
/// - Tile i covers output pixels [x0, x1) × [y0, y1) of a row-major grid of
///   T×T tiles (the last column and row are cut to the image). Its pixels are
///   bit-identical to the same pixels of a whole bake (BakeOptions::region),
///   whatever process, thread count or order baked it.
/// - tiles/<i>.tile holds a 64-byte header and the raw float planes;
///   tiles/<i>.json, written after it, holds its size and sha256. Both go
///   temp → fsync → rename, so a tile is either absent or complete; the
///   sidecar's presence means "done".
/// - Errors are values naming the tile and what is wrong; nothing here throws.
#include <cstdint>
#include <optional>
#include <string>

#include <nlohmann/json.hpp>

#include "engine/quality.h"
#include "engine/refine.h"
#include "job/run_job.h"

namespace procbake {

struct TileGrid {
    int out_w = 0, out_h = 0;
    int tile = 1024;  ///< side in pixels
    int cols() const { return (out_w + tile - 1) / tile; }
    int rows() const { return (out_h + tile - 1) / tile; }
    int count() const { return cols() * rows(); }
    /// Tile `index` in [0, count()): its output pixels.
    Region region(int index) const;
    std::string to_string() const;
};

/// tiles.json: what every task needs besides job.json and input/.
struct TileManifest {
    std::string job_id;
    TileGrid grid;
    ReadLimits read_limits;
    ParseLimits parse_limits;
};

/// Float planes a tile stores per pixel: refined (3 or 4), height (0 or 1),
/// normal (0 or 3).
struct TilePlanes {
    int refined = 0, height = 0, normal = 0;
    int per_pixel() const { return refined + height + normal; }
};

/// One verified tile, from its sidecar.
struct TileInfo {
    int index = -1;
    Region region;
    int64_t bytes = 0;
    std::string sha256;
    EvalCounts counts;
    double seconds = 0;
};

/// Bytes of tile `index`'s file for these planes (header included).
int64_t tile_file_bytes(const TileGrid& grid, int index, const TilePlanes& planes);

Status write_manifest(const std::string& job_dir, const TileManifest& m);
Result<TileManifest> read_manifest(const std::string& job_dir);

/// Parses job_dir/job.json against job_dir/input with the manifest's limits.
Result<Job> read_tile_job(const std::string& job_dir, const TileManifest& m);

/// Bakes tile `index` and writes it (file, then sidecar). A tile already done
/// and valid is left alone (a requeued task that had finished). `threads` ≥ 1.
Result<TileInfo> bake_tile(const std::string& job_dir, int index, int threads);

/// Whether tile `index` has its sidecar (it may still fail verification).
bool tile_present(const std::string& job_dir, int index);

/// Checks tile `index`: sidecar readable, file size as the grid and planes say,
/// header matching, sha256 of the file equal to the sidecar's. ErrorKind::io
/// names the problem.
Result<TileInfo> verify_tile(const std::string& job_dir, const TileManifest& m, int index, const TilePlanes& planes);

/// The planes tile `index`'s header names, or nullopt when its header cannot be read.
/// Unverified: pass them to verify_tile, which checks the header against the region.
std::optional<TilePlanes> tile_header_planes(const std::string& job_dir, int index);

/// Removes tile `index` (file and sidecar), e.g. after it failed verification.
void remove_tile(const std::string& job_dir, int index);

/// Statistics of an assembly, for report.json's "cluster" section and
/// docs/cluster.md.
struct AssemblyStats {
    double prepare_s = 0, stream_s = 0, write_s = 0;
    int64_t tile_bytes = 0;
    /// Scanline buffers the streaming held at once.
    int64_t peak_buffer_bytes = 0;
};

/// Writes the job's artifacts into `out_dir` from its verified tiles,
/// bit-identical to run_job and by run_job's recipe (run_job.h: prepare_run,
/// an ArtifactStream, finish_run): the LUTs, offsets, plan and accuracy come
/// from a one-pixel bake of the job (region-independent), the images are
/// streamed scanline by scanline from the tiles (memory ≈ one output row of
/// every image, never the whole image), and report.json lists the artifacts in
/// run_job's order. A `pov` job also needs its refined image in memory (the scene's
/// reference). Every tile is verified again as it is read. `opt.report_extra`
/// is merged into report.json.
Result<RunResult> assemble_tiles(const std::string& job_dir, const std::string& out_dir, const RunOptions& opt,
                                 AssemblyStats* stats = nullptr);

/// The planes a job's tiles hold, from a bake result (any region).
TilePlanes tile_planes_of(const BakeResult& r);

}  // namespace procbake
