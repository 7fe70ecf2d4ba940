#include "job/artifacts.h"

#include <fcntl.h>
#include <openssl/evp.h>
#include <sys/stat.h>
#include <unistd.h>

#include <atomic>
#include <thread>
#include <cmath>
#include <map>
#include <optional>
#include <set>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <sstream>

#include "job/accuracy.h"
#include "job/pov.h"
#include "job/sandbox.h"

namespace procbake {

namespace fs = std::filesystem;

namespace {

using Clock = std::chrono::steady_clock;

std::string hex(const unsigned char* d, size_t n)
{
    static const char* digits = "0123456789abcdef";
    std::string s(n * 2, '0');
    for (size_t i = 0; i < n; ++i) {
        s[2 * i] = digits[d[i] >> 4];
        s[2 * i + 1] = digits[d[i] & 15];
    }
    return s;
}

Status io_error(const std::string& what)
{
    return Error{ErrorKind::io, "", what};
}

Status fsync_path(const std::string& path, bool directory)
{
    int fd = ::open(path.c_str(), directory ? (O_RDONLY | O_DIRECTORY) : O_RDONLY);
    if (fd < 0)
        return io_error("cannot open for fsync: " + fs::path(path).filename().string());
    int rc = ::fsync(fd);
    ::close(fd);
    if (rc != 0)
        return io_error("fsync failed: " + fs::path(path).filename().string());
    return {};
}

std::string temp_name(const fs::path& final_path)
{
    static std::atomic<uint64_t> counter{0};
    return (final_path.parent_path() /
            ("." + final_path.filename().string() + ".tmp-" + std::to_string(::getpid()) + "-" +
             std::to_string(counter.fetch_add(1))))
        .string();
}

// Moves a finished temporary file into place: fsync(file) → rename → fsync(dir).
Status commit_temp(const std::string& tmp, const fs::path& final_path)
{
    if (Status s = fsync_path(tmp, false); !s) {
        std::error_code ec;
        fs::remove(tmp, ec);
        return s;
    }
    std::error_code ec;
    fs::rename(tmp, final_path, ec);
    if (ec) {
        fs::remove(tmp, ec);
        return io_error("cannot rename into place: " + final_path.filename().string());
    }
    return fsync_path(final_path.parent_path().string(), true);
}

struct Writer {
    fs::path dir;
    std::vector<ArtifactInfo> artifacts;
    const std::set<std::string>* prewritten = nullptr;  ///< already in `dir` (a streamed assembly)

    Status image(const std::string& name, const Image& img, FileFormat format, ColorSpace cs)
    {
        if (prewritten && prewritten->count(name))
            return record(name, to_string(cs));
        fs::path final_path = dir / name;
        std::error_code ec;
        fs::create_directories(final_path.parent_path(), ec);
        std::string tmp = temp_name(final_path);
        if (Status s = write_image(tmp, img, format, cs); !s) {
            fs::remove(tmp, ec);
            return s;
        }
        if (Status s = commit_temp(tmp, final_path); !s)
            return s;
        return record(name, to_string(cs));
    }

    Status bytes(const std::string& name, const std::string& data, const std::string& colorspace = "")
    {
        if (Status s = write_file_atomic(dir.string(), name, data); !s)
            return s;
        return record(name, colorspace);
    }

