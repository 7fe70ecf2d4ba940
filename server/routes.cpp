#include "routes.h"

#include <dirent.h>
#include <arpa/inet.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <sys/stat.h>
#include <httplib.h>

#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <ctime>
#include <filesystem>
#include <fstream>
#include <map>
#include <mutex>
#include <optional>
#include <thread>
#include <random>
#include <sstream>

#include <nlohmann/json.hpp>
#include <spdlog/spdlog.h>

#include "job/durable_file.h"
#include "job/report.h"
#include "engine/image_io.h"
#include "engine/plan.h"
#include "engine/refine.h"
#include "job/job_spec.h"
#include "job/schema_validate.h"
#include "static_files.h"

namespace procbake {

namespace fs = std::filesystem;
using json = nlohmann::json;
using Clock = std::chrono::steady_clock;

namespace {

// Image parts a job may carry, named after the job keys that refer to them.
constexpr const char* kImageParts[] = {"texture", "heightfield", "labels"};
// Bodies up to this size are read before an auth failure is answered, so that the client
// sees the 401 instead of a connection reset (closing with unread data sends RST).
constexpr int64_t kDrainBeforeReject = int64_t(1) << 20;
// A preview's LUT stage reports no progress, so the preview timeout cannot stop it: its
// cost (≈ lut.size² · octaves · materials) is bounded up front instead (docs/api.md).
constexpr int kPreviewMaxLutSize = 512;
constexpr double kPreviewMaxOctaves = 8;
constexpr int kPreviewMaxMaterials = 16;

// Every JSON answer is written with this: invalid UTF-8 is replaced, never thrown.
std::string dump_json(const nlohmann::json& j, int indent = -1)
{
    return j.dump(indent, ' ', false, nlohmann::json::error_handler_t::replace);
}

// ---------------------------------------------------------------------------------------
// Problems (RFC 9457): every error the API returns.

struct Problem {
    int status = 500;
    std::string slug;    ///< last part of `type`
    std::string title;
    std::string detail;  ///< names the field, the value and what is allowed
    std::string field;
    std::vector<std::pair<std::string, std::string>> headers;
    bool close = false;  ///< the connection cannot be reused (unread body)
};

Problem problem(int status, std::string slug, std::string title, std::string field, std::string detail)
{
    return Problem{status, std::move(slug), std::move(title), std::move(detail), std::move(field), {}, false};
}

// ---------------------------------------------------------------------------------------
// Per-request context: set by the pre-routing gate, read by handlers and the logger.
// httplib runs a request's gate, handler and logger on one thread.

struct RequestContext {
    Clock::time_point start = Clock::now();
    std::string tenant;
    std::string job_id;
    std::string content_type;         ///< the original Content-Type of a streamed upload
    std::optional<Problem> deferred;  ///< an auth failure answered after the body is read
    bool close = false;               ///< shut the connection down once the answer is sent
};
thread_local RequestContext t_ctx;

Problem from_error(const Error& e)
{
    switch (e.kind) {
    case ErrorKind::too_large: return problem(413, "too-large", "Over a limit", e.field, e.message);
    case ErrorKind::invalid_input: return problem(422, "invalid-input", "Invalid input", e.field, e.message);
    case ErrorKind::io: return problem(422, "invalid-input", "Invalid input", e.field, e.message);
    case ErrorKind::canceled: return problem(503, "canceled", "Canceled", e.field, e.message);
    default: return problem(500, "internal", "Internal error", e.field, "internal error; see the server log");
    }
}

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


std::string lower(std::string s)
{
    for (auto& c : s)
        c = char(std::tolower(static_cast<unsigned char>(c)));
    return s;
}

std::string iso_time(double unix_s)
{
    if (unix_s <= 0)
        return "";
    std::time_t t = std::time_t(unix_s);
    std::tm tm{};
    gmtime_r(&t, &tm);
    char buf[96];
    std::snprintf(buf, sizeof buf, "%04d-%02d-%02dT%02d:%02d:%02d.%03dZ", tm.tm_year + 1900, tm.tm_mon + 1,
                  tm.tm_mday, tm.tm_hour, tm.tm_min, tm.tm_sec, int(std::fmod(unix_s, 1.0) * 1000));
    return buf;
}

double now_s()
{
    return std::chrono::duration<double>(std::chrono::system_clock::now().time_since_epoch()).count();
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

// Values echoed in messages: printable ASCII only, at most 60 characters.
std::string quote(const std::string& s)
{
    std::string out = "\"";
    for (size_t i = 0; i < s.size() && i < 60; ++i) {
        unsigned char c = static_cast<unsigned char>(s[i]);
        if (c >= 0x20 && c < 0x7f && c != '"' && c != '\\')
            out += char(c);
        else {
            char buf[8];
            std::snprintf(buf, sizeof buf, "\\x%02x", c);
            out += buf;
        }
    }
    if (s.size() > 60)
        out += "…";
    return out + "\"";
}

// cpp-httplib 0.11.4 keeps a connection open after any answer (a "Connection: close" header
// in the response is not acted on), so bytes left of a refused body would be parsed as the
// next request (request smuggling behind a proxy). It gives handlers no socket, so the
// logger (called once the answer is written) finds the connection's descriptor by its peer
// address and shuts it down; httplib then sees end of stream and closes it.
void shutdown_connection(const std::string& peer_addr, int peer_port, int local_port)
{
    DIR* dir = opendir("/proc/self/fd");
    if (!dir)
        return;
    while (dirent* e = readdir(dir)) {
        int fd = std::atoi(e->d_name);
        if (fd <= 2)
            continue;
        struct stat st;
        if (fstat(fd, &st) != 0 || !S_ISSOCK(st.st_mode))
            continue;
        sockaddr_storage peer{}, local{};
        socklen_t pl = sizeof peer, ll = sizeof local;
        if (getpeername(fd, reinterpret_cast<sockaddr*>(&peer), &pl) != 0 ||
            getsockname(fd, reinterpret_cast<sockaddr*>(&local), &ll) != 0)
            continue;
        auto port_of = [](const sockaddr_storage& a) {
            return a.ss_family == AF_INET ? ntohs(reinterpret_cast<const sockaddr_in&>(a).sin_port)
                                          : ntohs(reinterpret_cast<const sockaddr_in6&>(a).sin6_port);
        };
        if (port_of(peer) != peer_port || port_of(local) != local_port)
            continue;
        char host[INET6_ADDRSTRLEN] = {};
        if (peer.ss_family == AF_INET)
            inet_ntop(AF_INET, &reinterpret_cast<sockaddr_in&>(peer).sin_addr, host, sizeof host);
        else
            inet_ntop(AF_INET6, &reinterpret_cast<sockaddr_in6&>(peer).sin6_addr, host, sizeof host);
        if (peer_addr == host) {
            ::shutdown(fd, SHUT_RDWR);
            break;
        }
    }
    closedir(dir);
}

// cpp-httplib 0.11.4 bounds each read of a request head (read timeout) but not the whole
// head, so a client trickling one header line every few seconds holds an HTTP thread for
// ever, and enough of them starve every other client. The watchdog gives each connection
// `deadline_s` to deliver a complete request head (from when it is first seen, or since
// its previous request finished) and shuts down the ones that do not. Connections are
// found as in shutdown_connection(), by their sockets in /proc/self/fd.
class HeadWatchdog {
public:
    void start(int local_port, double deadline_s)
    {
        m_port = local_port;
        m_deadline = deadline_s;
        m_thread = std::thread([this] { run(); });
    }
    ~HeadWatchdog()
    {
        m_stop = true;
        if (m_thread.joinable())
            m_thread.join();
    }
    /// The head of a request on this connection has been read (pre-routing handler).
    void request_started(const std::string& addr, int port)
    {
        std::lock_guard lock(m_mutex);
        auto& c = m_conns[key(addr, port)];
        c.in_request = true;
        c.seen = true;
    }
    /// The answer has been written; the next head's clock starts now (logger).
    void request_finished(const std::string& addr, int port)
    {
        std::lock_guard lock(m_mutex);
        auto& c = m_conns[key(addr, port)];
        c.in_request = false;
        c.since = Clock::now();
    }
    uint64_t closed() const { return m_closed.load(); }

private:
    struct Conn {
        Clock::time_point since = Clock::now();
        bool in_request = false;
        bool seen = false;
    };
    static std::string key(const std::string& addr, int port) { return addr + "|" + std::to_string(port); }

    void run()
    {
        while (!m_stop) {
            std::this_thread::sleep_for(std::chrono::milliseconds(250));
            scan();
        }
    }

    void scan()
    {
        DIR* dir = opendir("/proc/self/fd");
        if (!dir)
            return;
        const auto now = Clock::now();
        std::lock_guard lock(m_mutex);
        for (auto& [k, c] : m_conns)
            c.seen = false;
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
            if (port_of(local) != m_port)
                continue;
            char host[INET6_ADDRSTRLEN] = {};
            if (peer.ss_family == AF_INET)
                inet_ntop(AF_INET, &reinterpret_cast<sockaddr_in&>(peer).sin_addr, host, sizeof host);
            else
                inet_ntop(AF_INET6, &reinterpret_cast<sockaddr_in6&>(peer).sin6_addr, host, sizeof host);
            auto [it, fresh] = m_conns.try_emplace(key(host, port_of(peer)));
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
        }
        closedir(dir);
        for (auto it = m_conns.begin(); it != m_conns.end();)
            it = it->second.seen ? std::next(it) : m_conns.erase(it);
    }

    int m_port = 0;
    double m_deadline = 10;
    std::atomic<bool> m_stop{false};
    std::atomic<uint64_t> m_closed{0};
    std::mutex m_mutex;
    std::map<std::string, Conn> m_conns;
    std::thread m_thread;
};

// ---------------------------------------------------------------------------------------
// multipart/form-data, parsed from a body already read under the byte cap (httplib's own
// streaming parser buffers part headers without bound).

struct Part {
    std::string name, filename, content_type, data;
};

std::optional<Problem> parse_boundary(const std::string& content_type, std::string& boundary)
{
    std::string ct = lower(content_type);
    auto bad = [&](const std::string& why) {
        return problem(415, "unsupported-media-type", "Unsupported media type", "Content-Type",
                       "Content-Type " + quote(content_type) + ": " + why);
    };
    if (ct.rfind("multipart/form-data", 0) != 0)
        return bad("must be multipart/form-data with a part `job` and one part per image");
    auto p = ct.find("boundary=");
    if (p == std::string::npos)
        return bad("multipart/form-data needs a boundary parameter");
    boundary = content_type.substr(p + 9);
    if (auto semi = boundary.find(';'); semi != std::string::npos)
        boundary.resize(semi);
    if (boundary.size() >= 2 && boundary.front() == '"' && boundary.back() == '"')
        boundary = boundary.substr(1, boundary.size() - 2);
    if (boundary.empty() || boundary.size() > 70)
        return bad("boundary must be 1 to 70 characters");
    return std::nullopt;
}

std::string header_param(const std::string& header, const std::string& key)
{
    // key="value" (or key=value) inside a Content-Disposition header.
    std::string lh = lower(header);
    size_t p = 0;
    while ((p = lh.find(key + "=", p)) != std::string::npos) {
        if (p > 0 && lh[p - 1] != ' ' && lh[p - 1] != ';') {
            ++p;
            continue;
        }
        size_t v = p + key.size() + 1;
        if (v < header.size() && header[v] == '"') {
            size_t e = header.find('"', v + 1);
            return e == std::string::npos ? std::string() : header.substr(v + 1, e - v - 1);
        }
        size_t e = header.find(';', v);
        return header.substr(v, e == std::string::npos ? std::string::npos : e - v);
    }
    return {};
}

std::optional<Problem> parse_multipart(const std::string& body, const std::string& boundary, std::vector<Part>& parts)
{
    auto bad = [](const std::string& why) {
        return problem(400, "bad-multipart", "Malformed multipart body", "body", "multipart body: " + why);
    };
    const std::string delim = "--" + boundary;
    size_t pos = body.find(delim);
    if (pos == std::string::npos)
        return bad("no boundary " + quote(boundary) + " found");
    pos += delim.size();
    for (;;) {
        if (body.compare(pos, 2, "--") == 0)
            return std::nullopt;
        if (body.compare(pos, 2, "\r\n") != 0)
            return bad("a boundary must be followed by CRLF or --");
        pos += 2;
        size_t head_end = body.find("\r\n\r\n", pos);
        if (head_end == std::string::npos || head_end - pos > 8192)
            return bad("part headers must end with an empty line within 8192 bytes");
        Part part;
        std::istringstream heads(body.substr(pos, head_end - pos));
        std::string line;
        while (std::getline(heads, line)) {
            if (!line.empty() && line.back() == '\r')
                line.pop_back();
            auto colon = line.find(':');
            if (colon == std::string::npos)
                continue;
            std::string key = lower(line.substr(0, colon));
            std::string value = line.substr(colon + 1);
            value.erase(0, value.find_first_not_of(' '));
            if (key == "content-disposition") {
                part.name = header_param(value, "name");
                part.filename = header_param(value, "filename");
            } else if (key == "content-type") {
                part.content_type = value;
            }
        }
        size_t data_start = head_end + 4;
        size_t data_end = body.find("\r\n" + delim, data_start);
        if (data_end == std::string::npos)
            return bad("part " + quote(part.name) + " is not closed by the boundary");
        part.data = body.substr(data_start, data_end - data_start);
        if (part.name.empty())
            return bad("every part needs a Content-Disposition with a name");
        parts.push_back(std::move(part));
        if (parts.size() > 8)
            return bad("at most 8 parts: job, texture, heightfield, labels");
        pos = data_end + 2 + delim.size();
    }
}

// ---------------------------------------------------------------------------------------
// A submission (POST /v1/jobs and /v1/preview): the job and its images, checked.

struct Submission {
    Job job;             ///< image paths empty or the client's names (never opened)
    json doc;            ///< the job as sent, image keys rewritten to server files
    std::map<std::string, std::string> files;  ///< server file name → bytes
    std::optional<Image> texture, heightfield, labels;
    json plan;
    std::string body_sha;  ///< over part names and contents, not the boundary
};

const char* extension_of(const std::string& format)
{
    if (format == "png") return ".png";
    if (format == "jpeg") return ".jpg";
    if (format == "tiff") return ".tif";
    if (format == "openexr") return ".exr";
    return nullptr;
}

}  // namespace

struct HttpService::Impl {
    ServiceContext ctx;
    httplib::Server svr;
    HeadWatchdog head_watchdog;
    int bound_port = 0;
    int listen_fd = -1;
    std::atomic<int> previews{0};
    std::atomic<uint64_t> requests_by_class[6] = {};
    std::atomic<uint64_t> rejected_overload{0};

