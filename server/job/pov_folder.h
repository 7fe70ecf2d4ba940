#pragma once
/// The pov/ folder of a job with the `pov` output (SPEC §8): the verification scene
/// (job/pov.h emits it: a LUT bake's scene reads its tiles, a direct bake's recomputes
/// every function in SDL) and, when asked, its sandboxed render of the job's windows
/// compared with the reference within the constant kVerifyToleranceLsb16 (1 LSB16).
#include <nlohmann/json.hpp>

#include "engine/job.h"
#include "engine/refine.h"
#include "engine/status.h"
#include "job/durable_file.h"

namespace procbake {

struct PovFolderOptions {
    int threads = 1;  ///< unused (kept for callers)
    bool verify = false;  ///< render pov/verify.pov in the sandbox and compare
    double verify_seconds = 300;  ///< wall-time limit of the render
    bool texture_exact16 = true;  ///< the texture was baked as the 16-bit codes pov/texture.png holds
};

struct PovFolderReport {
    nlohmann::json pov;  ///< report.json "pov"
    nlohmann::json verify;  ///< report.json "verify" (with opt.verify)
    double verify_s = 0;  ///< time of the renders and comparisons (stage "verify")
};

/// Writes pov/ through `w` for `job` baked as `r` from `in`; with opt.verify also the
/// windows render (pov/verify_windows.png: every window in one mosaic, listed once durable;
/// one sandboxed POV-Ray run). A failed or impossible render never
/// fails: it is reported. Errors: writing or baking failed.
Result<PovFolderReport> write_pov_folder(const Job& job, const BakeInputs& in, const BakeResult& r,
                                         const PovFolderOptions& opt, ArtifactWriter& w);

}  // namespace procbake
