#include "job/pov_folder.h"

#include <optional>
#include <string>

#include "engine/compare.h"
#include "job/pov.h"
#include "job/report.h"
#include "job/sandbox.h"

namespace procbake {

namespace {

// The render itself, sandboxed, compared with pov/reference.png (and, for a direct
// bake, pov/reference_lut.png within 1 LSB16); never fails the job, only writing does.
Result<nlohmann::json> verify_render(ArtifactWriter& w, int W, int H, int64_t tolerance, bool has_reference_lut,
                                     const PovFolderOptions& opt)
{
    nlohmann::json v = {{"command", povray_verify_command(W, H)}, {"tolerance_max_lsb16", tolerance}};
    const std::string pov_dir = (w.dir / "pov").string();
    const std::string povray = find_executable("povray");
    SandboxLimits lim;
    lim.wall_seconds = opt.verify_seconds;
    SandboxResult sr = povray.empty() ? SandboxResult{SandboxOutcome::unavailable, -1, 0,
                                                      "povray (POV-Ray 3.7) is not installed", ""}
                                      : run_sandboxed(povray, povray_verify_args(W, H), pov_dir, lim);
    v["sandbox"] = {{"outcome", to_string(sr.outcome)}, {"seconds", sr.seconds}, {"exit_code", sr.exit_code}};
    if (sr.outcome == SandboxOutcome::unavailable) {
        v["status"] = "unavailable";
        v["message"] = sr.message;
    } else if (sr.outcome != SandboxOutcome::ok) {
        v["status"] = "error";
        v["message"] = sr.message;
        v["log_tail"] = sr.log_tail;
    } else {
        auto d = compare_png16((w.dir / "pov/verify.png").string(), (w.dir / "pov/reference.png").string());
        if (!d) {
            v["status"] = "error";
            v["message"] = d.error().message;
        } else {
            v["diff"] = diff_json(*d);
            v["max_lsb16"] = d->max_lsb;
            v["rmse_lsb16"] = d->rmse_lsb;
            v["psnr_db"] = v["diff"]["psnr_db"];
            bool pass = d->max_lsb <= tolerance;
            if (has_reference_lut) {
                auto dl = compare_png16((w.dir / "pov/verify.png").string(), (w.dir / "pov/reference_lut.png").string());
                if (dl) {
                    v["rebuild"] = diff_json(*dl);
                    v["rebuild"]["tolerance_max_lsb16"] = 1;
                    pass = pass && dl->max_lsb <= 1;
                } else {
                    pass = false;
                }
            }
            v["status"] = pass ? "passed" : "failed";
            // POV-Ray wrote the file in place; it becomes an artifact only once it is
            // durable (fsync of the file and its folder) — the job row commits after this.
            if (Status st = fsync_path(pov_dir + "/verify.png", false); !st)
                return st.error();
            if (Status st = fsync_path(pov_dir, true); !st)
                return st.error();
            if (Status st = w.record("pov/verify.png", "linear"); !st)
                return st.error();
        }
    }
    return v;
}

}  // namespace

Result<PovFolderReport> write_pov_folder(const Job& job, const BakeInputs& in, const BakeResult& r,
                                         const PovFolderOptions& opt, ArtifactWriter& w)
{
    PovFolderReport out;
    const BakeResult* rebuild = &r;
    Job lut_job = job;
    std::optional<BakeResult> aux;
    nlohmann::json tol;
    int64_t tolerance = 1;
    if (!r.plan.use_lut) {
        lut_job.lut = LutSpec{};
        BakeOptions bo;
        bo.threads = opt.threads;
        bo.measure_lut_error = false;
        auto b = bake(lut_job, in, bo);
        if (!b)
            return b.error();
        aux = std::move(*b);
        rebuild = &*aux;
        auto d = compare_images(r.refined, aux->refined, 1, 3);
        if (!d)
            return d.error();
        // The render rebuilds the LUT bake (≤ 1 LSB16), which differs from the direct bake
        // by this much: the tiles hold periodic realisations of the functions (SPEC §5).
        tolerance = d->max_lsb + 1;
        tol = {{"basis", "measured: direct bake vs the same job baked with LUTs (size 256, period 4), all pixels, + 1"},
               {"lut_vs_direct", diff_json(*d)}};
    } else {
        tol = {{"basis", "SPEC §8: the scene rebuilds the LUT bake exactly up to rounding ties"}};
    }
    tol["max_lsb16"] = tolerance;

    PovInputs pin{&lut_job, rebuild, in.texture, &r.refined, in.heightfield};
    auto files = emit_pov(pin);
    if (!files)
        return files.error();
    for (const PovFile& f : *files) {
        Status st = f.is_image ? w.image("pov/" + f.name, f.image, FileFormat::png16, f.colorspace)
                               : w.bytes("pov/" + f.name, f.text);
        if (!st)
            return st.error();
    }
    // A direct bake also ships the LUT bake the scene rebuilds, which the render must
    // match within 1 LSB16 whatever the realisations' difference.
    if (aux) {
        Image rgb(aux->refined.width, aux->refined.height, 3, ColorSpace::linear);
        for (size_t i = 0; i < rgb.pixels.size() / 3; ++i)
            for (int c = 0; c < 3; ++c)
                rgb.pixels[i * 3 + c] = aux->refined.pixels[i * aux->refined.channels + c];
        if (Status st = w.image("pov/reference_lut.png", rgb, FileFormat::png16, ColorSpace::linear); !st)
            return st.error();
    }
    const int W = r.plan.out_w, H = r.plan.out_h;
    out.pov = {{"folder", "pov"},
               {"command", povray_verify_command(W, H)},
               {"argv", povray_verify_args(W, H)},
               {"ini", "cd pov && LC_ALL=C povray verify.ini"},
               {"render", "pov/verify.png"},
               {"reference", "pov/reference.png"},
               {"evaluation", r.plan.use_lut ? "lut" : "direct (scene rebuilt from LUTs baked for it)"},
               {"reference_lut", aux ? nlohmann::json("pov/reference_lut.png") : nlohmann::json(nullptr)},
               {"tolerance", tol}};
    out.pov["texture_quantized_16bit"] = {
        {"exact", opt.texture_exact16},
        {"note", opt.texture_exact16
                     ? "the texture was baked as the 16-bit codes pov/texture.png holds"
                     : "texture values outside [0, 1]: pov/texture.png clamps them, the render cannot match there"}};
    if (opt.verify) {
        auto v = verify_render(w, W, H, tolerance, aux.has_value(), opt);
        if (!v)
            return v.error();
        out.verify = std::move(*v);
    }
    return out;
}

}  // namespace procbake
