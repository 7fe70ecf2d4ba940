#pragma once
/// Running a job into a folder of artifacts: read inputs, bake, write every artifact
/// atomically (temp → fsync → rename → fsync(dir)), and the report.json that lists
/// them with their sha256. Shared by `procbake bake` and the daemon, so a local bake
/// and a served one produce the same bytes.
#include <cstdint>
#include <functional>
#include <optional>
#include <set>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "engine/image_io.h"
#include "engine/job.h"
#include "engine/refine.h"
#include "engine/status.h"
#include "job/accuracy.h"
#include "job/job_spec.h"

namespace procbake {

struct ArtifactInfo {
    std::string name;          ///< relative to the output folder, e.g. "refined.exr", "pov/verify.pov"
    int64_t bytes = 0;
    std::string sha256;        ///< lowercase hex
    std::string content_type;
    std::string colorspace;    ///< linear, srgb, data, or "" for non-images
};

struct RunOptions {
    int threads = 1;
    std::function<bool(double)> progress;  ///< as BakeOptions::progress
    ReadLimits read_limits;
    ParseLimits parse_limits;
    /// Jobs with the `pov` output: render pov/verify.pov inside the sandbox (sandbox.h)
    /// and compare it with pov/reference.png; report.json's "verify" records max error,
    /// RMSE and PSNR in LSB16 and passed/failed/unavailable. A failed or impossible
    /// verification never fails the job: the bake is kept.
    bool verify = false;
    double verify_seconds = 300;  ///< wall-time limit of the render
    /// run_job bakes the output in strips of about this many pixels (whole rows,
    /// multiples of 16) and streams each strip into the image files while the next one
    /// bakes: memory stays flat with output size (docs/performance.md).
    int64_t stream_strip_pixels = int64_t(1) << 20;
    /// Extra top-level keys of report.json (the Slurm backend's "cluster" section).
    nlohmann::json report_extra = nlohmann::json::object();
};

/// A job's images as run_job bakes them (the texture quantised to 16 bits for `pov` jobs).
struct JobInputs {
    Image texture;
    std::optional<Image> height, labels;
    bool tex_exact16 = true;
    double read_s = 0;
    BakeInputs view() const { return {&texture, height ? &*height : nullptr, labels ? &*labels : nullptr}; }
};

/// Reads and checks the job's images (limits from `opt`), as run_job does.
Result<JobInputs> read_job_inputs(const Job& job, const RunOptions& opt);

struct RunResult {
    nlohmann::json report;
    std::vector<ArtifactInfo> artifacts;
};

/// Reads the job's images, bakes, writes the artifacts and report.json into `out_dir`
/// (created if missing). On error nothing half-written is left under a final name.
/// The images are baked in strips of stream_strip_rows() rows and streamed into their
/// files (refined, height, normal; a `pov` job also keeps the refined image whole for
/// its scene's reference): the bytes are those of one whole bake, for any strip size.
/// report.json "streaming" says how (strips, rows, formats, writer time).
Result<RunResult> run_job(const Job& job, const std::string& out_dir, const RunOptions& opt);

/// One image artifact: refined, height or normal (`plane` 0, 1, 2) in one file format.
struct ImageArtifact {
    const char* name;
    int plane;
    FileFormat format;
    ColorSpace colorspace;
};
/// The image artifacts `job` asks for at out_w × out_h, in the formats resolved_formats
/// gives, in the order report.json lists them (refined, then height, then normal; the
/// LUT images come between refined and height). Shared by run_job, write_run_artifacts
/// and the tile assembly, so all three write and list the same files.
std::vector<ImageArtifact> image_artifacts(const Job& job, int out_w, int out_h);

/// Rows per strip of a streamed bake of an out_w-wide output: about strip_pixels pixels,
/// a multiple of 16 rows (EXR ZIP line blocks), at least 16.
int stream_strip_rows(int out_w, int64_t strip_pixels);

/// The writing half of run_job: every artifact of `m` (the job as baked and its result)
/// and report.json into `out_dir`. Images named in `prewritten` are already in `out_dir`
/// (a streamed assembly wrote them, byte for byte as this would): they are listed, in
/// run_job's order, not written. The result's images may then be empty, except the
/// refined image of a `pov` job, which the scene's reference needs. `streamed_write_s`:
/// time already spent writing those (added to the "write" stage).
Result<RunResult> write_run_artifacts(const MeasuredBake& m, const JobInputs& in, const std::string& out_dir,
                                      const RunOptions& opt, const std::set<std::string>& prewritten = {},
                                      double streamed_write_s = 0);

/// Writes bytes to dir/name atomically: a temporary file in the same folder, fsync,
/// rename, fsync of the folder. Creates intermediate folders of `name`.
Status write_file_atomic(const std::string& dir, const std::string& name, const std::string& bytes);

/// sha256 of a file's content (lowercase hex); empty on read failure.
std::string sha256_file(const std::string& path);
std::string sha256_hex(const std::string& bytes);

/// Content-Type of an artifact name, from its extension.
std::string content_type_of(const std::string& name);

/// The plan as JSON (for report.json and GET /v1/jobs/{id}).
nlohmann::json plan_to_json(const Plan& plan, const Job& job);

}  // namespace procbake
