#include "routes.h"

#include <fcntl.h>
#include <sys/socket.h>
#include <sys/stat.h>
#include <unistd.h>
#include <httplib.h>

#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <ctime>
#include <filesystem>
#include <fstream>
#include <random>
#include <sstream>

#include <nlohmann/json.hpp>
#include <spdlog/spdlog.h>

#include "engine/util.h"
#include "job/durable_file.h"
#include "job/report.h"
#include "engine/image_io.h"
#include "engine/refine.h"
#include "http_guard.h"
#include "job/job_spec.h"
#include "job/schema_validate.h"
#include "static_files.h"
#include "submission.h"

namespace procbake {

namespace fs = std::filesystem;
using json = nlohmann::json;

namespace {

// Opens dir/name (name: checked, relative, '/'-separated) read-only, refusing a symlink at
// the last step or any step below `dir`. -1 on any failure.
int open_no_follow(const fs::path& dir, const std::string& name)
{
    int at = ::open(dir.c_str(), O_RDONLY | O_DIRECTORY | O_CLOEXEC);
    size_t start = 0;
    while (at >= 0) {
        size_t slash = name.find('/', start);
        std::string seg = name.substr(start, slash == std::string::npos ? std::string::npos : slash - start);
        int flags = O_RDONLY | O_NOFOLLOW | O_CLOEXEC | (slash == std::string::npos ? 0 : O_DIRECTORY);
        int next = ::openat(at, seg.c_str(), flags);
        ::close(at);
        if (slash == std::string::npos)
            return next;
        at = next;
        start = slash + 1;
    }
    return -1;
}

std::string new_job_id()
{
    static thread_local std::random_device rd;
    static const char* digits = "0123456789abcdef";
    std::string id = "j";
    for (int i = 0; i < 3; ++i) {
        uint32_t v = rd();
        for (int k = 0; k < 4; ++k) {
            id += digits[(v >> (8 * k + 4)) & 15];
            id += digits[(v >> (8 * k)) & 15];
        }
    }
    return id;
}

}  // namespace

struct HttpService::Impl {
    ServiceContext ctx;
    httplib::Server svr;
    HeadWatchdog head_watchdog;
    RequestGuard guard;
    DecodeBudget decode_budget;
    int bound_port = 0;
    int listen_fd = -1;
    std::atomic<int> previews{0};
    std::atomic<uint64_t> requests_by_class[6] = {};
    std::atomic<uint64_t> rejected_overload{0};

    explicit Impl(ServiceContext c) : ctx(c), guard(c.cfg, c.tokens), decode_budget(c.cfg.max_decode_pixels) {}

    // -----------------------------------------------------------------------------------
    // Handlers.

    std::optional<JobRow> own_job(const std::string& id)
    {
        t_ctx.job_id = id;
        if (!is_safe_name(id))
            return std::nullopt;
        auto row = ctx.store.get(id);
        // Another tenant's job answers exactly as a job that does not exist.
        if (!row || row->tenant != t_ctx.tenant)
            return std::nullopt;
        return row;
    }

    static Problem not_found(const std::string& id)
    {
        return problem(404, "not-found", "Not found", "id", "job " + quote_for_message(id) + ": not found");
    }

    json job_view(const JobRow& r)
    {
        double progress = r.state == "succeeded" ? 1.0 : 0.0;
        if (r.state == "running")
            progress = std::max(0.0, ctx.queue.progress(r.id));
        json j = {{"id", r.id},
                  {"state", r.state},
                  {"progress", progress},
                  {"created_at", iso_time(r.created_at)},
                  {"started_at", r.started_at > 0 ? json(iso_time(r.started_at)) : json(nullptr)},
                  {"finished_at", r.finished_at > 0 ? json(iso_time(r.finished_at)) : json(nullptr)},
                  {"attempts", r.attempts},
                  {"cancel_requested", r.cancel_requested},
                  {"links", {{"self", "/v1/jobs/" + r.id}, {"artifacts", "/v1/jobs/" + r.id + "/artifacts"}}}};
        j["job"] = json::parse(r.job_json, nullptr, false);
        j["plan"] = r.plan_json.empty() ? json(nullptr) : json::parse(r.plan_json, nullptr, false);
        j["timings"] = json(nullptr);
        if (!r.report_json.empty()) {
            json rep = json::parse(r.report_json, nullptr, false);
            if (rep.is_object() && rep.contains("stages"))
                j["timings"] = rep["stages"];
            if (rep.is_object() && rep.contains("lut_errors"))
                j["lut_errors"] = rep["lut_errors"];
        }
        if (r.state == "failed")
            j["error"] = {{"kind", r.error_kind}, {"field", r.error_field}, {"message", r.error_message}};
        else
            j["error"] = nullptr;
        if (!r.idem_key.empty())
            j["idempotency_key"] = r.idem_key;
        return j;
    }

