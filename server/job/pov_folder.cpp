#include "job/pov_folder.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <optional>
#include <string>
#include <vector>

#include "engine/compare.h"
#include "job/pov.h"
#include "job/report.h"
#include "job/sandbox.h"

namespace procbake {

namespace {
using Clock = std::chrono::steady_clock;

// report.json pov.windows: each window, its block in the mosaic, its own partial render.
nlohmann::json windows_json(const std::vector<PovWindow>& windows, const PovMosaic& mosaic, int W, int H)
{
    nlohmann::json wins = nlohmann::json::array();
    for (size_t k = 0; k < windows.size(); ++k) {
        const PovWindow& win = windows[k];
        wins.push_back({{"role", win.role},
                        {"x0", win.x0},
                        {"y0", win.y0},
                        {"x1", win.x1},
                        {"y1", win.y1},
                        {"mosaic_x0", mosaic.x0[k]},
                        {"command", povray_verify_command(W, H, win, "verify_w" + std::to_string(k) + ".png")}});
    }
    return wins;
}
}  // namespace

// The pov/ folder (SPEC §8): the verification scene (a LUT bake's scene reads its tiles,
// a direct bake's recomputes every function in SDL), and with opt.verify its sandboxed
// render of the job's windows and their comparison with the bake, within the constant
// kVerifyToleranceLsb16; verify_s is the render + compare time (stage "verify").
Result<PovFolderReport> write_pov_folder(const Job& job, const BakeInputs& in, const BakeResult& r,
                                         const PovFolderOptions& opt, ArtifactWriter& w)
{
    PovFolderReport res;
    nlohmann::json* pov_report = &res.pov;
    nlohmann::json* verify_report = &res.verify;
    const bool direct = !r.plan.use_lut;
    std::optional<PlanFunctions> fn;
    if (direct)
        fn = plan_functions(job, r.plan);
    const int W = r.plan.out_w, H = r.plan.out_h;
    const std::vector<PovWindow> windows =
        verify_windows(job, r.plan, *in.texture, job.verify.windows, job.verify.full);
    std::string unsupported;
    PovInputs pin{&job, &r, fn ? &*fn : nullptr, in.texture, &r.refined, in.heightfield, &windows};
    auto files = emit_pov(pin, &unsupported);
    if (!files)
        return files.error();
    for (const PovFile& f : *files) {
        Status st = f.is_image ? w.image("pov/" + f.name, f.image, FileFormat::png16, f.colorspace)
                               : w.bytes("pov/" + f.name, f.text);
        if (!st)
            return st.error();
    }
    const PovMosaic mosaic = pov_mosaic(windows);
    const nlohmann::json wins = windows_json(windows, mosaic, W, H);
    nlohmann::json tol = {{"max_lsb16", kVerifyToleranceLsb16},
                          {"basis",
                           "constant (server/job/pov.h kVerifyToleranceLsb16): the scene computes in "
                           "double in the engine's order; only the single-precision colour output can "
                           "move a rounding tie by one 16-bit step"}};
    *pov_report = {{"folder", "pov"},
                   {"command", povray_verify_command(W, H)},
                   {"argv", povray_verify_args(W, H)},
                   {"ini", "cd pov && LC_ALL=C povray verify.ini"},
                   {"render", "pov/verify.png"},
                   {"reference", "pov/reference.png"},
                   {"evaluation", direct ? "direct (every function recomputed in SDL: functions.inc)"
                                         : "lut (the scene reads the bake's tiles)"},
                   {"windows", wins},
                   {"windows_command", povray_windows_command(mosaic)},
                   {"windows_ini", "cd pov && LC_ALL=C povray verify_windows.ini"},
                   {"windows_render", "pov/verify_windows.png"},
                   {"tolerance", tol}};
    if (!unsupported.empty())
        (*pov_report)["unsupported"] = unsupported;
    (*pov_report)["texture_quantized_16bit"] = {
        {"exact", opt.texture_exact16},
        {"note", opt.texture_exact16
                     ? "the texture was baked as the 16-bit codes pov/texture.png holds"
                     : "texture values outside [0, 1]: pov/texture.png clamps them, the render cannot match there"}};
    if (!opt.verify)
        return res;

    // The render itself, sandboxed: every window in one run (verify_windows.pov, one
    // POV-Ray start); never fails the job.
    const auto t0 = Clock::now();
    nlohmann::json v = {{"tolerance_max_lsb16", kVerifyToleranceLsb16}, {"windows", nlohmann::json::array()}};
    const std::string pov_dir = (w.dir / "pov").string();
    const std::string povray = find_executable("povray");
    SandboxLimits lim;
    lim.wall_seconds = opt.verify_seconds;
    std::string status = "passed", message;
    int64_t max_lsb = 0, pixels = 0;
    double sq = 0;
    const std::string out = "verify_windows.png";
    SandboxResult sr =
        povray.empty() ? SandboxResult{SandboxOutcome::unavailable, -1, 0, "povray (POV-Ray 3.7) is not installed", ""}
                       : run_sandboxed(povray, povray_windows_args(mosaic), pov_dir, lim);
    v["sandbox"] = {{"outcome", to_string(sr.outcome)}, {"seconds", sr.seconds}, {"exit_code", sr.exit_code}};
    if (sr.outcome == SandboxOutcome::unavailable) {
        status = "unavailable";
        message = sr.message;
    } else if (sr.outcome != SandboxOutcome::ok) {
        status = "error";
        message = sr.message;
        v["log_tail"] = sr.log_tail;
    } else if (auto d = compare_mosaic_png16(pov_dir + "/" + out, pov_dir + "/reference.png", windows, mosaic); !d) {
        status = "error";
        message = d.error().message;
    } else {
        for (size_t k = 0; k < windows.size(); ++k) {
            const ImageDiff& dk = (*d)[k];
            nlohmann::json wj = wins[k];
            wj["diff"] = diff_json(dk);
            wj["max_at"] = {dk.max_x, dk.max_y};
            wj["passed"] = dk.max_lsb <= kVerifyToleranceLsb16;
            max_lsb = std::max(max_lsb, dk.max_lsb);
            sq += dk.rmse_lsb * dk.rmse_lsb * static_cast<double>(dk.values);
            pixels += dk.values;
            v["windows"].push_back(wj);
        }
        // POV-Ray wrote the file in place; it becomes an artifact only once it is durable
        // (fsync of the file and its folder) — the job row commits after this.
        if (Status st = fsync_path(pov_dir + "/" + out, false); !st)
            return st.error();
        if (Status st = fsync_path(pov_dir, true); !st)
            return st.error();
        if (Status st = w.record("pov/" + out, "linear"); !st)
            return st.error();
    }
    if (status == "passed") {
        v["max_lsb16"] = max_lsb;
        v["rmse_lsb16"] = pixels > 0 ? std::sqrt(sq / static_cast<double>(pixels)) : 0.0;
        v["values"] = pixels;
        if (!unsupported.empty()) {
            // The scene could not recompute this function exactly: no verdict.
            status = "unsupported";
            message = "the SDL library does not implement " + unsupported;
        } else if (max_lsb > kVerifyToleranceLsb16) {
            status = "failed";
        }
    }
    v["status"] = status;
    if (!message.empty())
        v["message"] = message;
    v["sandbox_seconds"] = sr.seconds;
    *verify_report = v;
    res.verify_s = std::chrono::duration<double>(Clock::now() - t0).count();
    return res;
}

}  // namespace procbake
