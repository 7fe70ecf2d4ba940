#pragma once
/// The pov/ folder of a job with the `pov` output (SPEC §8): the verification scene
/// rebuilt from LUT tiles (job/pov.h emits it) and, when asked, its sandboxed render
/// compared with the reference. A job evaluated directly gets LUTs baked for the purpose;
/// its tolerance is the measured LUT-versus-direct error.
#include <nlohmann/json.hpp>

#include "engine/job.h"
#include "engine/refine.h"
#include "engine/status.h"
#include "job/durable_file.h"

namespace procbake {

struct PovFolderOptions {
    int threads = 1;             ///< for the LUT bake of a job evaluated directly
    bool verify = false;         ///< render pov/verify.pov in the sandbox and compare
    double verify_seconds = 300; ///< wall-time limit of the render
    bool texture_exact16 = true; ///< the texture was baked as the 16-bit codes pov/texture.png holds
};

struct PovFolderReport {
    nlohmann::json pov;     ///< report.json "pov"
    nlohmann::json verify;  ///< report.json "verify" (with opt.verify)
};

/// Writes pov/ through `w` for `job` baked as `r` from `in`; with opt.verify also the
/// render (pov/verify.png, listed once durable). A failed or impossible render never
/// fails: it is reported. Errors: writing or baking failed.
Result<PovFolderReport> write_pov_folder(const Job& job, const BakeInputs& in, const BakeResult& r,
                                         const PovFolderOptions& opt, ArtifactWriter& w);

}  // namespace procbake