    void submit(const httplib::Request& req, httplib::Response& res, const httplib::ContentReader& reader)
    {
        std::string body;
        if (auto p = guard.read_body(reader, body))
            return send_problem(res, *p);
        if (t_ctx.deferred)
            return send_problem(res, *t_ctx.deferred);
        std::string key = req.get_header_value("Idempotency-Key");
        if (req.has_header("Idempotency-Key")) {
            bool ok = !key.empty() && key.size() <= 128;
            for (char c : key)
                ok &= c > 0x20 && c < 0x7f;
            if (!ok)
                return send_problem(res, problem(400, "bad-request", "Bad request", "Idempotency-Key",
                                                 "Idempotency-Key " + quote_for_message(key) +
                                                     ": must be 1 to 128 visible ASCII characters"));
        }
        Submission sub;
        if (auto p = parse_submission(std::move(body), t_ctx.content_type, false, ctx.cfg, decode_budget, sub))
            return send_problem(res, *p);

        std::lock_guard admission(ctx.queue.admission_mutex());
        if (!key.empty()) {
            if (auto prior = ctx.store.get_by_key(t_ctx.tenant, key)) {
                t_ctx.job_id = prior->id;
                if (prior->body_sha != sub.body_sha)
                    return send_problem(
                        res, problem(422, "idempotency-key-reused", "Idempotency key reused", "Idempotency-Key",
                                     "Idempotency-Key " + quote_for_message(key) + ": already used for job " +
                                         prior->id + " with another body; use a new key"));
                res.set_header("Location", "/v1/jobs/" + prior->id);
                res.set_header("Idempotent-Replayed", "true");
                return send_json(res, 202,
                                 {{"id", prior->id}, {"state", prior->state}, {"location", "/v1/jobs/" + prior->id}});
            }
        }
        std::string retry = std::to_string(ctx.cfg.retry_after_s);
        if (ctx.queue.depth() >= size_t(ctx.cfg.max_queue)) {
            rejected_overload++;
            Problem p = problem(503, "queue-full", "Queue full", "queue",
                                "queue: " + std::to_string(ctx.cfg.max_queue) +
                                    " jobs are waiting (max-queue); retry after " + retry + " s");
            p.headers.push_back({"Retry-After", retry});
            return send_problem(res, p);
        }
        if (ctx.store.count_active(t_ctx.tenant) >= ctx.cfg.max_jobs_per_tenant) {
            Problem p = problem(429, "too-many-jobs", "Too many jobs", "tenant",
                                "tenant " + quote_for_message(t_ctx.tenant) + ": " +
                                    std::to_string(ctx.cfg.max_jobs_per_tenant) +
                                    " jobs queued or running (max-jobs-per-tenant); retry after " + retry + " s");
            p.headers.push_back({"Retry-After", retry});
            return send_problem(res, p);
        }
        JobRow row;
        row.id = new_job_id();
        t_ctx.job_id = row.id;
        row.tenant = t_ctx.tenant;
        row.created_at = unix_now_s();
        row.idem_key = key;
        row.body_sha = sub.body_sha;
        row.job_json = dump_json(sub.doc);
        row.plan_json = dump_json(sub.plan);
        // The inputs are on disk (atomically) before the row commits, the row before the 202.
        std::string input_dir = (fs::path(ctx.queue.job_dir(row.id)) / "input").string();
        for (const auto& [name, bytes] : sub.files)
            if (Status st = write_file_atomic(input_dir, name, bytes); !st) {
                spdlog::error("job {}: {}", row.id, st.error().message);
                return send_problem(res, problem(500, "internal", "Internal error", "", "cannot store the upload"));
            }
        if (Status st = ctx.store.insert(row); !st) {
            spdlog::error("job {}: {}", row.id, st.error().message);
            return send_problem(res, problem(500, "internal", "Internal error", "", "cannot store the job"));
        }
        ctx.queue.push(row.id);
        spdlog::info("job {} state queued tenant {}", row.id, row.tenant);
        res.set_header("Location", "/v1/jobs/" + row.id);
        send_json(res, 202, {{"id", row.id}, {"state", "queued"}, {"location", "/v1/jobs/" + row.id}});
    }

