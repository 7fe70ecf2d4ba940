#include "http_guard.h"

#include <dirent.h>
#include <malloc.h>
#include <arpa/inet.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <sys/stat.h>

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstdlib>
#include <functional>

#include <spdlog/spdlog.h>

#include "job/schema_validate.h"

namespace procbake {

using json = nlohmann::json;

thread_local RequestContext t_ctx;

namespace {

// Bodies up to this size are read before an auth failure is answered, so that the client
// sees the 401 instead of a connection reset (closing with unread data sends RST).
constexpr int64_t kDrainBeforeReject = int64_t(1) << 20;

// The one socket lookup: httplib gives handlers no socket, so connections are found by
// their accepted sockets in /proc/self/fd. Calls `f(fd, peer host, peer port)` for every
// connected socket whose local port is `local_port`; `f` returns false to stop the scan.
void for_each_connection(int local_port, const std::function<bool(int, const std::string&, int)>& f)
{
    DIR* dir = opendir("/proc/self/fd");
    if (!dir)
        return;
    while (dirent* e = readdir(dir)) {
        int fd = std::atoi(e->d_name);
        struct stat st;
        if (fd <= 2 || fstat(fd, &st) != 0 || !S_ISSOCK(st.st_mode))
            continue;
        sockaddr_storage peer{}, local{};
        socklen_t pl = sizeof peer, ll = sizeof local;
        if (getsockname(fd, reinterpret_cast<sockaddr*>(&local), &ll) != 0 ||
            getpeername(fd, reinterpret_cast<sockaddr*>(&peer), &pl) != 0)
            continue;  // the listening socket has no peer
        auto port_of = [](const sockaddr_storage& a) {
            return a.ss_family == AF_INET ? ntohs(reinterpret_cast<const sockaddr_in&>(a).sin_port)
                                          : ntohs(reinterpret_cast<const sockaddr_in6&>(a).sin6_port);
        };
        if (port_of(local) != local_port)
            continue;
        char host[INET6_ADDRSTRLEN] = {};
        if (peer.ss_family == AF_INET)
            inet_ntop(AF_INET, &reinterpret_cast<sockaddr_in&>(peer).sin_addr, host, sizeof host);
        else
            inet_ntop(AF_INET6, &reinterpret_cast<sockaddr_in6&>(peer).sin6_addr, host, sizeof host);
        if (!f(fd, host, port_of(peer)))
            break;
    }
    closedir(dir);
}

std::string conn_key(const std::string& addr, int port)
{
    return addr + "|" + std::to_string(port);
}

}  // namespace

void send_problem(httplib::Response& res, const Problem& p)
{
    if (p.close)
        t_ctx.close = true;
    json j = {{"type", "urn:procbake:problem:" + p.slug},
              {"title", p.title},
              {"status", p.status},
              {"detail", p.detail},
              {"field", p.field}};
    res.status = p.status;
    for (const auto& [k, v] : p.headers)
        res.set_header(k, v);
    if (p.close)
        res.set_header("Connection", "close");
    res.set_content(dump_json(j) + "\n", "application/problem+json");
}

void send_json(httplib::Response& res, int status, const json& j)
{
    res.status = status;
    res.set_content(dump_json(j, 2) + "\n", "application/json");
}

void return_free_memory()
{
    malloc_trim(0);
}

bool is_upload_route(const httplib::Request& req)
{
    return req.method == "POST" && (req.path == "/v1/jobs" || req.path == "/v1/preview");
}

std::optional<Problem> RequestGuard::authenticate(const httplib::Request& req)
{
    if (m_cfg.insecure_no_auth) {
        t_ctx.tenant = "local";
        return std::nullopt;
    }
    std::string auth = req.get_header_value("Authorization");
    auto tenant = m_tokens.tenant_of_header(auth);
    if (tenant) {
        t_ctx.tenant = *tenant;
        return std::nullopt;
    }
    Problem p = problem(401, "unauthorized", "Unauthorized", "Authorization",
                        auth.empty() ? "Authorization: missing; send `Authorization: Bearer TOKEN`"
                                     : "Authorization: the token is not valid; send `Authorization: Bearer TOKEN`");
    p.headers.push_back({"WWW-Authenticate", "Bearer realm=\"procbake\""});
    return p;
}

// Header limits, the Content-Length / Transfer-Encoding rules, the upload cap.
std::optional<Problem> RequestGuard::check_head(const httplib::Request& req, int64_t& cl, bool& has_te)
{
    int64_t header_bytes = 0;
    for (const auto& [k, v] : req.headers)
        header_bytes += int64_t(k.size() + v.size());
    if (int(req.headers.size()) > m_cfg.max_header_count || header_bytes > m_cfg.max_header_bytes) {
        Problem p =
            problem(431, "headers-too-large", "Request header fields too large", "headers",
                    "headers: " + std::to_string(req.headers.size()) + " fields, " + std::to_string(header_bytes) +
                        " bytes; at most " + std::to_string(m_cfg.max_header_count) + " fields and " +
                        std::to_string(m_cfg.max_header_bytes) + " bytes");
        p.close = true;
        return p;
    }
    has_te = req.has_header("Transfer-Encoding");
    bool has_cl = req.has_header("Content-Length");
    cl = 0;
    if (has_cl) {
        std::string v = req.get_header_value("Content-Length");
        char* end = nullptr;
        errno = 0;
        long long x = std::strtoll(v.c_str(), &end, 10);
        if (v.empty() || *end || errno || x < 0 || req.get_header_value_count("Content-Length") != 1) {
            Problem p = problem(400, "bad-request", "Bad request", "Content-Length",
                                "Content-Length " + quote_for_message(v) + ": must be one non-negative integer");
            p.close = true;
            return p;
        }
        cl = x;
    }
    if (has_te && has_cl) {
        Problem p = problem(400, "bad-request", "Bad request", "Transfer-Encoding",
                            "Transfer-Encoding and Content-Length: send only one of them");
        p.close = true;
        return p;
    }
    bool method_has_body = req.method == "POST" || req.method == "PUT" || req.method == "PATCH";
    if (has_te) {
        std::string te = ascii_lower(req.get_header_value("Transfer-Encoding"));
        if (te != "chunked") {
            Problem p = problem(501, "not-implemented", "Not implemented", "Transfer-Encoding",
                                "Transfer-Encoding " + quote_for_message(te) + ": only chunked is supported");
            p.close = true;
            return p;
        }
        if (!is_upload_route(req)) {
            Problem p = problem(411, "length-required", "Length required", "Content-Length",
                                "Transfer-Encoding chunked: allowed only for POST /v1/jobs and /v1/preview; "
                                "send a Content-Length");
            p.close = true;
            return p;
        }
    } else if (method_has_body && !has_cl) {
        Problem p = problem(411, "length-required", "Length required", "Content-Length",
                            "Content-Length: missing; a " + req.method +
                                " body needs a Content-Length (or Transfer-Encoding: chunked for uploads)");
        p.close = true;
        return p;
    }
    if (cl > m_cfg.max_upload_bytes) {
        Problem p = problem(413, "too-large", "Payload too large", "Content-Length",
                            "Content-Length " + std::to_string(cl) + ": must be at most " +
                                std::to_string(m_cfg.max_upload_bytes) + " bytes (max-upload-bytes)");
        p.close = true;
        return p;
    }
    if (!method_has_body && req.method != "DELETE" && cl > 0) {
        Problem p = problem(400, "bad-request", "Bad request", "Content-Length",
                            "Content-Length " + std::to_string(cl) + ": a " + req.method + " has no body");
        p.close = true;
        return p;
    }
    if (req.has_header("Content-Encoding") && method_has_body) {
        Problem p = problem(415, "unsupported-media-type", "Unsupported media type", "Content-Encoding",
                            "Content-Encoding " + quote_for_message(req.get_header_value("Content-Encoding")) +
                                ": not supported; send the body uncompressed");
        p.close = true;
        return p;
    }
    return std::nullopt;
}

std::optional<Problem> RequestGuard::gate(const httplib::Request& req)
{
    t_ctx = RequestContext{};
    int64_t cl = 0;
    bool has_te = false;
    if (auto p = check_head(req, cl, has_te))
        return p;
    bool method_has_body = req.method == "POST" || req.method == "PUT" || req.method == "PATCH";
    if (is_upload_route(req)) {
        // Our handler reads the raw body; httplib must not start its multipart parser.
        t_ctx.content_type = req.get_header_value("Content-Type");
        auto& headers = const_cast<httplib::Request&>(req).headers;
        for (auto& [k, v] : headers)
            if (ascii_lower(k) == "content-type")
                v = "application/octet-stream";
    }
    if (req.path == "/v1" || req.path.rfind("/v1/", 0) == 0) {
        auto auth = authenticate(req);
        if (auth) {
            if (is_upload_route(req) && !has_te && cl <= kDrainBeforeReject) {
                t_ctx.deferred = auth;
                return take_upload_slot(req);
            }
            // The body is left unread: a chunked one (any size) or a large one.
            auth->close = method_has_body && (cl > 0 || has_te);
            return auth;
        }
    }
    if (is_upload_route(req))
        return take_upload_slot(req);
    return std::nullopt;
}

int RequestGuard::upload_slots() const
{
    return std::max(1, m_cfg.http_threads - m_cfg.reserved_http_threads);
}

std::optional<Problem> RequestGuard::take_upload_slot(const httplib::Request& req)
{
    const int slots = upload_slots();
    const auto now = Clock::now();
    std::lock_guard lock(m_uploads_mutex);
    int stalled = 0;
    int active = 0;
    for (const auto& [id, u] : m_uploads) {
        stalled += !u.shed && now - u.start > kStallAfter;
        active += !u.shed;
    }
    // One HTTP thread is never an upload's, stalled or not.
    if (stalled >= slots || active >= std::max(1, m_cfg.http_threads - 1)) {
        m_refused_busy++;
        Problem p = problem(503, "busy", "Busy", "upload",
                            "upload: " + std::to_string(stalled) +
                                " slow uploads hold http-threads minus reserved-http-threads; retry after 1 s");
        p.headers.push_back({"Retry-After", "1"});
        p.close = true;  // the body is left unread
        return p;
    }
    const uint64_t id = m_next_upload++;
    m_uploads[id] = Upload{now, req.remote_addr, req.remote_port, false};
    // Released once read_body() returns, or when t_ctx is reset (logger, next gate).
    t_ctx.upload_slot = std::shared_ptr<void>(static_cast<void*>(this), [this, id](void*) {
        std::lock_guard l(m_uploads_mutex);
        m_uploads.erase(id);
    });
    return std::nullopt;
}

void RequestGuard::shed_stalled(int local_port)
{
    std::vector<std::pair<std::string, int>> victims;
    {
        const auto now = Clock::now();
        std::lock_guard lock(m_uploads_mutex);
        std::vector<Upload*> stalled;
        for (auto& [id, u] : m_uploads)  // in admission order: the youngest come last
            if (!u.shed && now - u.start > kStallAfter)
                stalled.push_back(&u);
        for (size_t i = size_t(upload_slots()); i < stalled.size(); ++i) {
            stalled[i]->shed = true;
            victims.emplace_back(stalled[i]->addr, stalled[i]->port);
        }
    }
    for (const auto& [addr, port] : victims) {
        m_refused_busy++;
        spdlog::warn("upload from {}:{} shut down: {} slow uploads already hold the upload threads", addr, port,
                     upload_slots());
        shutdown_connection(addr, port, local_port);
    }
}

bool RequestGuard::body_late(int64_t seen) const
{
    double elapsed = std::chrono::duration<double>(Clock::now() - t_ctx.start).count();
    double allowed = double(m_cfg.body_grace_s) + double(seen) / double(std::max<int64_t>(1, m_cfg.min_body_rate));
    return elapsed > std::min(allowed, double(m_cfg.max_request_s));
}

// Reads a streamed body under the byte cap and the body deadline. Past the cap
// it keeps reading (and dropping) up to a second cap's worth, so that a client that
// sends a little too much still gets its 413 rather than a reset.
std::optional<Problem> RequestGuard::read_body(const httplib::ContentReader& reader, std::string& body)
{
    const int64_t cap = m_cfg.max_upload_bytes;
    int64_t seen = 0;
    bool late = false;
    bool ok = reader([&](const char* data, size_t n) {
        seen += int64_t(n);
        if (body_late(seen)) {
            late = true;
            return false;
        }
        if (seen <= cap) {
            body.append(data, n);
            return true;
        }
        body.clear();
        return seen <= 2 * cap;
    });
    t_ctx.body_bytes = seen;
    t_ctx.upload_slot.reset();
    if (late) {
        m_refused_slow++;
        double elapsed = std::chrono::duration<double>(Clock::now() - t_ctx.start).count();
        Problem p =
            problem(408, "request-timeout", "Request timeout", "body",
                    "body: " + std::to_string(seen) + " bytes in " + format_number(std::round(elapsed * 10) / 10) +
                        " s; after body-grace-seconds " + std::to_string(m_cfg.body_grace_s) +
                        " a body must arrive at min-body-rate " + std::to_string(m_cfg.min_body_rate) +
                        " bytes/s, and within max-request-seconds " + std::to_string(m_cfg.max_request_s));
        p.close = true;
        return p;
    }
    if (seen > cap) {
        Problem p = problem(413, "too-large", "Payload too large", "body",
                            "body: more than " + std::to_string(cap) + " bytes; must be at most " +
                                std::to_string(cap) + " bytes (max-upload-bytes)");
        p.close = true;
        return p;
    }
    if (!ok) {
        Problem p = problem(400, "bad-request", "Bad request", "body", "body: could not be read completely");
        p.close = true;
        return p;
    }
    return std::nullopt;
}

// Parses and checks a submission; nothing is written. `preview` applies the preview's
// output limit instead of the job limits.
bool RequestGuard::drain_body(const httplib::ContentReader& reader)
{
    int64_t seen = 0;
    bool all = reader([&](const char*, size_t n) {
        seen += int64_t(n);
        return seen <= kDrainBeforeReject && !body_late(seen);
    });
    t_ctx.upload_slot.reset();
    return all;
}


void shutdown_connection(const std::string& peer_addr, int peer_port, int local_port)
{
    for_each_connection(local_port, [&](int fd, const std::string& host, int port) {
        if (port != peer_port || host != peer_addr)
            return true;
        ::shutdown(fd, SHUT_RDWR);
        return false;
    });
}

void HeadWatchdog::start(int local_port, double deadline_s)
{
    m_port = local_port;
    m_deadline = deadline_s;
    m_thread = std::thread([this] { run(); });
}

HeadWatchdog::~HeadWatchdog()
{
    m_stop = true;
    if (m_thread.joinable())
        m_thread.join();
}

void HeadWatchdog::request_started(const std::string& addr, int port)
{
    std::lock_guard lock(m_mutex);
    auto& c = m_conns[conn_key(addr, port)];
    c.in_request = true;
    c.seen = true;
}

void HeadWatchdog::request_finished(const std::string& addr, int port)
{
    std::lock_guard lock(m_mutex);
    auto& c = m_conns[conn_key(addr, port)];
    c.in_request = false;
    c.since = Clock::now();
}

void HeadWatchdog::run()
{
    while (!m_stop) {
        std::this_thread::sleep_for(std::chrono::milliseconds(250));
        scan();
        if (after_scan)
            after_scan();
    }
}

void HeadWatchdog::scan()
{
    const auto now = Clock::now();
    std::lock_guard lock(m_mutex);
    for (auto& [k, c] : m_conns)
        c.seen = false;
    for_each_connection(m_port, [&](int fd, const std::string& host, int port) {
        auto [it, fresh] = m_conns.try_emplace(conn_key(host, port));
        Conn& c = it->second;
        c.seen = true;
        if (fresh)
            c.since = now;
        double waited = std::chrono::duration<double>(now - c.since).count();
        if (!c.in_request && waited > m_deadline) {
            ::shutdown(fd, SHUT_RDWR);
            ++m_closed;
            spdlog::warn("connection from {} closed: no complete request head within {} s", host, m_deadline);
            c.since = now;  // httplib closes it shortly; do not count it twice
        }
        return true;
    });
    for (auto it = m_conns.begin(); it != m_conns.end();)
        it = it->second.seen ? std::next(it) : m_conns.erase(it);
}

}  // namespace procbake
