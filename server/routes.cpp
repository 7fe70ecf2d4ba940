#include <sys/socket.h>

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
#include "preview_png.h"
#include "job/job_spec.h"
#include "job/schema_validate.h"
#include "static_files.h"
#include "routes_impl.h"
#include "submission.h"

namespace procbake {

namespace fs = std::filesystem;
using json = nlohmann::json;

namespace {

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

std::optional<JobRow> HttpService::Impl::own_job(const std::string& id)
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

Problem HttpService::Impl::not_found(const std::string& id)
{
    return problem(404, "not-found", "Not found", "id", "job " + quote_for_message(id) + ": not found");
}

json HttpService::Impl::job_view(const JobRow& r)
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

void HttpService::Impl::submit(const httplib::Request& req, httplib::Response& res,
                               const httplib::ContentReader& reader)
{
    // Refused before the body is read: a full disk or a full quota costs no upload.
    if (!t_ctx.deferred)
        if (auto p = storage_refusal(t_ctx.tenant)) {
            p->close = !guard.drain_body(reader);
            return send_problem(res, *p);
        }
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
                                 "Idempotency-Key " + quote_for_message(key) + ": already used for job " + prior->id +
                                     " with another body; use a new key"));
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
        Problem p =
            problem(429, "too-many-jobs", "Too many jobs", "tenant",
                    "tenant " + quote_for_message(t_ctx.tenant) + ": " + std::to_string(ctx.cfg.max_jobs_per_tenant) +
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
        if (Status st = write_file_atomic(input_dir, name, bytes); !st)
            return send_problem(res, store_failed(row.id, st.error().message, true));
    if (Status st = ctx.store.insert(row); !st)
        return send_problem(
            res, store_failed(row.id, st.error().message, st.error().message.find("full") != std::string::npos));
    ctx.queue.push(row.id);
    spdlog::info("job {} state queued tenant {}", row.id, row.tenant);
    res.set_header("Location", "/v1/jobs/" + row.id);
    send_json(res, 202, {{"id", row.id}, {"state", "queued"}, {"location", "/v1/jobs/" + row.id}});
}

void HttpService::Impl::preview(const httplib::Request& req, httplib::Response& res,
                                const httplib::ContentReader& reader)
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
    sub.tenant = t_ctx.tenant;
    bool png16 = false;
    if (auto p = parse_preview_query(req.get_param_value("region"), req.get_param_value("depth"),
                                     ctx.cfg.preview_max_side, sub.preview_region, png16)) {
        p->close = !guard.drain_body(reader);
        return send_problem(res, *p);
    }
    if (auto p = guard.read_body(reader, body))
        return send_problem(res, *p);
    PreviewCache* cache = preview_cache.max_bytes() > 0 ? &preview_cache : nullptr;
    // Off with preview-cache-mb 0, like the other preview caches (no look-up, no count).
    SelectionMemo* selection = preview_selection.max_bytes() > 0 ? &preview_selection : nullptr;
    if (auto p =
            parse_submission(std::move(body), t_ctx.content_type, true, ctx.cfg, decode_budget, sub, cache, selection))
        return send_problem(res, *p);
    // An identical request (after every check above) is answered with the bytes it got.
    std::string answer_key;
    if (preview_responses.max_bytes() > 0) {
        const auto& r = sub.preview_region;
        const std::string region = r ? std::to_string(r->x0) + "," + std::to_string(r->y0) + "," +
                                           std::to_string(r->x1) + "," + std::to_string(r->y1)
                                     : "";
        answer_key = PreviewResponseCache::key(sub.tenant, sub.doc.dump(), sub.images_sha, region, png16);
        if (auto hit = preview_responses.find(answer_key))
            return send_preview(res, hit);
    }
    Job job = sub.job;
    job.outputs = OutputSet{};  // refined only
    BakeInputs in{&*sub.texture, sub.heightfield ? &*sub.heightfield : nullptr, sub.labels ? &*sub.labels : nullptr,
                  selection, &sub.tenant};  // the same plan with or without (engine/selection_memo.h)
    BakeOptions bo;
    bo.threads = 1;
    bo.measure_lut_error = false;
    bo.region = sub.preview_region;  // each pixel equals the same pixel of the full bake
    if (preview_values.max_bytes() > 0) {
        bo.value_memo = &preview_values;  // bit-identical with or without (engine/value_memo.h)
        bo.value_memo_scope = sub.tenant;
    }
    auto deadline = Clock::now() + std::chrono::seconds(ctx.cfg.preview_timeout_s);
    bo.progress = [deadline](double) { return Clock::now() < deadline; };
    auto baked = bake(job, in, bo);
    if (!baked) {
        if (baked.error().kind == ErrorKind::canceled)
            return send_problem(res, problem(503, "timeout", "Preview timeout", "output",
                                             "preview: not baked within " + std::to_string(ctx.cfg.preview_timeout_s) +
                                                 " s (preview-timeout); make the output smaller"));
        return send_problem(res, from_error(baked.error()));
    }
    // Encoded in memory by our own writer (preview_png.h): a preview is no artifact, so its
    // bytes may differ from refined.png's (the pixels do not).
    PreviewPngOptions po;
    po.sixteen_bit = png16;
    auto png = encode_preview_png(baked->refined, ColorSpace::srgb, po);
    if (!png || png->empty())
        return send_problem(res, problem(500, "internal", "Internal error", "", "cannot encode the preview"));
    auto answer = std::make_shared<const std::string>(std::move(*png));  // sent from here (send_preview)
    if (!answer_key.empty())
        preview_responses.insert(answer_key, answer);
    send_preview(res, answer);
}