    void preview(const httplib::Request& req, httplib::Response& res, const httplib::ContentReader& reader)
    {
        std::string body;
        if (t_ctx.deferred) {
            if (auto p = guard.read_body(reader, body))
                return send_problem(res, *p);
            return send_problem(res, *t_ctx.deferred);
        }
        // The slot is taken before the body is read or decoded: a busy daemon spends nothing
        // on a preview it cannot run.
        struct Slot {
            std::atomic<int>& n;
            ~Slot() { n--; }
        };
        if (previews.fetch_add(1) >= ctx.cfg.max_previews) {
            previews--;
            Problem p = problem(503, "busy", "Busy", "preview",
                                "preview: " + std::to_string(ctx.cfg.max_previews) +
                                    " previews are running (max-previews); retry after 1 s");
            p.headers.push_back({"Retry-After", "1"});
            p.close = !guard.drain_body(reader);
            return send_problem(res, p);
        }
        Slot slot{previews};
        Submission sub;
        bool png16 = false;
        if (auto p = parse_preview_query(req.get_param_value("region"), req.get_param_value("depth"),
                                         ctx.cfg.preview_max_side, sub.preview_region, png16)) {
            p->close = !guard.drain_body(reader);
            return send_problem(res, *p);
        }
        if (auto p = guard.read_body(reader, body))
            return send_problem(res, *p);
        if (auto p = parse_submission(std::move(body), t_ctx.content_type, true, ctx.cfg, decode_budget, sub))
            return send_problem(res, *p);
        Job job = sub.job;
        job.outputs = OutputSet{};  // refined only
        BakeInputs in{&*sub.texture, sub.heightfield ? &*sub.heightfield : nullptr,
                      sub.labels ? &*sub.labels : nullptr};
        BakeOptions bo;
        bo.threads = 1;
        bo.measure_lut_error = false;
        bo.region = sub.preview_region;  // each pixel equals the same pixel of the full bake
        auto deadline = Clock::now() + std::chrono::seconds(ctx.cfg.preview_timeout_s);
        bo.progress = [deadline](double) { return Clock::now() < deadline; };
        auto baked = bake(job, in, bo);
        if (!baked) {
            if (baked.error().kind == ErrorKind::canceled)
                return send_problem(res,
                                    problem(503, "timeout", "Preview timeout", "output",
                                            "preview: not baked within " + std::to_string(ctx.cfg.preview_timeout_s) +
                                                " s (preview-timeout); make the output smaller"));
            return send_problem(res, from_error(baked.error()));
        }
        // Encoded in memory: no temporary file, nothing to clean up.
        auto png = encode_image(baked->refined, png16 ? FileFormat::png16 : FileFormat::png8, ColorSpace::srgb);
        if (!png || png->empty())
            return send_problem(res, problem(500, "internal", "Internal error", "", "cannot encode the preview"));
        res.status = 200;
        res.set_header("Cache-Control", "no-store");
        res.set_content(std::move(*png), "image/png");
    }

    void get_job(const httplib::Request& req, httplib::Response& res)
    {
        std::string id = req.matches[1];
        auto row = own_job(id);
        if (!row)
            return send_problem(res, not_found(id));
        send_json(res, 200, job_view(*row));
    }

    void list_jobs(const httplib::Request& req, httplib::Response& res)
    {
        std::string state = req.get_param_value("state");
        if (!state.empty() && state != "queued" && state != "running" && state != "succeeded" && state != "failed" &&
            state != "canceled")
            return send_problem(res, problem(400, "bad-request", "Bad request", "state",
                                             "state " + quote_for_message(state) +
                                                 ": must be one of queued, running, succeeded, failed, canceled"));
        int limit = 100;
        if (req.has_param("limit")) {
            std::string v = req.get_param_value("limit");
            char* end = nullptr;
            long x = std::strtol(v.c_str(), &end, 10);
            if (v.empty() || *end || x < 1 || x > 1000)
                return send_problem(res,
                                    problem(400, "bad-request", "Bad request", "limit",
                                            "limit " + quote_for_message(v) + ": must be an integer in [1, 1000]"));
            limit = int(x);
        }
        json jobs = json::array();
        for (const auto& r : ctx.store.list(t_ctx.tenant, state, limit)) {
            json v = job_view(r);
            v.erase("job");
            v.erase("plan");
            jobs.push_back(v);
        }
        send_json(res, 200, {{"jobs", jobs}});
    }

