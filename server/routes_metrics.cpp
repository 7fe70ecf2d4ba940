#include <iterator>
#include <sstream>

#include "routes_impl.h"

namespace procbake {

void HttpService::Impl::metrics(const httplib::Request&, httplib::Response& res)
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
    m << "# HELP procbake_preview_cache_total Preview input decodes skipped (hit) or done (miss).\n"
      << "# TYPE procbake_preview_cache_total counter\n"
      << "procbake_preview_cache_total{result=\"hit\"} " << preview_cache.hits() << "\n"
      << "procbake_preview_cache_total{result=\"miss\"} " << preview_cache.misses() << "\n";
    m << "# HELP procbake_preview_cache Decoded preview inputs held now.\n# TYPE procbake_preview_cache gauge\n"
      << "procbake_preview_cache{of=\"bytes\"} " << preview_cache.bytes() << "\n"
      << "procbake_preview_cache{of=\"entries\"} " << preview_cache.entries() << "\n";
    m << "# HELP procbake_preview_value_cache_total Function values at preview rows looked up (hit) or "
         "evaluated (miss).\n"
      << "# TYPE procbake_preview_value_cache_total counter\n"
      << "procbake_preview_value_cache_total{result=\"hit\"} " << preview_values.hits() << "\n"
      << "procbake_preview_value_cache_total{result=\"miss\"} " << preview_values.misses() << "\n";
    m << "# HELP procbake_preview_value_cache Preview rows and function values held now.\n"
         "# TYPE procbake_preview_value_cache gauge\n"
      << "procbake_preview_value_cache{of=\"bytes\"} " << preview_values.bytes() << "\n"
      << "procbake_preview_value_cache{of=\"entries\"} " << preview_values.entries() << "\n";
    m << "# HELP procbake_preview_selection_cache_total Preview selections by colour looked up (hit) or "
         "computed (miss); a preview plans twice (its checks, then its bake), so a cold one counts a miss "
         "and a hit.\n"
      << "# TYPE procbake_preview_selection_cache_total counter\n"
      << "procbake_preview_selection_cache_total{result=\"hit\"} " << preview_selection.hits() << "\n"
      << "procbake_preview_selection_cache_total{result=\"miss\"} " << preview_selection.misses() << "\n";
    m << "# HELP procbake_preview_response_cache_total Previews answered from the response cache (hit) or baked "
         "(miss).\n"
      << "# TYPE procbake_preview_response_cache_total counter\n"
      << "procbake_preview_response_cache_total{result=\"hit\"} " << preview_responses.hits() << "\n"
      << "procbake_preview_response_cache_total{result=\"miss\"} " << preview_responses.misses() << "\n";
    m << "# HELP procbake_preview_response_cache Preview PNGs held now.\n"
         "# TYPE procbake_preview_response_cache gauge\n"
      << "procbake_preview_response_cache{of=\"bytes\"} " << preview_responses.bytes() << "\n"
      << "procbake_preview_response_cache{of=\"entries\"} " << preview_responses.entries() << "\n";
    m << "# HELP procbake_storage_low 1 while no job starts for lack of space on the data folder.\n"
      << "# TYPE procbake_storage_low gauge\n"
      << "procbake_storage_low " << (ctx.storage.low() ? 1 : 0) << "\n";
    m << "# HELP procbake_storage_free_bytes Free bytes on the data folder.\n"
      << "# TYPE procbake_storage_free_bytes gauge\n"
      << "procbake_storage_free_bytes " << ctx.storage.free_bytes() << "\n";
    m << "# HELP procbake_storage_faults_total Job writes that failed and put the job back in the queue.\n"
      << "# TYPE procbake_storage_faults_total counter\n"
      << "procbake_storage_faults_total " << ctx.storage.faults() << "\n";
    res.set_content(m.str(), "text/plain; version=0.0.4");
}

}  // namespace procbake