void HttpService::Impl::send_preview(httplib::Response& res, std::shared_ptr<const std::string> png)
{
    res.status = 200;
    res.set_header("Cache-Control", "no-store");
    // Sent from the answer itself (shared with the response cache), not copied into the
    // body: a 512² preview's copy and its fresh pages cost ~0.5 ms of CPU.
    const size_t n = png->size();
    res.set_content_provider(n, "image/png",
                             [png = std::move(png)](size_t offset, size_t length, httplib::DataSink& sink) {
                                 return sink.write(png->data() + offset, length);
                             });
}

void HttpService::Impl::get_job(const httplib::Request& req, httplib::Response& res)
{
    std::string id = req.matches[1];
    auto row = own_job(id);
    if (!row)
        return send_problem(res, not_found(id));
    send_json(res, 200, job_view(*row));
}

void HttpService::Impl::list_jobs(const httplib::Request& req, httplib::Response& res)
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
            return send_problem(res, problem(400, "bad-request", "Bad request", "limit",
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

std::optional<Problem> HttpService::Impl::storage_refusal(const std::string& tenant)
{
    std::string retry = std::to_string(ctx.cfg.retry_after_s);
    if (!ctx.storage.ok()) {
        Problem p =
            problem(507, "insufficient-storage", "Insufficient storage", "storage",
                    "storage: " + std::to_string(ctx.storage.free_bytes()) +
                        " bytes free on the data folder (min-free-bytes " + std::to_string(ctx.storage.floor()) +
                        "); no job is accepted until space returns; retry after " + retry + " s");
        p.headers.push_back({"Retry-After", retry});
        return p;
    }
    if (ctx.cfg.max_tenant_bytes > 0) {
        int64_t used = ctx.store.tenant_bytes(tenant);
        if (used >= ctx.cfg.max_tenant_bytes)
            return problem(507, "over-quota", "Over quota", "tenant",
                           "tenant " + quote_for_message(tenant) + ": " + std::to_string(used) +
                               " artifact bytes stored (max-tenant-bytes " + std::to_string(ctx.cfg.max_tenant_bytes) +
                               "); delete finished jobs (DELETE /v1/jobs/ID) to submit more");
    }
    return std::nullopt;
}

Problem HttpService::Impl::store_failed(const std::string& id, const std::string& why, bool storage)
{
    spdlog::error("job {}: {}", id, why);
    std::error_code ec;
    fs::remove_all(ctx.queue.job_dir(id), ec);  // nothing half-stored stays behind
    if (!storage)
        return problem(500, "internal", "Internal error", "", "cannot store the job");
    ctx.storage.fault(0);
    std::string retry = std::to_string(ctx.cfg.retry_after_s);
    Problem p = problem(507, "insufficient-storage", "Insufficient storage", "storage",
                        "storage: the upload could not be stored on the data folder; retry after " + retry + " s");
    p.headers.push_back({"Retry-After", retry});
    return p;
}

void HttpService::Impl::delete_job(const httplib::Request& req, httplib::Response& res)
{
    std::string id = req.matches[1];
    auto row = own_job(id);
    if (!row)
        return send_problem(res, not_found(id));
    std::string keep = req.get_param_value("keep");
    if (req.has_param("keep") && keep != "true" && keep != "false")
        return send_problem(res, problem(400, "bad-request", "Bad request", "keep",
                                         "keep " + quote_for_message(keep) + ": must be true or false"));
    // An active job is canceled (and kept, so its state can be read); ?keep=true never removes.
    if (row->state == "queued" || row->state == "running" || keep == "true")
        return cancel_job(req, res);
    if (!ctx.queue.remove_finished(id)) {
        auto now = ctx.store.get(id);
        if (!now)
            return send_problem(res, not_found(id));
        return send_problem(
            res, problem(409, "conflict", "Conflict", "state",
                         "job " + id + " state " + quote_for_message(now->state) + ": changed while deleting; retry"));
    }
    res.status = 204;
}

void HttpService::Impl::cancel_job(const httplib::Request& req, httplib::Response& res)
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
                                  ": only queued or running jobs can be canceled (DELETE without ?keep=true "
                                  "removes a finished job)"));
}