    void cancel_job(const httplib::Request& req, httplib::Response& res)
    {
        std::string id = req.matches[1];
        auto row = own_job(id);
        if (!row)
            return send_problem(res, not_found(id));
        switch (ctx.queue.cancel(id)) {
            case CancelOutcome::canceled:
                return send_json(res, 200, {{"id", id}, {"state", "canceled"}});
            case CancelOutcome::canceling:
                return send_json(res, 202, {{"id", id}, {"state", "running"}, {"cancel_requested", true}});
            case CancelOutcome::not_found:
                return send_problem(res, not_found(id));
            case CancelOutcome::already_finished:
                break;
        }
        auto now = ctx.store.get(id);
        if (now && now->state == "canceled")
            return send_json(res, 200, {{"id", id}, {"state", "canceled"}});
        send_problem(res, problem(409, "conflict", "Conflict", "state",
                                  "job " + id + " state " + quote_for_message(now ? now->state : "") +
                                      ": only queued or running jobs can be canceled"));
    }

    std::optional<Problem> finished_job(const JobRow& row)
    {
        if (row.state == "succeeded")
            return std::nullopt;
        return problem(409, "conflict", "Conflict", "state",
                       "job " + row.id + " state " + quote_for_message(row.state) +
                           ": artifacts exist only once the job has succeeded");
    }

    void list_artifacts(const httplib::Request& req, httplib::Response& res)
    {
        std::string id = req.matches[1];
        auto row = own_job(id);
        if (!row)
            return send_problem(res, not_found(id));
        if (auto p = finished_job(*row))
            return send_problem(res, *p);
        json list = json::array();
        for (const auto& a : ctx.store.artifacts(id))
            list.push_back({{"name", a.name},
                            {"bytes", a.bytes},
                            {"sha256", a.sha256},
                            {"content_type", a.content_type},
                            {"url", "/v1/jobs/" + id + "/artifacts/" + a.name}});
        send_json(res, 200, {{"id", id}, {"artifacts", list}});
    }

    static bool is_safe_artifact_name(const std::string& name)
    {
        if (name.empty() || name.size() > 200 || name.front() == '/')
            return false;
        std::stringstream ss(name);
        std::string seg;
        while (std::getline(ss, seg, '/')) {
            if (seg.empty() || seg == "." || seg == ".." || seg.front() == '.')
                return false;
            for (char c : seg)
                if (!(std::isalnum(static_cast<unsigned char>(c)) || c == '_' || c == '-' || c == '.'))
                    return false;
        }
        return name.back() != '/';
    }

    void get_artifact(const httplib::Request& req, httplib::Response& res)
    {
        std::string id = req.matches[1];
        std::string name = req.matches[2];
        auto row = own_job(id);
        if (!row)
            return send_problem(res, not_found(id));
        if (!is_safe_artifact_name(name))
            return send_problem(res, problem(400, "bad-request", "Bad request", "name",
                                             "artifact name " + quote_for_message(name) +
                                                 ": must be a relative name like refined.png or luts/f2.png "
                                                 "(no '..', no leading '/' or '.'); see GET /v1/jobs/" +
                                                 id + "/artifacts"));
        if (auto p = finished_job(*row))
            return send_problem(res, *p);
        std::optional<StoredArtifact> art;
        std::string names;
        for (const auto& a : ctx.store.artifacts(id)) {
            if (a.name == name)
                art = a;
            names += (names.empty() ? "" : ", ") + a.name;
        }
        if (!art)
            return send_problem(
                res, problem(404, "not-found", "Not found", "name",
                             "artifact name " + quote_for_message(name) + ": not found; must be one of " + names));
        std::string etag = "\"" + art->sha256 + "\"";
        res.set_header("ETag", etag);
        res.set_header("Cache-Control", "private, max-age=31536000, immutable");
        res.set_header("X-Content-SHA256", art->sha256);
        std::string inm = req.get_header_value("If-None-Match");
        if (!inm.empty() && (inm == etag || inm == "*" || inm.find(etag) != std::string::npos)) {
            res.status = 304;
            return;
        }
        // Opened without following a symlink at any step (issue 15, D7): a link planted
        // under out/ is never served with the stored ETag.
        int fd = open_no_follow(fs::path(ctx.queue.job_dir(id)) / "out", name);
        struct stat st;
        if (fd < 0 || fstat(fd, &st) != 0 || !S_ISREG(st.st_mode) || int64_t(st.st_size) != art->bytes) {
            if (fd >= 0)
                ::close(fd);
            spdlog::error("job {}: artifact {} is missing, not a regular file or has the wrong size", id, name);
            return send_problem(res, problem(500, "internal", "Internal error", "name",
                                             "artifact " + quote_for_message(name) + ": cannot be read"));
        }
        auto file = std::shared_ptr<int>(new int(fd), [](int* f) {
            ::close(*f);
            delete f;
        });
        res.status = 200;
        res.set_content_provider(size_t(st.st_size), art->content_type,
                                 [file](size_t offset, size_t length, httplib::DataSink& sink) {
                                     char buf[1 << 16];
                                     ssize_t n = ::pread(*file, buf, std::min(length, sizeof buf), off_t(offset));
                                     if (n <= 0)
                                         return false;
                                     return sink.write(buf, size_t(n));
                                 });
    }

