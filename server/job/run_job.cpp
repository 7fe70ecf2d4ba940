#include "job/run_job.h"

#include <algorithm>
#include <atomic>
#include <chrono>
#include <filesystem>
#include <map>
#include <thread>

#include "engine/util.h"
#include "job/pov.h"
#include "job/pov_folder.h"
#include "job/report.h"

namespace procbake {

namespace fs = std::filesystem;

namespace {

// The offset map of eq. 2 as a 16-bit RGB image: R, G hold 4·k (k < 16384, so 4k/65535
// is exact in 16 bits); the offset is k/256.
Image offsets_image(const Image& offsets)
{
    Image img(offsets.width, offsets.height, 3, ColorSpace::data);
    for (int y = 0; y < offsets.height; ++y)
        for (int x = 0; x < offsets.width; ++x) {
            const float* s = offsets.at(x, y);
            float* d = img.at(x, y);
            d[0] = static_cast<float>(4.0 * s[0] / 65535.0);
            d[1] = static_cast<float>(4.0 * s[1] / 65535.0);
            d[2] = 0.0f;
        }
    return img;
}

const Image& plane_of(const BakeResult& r, int plane)
{
    return plane == 0 ? r.refined : plane == 1 ? r.height : r.normal;
}

// Adds `from`'s wall and CPU seconds to `into`'s (one stage over several bakes).
void add_time(StageTime& into, const StageTime& from)
{
    into.seconds += from.seconds;
    into.cpu_seconds += from.cpu_seconds;
}

// What the strips of a streamed bake did, summed.
struct StripTotals {
    EvalCounts counts;
    std::map<std::string, StageTime> stage_s;  // every stage of every strip (wall and CPU seconds)
    double wait_s = 0;  // the baking thread waiting for the writer
    std::vector<ErrorStats> error_rows;  // the whole-pixel LUT error's rows, top to bottom
    std::atomic<double> writer_busy_s{0};
};

// Bakes the output in `strips` strips of `rows` rows into `images`: strip k+1 bakes
// while a writer thread writes strip k (each file on its own thread). With no `images`
// (bake_strips_only) each strip is dropped once baked and nothing runs beside the bake.
Status stream_strips(const PreparedRun& p, const RunOptions& opt, int rows, int strips, ArtifactStream* images,
                     StripTotals& t)
{
    const Job& job = p.measured.job;
    const BakeResult& r = p.measured.result;
    const BakeInputs in = p.inputs.view();
    const int out_w = r.plan.out_w, out_h = r.plan.out_h;
    BakeResult writing;  // the strip the writer thread holds
    Status write_status;
    std::thread writer;
    auto join_writer = [&] {
        if (!writer.joinable())
            return;
        auto t0 = Clock::now();
        writer.join();
        t.wait_s += seconds_since(t0);
    };
    // Whatever leaves this function (an error return or an exception), the writer is
    // joined first: a joinable std::thread must never be destroyed.
    struct JoinGuard {
        std::thread& t;
        ~JoinGuard()
        {
            if (t.joinable())
                t.join();
        }
    } join_guard{writer};
    for (int k = 0; k < strips; ++k) {
        const int y0 = k * rows, y1 = std::min(out_h, y0 + rows);
        BakeOptions so;
        so.threads = opt.threads;
        so.region = Region{0, y0, out_w, y1};
        // The one-pixel bake left the whole-pixel LUT error to the strips: each compares
        // its own rows (its refined rows are the LUT side), so no pixel is baked twice
        // with the tiles.
        so.measure_lut_error = p.deferred_lut_error;
        so.whole_pixel_error = BakeOptions::WholePixelError::region_rows;
        so.prebuilt_luts = &r.luts;  // the one-pixel bake's tiles, never rebuilt per strip
        so.prebuilt_plan = &r.plan;  // and its plan
        if (opt.progress)
            so.progress = [&, y0, y1](double q) { return opt.progress((y0 + q * (y1 - y0)) / out_h); };
        auto strip = bake(job, in, so);
        join_writer();
        if (!strip)
            return strip.error();
        if (!write_status)
            return write_status;
        add_counts(t.counts, strip->counts);
        t.error_rows.insert(t.error_rows.end(), strip->lut_error_rows.begin(), strip->lut_error_rows.end());
        for (const auto& st : strip->stages)
            add_time(t.stage_s[st.name], st);
        if (!images)
            continue;  // the strip's buffers are freed here, for the next strip to reuse
        writing = std::move(*strip);
        writer = std::thread([&, y0, y1] {
            // Nothing escapes this thread: an exception becomes write_status.
            auto t0 = Clock::now();
            try {
                write_status =
                    images->write_rows(y0, y1,
                                       {plane_of(writing, 0).pixels.data(), plane_of(writing, 1).pixels.data(),
                                        plane_of(writing, 2).pixels.data()},
                                       true);
            } catch (const std::exception& e) {
                write_status = Error{ErrorKind::internal, "out", std::string("writing strip: ") + e.what()};
            }
            t.writer_busy_s = t.writer_busy_s + seconds_since(t0);
        });
    }
    join_writer();
    return write_status;
}

// Rows per strip of the job's streamed bake. Normals re-evaluate one row of heights on
// each side of a strip boundary: at least 64 rows a strip keeps that under 3% of the
// work (unless a test asks for less).
int strip_rows_of(const Plan& plan, const RunOptions& opt)
{
    int rows = stream_strip_rows(plan.out_w, opt.stream_strip_pixels);
    if (plan.eval_normal && opt.stream_strip_pixels >= (int64_t(1) << 20))
        rows = std::max(rows, 64);
    return rows;
}

// Stage times of a streamed bake: the strips' added to the one-pixel bake's (whose tiles
// the strips reused), then the stages only the strips ran.
std::vector<StageTime> strip_stages(const std::vector<StageTime>& measured, StripTotals& t)
{
    std::vector<StageTime> stages = measured;
    for (auto& st : stages) {
        auto it = t.stage_s.find(st.name);
        if (it != t.stage_s.end()) {
            add_time(st, it->second);
            t.stage_s.erase(it);
        }
    }
    for (const auto& [name, sum] : t.stage_s)
        stages.push_back({name, sum.seconds, sum.cpu_seconds});
    return stages;
}

// A bake of the output's first pixel only (the measured bake, the deferred LUT error's
// fallback). Cancel still works during it, but it reports no progress: the strips do
// (0 → 1 once). opt must outlive the bake.
BakeOptions one_pixel_options(const RunOptions& opt)
{
    BakeOptions bo;
    bo.threads = std::max(1, opt.threads);
    if (opt.progress)
        bo.progress = [&opt](double) { return opt.progress(0.0); };
    bo.region = Region{0, 0, 1, 1};
    return bo;
}

// The whole-pixel LUT error the one-pixel bake deferred (PreparedRun::deferred_lut_error):
// the strips' rows summed in row order (the figure a whole bake gives, bit for bit), or,
// where no strip was baked (nothing to write but the LUTs), one bake that measures.
Status finish_lut_error(PreparedRun& p, const RunOptions& opt, int strips, const std::vector<ErrorStats>& rows)
{
    if (!p.deferred_lut_error)
        return {};
    BakeResult& r = p.measured.result;
    if (strips > 0) {
        r.lut_errors.push_back(whole_pixel_error_of(rows));
        return {};
    }
    BakeOptions bo = one_pixel_options(opt);
    bo.prebuilt_luts = &r.luts;
    bo.prebuilt_plan = &r.plan;
    auto once = bake(p.measured.job, p.inputs.view(), bo);
    if (!once)
        return once.error();
    r.lut_errors = std::move(once->lut_errors);
    for (const StageTime& st : once->stages)
        for (StageTime& mine : r.stages)
            if (st.name == "lut_error" && mine.name == st.name)
                add_time(mine, st);
    return {};
}

}  // namespace

Result<JobInputs> read_job_inputs(const Job& job, const RunOptions& opt)
{
    JobInputs ji;
    auto t_read = Clock::now();
    Decode decode = Decode::automatic;
    if (!parse_decode(job.colorspace, &decode))
        return invalid("colorspace", "colorspace \"" + job.colorspace + "\": must be one of auto, srgb, linear, data");
    auto tex = read_image(job.texture, "texture", decode, opt.read_limits);
    if (!tex)
        return tex.error();
    if (Status s = check_output_size(job, tex->width, tex->height, opt.parse_limits); !s)
        return s.error();
    ji.texture = std::move(*tex);
    if (!job.heightfield.empty()) {
        auto h = read_image(job.heightfield, "heightfield", Decode::data, opt.read_limits);
        if (!h)
            return h.error();
        ji.height = std::move(*h);
    }
    if (!job.labels.empty()) {
        auto l = read_image(job.labels, "labels", Decode::data, opt.read_limits);
        if (!l)
            return l.error();
        ji.labels = std::move(*l);
    }
    // The scene reads the texture as a 16-bit PNG: bake from exactly those numbers, so
    // the render can match the bake within 1 LSB16 (SPEC §8).
    if (job.outputs.pov)
        ji.texture = quantize_texture16(ji.texture, &ji.tex_exact16);
    ji.read_s = std::chrono::duration<double>(Clock::now() - t_read).count();
    return ji;
}

int stream_strip_rows(int out_w, int64_t strip_pixels)
{
    // Whole ZIP line blocks of 16 rows, about strip_pixels pixels.
    int64_t rows = std::max<int64_t>(1, strip_pixels / std::max(1, out_w));
    rows = std::max<int64_t>(16, rows / 16 * 16);
    return static_cast<int>(std::min<int64_t>(rows, 65536));
}

Result<PreparedRun> prepare_run(const Job& job, const RunOptions& opt, bool defer_lut_error)
{
    // The pool's threads start while the inputs are read and decoded: started by bake(),
    // their start (0.3-0.7 ms on the caller here) had run serially in the plan stage.
    prepare_bake_threads(opt.threads);
    auto ji = read_job_inputs(job, opt);
    if (!ji)
        return ji.error();
    BakeOptions bo = one_pixel_options(opt);
    if (defer_lut_error)
        bo.whole_pixel_error = BakeOptions::WholePixelError::deferred;
    auto measured = bake_measured(job, ji->view(), bo, opt.parse_limits.max_lut_size);
    if (!measured)
        return measured.error();
    const Plan& plan = measured->result.plan;
    const bool deferred = defer_lut_error && !measured->result.luts.empty() &&
                          static_cast<int64_t>(plan.out_w) * plan.out_h <= kExhaustiveErrorPixels;
    return PreparedRun{std::move(*ji), std::move(*measured), deferred};
}

Status open_image_stream(const PreparedRun& p, const std::string& out_dir, std::array<int, 3> channels,
                         ArtifactStream& images)
{
    const Plan& plan = p.measured.result.plan;
    // A `pov` job's scene reference needs the refined image whole.
    return images.open(p.measured.job, out_dir, plan.out_w, plan.out_h, channels, p.measured.job.outputs.pov);
}

Result<RunResult> finish_run(PreparedRun& p, ArtifactStream& images, const EvalCounts& counts,
                             std::vector<StageTime> stages, const std::string& out_dir, const RunOptions& opt,
                             double streamed_write_s)
{
    BakeResult& r = p.measured.result;
    r.region = {0, 0, r.plan.out_w, r.plan.out_h};
    r.counts = counts;
    r.refined = images.take_refined();
    r.height = Image();
    r.normal = Image();
    r.stages = std::move(stages);
    return write_run_artifacts(p.measured, p.inputs, out_dir, opt, images.committed(), streamed_write_s);
}

Result<RunResult> run_job(const Job& job_in, const std::string& out_dir, const RunOptions& opt)
{
    auto p = prepare_run(job_in, opt, true);
    if (!p)
        return p.error();
    const Job& job = p->measured.job;
    const BakeResult& r = p->measured.result;
    const int out_w = r.plan.out_w, out_h = r.plan.out_h;

    ArtifactStream images;
    if (Status s = open_image_stream(*p, out_dir, {r.plan.has_alpha ? 4 : 3, 1, 3}, images); !s)
        return s.error();
    const bool keep_refined = job.outputs.pov;
    const int rows = strip_rows_of(r.plan, opt);
    // A job with no image to write (e.g. only `luts`) bakes no strip at all: the LUTs,
    // offsets and accuracy came from the one-pixel bake.
    const int strips = images.size() == 0 && !keep_refined ? 0 : (out_h + rows - 1) / rows;
    StripTotals t;
    t.counts = strips == 0 ? r.counts : EvalCounts{};
    t.counts.material.resize(job.materials.size(), 0);
    if (Status s = stream_strips(*p, opt, rows, strips, &images, t); !s)
        return s.error();
    if (Status s = finish_lut_error(*p, opt, strips, t.error_rows); !s)
        return s.error();
    auto t0 = Clock::now();
    Status committed = images.commit_all();
    t.wait_s += seconds_since(t0);
    if (!committed)
        return committed.error();

    // Counts are the strips' (with normals they include the one-row height apron each
    // strip boundary re-evaluates).
    std::vector<StageTime> stages = strip_stages(r.stages, t);
    RunOptions wo = opt;
    const unsigned formats = resolved_formats(job.output, out_w, out_h);
    wo.report_extra["streaming"] = {{"strips", strips},
                                    {"strip_rows", rows},
                                    {"formats", nlohmann::json::array()},
                                    {"writer_busy_seconds", t.writer_busy_s.load()},
                                    {"write_wait_seconds", t.wait_s}};
    if (formats & kFormatExr)
        wo.report_extra["streaming"]["formats"].push_back("exr");
    if (formats & kFormatPng)
        wo.report_extra["streaming"]["formats"].push_back("png");
    const EvalCounts counts = t.counts;
    return finish_run(*p, images, counts, std::move(stages), out_dir, wo, t.wait_s);
}

Result<StripBake> bake_strips_only(const Job& job_in, const RunOptions& opt)
{
    auto p = prepare_run(job_in, opt, true);
    if (!p)
        return p.error();
    const BakeResult& r = p->measured.result;
    StripBake out;
    out.rows = strip_rows_of(r.plan, opt);
    out.strips = (r.plan.out_h + out.rows - 1) / out.rows;
    out.read_s = p->inputs.read_s;
    StripTotals t;
    t.counts.material.resize(p->measured.job.materials.size(), 0);
    if (Status s = stream_strips(*p, opt, out.rows, out.strips, nullptr, t); !s)
        return s.error();
    out.counts = t.counts;
    out.stages = strip_stages(r.stages, t);
    return out;
}

Result<RunResult> write_run_artifacts(const MeasuredBake& m, const JobInputs& ji, const std::string& out_dir,
                                      const RunOptions& opt, const std::set<std::string>& prewritten,
                                      double streamed_write_s)
{
    // Accuracy (issue 5): an error budget resolved lut.size and octaves in bake_measured();
    // everything after the bake reads the job as baked.
    const Job& job = m.job;
    const BakeResult& r = m.result;
    auto t_write = Clock::now();
    std::error_code ec;
    fs::create_directories(out_dir, ec);
    if (ec)
        return Error{ErrorKind::io, "out", "cannot create the output folder"};
    ArtifactWriter w{fs::path(out_dir), {}, &prewritten};
    const std::vector<ImageArtifact> images = image_artifacts(job, r.plan.out_w, r.plan.out_h);
    auto write_plane = [&](int plane) -> Status {
        for (const auto& a : images)
            if (a.plane == plane)
                if (Status s = w.image(a.name, plane_of(r, plane), a.format, a.colorspace); !s)
                    return s;
        return {};
    };
    if (Status s = write_plane(0); !s)
        return s.error();
    if (job.outputs.luts) {
        for (const auto& tp : r.luts) {
            const LutTile& t = *tp;
            Image img = lut_image(t);
            if (Status s = w.image("luts/" + t.name + ".png", img, FileFormat::png16, ColorSpace::data); !s)
                return s.error();
            if (Status s = w.image("luts/" + t.name + ".exr", img, FileFormat::exr_float, ColorSpace::data); !s)
                return s.error();
        }
        if (!r.offsets.empty())
            if (Status s = w.image("luts/offsets.png", offsets_image(r.offsets), FileFormat::png16, ColorSpace::data);
                !s)
                return s.error();
    }
    for (int plane : {1, 2})
        if (Status s = write_plane(plane); !s)
            return s.error();
    RunReportParts parts;
    if (job.outputs.pov) {
        PovFolderOptions po{opt.threads, opt.verify, opt.verify_seconds, ji.tex_exact16};
        auto pov = write_pov_folder(job, ji.view(), r, po, w);
        if (!pov)
            return pov.error();
        parts.has_pov = true;
        parts.pov = std::move(pov->pov);
        parts.has_verify = opt.verify;
        parts.verify = std::move(pov->verify);
        parts.verify_s = pov->verify_s;
    }
    parts.read_s = ji.read_s;
    parts.write_s = streamed_write_s + seconds_since(t_write) - parts.verify_s;
    parts.artifacts = &w.artifacts;
    parts.extra = &opt.report_extra;
    RunResult out;
    out.report = run_report(m, parts);
    if (Status s = write_file_atomic(out_dir, "report.json", out.report.dump(2) + "\n"); !s)
        return s.error();
    out.artifacts = w.artifacts;
    return out;
}

}  // namespace procbake
