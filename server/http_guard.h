#pragma once
/// The request guard of procbaked: what stands between cpp-httplib 0.11.4 and the handlers
/// (SPEC §9). The gate checks a request's head before httplib reads a body (header limits,
/// Content-Length/Transfer-Encoding rules, the upload cap, the token); read_body() streams a
/// body under the byte cap and the deadlines; the head watchdog closes connections that
/// trickle their request head; shutdown_connection() closes one whose answer left bytes of
/// the body unread. Threads: the gate and the body readers run on the request's HTTP thread;
/// the watchdog has its own.
#include <atomic>
#include <chrono>
#include <functional>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <thread>

#include <httplib.h>
#include <nlohmann/json.hpp>

#include "auth.h"
#include "config.h"
#include "problem.h"

namespace procbake {

using Clock = std::chrono::steady_clock;

/// Per-request context: set by the gate, read by handlers and the logger. httplib runs a
/// request's gate, handler and logger on one thread.
struct RequestContext {
    Clock::time_point start = Clock::now();
    std::string tenant;
    std::string job_id;
    std::string content_type;  ///< the original Content-Type of a streamed upload
    std::optional<Problem> deferred;  ///< an auth failure answered after the body is read
    bool close = false;  ///< shut the connection down once the answer is sent
    std::shared_ptr<void> upload_slot;  ///< held by an upload from its gate until its body is read
    int64_t body_bytes = 0;  ///< bytes of the body read_body() received
};

/// After a request with a body this large the freed heap is handed back (malloc_trim).
constexpr int64_t kTrimAfterBytes = int64_t(1) << 20;
/// Hands freed heap pages of every malloc arena back to the system (glibc malloc_trim):
/// a large upload's buffers and JSON tree would otherwise stay resident in the arena of
/// the HTTP thread that parsed it. Costs a walk over the arenas: call it after large
/// requests only.
void return_free_memory();
extern thread_local RequestContext t_ctx;

/// Writes `p` as application/problem+json (and marks the connection for closing if p.close).
void send_problem(httplib::Response& res, const Problem& p);
void send_json(httplib::Response& res, int status, const nlohmann::json& j);

/// POST /v1/jobs and POST /v1/preview: the routes whose handlers read the raw body.
bool is_upload_route(const httplib::Request& req);

/// Slow uploads may hold at most upload_slots() HTTP threads: reserved-http-threads of the
/// pool stay free for /healthz, /metrics and the GET routes, whatever slow bodies do. An
/// upload whose body is still arriving kStallAfter after its head is "stalled". While
/// upload_slots() uploads are stalled a new upload is answered 503 + Retry-After before its
/// body is read, and shed_stalled() (run by the head watchdog) shuts down the youngest
/// stalled uploads past that number. Fast uploads never stall, so a burst of them is
/// admitted as before (httplib queues the connections).
class RequestGuard {
public:
    RequestGuard(const ServerConfig& cfg, TokenStore& tokens) : m_cfg(cfg), m_tokens(tokens) {}
    /// Checks a request head; resets t_ctx first. A problem: answer it, do not route.
    std::optional<Problem> gate(const httplib::Request& req);
    /// Reads a streamed body under max-upload-bytes and the body deadline (see body_late()).
    std::optional<Problem> read_body(const httplib::ContentReader& reader, std::string& body);
    /// Reads and drops up to 1 MiB of a body that will be refused, so the client sees the
    /// answer rather than a reset. False: some of it is left unread.
    bool drain_body(const httplib::ContentReader& reader);
    /// max(1, http-threads − reserved-http-threads).
    int upload_slots() const;
    /// Shuts down the youngest stalled uploads beyond upload_slots() (watchdog thread).
    void shed_stalled(int local_port);
    static constexpr std::chrono::milliseconds kStallAfter{250};
    uint64_t refused_busy() const { return m_refused_busy.load(); }
    uint64_t refused_slow() const { return m_refused_slow.load(); }

private:
    std::optional<Problem> authenticate(const httplib::Request& req);
    std::optional<Problem> check_head(const httplib::Request& req, int64_t& cl, bool& has_te);
    std::optional<Problem> take_upload_slot(const httplib::Request& req);
    struct Upload {
        Clock::time_point start;
        std::string addr;
        int port = 0;
        bool shed = false;
    };
    /// The body deadline: `seen` bytes must have arrived within
    /// min(max-request-seconds, body-grace-seconds + seen / min-body-rate) of the head, so
    /// a trickled body is cut off after a few seconds while a large body that keeps the
    /// rate may take up to max-request-seconds.
    bool body_late(int64_t seen) const;
    const ServerConfig& m_cfg;
    TokenStore& m_tokens;
    std::mutex m_uploads_mutex;
    std::map<uint64_t, Upload> m_uploads;  ///< bodies being received, by admission number
    uint64_t m_next_upload = 0;
    std::atomic<uint64_t> m_refused_busy{0};
    std::atomic<uint64_t> m_refused_slow{0};
};

/// Shuts down the accepted socket of the connection from peer_addr:peer_port to local_port.
/// cpp-httplib 0.11.4 keeps a connection open after any answer, so bytes left of a refused
/// body would be parsed as the next request (request smuggling behind a proxy).
void shutdown_connection(const std::string& peer_addr, int peer_port, int local_port);

/// cpp-httplib 0.11.4 bounds each read of a request head (read timeout) but not the whole
/// head, so a client trickling one header line every few seconds holds an HTTP thread for
/// ever, and enough of them starve every other client. The watchdog gives each connection
/// `deadline_s` to deliver a complete request head (from when it is first seen, or since
/// its previous request finished) and shuts down the ones that do not.
class HeadWatchdog {
public:
    void start(int local_port, double deadline_s);
    ~HeadWatchdog();
    /// Called after every scan (about every 250 ms), on the watchdog's thread.
    std::function<void()> after_scan;
    /// The head of a request on this connection has been read (pre-routing handler).
    void request_started(const std::string& addr, int port);
    /// The answer has been written; the next head's clock starts now (logger).
    void request_finished(const std::string& addr, int port);
    uint64_t closed() const { return m_closed.load(); }

private:
    struct Conn {
        Clock::time_point since = Clock::now();
        bool in_request = false;
        bool seen = false;
    };
    void run();
    void scan();

    int m_port = 0;
    double m_deadline = 10;
    std::atomic<bool> m_stop{false};
    std::atomic<uint64_t> m_closed{0};
    std::mutex m_mutex;
    std::map<std::string, Conn> m_conns;
    std::thread m_thread;
};

}  // namespace procbake