    // One ustar header block for a regular file (POSIX.1-1988 ustar layout); mtime 0 and
    // fixed owner, so the archive's bytes are a function of the artifacts alone.
    static std::string tar_header(const std::string& name, uint64_t size)
    {
        std::string h(512, '\0');
        std::string base = name, prefix;
        if (name.size() > 100) {  // split at a '/' into prefix (155) and name (100)
            size_t cut = name.rfind('/', 155);
            prefix = name.substr(0, cut);
            base = name.substr(cut + 1);
        }
        auto put = [&](size_t at, size_t width, const std::string& v) {
            h.replace(at, std::min(v.size(), width), v.substr(0, width));
        };
        auto octal = [&](size_t at, size_t width, uint64_t v) {
            char buf[24];
            std::snprintf(buf, sizeof buf, "%0*llo", int(width - 1), static_cast<unsigned long long>(v));
            put(at, width - 1, buf);
        };
        put(0, 100, base);
        octal(100, 8, 0644);
        octal(108, 8, 0);
        octal(116, 8, 0);
        octal(124, 12, size);
        octal(136, 12, 0);
        h.replace(148, 8, 8, ' ');
        h[156] = '0';
        put(257, 6, std::string("ustar\0", 6));
        put(263, 2, "00");
        put(265, 32, "procbake");
        put(297, 32, "procbake");
        put(345, 155, prefix);
        unsigned sum = 0;
        for (unsigned char c : h)
            sum += c;
        char chk[8];
        std::snprintf(chk, sizeof chk, "%06o", sum);
        h.replace(148, 7, std::string(chk, 6) + '\0');
        return h;
    }

    // GET /v1/jobs/{id}/archive: every artifact in one uncompressed tar (the images are
    // compressed already), streamed from the job folder.
    void get_archive(const httplib::Request& req, httplib::Response& res)
    {
        std::string id = req.matches[1];
        auto row = own_job(id);
        if (!row)
            return send_problem(res, not_found(id));
        if (auto p = finished_job(*row))
            return send_problem(res, *p);
        // Every file opened now, as get_artifact does (no symlink at any step, a regular
        // file of the stored size); the descriptors live as long as the response.
        struct Entry {
            std::string header;
            int fd;
            uint64_t size;
        };
        auto entries = std::shared_ptr<std::vector<Entry>>(new std::vector<Entry>, [](std::vector<Entry>* v) {
            for (const auto& e : *v)
                ::close(e.fd);
            delete v;
        });
        uint64_t total = 1024;  // two zero blocks end the archive
        for (const auto& a : ctx.store.artifacts(id)) {
            int fd =
                is_safe_artifact_name(a.name) ? open_no_follow(fs::path(ctx.queue.job_dir(id)) / "out", a.name) : -1;
            struct stat st;
            if (fd < 0 || fstat(fd, &st) != 0 || !S_ISREG(st.st_mode) || int64_t(st.st_size) != a.bytes) {
                if (fd >= 0)
                    ::close(fd);
                spdlog::error("job {}: artifact {} is missing, not a regular file or has the wrong size", id, a.name);
                return send_problem(res, problem(500, "internal", "Internal error", "name",
                                                 "artifact " + quote_for_message(a.name) + ": cannot be read"));
            }
            entries->push_back({tar_header(a.name, uint64_t(st.st_size)), fd, uint64_t(st.st_size)});
            total += 512 + (uint64_t(st.st_size) + 511) / 512 * 512;
        }
        // The stream as one sequence: per entry its header, the file, zero padding to 512.
        auto produce = [entries](size_t offset, size_t length, httplib::DataSink& sink) {
            uint64_t at = 0;
            for (const auto& e : *entries) {
                uint64_t padded = (e.size + 511) / 512 * 512, end = at + 512 + padded;
                if (offset < end) {
                    if (offset < at + 512)
                        return sink.write(e.header.data() + (offset - at), std::min<size_t>(length, at + 512 - offset));
                    uint64_t in = offset - at - 512;
                    if (in < e.size) {
                        char buf[1 << 16];
                        ssize_t n = ::pread(e.fd, buf, size_t(std::min<uint64_t>({length, sizeof buf, e.size - in})),
                                            off_t(in));
                        return n > 0 && sink.write(buf, size_t(n));
                    }
                    static const char zeros[512] = {};
                    return sink.write(zeros, std::min<size_t>(length, end - offset));
                }
                at = end;
            }
            static const char zeros[1024] = {};
            return sink.write(zeros, std::min<size_t>(length, at + 1024 - offset));
        };
        res.status = 200;
        res.set_header("Content-Disposition", "attachment; filename=\"" + id + ".tar\"");
        res.set_content_provider(size_t(total), "application/x-tar", produce);
    }