void HttpService::Impl::setup()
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
        // Range is ignored (RFC 9110 allows it): httplib 0.11.4 answered a range with 200
        // and, for one past the end, a Content-Length of 2^64 - n. The whole file is sent.
        const_cast<httplib::Request&>(req).ranges.clear();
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
                     bytes, ms, t_ctx.tenant.empty() ? "-" : t_ctx.tenant, t_ctx.job_id.empty() ? "-" : t_ctx.job_id);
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

    svr.Get("/healthz", [this](const httplib::Request&, httplib::Response& res) {
        // The version is the engine's, as report.json names it (batch manifests record it).
        // storage "low": no job starts and submits get 507 until space returns (issue 15, D4).
        bool ok = ctx.storage.ok();
        res.set_content(dump_json({{"status", "ok"},
                                   {"version", PROCBAKE_VERSION},
                                   {"storage", ok ? "ok" : "low"},
                                   {"free_bytes", ctx.storage.free_bytes()}}) +
                            "\n",
                        "application/json");
    });
    svr.Get("/metrics", guarded(&Impl::metrics));
    // The tuning page (clients/web, docs/clients.md): embedded files, no token; the page
    // sends the token on its /v1 calls.
    svr.Get(R"(/|/[A-Za-z0-9_.-]+|/sample/[A-Za-z0-9_.-]+)", [](const httplib::Request& req, httplib::Response& res) {
        if (!serve_static(req.path, res))
            send_problem(
                res, problem(404, "not-found", "Not found", "path",
                             "GET path " + quote_for_message(req.path) + ": no such page or route; see docs/api.md"));
    });
    svr.Get("/v1/schema", [](const httplib::Request&, httplib::Response& res) {
        res.set_content(job_schema_text(), "application/schema+json");
    });
    svr.Post("/v1/jobs", guarded_reader(&Impl::submit));
    svr.Post("/v1/preview", guarded_reader(&Impl::preview));
    svr.Get("/v1/jobs", guarded(&Impl::list_jobs));
    svr.Get(R"(/v1/jobs/([^/]+))", guarded(&Impl::get_job));
    svr.Delete(R"(/v1/jobs/([^/]+))", guarded(&Impl::delete_job));
    svr.Get(R"(/v1/jobs/([^/]+)/artifacts)", guarded(&Impl::list_artifacts));
    svr.Get(R"(/v1/jobs/([^/]+)/artifacts/(.*))", guarded(&Impl::get_artifact));
    svr.Get(R"(/v1/jobs/([^/]+)/archive)", guarded(&Impl::get_archive));
}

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
