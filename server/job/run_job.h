#pragma once
/// Running a job into a folder of artifacts: read inputs, bake, write every artifact
/// durably (job/durable_file.h) and the report.json that lists them with their sha256
/// (job/report.h). Shared by `procbake bake`, the tile assembly and the daemon, so a
/// local bake, a split one and a served one produce the same bytes.
#include <cstdint>
#include <functional>
#include <optional>
#include <set>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "engine/image_io.h"
#include "engine/job.h"
#include "engine/quality.h"
#include "engine/refine.h"
#include "engine/status.h"
#include "job/artifact_stream.h"
#include "job/durable_file.h"
#include "job/job_spec.h"

namespace procbake {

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

/// What bake_strips_only measured: run_job's stage times (report.json "stages", without
/// "write") and evaluation counts, and how the output was split.
struct StripBake {
    std::vector<StageTime> stages;
    EvalCounts counts;
    int strips = 0, rows = 0;
    double read_s = 0;
};

/// The bake stages of run_job alone (`procbake bench bake`): prepare_run and the same
/// strips with the same options, each strip dropped once baked, so no file is opened and
/// no writer runs beside the bake; a strip's freed buffers serve the next (buffer.h).
/// Every strip is baked, even for a job whose outputs need none. The pixels are those
/// run_job writes; the deferred whole-pixel LUT error is measured but not kept.
Result<StripBake> bake_strips_only(const Job& job, const RunOptions& opt);

/// Rows per strip of a streamed bake of an out_w-wide output: about strip_pixels pixels,
/// a multiple of 16 rows (EXR ZIP line blocks), at least 16.
int stream_strip_rows(int out_w, int64_t strip_pixels);

// ---- The recipe run_job and the tile assembly share ----------------------------------
// prepare_run → open an ArtifactStream (open_image_stream) → write its rows → commit →
// finish_run.

/// A job ready to stream: its inputs and a one-pixel measured bake, which holds
/// everything that does not depend on the pixels (plan, LUTs, offsets, LUT errors,
/// accuracy, an error budget's choice: every pixel is a function of the job alone,
/// refine.h).
struct PreparedRun {
    JobInputs inputs;
    MeasuredBake measured;
    /// The one-pixel bake left the whole-pixel LUT error ("bake" in lut_errors) to the
    /// strips (run_job: each strip measures its own rows, BakeOptions::WholePixelError).
    bool deferred_lut_error = false;
};

/// Reads the job's inputs and bakes its first pixel, measured (engine/quality.h: the
/// same call everywhere, so an error budget resolves the same lut.size and octaves).
/// opt.progress may cancel it but sees no progress. defer_lut_error: a LUT job's
/// whole-pixel error is left to the strips (only run_job's strips measure it; the tile
/// assembly's lut_errors come whole from this bake).
Result<PreparedRun> prepare_run(const Job& job, const RunOptions& opt, bool defer_lut_error = false);

/// Opens the stream of every image artifact of the prepared job, with `channels` per
/// plane; a `pov` job keeps its refined image whole.
Status open_image_stream(const PreparedRun& p, const std::string& out_dir, std::array<int, 3> channels,
                         ArtifactStream& images);

/// After every row of `images` is written and committed: the measured bake becomes the
/// whole output's (region, `counts`, `stages`; the images are in their files, except the
/// refined image a `pov` job kept), then every other artifact and report.json are
/// written. `streamed_write_s`: time already spent writing images.
Result<RunResult> finish_run(PreparedRun& p, ArtifactStream& images, const EvalCounts& counts,
                             std::vector<StageTime> stages, const std::string& out_dir, const RunOptions& opt,
                             double streamed_write_s = 0);

/// The writing half of run_job: every artifact of `m` (the job as baked and its result)
/// and report.json into `out_dir`. Images named in `prewritten` are already in `out_dir`
/// (streamed, byte for byte as this would write them): they are listed, in run_job's
/// order, not written. The result's images may then be empty, except the refined image
/// of a `pov` job, which the scene's reference needs. `streamed_write_s`: time already
/// spent writing those (added to the "write" stage).
Result<RunResult> write_run_artifacts(const MeasuredBake& m, const JobInputs& in, const std::string& out_dir,
                                      const RunOptions& opt, const std::set<std::string>& prewritten = {},
                                      double streamed_write_s = 0);

}  // namespace procbake