    void metrics(const httplib::Request&, httplib::Response& res)
    {
        std::ostringstream m;
        m << "# HELP procbake_queue_depth Jobs waiting for a worker.\n# TYPE procbake_queue_depth gauge\n"
          << "procbake_queue_depth " << ctx.queue.depth() << "\n";
        m << "# HELP procbake_jobs Jobs by state.\n# TYPE procbake_jobs gauge\n";
        for (const auto& [state, n] : ctx.store.count_by_state())
            m << "procbake_jobs{state=\"" << state << "\"} " << n << "\n";
        BakeStats s = ctx.queue.stats();
        m << "# HELP procbake_bake_seconds Duration of successful bakes.\n# TYPE procbake_bake_seconds histogram\n";
        uint64_t cum = 0;
        for (size_t b = 0; b < std::size(BakeStats::kBuckets); ++b) {
            cum += s.counts[b];
            m << "procbake_bake_seconds_bucket{le=\"" << BakeStats::kBuckets[b] << "\"} " << cum << "\n";
        }
        cum += s.counts[std::size(BakeStats::kBuckets)];
        m << "procbake_bake_seconds_bucket{le=\"+Inf\"} " << cum << "\n";
        m << "procbake_bake_seconds_sum " << s.sum << "\nprocbake_bake_seconds_count " << s.total << "\n";
        m << "# HELP procbake_artifact_bytes_written_total Bytes of artifacts written.\n"
          << "# TYPE procbake_artifact_bytes_written_total counter\n"
          << "procbake_artifact_bytes_written_total " << s.bytes_written << "\n";
        m << "# HELP procbake_http_requests_total HTTP responses by status class.\n"
          << "# TYPE procbake_http_requests_total counter\n";
        for (int c = 1; c <= 5; ++c)
            m << "procbake_http_requests_total{code=\"" << c << "xx\"} " << requests_by_class[c].load() << "\n";
        m << "# HELP procbake_rejected_queue_full_total Submits answered 503.\n"
          << "# TYPE procbake_rejected_queue_full_total counter\n"
          << "procbake_rejected_queue_full_total " << rejected_overload.load() << "\n";
        m << "# HELP procbake_rejected_uploads_busy_total Uploads answered 503: every upload slot was taken.\n"
          << "# TYPE procbake_rejected_uploads_busy_total counter\n"
          << "procbake_rejected_uploads_busy_total " << guard.refused_busy() << "\n";
        m << "# HELP procbake_rejected_slow_body_total Uploads answered 408: the body fell behind min-body-rate.\n"
          << "# TYPE procbake_rejected_slow_body_total counter\n"
          << "procbake_rejected_slow_body_total " << guard.refused_slow() << "\n";
        m << "# HELP procbake_decode_pixels Uploaded pixels decoded now, at most at once, and the budget.\n"
          << "# TYPE procbake_decode_pixels gauge\n"
          << "procbake_decode_pixels{of=\"in_flight\"} " << decode_budget.in_flight() << "\n"
          << "procbake_decode_pixels{of=\"high_water\"} " << decode_budget.high_water() << "\n"
          << "procbake_decode_pixels{of=\"budget\"} " << decode_budget.max_pixels() << "\n";
        m << "# HELP procbake_rejected_decode_budget_total Decodes refused by max-decode-pixels (413 or 503).\n"
          << "# TYPE procbake_rejected_decode_budget_total counter\n"
          << "procbake_rejected_decode_budget_total " << decode_budget.refused() << "\n";
        res.set_content(m.str(), "text/plain; version=0.0.4");
    }

