#pragma once
/// Private to the routes*.cpp files: the state of the HTTP service and its handlers.
/// routes.cpp: the routing table, submit, preview, the job views, cancel and delete;
/// routes_artifacts.cpp: artifact listing and serving (no symlink followed), the tar archive;
/// routes_metrics.cpp: the Prometheus text. Handlers run on httplib's worker threads; the
/// shared state here is atomic or owned by thread-safe members (store, queue, guard, budget).
#include <httplib.h>

#include <algorithm>
#include <atomic>
#include <optional>
#include <string>

#include <nlohmann/json.hpp>
#include <spdlog/spdlog.h>

#include "decode_guard.h"
#include "engine/selection_memo.h"
#include "http_guard.h"
#include "preview_cache.h"
#include "problem.h"
#include "routes.h"

namespace procbake {

struct HttpService::Impl {
    ServiceContext ctx;
    httplib::Server svr;
    HeadWatchdog head_watchdog;
    RequestGuard guard;
    DecodeBudget decode_budget;
    PreviewCache preview_cache;  ///< decoded preview inputs, by their bytes' hash
    PreviewResponseCache preview_responses;  ///< preview PNGs, by the whole request
    ValueMemo preview_values;  ///< function values at preview rows (engine/value_memo.h)
    SelectionMemo preview_selection;  ///< selection by colour of preview textures (engine/selection_memo.h)
    int bound_port = 0;
    int listen_fd = -1;
    std::atomic<int> previews{0};
    std::atomic<uint64_t> requests_by_class[6] = {};
    std::atomic<uint64_t> rejected_overload{0};

    explicit Impl(ServiceContext c)
        : ctx(c),
          guard(c.cfg, c.tokens),
          decode_budget(c.cfg.max_decode_pixels),
          preview_cache(int64_t(c.cfg.preview_cache_mb) << 20, c.cfg.preview_cache_entries),
          preview_responses(int64_t(c.cfg.preview_response_cache_mb) << 20, c.cfg.preview_response_cache_entries),
          preview_values(int64_t(c.cfg.preview_value_cache_mb) << 20, c.cfg.preview_value_cache_entries),
          // Beside the decoded inputs it is keyed by: off with them, 1/8 of their bytes.
          preview_selection(int64_t(c.cfg.preview_cache_mb) << 17, std::min(c.cfg.preview_cache_entries, 16))
    {
    }

    using json = nlohmann::json;

    // routes.cpp: jobs.
    std::optional<JobRow> own_job(const std::string& id);
    static Problem not_found(const std::string& id);
    json job_view(const JobRow& r);
    void submit(const httplib::Request& req, httplib::Response& res, const httplib::ContentReader& reader);
    void preview(const httplib::Request&, httplib::Response& res, const httplib::ContentReader& reader);
    static void send_preview(httplib::Response& res, std::shared_ptr<const std::string> png);
    void get_job(const httplib::Request& req, httplib::Response& res);
    void list_jobs(const httplib::Request& req, httplib::Response& res);
    void cancel_job(const httplib::Request& req, httplib::Response& res);
    /// DELETE /v1/jobs/{id}: a finished job removed (204), an active one canceled.
    void delete_job(const httplib::Request& req, httplib::Response& res);
    /// 507 while storage is low or the tenant is over max-tenant-bytes.
    std::optional<Problem> storage_refusal(const std::string& tenant);
    /// A submit could not store its upload or row: its folder removed; 507 when `storage`.
    Problem store_failed(const std::string& id, const std::string& why, bool storage);

    // routes_artifacts.cpp.
    std::optional<Problem> finished_job(const JobRow& row);
    /// The caller's succeeded job `id`; otherwise the 404/409 is sent and nullopt returned.
    std::optional<JobRow> succeeded_own_job(const std::string& id, httplib::Response& res);
    void list_artifacts(const httplib::Request& req, httplib::Response& res);
    static bool is_safe_artifact_name(const std::string& name);
    void get_artifact(const httplib::Request& req, httplib::Response& res);
    static std::string tar_header(const std::string& name, uint64_t size);
    void get_archive(const httplib::Request& req, httplib::Response& res);

    // routes_metrics.cpp.
    void metrics(const httplib::Request&, httplib::Response& res);

    // routes.cpp: server options and the routing table.
    void setup();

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
};

}  // namespace procbake
