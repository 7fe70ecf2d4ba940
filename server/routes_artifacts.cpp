#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cctype>
#include <cstdio>
#include <filesystem>
#include <memory>
#include <sstream>
#include <vector>

#include "job/schema_validate.h"
#include "routes_impl.h"

namespace procbake {

namespace fs = std::filesystem;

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

}  // namespace

std::optional<Problem> HttpService::Impl::finished_job(const JobRow& row)
{
    if (row.state == "succeeded")
        return std::nullopt;
    return problem(409, "conflict", "Conflict", "state",
                   "job " + row.id + " state " + quote_for_message(row.state) +
                       ": artifacts exist only once the job has succeeded");
}

std::optional<JobRow> HttpService::Impl::succeeded_own_job(const std::string& id, httplib::Response& res)
{
    auto row = own_job(id);
    if (!row) {
        send_problem(res, not_found(id));
        return std::nullopt;
    }
    if (auto p = finished_job(*row)) {
        send_problem(res, *p);
        return std::nullopt;
    }
    return row;
}

void HttpService::Impl::list_artifacts(const httplib::Request& req, httplib::Response& res)
{
    std::string id = req.matches[1];
    auto row = succeeded_own_job(id, res);
    if (!row)
        return;
    json list = json::array();
    for (const auto& a : ctx.store.artifacts(id))
        list.push_back({{"name", a.name},
                        {"bytes", a.bytes},
                        {"sha256", a.sha256},
                        {"content_type", a.content_type},
                        {"url", "/v1/jobs/" + id + "/artifacts/" + a.name}});
    send_json(res, 200, {{"id", id}, {"artifacts", list}});
}

bool HttpService::Impl::is_safe_artifact_name(const std::string& name)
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

void HttpService::Impl::get_artifact(const httplib::Request& req, httplib::Response& res)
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
std::string HttpService::Impl::tar_header(const std::string& name, uint64_t size)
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
void HttpService::Impl::get_archive(const httplib::Request& req, httplib::Response& res)
{
    std::string id = req.matches[1];
    auto row = succeeded_own_job(id, res);
    if (!row)
        return;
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
        int fd = is_safe_artifact_name(a.name) ? open_no_follow(fs::path(ctx.queue.job_dir(id)) / "out", a.name) : -1;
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
                    ssize_t n =
                        ::pread(e.fd, buf, size_t(std::min<uint64_t>({length, sizeof buf, e.size - in})), off_t(in));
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

}  // namespace procbake