    // Wraps a handler: exceptions become a 500 problem, never a what() or a stack trace.
    template <typename F>
    auto guarded(F f)
    {
        return [this, f](const httplib::Request& req, httplib::Response& res) {
            try {
                (this->*f)(req, res);
            } catch (const std::exception& e) {
                spdlog::error("{} {}: exception: {}", req.method, req.path, e.what());
                send_problem(res, problem(500, "internal", "Internal error", "", "internal error; see the server log"));
            }
        };
    }
    template <typename F>
    auto guarded_reader(F f)
    {
        return [this, f](const httplib::Request& req, httplib::Response& res, const httplib::ContentReader& r) {
            try {
                (this->*f)(req, res, r);
            } catch (const std::exception& e) {
                spdlog::error("{} {}: exception: {}", req.method, req.path, e.what());
                send_problem(res, problem(500, "internal", "Internal error", "", "internal error; see the server log"));
            }
        };
    }

    void setup()
    {
        const ServerConfig& cfg = ctx.cfg;
        int threads = cfg.http_threads;
        svr.new_task_queue = [threads] { return new httplib::ThreadPool(size_t(threads)); };
        svr.set_tcp_nodelay(true);
        // SO_REUSEADDR only: httplib's default adds SO_REUSEPORT, which would let a second
        // daemon share the port silently. The descriptor is kept to raise the backlog.
        svr.set_socket_options([this](socket_t sock) {
            int yes = 1;
            setsockopt(sock, SOL_SOCKET, SO_REUSEADDR, &yes, sizeof yes);
            listen_fd = sock;
        });
        svr.set_read_timeout(cfg.read_timeout_s, 0);
        svr.set_write_timeout(cfg.write_timeout_s, 0);
        svr.set_keep_alive_max_count(size_t(cfg.keep_alive_max));
        svr.set_keep_alive_timeout(2);
        svr.set_payload_max_length(size_t(cfg.max_upload_bytes));

        svr.set_pre_routing_handler([this](const httplib::Request& req, httplib::Response& res) {
            head_watchdog.request_started(req.remote_addr, req.remote_port);
            auto p = guard.gate(req);
            if (!p)
                return httplib::Server::HandlerResponse::Unhandled;
            send_problem(res, *p);
            return httplib::Server::HandlerResponse::Handled;
        });
        svr.set_error_handler([](const httplib::Request& req, httplib::Response& res) {
            if (!res.body.empty() || res.content_length_ > 0 || res.status == 304)
                return;
            std::string detail = req.method + " " + quote_for_message(req.path) + ": no such route; see docs/api.md";
            Problem p = problem(res.status, "http-" + std::to_string(res.status), "Error", "path", detail);
            if (res.status == 400 && !req.method.empty()) {
                // httplib 0.11.4 answers 400 after a valid request line only when a header
                // line is over its 8192-byte limit (other bad lines are skipped) or the
                // connection ended mid-head, when nobody reads the answer (issue 15, D6).
                res.status = 431;
                p = problem(431, "headers-too-large", "Request header fields too large", "headers",
                            "headers: a header line is longer than 8192 bytes");
                p.close = true;
            } else if (res.status == 400)
                p = problem(400, "bad-request", "Bad request", "request", "request: malformed");
            else if (res.status == 413)
                p = problem(413, "too-large", "Payload too large", "body", "body: over max-upload-bytes");
            else if (res.status == 414)
                p = problem(414, "uri-too-long", "URI too long", "path",
                            "path: the request line is longer than 8192 bytes");
            else if (res.status == 405)
                p = problem(405, "method-not-allowed", "Method not allowed", "method", detail);
            send_problem(res, p);
        });
        svr.set_exception_handler([](const httplib::Request&, httplib::Response& res, std::exception_ptr) {
            send_problem(res, problem(500, "internal", "Internal error", "", "internal error; see the server log"));
        });
        svr.set_logger([this](const httplib::Request& req, const httplib::Response& res) {
            int c = res.status / 100;
            if (c >= 1 && c <= 5)
                requests_by_class[c]++;
            double ms = std::chrono::duration<double, std::milli>(Clock::now() - t_ctx.start).count();
            size_t bytes = res.body.empty() ? res.content_length_ : res.body.size();
            spdlog::info("{} {} {} {}B {:.1f}ms tenant={} job={}", req.method, quote_for_message(req.path), res.status,
                         bytes, ms, t_ctx.tenant.empty() ? "-" : t_ctx.tenant,
                         t_ctx.job_id.empty() ? "-" : t_ctx.job_id);
            bool library_refusal = res.status == 400 || res.status == 408 || res.status == 413 || res.status == 414 ||
                                   res.status == 431 || res.status == 501;
            if (t_ctx.close || library_refusal)
                shutdown_connection(req.remote_addr, req.remote_port, bound_port);
            head_watchdog.request_finished(req.remote_addr, req.remote_port);
            bool large = t_ctx.body_bytes >= kTrimAfterBytes;
            t_ctx = RequestContext{};
            if (large)
                return_free_memory();
        });

        svr.Get("/healthz", [](const httplib::Request&, httplib::Response& res) {
            // The version is the engine's, as report.json names it (batch manifests record it).
            res.set_content(dump_json({{"status", "ok"}, {"version", PROCBAKE_VERSION}}) + "\n", "application/json");
        });
        svr.Get("/metrics", guarded(&Impl::metrics));
        // The tuning page (clients/web, docs/clients.md): embedded files, no token; the page
        // sends the token on its /v1 calls.
        svr.Get(R"(/|/[A-Za-z0-9_.-]+|/sample/[A-Za-z0-9_.-]+)",
                [](const httplib::Request& req, httplib::Response& res) {
                    if (!serve_static(req.path, res))
                        send_problem(res, problem(404, "not-found", "Not found", "path",
                                                  "GET path " + quote_for_message(req.path) +
                                                      ": no such page or route; see docs/api.md"));
                });
        svr.Get("/v1/schema", [](const httplib::Request&, httplib::Response& res) {
            res.set_content(job_schema_text(), "application/schema+json");
        });
        svr.Post("/v1/jobs", guarded_reader(&Impl::submit));
        svr.Post("/v1/preview", guarded_reader(&Impl::preview));
        svr.Get("/v1/jobs", guarded(&Impl::list_jobs));
        svr.Get(R"(/v1/jobs/([^/]+))", guarded(&Impl::get_job));
        svr.Delete(R"(/v1/jobs/([^/]+))", guarded(&Impl::cancel_job));
        svr.Get(R"(/v1/jobs/([^/]+)/artifacts)", guarded(&Impl::list_artifacts));
        svr.Get(R"(/v1/jobs/([^/]+)/artifacts/(.*))", guarded(&Impl::get_artifact));
        svr.Get(R"(/v1/jobs/([^/]+)/archive)", guarded(&Impl::get_archive));
    }
};

HttpService::HttpService(ServiceContext ctx) : m(std::make_unique<Impl>(ctx))
{
    m->setup();
}

HttpService::~HttpService() = default;

bool HttpService::bind(std::string& error)
{
    if (m->ctx.cfg.port == 0) {
        m->bound_port = m->svr.bind_to_any_port(m->ctx.cfg.host);
        if (m->bound_port <= 0) {
            error = "cannot listen on " + m->ctx.cfg.host + ":0";
            return false;
        }
        return true;
    }
    if (!m->svr.bind_to_port(m->ctx.cfg.host, m->ctx.cfg.port)) {
        error = "cannot listen on " + m->ctx.cfg.host + ":" + std::to_string(m->ctx.cfg.port) +
                " (in use, or not an address of this machine)";
        return false;
    }
    m->bound_port = m->ctx.cfg.port;
    return true;
}

int HttpService::port() const
{
    return m->bound_port;
}

void HttpService::run()
{
    // cpp-httplib 0.11.4 listens with a backlog of 5: a burst of connections would be
    // reset. listen() again on the bound socket raises it.
    if (m->listen_fd >= 0)
        ::listen(m->listen_fd, 1024);
    m->head_watchdog.after_scan = [this] { m->guard.shed_stalled(m->bound_port); };
    m->head_watchdog.start(m->bound_port, m->ctx.cfg.header_timeout_s);
    m->svr.listen_after_bind();
}

void HttpService::stop()
{
    m->svr.stop();
}

}  // namespace procbake