    Status record(const std::string& name, const std::string& colorspace)
    {
        ArtifactInfo a;
        a.name = name;
        fs::path p = dir / name;
        std::error_code ec;
        a.bytes = static_cast<int64_t>(fs::file_size(p, ec));
        a.sha256 = sha256_file(p.string());
        if (ec || a.sha256.empty())
            return io_error("cannot read back artifact " + name);
        a.content_type = content_type_of(name);
        a.colorspace = colorspace;
        artifacts.push_back(a);
        return {};
    }
};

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

nlohmann::json error_stats_json(const ErrorStats& e)
{
    return {{"name", e.name}, {"samples", e.samples}, {"rmse", e.rmse}, {"max", e.max}};
}

}  // namespace

std::string sha256_hex(const std::string& bytes)
{
    unsigned char md[EVP_MAX_MD_SIZE];
    unsigned int len = 0;
    EVP_Digest(bytes.data(), bytes.size(), md, &len, EVP_sha256(), nullptr);
    return hex(md, len);
}

std::string sha256_file(const std::string& path)
{
    std::ifstream f(path, std::ios::binary);
    if (!f)
        return {};
    EVP_MD_CTX* ctx = EVP_MD_CTX_new();
    EVP_DigestInit_ex(ctx, EVP_sha256(), nullptr);
    std::vector<char> buf(1 << 16);
    while (f) {
        f.read(buf.data(), static_cast<std::streamsize>(buf.size()));
        if (f.gcount() > 0)
            EVP_DigestUpdate(ctx, buf.data(), static_cast<size_t>(f.gcount()));
    }
    unsigned char md[EVP_MAX_MD_SIZE];
    unsigned int len = 0;
    EVP_DigestFinal_ex(ctx, md, &len);
    EVP_MD_CTX_free(ctx);
    return hex(md, len);
}

std::string content_type_of(const std::string& name)
{
    std::string ext = fs::path(name).extension().string();
    if (ext == ".png")
        return "image/png";
    if (ext == ".exr")
        return "image/x-exr";
    if (ext == ".json")
        return "application/json";
    if (ext == ".pov" || ext == ".ini" || ext == ".inc" || ext == ".txt")
        return "text/plain; charset=utf-8";
    return "application/octet-stream";
}

Status write_file_atomic(const std::string& dir, const std::string& name, const std::string& bytes)
{
    fs::path final_path = fs::path(dir) / name;
    std::error_code ec;
    fs::create_directories(final_path.parent_path(), ec);
    std::string tmp = temp_name(final_path);
    {
        std::ofstream f(tmp, std::ios::binary | std::ios::trunc);
        if (!f)
            return io_error("cannot create " + name);
        f.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
        f.flush();
        if (!f) {
            f.close();
            fs::remove(tmp, ec);
            return io_error("cannot write " + name);
        }
    }
    return commit_temp(tmp, final_path);
}

nlohmann::json plan_to_json(const Plan& p, const Job& job)
{
    nlohmann::json mats = nlohmann::json::array();
    for (size_t m = 0; m < job.materials.size(); ++m) {
        bool used = std::find(p.materials_used.begin(), p.materials_used.end(), static_cast<int>(m)) !=
                    p.materials_used.end();
        mats.push_back({{"index", m},
                        {"function", to_string(job.materials[m].function.kind)},
                        {"texels", p.texels_per_material[m]},
                        {"evaluated", used}});
    }
    return {{"texture", {{"width", p.tex_w}, {"height", p.tex_h}}},
            {"output", {{"width", p.out_w}, {"height", p.out_h}, {"samples_per_pixel", p.samples}}},
            {"footprint_texels_per_pixel", p.footprint},
            {"interpolation", to_string(p.interp)},
            {"wrap", to_string(p.wrap)},
            {"selection", to_string(p.selection)},
            {"blend", to_string(p.blend)},
            {"evaluation", p.use_lut ? "lut" : "direct"},
            {"domain_dims", p.dims},
            {"band_limit", p.band_limit},
            {"materials", mats},
            {"f2", p.eval_f2},
            {"r", p.eval_r},
            {"height", p.eval_height},
            {"normal", p.eval_normal},
            {"notes", p.notes}};
}

namespace {

nlohmann::json diff_json(const ImageDiff& d)
{
    nlohmann::json j = {{"max_lsb16", d.max_lsb},
                        {"rmse_lsb16", d.rmse_lsb},
                        {"values_over_1_lsb16", d.over},
                        {"values", d.values}};
    // JSON has no infinity: identical images have no PSNR.
    j["psnr_db"] = std::isfinite(d.psnr_db) ? nlohmann::json(d.psnr_db) : nlohmann::json(nullptr);
    return j;
}

// The pov/ folder (SPEC §8): the verification scene (a LUT bake's scene reads its tiles,
// a direct bake's recomputes every function in SDL), and with opt.verify its sandboxed
// render of the job's windows and their comparison with the bake, within the constant
// kVerifyToleranceLsb16. `verify_s` receives the render + compare time (stage "verify").
Status write_pov(const Job& job, const BakeInputs& in, const BakeResult& r, const RunOptions& opt, Writer& w,
                 nlohmann::json* pov_report, nlohmann::json* verify_report, double* verify_s)
{
    const bool direct = !r.plan.use_lut;
    std::optional<PlanFunctions> fn;
    if (direct)
        fn = plan_functions(job, r.plan, 0.0);
    const int W = r.plan.out_w, H = r.plan.out_h;
    const std::vector<PovWindow> windows = verify_windows(job, r.plan, *in.texture, job.verify.windows, job.verify.full);
    std::string unsupported;
    PovInputs pin{&job, &r, fn ? &*fn : nullptr, in.texture, &r.refined, in.heightfield, &windows};
    auto files = emit_pov(pin, &unsupported);
    if (!files)
        return files.error();
    for (const PovFile& f : *files) {
        Status st = f.is_image ? w.image("pov/" + f.name, f.image, FileFormat::png16, f.colorspace)
                               : w.bytes("pov/" + f.name, f.text);
        if (!st)
            return st;
    }
    nlohmann::json wins = nlohmann::json::array();
    for (size_t k = 0; k < windows.size(); ++k) {
        const PovWindow& win = windows[k];
        const std::string out = "verify_w" + std::to_string(k) + ".png";
        wins.push_back({{"role", win.role},
                        {"x0", win.x0}, {"y0", win.y0}, {"x1", win.x1}, {"y1", win.y1},
                        {"render", "pov/" + out},
                        {"command", povray_verify_command(W, H, win, out)}});
    }
    nlohmann::json tol = {{"max_lsb16", kVerifyToleranceLsb16},
                          {"basis", "constant (server/job/pov.h kVerifyToleranceLsb16): the scene computes in "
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
                   {"tolerance", tol}};
    if (!unsupported.empty())
        (*pov_report)["unsupported"] = unsupported;
    if (!opt.verify)
        return {};

    // The render itself, sandboxed, one run per window; never fails the job.
    const auto t0 = Clock::now();
    nlohmann::json v = {{"tolerance_max_lsb16", kVerifyToleranceLsb16}, {"windows", nlohmann::json::array()}};
    const std::string pov_dir = (w.dir / "pov").string();
    const std::string povray = find_executable("povray");
    SandboxLimits lim;
    lim.wall_seconds = opt.verify_seconds;
    std::string status = "passed", message;
    int64_t max_lsb = 0, pixels = 0;
    double sq = 0;
    double sandbox_s = 0;
    for (size_t k = 0; k < windows.size() && status == "passed"; ++k) {
        const PovWindow& win = windows[k];
        const std::string out = "verify_w" + std::to_string(k) + ".png";
        nlohmann::json wj = wins[k];
        SandboxResult sr = povray.empty() ? SandboxResult{SandboxOutcome::unavailable, -1, 0,
                                                          "povray (POV-Ray 3.7) is not installed", ""}
                                          : run_sandboxed(povray, povray_verify_args(W, H, win, out), pov_dir, lim);
        sandbox_s += sr.seconds;
        wj["sandbox"] = {{"outcome", to_string(sr.outcome)}, {"seconds", sr.seconds}, {"exit_code", sr.exit_code}};
        if (sr.outcome == SandboxOutcome::unavailable) {
            status = "unavailable";
            message = sr.message;
        } else if (sr.outcome != SandboxOutcome::ok) {
            status = "error";
            message = sr.message;
            v["log_tail"] = sr.log_tail;
        } else {
            auto d = compare_png16(pov_dir + "/" + out, (w.dir / "pov/reference.png").string(), win);
            if (!d) {
                status = "error";
                message = d.error().message;
            } else {
                wj["diff"] = diff_json(*d);
                wj["max_at"] = {d->max_x, d->max_y};
                wj["passed"] = d->max_lsb <= kVerifyToleranceLsb16;
                max_lsb = std::max(max_lsb, d->max_lsb);
                sq += d->rmse_lsb * d->rmse_lsb * static_cast<double>(d->values);
                pixels += d->values;
                // POV-Ray wrote the file in place; it becomes an artifact only once it is
                // durable (fsync of the file and its folder) — the job row commits after this.
                if (Status st = fsync_path(pov_dir + "/" + out, false); !st)
                    return st;
                if (Status st = fsync_path(pov_dir, true); !st)
                    return st;
                if (Status st = w.record("pov/" + out, "linear"); !st)
                    return st;
            }
        }
        v["windows"].push_back(wj);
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
    v["sandbox_seconds"] = sandbox_s;
    *verify_report = v;
    *verify_s = std::chrono::duration<double>(Clock::now() - t0).count();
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

namespace {

// One image artifact of a streamed bake: written strip by strip into a temporary name,
// committed when every row is in.
struct StreamedImage {
    std::string name;
    int plane;  // 0 refined, 1 height, 2 normal
    FileFormat format;
    ColorSpace cs;
    std::string tmp;
    ImageStreamWriter out;
};

const Image& plane_of(const BakeResult& r, int plane)
{
    return plane == 0 ? r.refined : plane == 1 ? r.height : r.normal;
}

}  // namespace

std::vector<ImageArtifact> image_artifacts(const Job& job, int out_w, int out_h)
{
    static const ImageArtifact kAll[] = {
        {"refined.exr", 0, FileFormat::exr_half, ColorSpace::linear},
        {"refined.png", 0, FileFormat::png16, ColorSpace::srgb},
        {"height.exr", 1, FileFormat::exr_float, ColorSpace::data},
        {"height.png", 1, FileFormat::png16, ColorSpace::data},
        {"normal.png", 2, FileFormat::png16, ColorSpace::data},
        {"normal.exr", 2, FileFormat::exr_half, ColorSpace::data}};
    const unsigned formats = resolved_formats(job.output, out_w, out_h);
    const bool wanted[3] = {job.outputs.refined, job.outputs.height, job.outputs.normal};
    std::vector<ImageArtifact> out;
    for (const auto& a : kAll)
        if (wanted[a.plane] && (formats & (a.format == FileFormat::png16 ? kFormatPng : kFormatExr)))
            out.push_back(a);
    return out;
}

int stream_strip_rows(int out_w, int64_t strip_pixels)
{
    // Whole ZIP line blocks of 16 rows, about strip_pixels pixels.
    int64_t rows = std::max<int64_t>(1, strip_pixels / std::max(1, out_w));
    rows = std::max<int64_t>(16, rows / 16 * 16);
    return static_cast<int>(std::min<int64_t>(rows, 65536));
}

Result<RunResult> run_job(const Job& job_in, const std::string& out_dir, const RunOptions& opt)
{
    auto ji = read_job_inputs(job_in, opt);
    if (!ji)
        return ji.error();
    BakeInputs in = ji->view();
    BakeOptions bo;
    bo.threads = opt.threads;
    // Cancel still works during the one-pixel bake(s), but they report no progress: the
    // strips below do (0 → 1 once).
    if (opt.progress)
        bo.progress = [&](double) { return opt.progress(0.0); };
    // What does not depend on the pixels (plan, LUTs, offsets, LUT errors, accuracy,
    // an error budget's choice) from a one-pixel bake; every pixel of the output is a
    // function of the job alone (refine.h), so the strips below give the bytes one
    // whole bake would.
    bo.region = Region{0, 0, 1, 1};
    auto measured = bake_measured(job_in, in, bo, opt.parse_limits.max_lut_size);
    if (!measured)
        return measured.error();
    const Job& job = measured->job;
    BakeResult& r = measured->result;
    const int out_w = r.plan.out_w, out_h = r.plan.out_h;

    // The images, streamed: strip k+1 bakes while a writer thread writes strip k.
    const unsigned formats = resolved_formats(job.output, out_w, out_h);
    std::vector<StreamedImage> images;
    for (const auto& a : image_artifacts(job, out_w, out_h))
        images.push_back({a.name, a.plane, a.format, a.colorspace, {}, {}});
    std::error_code ec;
    fs::create_directories(out_dir, ec);
    if (ec)
        return Error{ErrorKind::io, "out", "cannot create the output folder"};
    auto abandon_all = [&] {
        for (auto& im : images)
            im.out.abandon();
    };
    const int channels[3] = {r.plan.has_alpha ? 4 : 3, 1, 3};
    for (auto& im : images) {
        im.tmp = temp_name(fs::path(out_dir) / im.name);
        if (Status s = im.out.open(im.tmp, out_w, out_h, channels[im.plane], im.format, im.cs); !s) {
            abandon_all();
            return s.error();
        }
    }
    // A `pov` job's scene reference needs the refined image whole.
    const bool keep_refined = job.outputs.pov;
    Image full_refined;
    if (keep_refined)
        full_refined = Image(out_w, out_h, channels[0], ColorSpace::linear);

    // Normals re-evaluate one row of heights on each side of a strip boundary: at least
    // 64 rows a strip keeps that under 3% of the work (unless a test asks for less).
    int rows = stream_strip_rows(out_w, opt.stream_strip_pixels);
    if (r.plan.eval_normal && opt.stream_strip_pixels >= (int64_t(1) << 20))
        rows = std::max(rows, 64);
    // A job with no image to write (e.g. only `luts`) bakes no strip at all: the LUTs,
    // offsets and accuracy came from the one-pixel bake.
    const int strips = images.empty() && !keep_refined ? 0 : (out_h + rows - 1) / rows;
    EvalCounts counts = strips == 0 ? r.counts : EvalCounts{};
    counts.material.resize(job.materials.size(), 0);
    std::map<std::string, double> strip_stage_s;  // every stage of every strip, summed
    double wait_s = 0;
    std::atomic<double> writer_busy_s{0};
    BakeResult writing;  // the strip the writer thread holds
    Status write_status;
    std::thread writer;
    auto join_writer = [&] {
        if (!writer.joinable())
            return;
        auto t = Clock::now();
        writer.join();
        wait_s += std::chrono::duration<double>(Clock::now() - t).count();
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
        so.measure_lut_error = false;
        so.prebuilt_luts = &r.luts;  // the one-pixel bake's tiles, never rebuilt per strip
        if (opt.progress)
            so.progress = [&, y0, y1](double p) { return opt.progress((y0 + p * (y1 - y0)) / out_h); };
        auto strip = bake(job, in, so);
        join_writer();
        if (!strip || !write_status) {
            abandon_all();
            return strip ? write_status.error() : strip.error();
        }
        for (size_t m = 0; m < counts.material.size() && m < strip->counts.material.size(); ++m)
            counts.material[m] += strip->counts.material[m];
        counts.f2 += strip->counts.f2;
        counts.r += strip->counts.r;
        counts.lut_samples += strip->counts.lut_samples;
        counts.samples += strip->counts.samples;
        for (const auto& st : strip->stages)
            strip_stage_s[st.name] += st.seconds;
        if (keep_refined)
            std::copy(strip->refined.pixels.begin(), strip->refined.pixels.end(), full_refined.at(0, y0));
        writing = std::move(*strip);
        writer = std::thread([&, y0, y1] {
            // Each file on its own thread: PNG compression is single-threaded. Nothing
            // escapes this thread: an exception becomes write_status, and a thread that
            // cannot be started leaves its file to this one.
            auto t = Clock::now();
            std::vector<Status> st(images.size());
            auto write_one = [&](size_t i) {
                try {
                    st[i] = images[i].out.write_rows(y0, y1, plane_of(writing, images[i].plane).pixels.data());
                } catch (const std::exception& e) {
                    st[i] = Error{ErrorKind::internal, images[i].name, images[i].name + ": " + e.what()};
                }
            };
            std::vector<std::thread> pool;
            size_t started = 1;
            try {
                for (; started < images.size(); ++started)
                    pool.emplace_back(write_one, started);
            } catch (const std::exception&) {
            }
            if (!images.empty())
                write_one(0);
            for (size_t i = started; i < images.size(); ++i)
                write_one(i);
            for (auto& th : pool)
                th.join();
            for (auto& s : st)
                if (!s) {
                    write_status = s;
                    break;
                }
            writer_busy_s = writer_busy_s + std::chrono::duration<double>(Clock::now() - t).count();
        });
    }
    join_writer();
    writing = BakeResult();
    if (!write_status) {
        abandon_all();
        return write_status.error();
    }
    std::set<std::string> prewritten;
    for (auto& im : images) {
        auto t = Clock::now();
        Status s = im.out.close();
        if (s)
            s = commit_temp(im.tmp, fs::path(out_dir) / im.name);
        wait_s += std::chrono::duration<double>(Clock::now() - t).count();
        if (!s) {
            abandon_all();
            return s.error();
        }
        prewritten.insert(im.name);
    }

    // The report: the work done. Counts are the strips' (with normals they include the
    // one-row height apron each strip boundary re-evaluates); stage times add the
    // strips' to the one-pixel bake's (whose tiles the strips reused).
    r.region = {0, 0, out_w, out_h};
    r.counts = counts;
    r.refined = std::move(full_refined);
    r.height = Image();
    r.normal = Image();
    for (auto& st : r.stages) {
        auto it = strip_stage_s.find(st.name);
        if (it != strip_stage_s.end()) {
            st.seconds += it->second;
            strip_stage_s.erase(it);
        }
    }
    for (const auto& [name, seconds] : strip_stage_s)
        r.stages.push_back({name, seconds});
    RunOptions wo = opt;
    wo.report_extra["streaming"] = {{"strips", strips},
                                    {"strip_rows", rows},
                                    {"formats", nlohmann::json::array()},
                                    {"writer_busy_seconds", writer_busy_s.load()},
                                    {"write_wait_seconds", wait_s}};
    if (formats & kFormatExr)
        wo.report_extra["streaming"]["formats"].push_back("exr");
    if (formats & kFormatPng)
        wo.report_extra["streaming"]["formats"].push_back("png");
    auto out = write_run_artifacts(*measured, *ji, out_dir, wo, prewritten, wait_s);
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
    const MeasuredBake* measured = &m;
    const BakeInputs in = ji.view();
    const bool tex_exact16 = ji.tex_exact16;
    const double read_s = ji.read_s;

    auto t_write = Clock::now();
    std::error_code ec;
    fs::create_directories(out_dir, ec);
    if (ec)
        return Error{ErrorKind::io, "out", "cannot create the output folder"};
    Writer w{fs::path(out_dir), {}, &prewritten};
    auto check = [](const Status& s) { return s.ok(); };
    Status st;
    const std::vector<ImageArtifact> images = image_artifacts(job, r.plan.out_w, r.plan.out_h);
    auto write_plane = [&](int plane) {
        for (const auto& a : images)
            if (a.plane == plane && !check(st = w.image(a.name, plane_of(r, plane), a.format, a.colorspace)))
                return false;
        return true;
    };
    if (!write_plane(0))
        return st.error();
    if (job.outputs.luts) {
        for (const auto& tp : r.luts) {
            const LutTile& t = *tp;
            Image img = lut_image(t);
            if (!check(st = w.image("luts/" + t.name + ".png", img, FileFormat::png16, ColorSpace::data)))
                return st.error();
            if (!check(st = w.image("luts/" + t.name + ".exr", img, FileFormat::exr_float, ColorSpace::data)))
                return st.error();
        }
        if (!r.offsets.empty() &&
            !check(st = w.image("luts/offsets.png", offsets_image(r.offsets), FileFormat::png16, ColorSpace::data)))
            return st.error();
    }
    if (!write_plane(1) || !write_plane(2))
        return st.error();
    nlohmann::json pov_report, verify_report;
    double verify_s = 0;
    if (job.outputs.pov) {
        auto p = write_pov(job, in, r, opt, w, &pov_report, &verify_report, &verify_s);
        if (!p)
            return p.error();
    }
    if (job.outputs.pov)
        pov_report["texture_quantized_16bit"] = {
            {"exact", tex_exact16},
            {"note", tex_exact16 ? "the texture was baked as the 16-bit codes pov/texture.png holds"
                                 : "texture values outside [0, 1]: pov/texture.png clamps them, the render cannot match there"}};
    double write_s = streamed_write_s + std::chrono::duration<double>(Clock::now() - t_write).count() - verify_s;

    nlohmann::json stages = nlohmann::json::array();
    stages.push_back({{"name", "read"}, {"seconds", read_s}});
    for (const auto& s : r.stages)
        stages.push_back({{"name", s.name}, {"seconds", s.seconds}});
    stages.push_back({{"name", "write"}, {"seconds", write_s}});
    if (job.outputs.pov && opt.verify)
        stages.push_back({{"name", "verify"}, {"seconds", verify_s}});

    nlohmann::json mats = nlohmann::json::array();
    for (size_t m = 0; m < r.counts.material.size(); ++m)
        mats.push_back({{"index", m},
                        {"function", to_string(job.materials[m].function.kind)},
                        {"evaluations", r.counts.material[m]}});
    nlohmann::json errs = nlohmann::json::array();
    for (const auto& e : r.lut_errors)
        errs.push_back(error_stats_json(e));
    nlohmann::json arts = nlohmann::json::array();
    for (const auto& a : w.artifacts) {
        nlohmann::json j = {{"name", a.name}, {"bytes", a.bytes}, {"sha256", a.sha256}, {"content_type", a.content_type}};
        if (!a.colorspace.empty())
            j["colorspace"] = a.colorspace;
        arts.push_back(j);
    }
    RunResult out;
    out.report = {{"engine", {{"name", "procbake"}, {"version", PROCBAKE_VERSION}}},
                  {"job", job_to_json(job)},
                  {"plan", plan_to_json(r.plan, job)},
                  {"evaluations",
                   {{"samples", r.counts.samples},
                    {"materials", mats},
                    {"f2", r.counts.f2},
                    {"r", r.counts.r},
                    {"lut_samples", r.counts.lut_samples}}},
                  {"stages", stages},
                  {"lut_errors", errs},
                  {"accuracy", accuracy_json(*measured)},  // issue 5
                  {"artifacts", arts}};
    if (job.outputs.pov) {
        out.report["pov"] = pov_report;
        if (opt.verify)
            out.report["verify"] = verify_report;
    }
    if (measured->quality)
        out.report["quality"] = quality_json(*measured);  // issue 5: the error budget's choice
    for (const auto& [key, value] : opt.report_extra.items())
        out.report[key] = value;  // e.g. "cluster" from the Slurm backend
    if (!check(st = write_file_atomic(out_dir, "report.json", out.report.dump(2) + "\n")))
        return st.error();
    out.artifacts = w.artifacts;
    return out;
}

}  // namespace procbake