    explicit Impl(ServiceContext c) : ctx(c) {}

    // -----------------------------------------------------------------------------------
    // The gate: runs before httplib reads a body.

    std::optional<Problem> authenticate(const httplib::Request& req)
    {
        if (ctx.cfg.insecure_no_auth) {
            t_ctx.tenant = "local";
            return std::nullopt;
        }
        std::string auth = req.get_header_value("Authorization");
        auto tenant = ctx.tokens.tenant_of_header(auth);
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

    static bool is_upload_route(const httplib::Request& req)
    {
        return req.method == "POST" && (req.path == "/v1/jobs" || req.path == "/v1/preview");
    }

    std::optional<Problem> gate(const httplib::Request& req)
    {
        t_ctx = RequestContext{};
        int64_t header_bytes = 0;
        for (const auto& [k, v] : req.headers)
            header_bytes += int64_t(k.size() + v.size());
        if (int(req.headers.size()) > ctx.cfg.max_header_count || header_bytes > ctx.cfg.max_header_bytes) {
            Problem p = problem(431, "headers-too-large", "Request header fields too large", "headers",
                                "headers: " + std::to_string(req.headers.size()) + " fields, " +
                                    std::to_string(header_bytes) + " bytes; at most " +
                                    std::to_string(ctx.cfg.max_header_count) + " fields and " +
                                    std::to_string(ctx.cfg.max_header_bytes) + " bytes");
            p.close = true;
            return p;
        }
        bool has_te = req.has_header("Transfer-Encoding");
        bool has_cl = req.has_header("Content-Length");
        int64_t cl = 0;
        if (has_cl) {
            std::string v = req.get_header_value("Content-Length");
            char* end = nullptr;
            errno = 0;
            long long x = std::strtoll(v.c_str(), &end, 10);
            if (v.empty() || *end || errno || x < 0 || req.get_header_value_count("Content-Length") != 1) {
                Problem p = problem(400, "bad-request", "Bad request", "Content-Length",
                                    "Content-Length " + quote(v) + ": must be one non-negative integer");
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
            std::string te = lower(req.get_header_value("Transfer-Encoding"));
            if (te != "chunked") {
                Problem p = problem(501, "not-implemented", "Not implemented", "Transfer-Encoding",
                                    "Transfer-Encoding " + quote(te) + ": only chunked is supported");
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
        if (cl > ctx.cfg.max_upload_bytes) {
            Problem p = problem(413, "too-large", "Payload too large", "Content-Length",
                                "Content-Length " + std::to_string(cl) + ": must be at most " +
                                    std::to_string(ctx.cfg.max_upload_bytes) + " bytes (max-upload-bytes)");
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
                                "Content-Encoding " + quote(req.get_header_value("Content-Encoding")) +
                                    ": not supported; send the body uncompressed");
            p.close = true;
            return p;
        }
        if (is_upload_route(req)) {
            // Our handler reads the raw body; httplib must not start its multipart parser.
            t_ctx.content_type = req.get_header_value("Content-Type");
            auto& headers = const_cast<httplib::Request&>(req).headers;
            for (auto& [k, v] : headers)
                if (lower(k) == "content-type")
                    v = "application/octet-stream";
        }
        if (req.path == "/v1" || req.path.rfind("/v1/", 0) == 0) {
            auto auth = authenticate(req);
            if (auth) {
                if (is_upload_route(req) && !has_te && cl <= kDrainBeforeReject) {
                    t_ctx.deferred = auth;
                    return std::nullopt;
                }
                // The body is left unread: a chunked one (any size) or a large one.
                auth->close = method_has_body && (cl > 0 || has_te);
                return auth;
            }
        }
        return std::nullopt;
    }

    // Reads a streamed body under the byte cap and the whole-request deadline. Past the cap
    // it keeps reading (and dropping) up to a second cap's worth, so that a client that
    // sends a little too much still gets its 413 rather than a reset.
    std::optional<Problem> read_body(const httplib::ContentReader& reader, std::string& body)
    {
        const int64_t cap = ctx.cfg.max_upload_bytes;
        const auto deadline = t_ctx.start + std::chrono::seconds(ctx.cfg.max_request_s);
        int64_t seen = 0;
        bool late = false;
        bool ok = reader([&](const char* data, size_t n) {
            seen += int64_t(n);
            if (Clock::now() > deadline) {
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
        if (late) {
            Problem p = problem(408, "request-timeout", "Request timeout", "body",
                                "body: not received within " + std::to_string(ctx.cfg.max_request_s) +
                                    " s (max-request-seconds)");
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
    std::optional<Problem> parse_submission(const std::string& body, bool preview, Submission& sub)
    {
        std::string boundary;
        if (auto p = parse_boundary(t_ctx.content_type, boundary))
            return p;
        std::vector<Part> parts;
        if (auto p = parse_multipart(body, boundary, parts))
            return p;
        std::map<std::string, const Part*> by_name;
        for (const auto& part : parts) {
            bool known = part.name == "job";
            for (const char* k : kImageParts)
                known |= part.name == k;
            if (!known)
                return problem(422, "invalid-input", "Invalid input", escape_for_message(part.name),
                               "part " + quote(part.name) + ": unknown; must be one of job, texture, heightfield, labels");
            if (by_name.count(part.name))
                return problem(422, "invalid-input", "Invalid input", escape_for_message(part.name),
                               "part " + quote(part.name) + ": sent twice; send each part once");
            by_name[part.name] = &part;
        }
        auto job_part = by_name.find("job");
        if (job_part == by_name.end())
            return problem(422, "invalid-input", "Invalid input", "job",
                           "part \"job\": missing; send the job JSON as a multipart part named job");
        if (std::string ct = lower(job_part->second->content_type);
            !ct.empty() && ct.rfind("application/json", 0) != 0 && ct.rfind("text/plain", 0) != 0 &&
            ct != "application/octet-stream")
            return problem(415, "unsupported-media-type", "Unsupported media type", "job",
                           "part \"job\" Content-Type " + quote(job_part->second->content_type) +
                               ": must be application/json");

        // The job: strict JSON (syntax errors are 400), then the schema and the rules (422/413).
        auto doc = parse_json_strict(job_part->second->data);
        if (!doc) {
            const Error& e = doc.error();
            if (e.field.empty() || e.field == "job")
                return problem(400, "malformed-json", "Malformed JSON", "job", e.message);
            return from_error(e);
        }
        if (!doc->is_object())
            return problem(422, "invalid-input", "Invalid input", "job", "job: must be a JSON object");
        ParseLimits limits = ctx.cfg.parse_limits;
        if (preview) {
            limits.max_lut_size = std::min(limits.max_lut_size, kPreviewMaxLutSize);
            limits.max_octaves = std::min(limits.max_octaves, kPreviewMaxOctaves);
            limits.max_materials = std::min(limits.max_materials, kPreviewMaxMaterials);
        }
        auto job = parse_job_value(*doc, "", limits);
        if (!job) {
            Problem p = from_error(job.error());
            // A job only a preview refuses: say so, and where it fits.
            if (preview && parse_job_value(*doc, "", ctx.cfg.parse_limits))
                p.detail += "; a preview allows at most lut.size " + std::to_string(limits.max_lut_size) + ", " +
                            std::to_string(limits.max_materials) + " materials and " +
                            format_number(limits.max_octaves) + " octaves; use POST /v1/jobs for more";
            return p;
        }
        sub.job = *job;
        sub.doc = *doc;

        // Images: exactly the parts the job names; the client's file names are never opened.
        std::string hash_input = "job\n" + sha256_hex(job_part->second->data) + "\n";
        for (const char* key : kImageParts) {
            bool named = doc->contains(key) && (*doc)[key].is_string() && !(*doc)[key].get<std::string>().empty();
            auto it = by_name.find(key);
            if (named && it == by_name.end())
                return problem(422, "invalid-input", "Invalid input", key,
                               std::string(key) + " " + quote((*doc)[key].get<std::string>()) +
                                   ": the job names it but the part \"" + key +
                                   "\" is missing; send the image as a multipart part named " + key);
            if (!named && it != by_name.end())
                return problem(422, "invalid-input", "Invalid input", key,
                               std::string("part \"") + key + "\": the job has no key " + key +
                                   "; name the image in the job or leave the part out");
            if (!named)
                continue;
            const std::string& bytes = it->second->data;
            auto info = probe_image_memory(bytes, key);
            if (!info)
                return problem(422, "invalid-input", "Invalid input", key, info.error().message);
            const char* ext = extension_of(info->format);
            if (!ext)
                return problem(415, "unsupported-media-type", "Unsupported media type", key,
                               std::string(key) + " format " + quote(info->format) +
                                   ": must be one of png, jpeg, tiff, openexr");
            const ReadLimits& rl = ctx.cfg.read_limits;
            if (info->width <= 0 || info->height <= 0)
                return problem(422, "invalid-input", "Invalid input", key,
                               std::string(key) + " " + std::to_string(info->width) + "x" +
                                   std::to_string(info->height) + ": an image needs at least 1x1 pixels");
            if (info->width > rl.max_width || info->height > rl.max_height ||
                int64_t(info->width) * info->height > rl.max_pixels)
                return problem(413, "too-large", "Image too large", key,
                               std::string(key) + " " + std::to_string(info->width) + "x" +
                                   std::to_string(info->height) + ": must be at most " +
                                   std::to_string(rl.max_width) + "x" + std::to_string(rl.max_height) + " and " +
                                   std::to_string(rl.max_pixels) + " pixels");
            if (std::string(key) == "texture") {
                // The output's size follows from the header: refused before anything is decoded.
                if (Status st = check_output_size(sub.job, info->width, info->height, limits); !st)
                    return from_error(st.error());
                if (preview) {
                    int w = 0, h = 0;
                    output_size(sub.job, info->width, info->height, &w, &h);
                    int side = ctx.cfg.preview_max_side;
                    if (w > side || h > side)
                        return problem(413, "too-large", "Preview too large", "output",
                                       "output " + std::to_string(w) + "x" + std::to_string(h) +
                                           ": a preview must be at most " + std::to_string(side) + "x" +
                                           std::to_string(side) + "; use POST /v1/jobs for larger bakes");
                }
            }
            Decode decode = Decode::data;
            if (std::string(key) == "texture")
                parse_decode(sub.job.colorspace, &decode);
            auto img = read_image_memory(bytes, key, decode, rl);
            if (!img)
                return from_error(img.error());
            if (std::string(key) == "texture") {
                sub.texture = std::move(*img);
            } else if (std::string(key) == "heightfield") {
                sub.heightfield = std::move(*img);
            } else {
                sub.labels = std::move(*img);
            }
            std::string file = std::string(key) + ext;
            sub.doc[key] = file;
            sub.files[file] = bytes;
            hash_input += std::string(key) + "\n" + sha256_hex(bytes) + "\n";
        }
        if (!sub.texture)
            return problem(422, "invalid-input", "Invalid input", "texture", "texture: missing; the job must name one");
        BakeInputs in{&*sub.texture, sub.heightfield ? &*sub.heightfield : nullptr,
                      sub.labels ? &*sub.labels : nullptr};
        auto plan = make_plan(sub.job, in);
        if (!plan)
            return from_error(plan.error());
        sub.plan = plan_to_json(*plan, sub.job);
        sub.body_sha = sha256_hex(hash_input);
        return std::nullopt;
    }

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
        return problem(404, "not-found", "Not found", "id", "job " + quote(id) + ": not found");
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
                  {"links",
                   {{"self", "/v1/jobs/" + r.id}, {"artifacts", "/v1/jobs/" + r.id + "/artifacts"}}}};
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
        if (auto p = read_body(reader, body))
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
                                                 "Idempotency-Key " + quote(key) +
                                                     ": must be 1 to 128 visible ASCII characters"));
        }
        Submission sub;
        if (auto p = parse_submission(body, false, sub))
            return send_problem(res, *p);

        std::lock_guard admission(ctx.queue.admission_mutex());
        if (!key.empty()) {
            if (auto prior = ctx.store.get_by_key(t_ctx.tenant, key)) {
                t_ctx.job_id = prior->id;
                if (prior->body_sha != sub.body_sha)
                    return send_problem(res, problem(422, "idempotency-key-reused", "Idempotency key reused",
                                                     "Idempotency-Key",
                                                     "Idempotency-Key " + quote(key) + ": already used for job " +
                                                         prior->id + " with another body; use a new key"));
                res.set_header("Location", "/v1/jobs/" + prior->id);
                res.set_header("Idempotent-Replayed", "true");
                return send_json(res, 202, {{"id", prior->id}, {"state", prior->state}, {"location", "/v1/jobs/" + prior->id}});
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
                                "tenant " + quote(t_ctx.tenant) + ": " + std::to_string(ctx.cfg.max_jobs_per_tenant) +
                                    " jobs queued or running (max-jobs-per-tenant); retry after " + retry + " s");
            p.headers.push_back({"Retry-After", retry});
            return send_problem(res, p);
        }
        JobRow row;
        row.id = new_job_id();
        t_ctx.job_id = row.id;
        row.tenant = t_ctx.tenant;
        row.created_at = now_s();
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

    // Reads and drops up to kDrainBeforeReject bytes of a body that will be refused, so the
    // client sees the answer rather than a reset. False: some of it is left unread.
    bool drain_body(const httplib::ContentReader& reader)
    {
        const auto deadline = t_ctx.start + std::chrono::seconds(ctx.cfg.max_request_s);
        int64_t seen = 0;
        return reader([&](const char*, size_t n) {
            seen += int64_t(n);
            return seen <= kDrainBeforeReject && Clock::now() <= deadline;
        });
    }

    void preview(const httplib::Request&, httplib::Response& res, const httplib::ContentReader& reader)
    {
        std::string body;
        if (t_ctx.deferred) {
            if (auto p = read_body(reader, body))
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
            p.close = !drain_body(reader);
            return send_problem(res, p);
        }
        Slot slot{previews};
        if (auto p = read_body(reader, body))
            return send_problem(res, *p);
        Submission sub;
        if (auto p = parse_submission(body, true, sub))
            return send_problem(res, *p);
        Job job = sub.job;
        job.outputs = OutputSet{};  // refined only
        BakeInputs in{&*sub.texture, sub.heightfield ? &*sub.heightfield : nullptr,
                      sub.labels ? &*sub.labels : nullptr};
        BakeOptions bo;
        bo.threads = 1;
        bo.measure_lut_error = false;
        auto deadline = Clock::now() + std::chrono::seconds(ctx.cfg.preview_timeout_s);
        bo.progress = [deadline](double) { return Clock::now() < deadline; };
        auto baked = bake(job, in, bo);
        if (!baked) {
            if (baked.error().kind == ErrorKind::canceled)
                return send_problem(res, problem(503, "timeout", "Preview timeout", "output",
                                                 "preview: not baked within " +
                                                     std::to_string(ctx.cfg.preview_timeout_s) +
                                                     " s (preview-timeout); make the output smaller"));
            return send_problem(res, from_error(baked.error()));
        }
        // Encoded in memory: no temporary file, nothing to clean up.
        auto png = encode_image(baked->refined, FileFormat::png8, ColorSpace::srgb);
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
                                             "state " + quote(state) +
                                                 ": must be one of queued, running, succeeded, failed, canceled"));
        int limit = 100;
        if (req.has_param("limit")) {
            std::string v = req.get_param_value("limit");
            char* end = nullptr;
            long x = std::strtol(v.c_str(), &end, 10);
            if (v.empty() || *end || x < 1 || x > 1000)
                return send_problem(res, problem(400, "bad-request", "Bad request", "limit",
                                                 "limit " + quote(v) + ": must be an integer in [1, 1000]"));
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
        case CancelOutcome::canceled: return send_json(res, 200, {{"id", id}, {"state", "canceled"}});
        case CancelOutcome::canceling:
            return send_json(res, 202, {{"id", id}, {"state", "running"}, {"cancel_requested", true}});
        case CancelOutcome::not_found: return send_problem(res, not_found(id));
        case CancelOutcome::already_finished: break;
        }
        auto now = ctx.store.get(id);
        if (now && now->state == "canceled")
            return send_json(res, 200, {{"id", id}, {"state", "canceled"}});
        send_problem(res, problem(409, "conflict", "Conflict", "state",
                                  "job " + id + " state " + quote(now ? now->state : "") +
                                      ": only queued or running jobs can be canceled"));
    }

    std::optional<Problem> finished_job(const JobRow& row)
    {
        if (row.state == "succeeded")
            return std::nullopt;
        return problem(409, "conflict", "Conflict", "state",
                       "job " + row.id + " state " + quote(row.state) +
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
                                             "artifact name " + quote(name) +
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
            return send_problem(res, problem(404, "not-found", "Not found", "name",
                                             "artifact name " + quote(name) + ": not found; must be one of " + names));
        std::string etag = "\"" + art->sha256 + "\"";
        res.set_header("ETag", etag);
        res.set_header("Cache-Control", "private, max-age=31536000, immutable");
        res.set_header("X-Content-SHA256", art->sha256);
        std::string inm = req.get_header_value("If-None-Match");
        if (!inm.empty() && (inm == etag || inm == "*" || inm.find(etag) != std::string::npos)) {
            res.status = 304;
            return;
        }
        fs::path path = fs::path(ctx.queue.job_dir(id)) / "out" / name;
        std::error_code ec;
        auto size = fs::file_size(path, ec);
        if (ec || int64_t(size) != art->bytes) {
            spdlog::error("job {}: artifact {} is missing or has the wrong size", id, name);
            return send_problem(res, problem(500, "internal", "Internal error", "name",
                                             "artifact " + quote(name) + ": cannot be read"));
        }
        auto file = std::make_shared<std::ifstream>(path, std::ios::binary);
        res.status = 200;
        res.set_content_provider(size_t(size), art->content_type,
                                 [file](size_t offset, size_t length, httplib::DataSink& sink) {
                                     char buf[1 << 16];
                                     file->seekg(std::streamoff(offset));
                                     file->read(buf, std::streamsize(std::min(length, sizeof buf)));
                                     auto n = file->gcount();
                                     if (n <= 0)
                                         return false;
                                     return sink.write(buf, size_t(n));
                                 });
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
        res.set_content(m.str(), "text/plain; version=0.0.4");
    }

    // Wraps a handler: exceptions become a 500 problem, never a what() or a stack trace.
    template <typename F> auto guarded(F f)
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
    template <typename F> auto guarded_reader(F f)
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
            auto p = gate(req);
            if (!p)
                return httplib::Server::HandlerResponse::Unhandled;
            send_problem(res, *p);
            return httplib::Server::HandlerResponse::Handled;
        });
        svr.set_error_handler([](const httplib::Request& req, httplib::Response& res) {
            if (!res.body.empty() || res.content_length_ > 0 || res.status == 304)
                return;
            std::string detail = req.method + " " + quote(req.path) + ": no such route; see docs/api.md";
            Problem p = problem(res.status, "http-" + std::to_string(res.status), "Error", "path", detail);
            if (res.status == 400)
                p = problem(400, "bad-request", "Bad request", "request", "request: malformed");
            else if (res.status == 413)
                p = problem(413, "too-large", "Payload too large", "body", "body: over max-upload-bytes");
            else if (res.status == 414)
                p = problem(414, "uri-too-long", "URI too long", "path", "request line: too long");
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
            spdlog::info("{} {} {} {}B {:.1f}ms tenant={} job={}", req.method, quote(req.path), res.status, bytes, ms,
                         t_ctx.tenant.empty() ? "-" : t_ctx.tenant, t_ctx.job_id.empty() ? "-" : t_ctx.job_id);
            bool library_refusal = res.status == 400 || res.status == 408 || res.status == 413 ||
                                   res.status == 414 || res.status == 431 || res.status == 501;
            if (t_ctx.close || library_refusal)
                shutdown_connection(req.remote_addr, req.remote_port, bound_port);
            head_watchdog.request_finished(req.remote_addr, req.remote_port);
            t_ctx = RequestContext{};
        });

        svr.Get(R"(/|/(index\.html|app\.js|style\.css|sample/texture\.png))", [](const httplib::Request& req, httplib::Response& res) { if (!serve_static(req.path, res)) res.status = 404; });
        svr.Get("/healthz", [](const httplib::Request&, httplib::Response& res) {
            // The version is the engine's, as report.json names it (batch manifests record it).
            res.set_content(dump_json({{"status", "ok"}, {"version", PROCBAKE_VERSION}}) + "\n", "application/json");
        });
        svr.Get("/metrics", guarded(&Impl::metrics));
        // The tuning page (clients/web, docs/clients.md): embedded files, no token; the page
        // sends the token on its /v1 calls.
        svr.Get(R"(/|/[A-Za-z0-9_.-]+|/sample/[A-Za-z0-9_.-]+)", [](const httplib::Request& req, httplib::Response& res) {
            if (!serve_static(req.path, res))
                send_problem(res, problem(404, "not-found", "Not found", "path",
                                          "GET " + quote(req.path) + ": no such page or route; see docs/api.md"));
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
    }
};

HttpService::HttpService(ServiceContext ctx) : m(std::make_unique<Impl>(ctx)) { m->setup(); }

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

int HttpService::port() const { return m->bound_port; }

void HttpService::run()
{
    // cpp-httplib 0.11.4 listens with a backlog of 5: a burst of connections would be
    // reset. listen() again on the bound socket raises it.
    if (m->listen_fd >= 0)
        ::listen(m->listen_fd, 1024);
    m->head_watchdog.start(m->bound_port, m->ctx.cfg.header_timeout_s);
    m->svr.listen_after_bind();
}

void HttpService::stop() { m->svr.stop(); }

}  // namespace procbake
