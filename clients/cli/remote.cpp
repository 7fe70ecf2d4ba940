#include "remote.h"
#include "cli_util.h"

#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <random>
#include <sstream>
#include <thread>

#include <httplib.h>
#include <nlohmann/json.hpp>

#include "job/durable_file.h"

namespace procbake {

namespace fs = std::filesystem;
using json = nlohmann::json;

namespace {

constexpr int kExitOk = 0;
constexpr int kExitFailed = 1;
constexpr int kExitBadInput = 2;

struct Remote {
    std::string server;
    std::string token;
    std::string out;
    std::string idempotency_key;
    bool wait = false;
    std::vector<std::string> positional;
};

std::string s_command = "COMMAND";  // submit, status, fetch or cancel: the one running

int usage_error(const std::string& msg)
{
    std::fprintf(stderr, "procbake: %s\n(see procbake %s --help)\n", msg.c_str(), s_command.c_str());
    return kExitBadInput;
}

// Parses the common options; false (with a message printed) on a bad argument.
bool parse_remote(const std::vector<std::string>& args, Remote& r, bool allow_wait, int* code)
{
    if (const char* s = std::getenv("PROCBAKE_SERVER"))
        r.server = s;
    if (const char* t = std::getenv("PROCBAKE_TOKEN"))
        r.token = t;
    for (size_t i = 0; i < args.size(); ++i) {
        const std::string& a = args[i];
        auto value = [&](std::string& dst) {
            if (i + 1 >= args.size())
                return false;
            dst = args[++i];
            return true;
        };
        bool ok = true;
        if (a == "--server")
            ok = value(r.server);
        else if (a == "--token")
            ok = value(r.token);
        else if (a == "--out")
            ok = value(r.out);
        else if (a == "--idempotency-key" && allow_wait)
            ok = value(r.idempotency_key);
        else if (a == "--wait" && allow_wait)
            r.wait = true;
        else if (a.rfind("--", 0) == 0) {
            *code = usage_error("unexpected option \"" + a + "\"");
            return false;
        } else
            r.positional.push_back(a);
        if (!ok) {
            *code = usage_error(a + ": needs a value");
            return false;
        }
    }
    if (r.server.empty()) {
        *code = usage_error("--server URL (or PROCBAKE_SERVER) is required, e.g. http://127.0.0.1:8080");
        return false;
    }
    if (r.server.rfind("http://", 0) != 0 && r.server.rfind("https://", 0) != 0) {
        *code = usage_error("--server \"" + r.server + "\": must start with http:// or https://");
        return false;
    }
    while (!r.server.empty() && r.server.back() == '/')
        r.server.pop_back();
    return true;
}

// The server the calling thread talks to, for error messages (batches run jobs on threads).
thread_local std::string t_server;

std::unique_ptr<httplib::Client> client_for(const Remote& r)
{
    t_server = r.server;
    auto c = std::make_unique<httplib::Client>(r.server);
    c->set_connection_timeout(5, 0);
    c->set_read_timeout(120, 0);
    c->set_write_timeout(60, 0);
    c->set_keep_alive(true);
    return c;
}

httplib::Headers auth_headers(const Remote& r)
{
    httplib::Headers h;
    if (!r.token.empty())
        h.emplace("Authorization", "Bearer " + r.token);
    return h;
}

// Prints a server error: the problem's detail when there is one.
int report_http_error(const char* what, const httplib::Result& res)
{
    if (!res) {
        std::fprintf(stderr, "procbake: %s: cannot reach the server at %s (%s)\n", what, t_server.c_str(),
                     httplib::to_string(res.error()).c_str());
        return kExitFailed;
    }
    std::string detail = res->body;
    json j = json::parse(res->body, nullptr, false);
    if (j.is_object() && j.contains("detail") && j["detail"].is_string())
        detail = j["detail"].get<std::string>();
    std::fprintf(stderr, "procbake: %s: HTTP %d from %s: %s\n", what, res->status, t_server.c_str(), detail.c_str());
    return res->status >= 400 && res->status < 500 && res->status != 401 && res->status != 404 && res->status != 429
               ? kExitBadInput
               : kExitFailed;
}

// The artifact listing, checked: every entry an object with string name and sha256.
bool artifact_list(const std::string& body, json& list)
{
    list = json::parse(body, nullptr, false);
    if (!list.is_object() || !list.contains("artifacts") || !list["artifacts"].is_array())
        return false;
    for (const auto& a : list["artifacts"])
        if (!a.is_object() || !a.contains("name") || !a["name"].is_string() || !a.contains("sha256") ||
            !a["sha256"].is_string())
            return false;
    return true;
}

// A job view (GET /v1/jobs/ID): an object whose state is a string.
bool job_object(const json& j)
{
    return j.is_object() && j.contains("state") && j["state"].is_string();
}

std::string random_key()
{
    std::random_device rd;
    char buf[40];
    std::snprintf(buf, sizeof buf, "cli-%08x%08x%08x", rd(), rd(), rd());
    return buf;
}

// Artifact names come from the server; never let one escape the output folder.
bool is_safe_relative(const std::string& name)
{
    if (name.empty() || name.front() == '/' || name.find('\\') != std::string::npos)
        return false;
    for (const auto& part : fs::path(name))
        if (part == ".." || part == "." || part.empty())
            return false;
    return true;
}

int fetch_all(const Remote& r, const std::string& id, const std::string& out)
{
    auto c = client_for(r);
    auto res = c->Get(("/v1/jobs/" + id + "/artifacts").c_str(), auth_headers(r));
    if (!res || res->status != 200)
        return report_http_error("fetch", res);
    json list;
    if (!artifact_list(res->body, list)) {
        std::fprintf(stderr, "procbake: fetch: the server sent an unexpected artifact list\n");
        return kExitFailed;
    }
    int n = 0;
    for (const auto& a : list["artifacts"]) {
        std::string name = cli::json_string(a, "name");
        std::string sha = cli::json_string(a, "sha256");
        if (!is_safe_relative(name)) {
            std::fprintf(stderr, "procbake: fetch: refusing artifact name \"%s\"\n", name.c_str());
            return kExitFailed;
        }
        auto got = c->Get(("/v1/jobs/" + id + "/artifacts/" + name).c_str(), auth_headers(r));
        if (!got || got->status != 200)
            return report_http_error(("fetch " + name).c_str(), got);
        std::string actual = sha256_hex(got->body);
        if (actual != sha) {
            std::fprintf(stderr, "procbake: fetch %s: sha256 %s does not match the listed %s\n", name.c_str(),
                         actual.c_str(), sha.c_str());
            return kExitFailed;
        }
        if (Status st = write_file_atomic(out, name, got->body); !st) {
            std::fprintf(stderr, "procbake: fetch %s: %s\n", name.c_str(), st.error().message.c_str());
            return kExitFailed;
        }
        ++n;
    }
    std::printf("fetched %d artifacts of %s → %s (sha256 verified)\n", n, id.c_str(), out.c_str());
    return kExitOk;
}

// Polls until the job finishes; a progress bar on a terminal.
int wait_for(const Remote& r, const std::string& id)
{
    auto c = client_for(r);
    bool tty = ::isatty(2) != 0;
    auto start = std::chrono::steady_clock::now();
    int failures = 0;
    std::string last_state;
    for (;;) {
        auto res = c->Get(("/v1/jobs/" + id).c_str(), auth_headers(r));
        if (!res || res->status >= 500) {
            // The daemon may be restarting; an acknowledged job is never lost.
            if (++failures > 60)
                return report_http_error("wait", res);
            std::this_thread::sleep_for(std::chrono::milliseconds(500));
            continue;
        }
        failures = 0;
        if (res->status != 200)
            return report_http_error("wait", res);
        json j = json::parse(res->body, nullptr, false);
        if (!job_object(j)) {
            if (tty)
                std::fprintf(stderr, "\n");
            std::fprintf(stderr, "procbake: wait: the server sent no job (no JSON object with a state)\n");
            return kExitFailed;
        }
        std::string state = cli::json_string(j, "state");
        double p = std::clamp(cli::json_number(j, "progress", 0.0), 0.0, 1.0);
        double el = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
        if (tty) {
            int pct = int(p * 100), bars = pct / 4;
            std::fprintf(stderr, "\r%-9s [%.*s%*s] %3d%% %.1fs", state.c_str(), bars,
                         "=========================", 25 - bars, "", pct, el);
            std::fflush(stderr);
        } else if (state != last_state) {
            std::fprintf(stderr, "%s %s\n", id.c_str(), state.c_str());
        }
        last_state = state;
        if (state == "succeeded" || state == "failed" || state == "canceled") {
            if (tty)
                std::fprintf(stderr, "\n");
            if (state == "failed") {
                std::string msg = j.contains("error") ? cli::json_string(j["error"], "message") : "";
                std::fprintf(stderr, "procbake: job %s failed: %s\n", id.c_str(), msg.c_str());
                return kExitFailed;
            }
            if (state == "canceled") {
                std::fprintf(stderr, "procbake: job %s was canceled\n", id.c_str());
                return kExitFailed;
            }
            return kExitOk;
        }
        std::this_thread::sleep_for(std::chrono::milliseconds(tty ? 250 : 500));
    }
}

}  // namespace

const char* remote_usage()
{
    return "  procbake submit JOB.json --server URL [--token T] [--wait] [--out DIR] [--idempotency-key K]\n"
           "  procbake status ID [--server URL] [--token T]\n"
           "  procbake fetch ID --out DIR [--server URL] [--token T]\n"
           "  procbake cancel ID [--server URL] [--token T]\n"
           "  procbake delete ID [--server URL] [--token T]   (finished: removed; active: canceled)\n"
           "      URL from --server or PROCBAKE_SERVER, token from --token or PROCBAKE_TOKEN\n";
}

int cmd_submit(const std::vector<std::string>& args)
{
    s_command = "submit";
    Remote r;
    int code = 0;
    if (!parse_remote(args, r, true, &code))
        return code;
    if (r.positional.size() != 1)
        return usage_error("submit: exactly one JOB.json is required");
    if (!r.out.empty() && !r.wait)
        return usage_error("submit: --out needs --wait");
    const std::string& job_path = r.positional[0];
    std::string text;
    if (!cli::read_file(job_path, text)) {
        std::fprintf(stderr, "procbake: job: cannot read %s\n", job_path.c_str());
        return kExitBadInput;
    }
    httplib::MultipartFormDataItems items;
    items.push_back({"job", text, fs::path(job_path).filename().string(), "application/json"});
    // The images the job names, as parts named after their keys; relative to the job file.
    json doc = json::parse(text, nullptr, false);
    if (doc.is_object())
        for (const char* key : {"texture", "heightfield", "labels"}) {
            if (!doc.contains(key) || !doc[key].is_string())
                continue;
            fs::path p = doc[key].get<std::string>();
            if (p.is_relative())
                p = fs::path(job_path).parent_path() / p;
            std::string bytes;
            if (!cli::read_file(p.string(), bytes)) {
                std::fprintf(stderr, "procbake: %s: cannot read %s\n", key, p.string().c_str());
                return kExitBadInput;
            }
            items.push_back({key, bytes, p.filename().string(), "application/octet-stream"});
        }
    // The same key on every retry: a resend after a lost answer never makes a second job.
    std::string key = r.idempotency_key.empty() ? random_key() : r.idempotency_key;
    httplib::Headers h = auth_headers(r);
    h.emplace("Idempotency-Key", key);
    auto c = client_for(r);
    httplib::Result res{nullptr, httplib::Error::Unknown};
    for (int attempt = 0;; ++attempt) {
        res = c->Post("/v1/jobs", h, items);
        bool retry = !res || res->status == 503 || res->status == 429;
        if (!retry || attempt >= 5)
            break;
        int wait_s = 2;
        if (res && res->has_header("Retry-After"))
            wait_s = std::clamp(std::atoi(res->get_header_value("Retry-After").c_str()), 1, 30);
        std::fprintf(stderr, "procbake: submit: %s; retrying in %d s\n",
                     res ? ("HTTP " + std::to_string(res->status)).c_str() : "no answer", wait_s);
        std::this_thread::sleep_for(std::chrono::seconds(wait_s));
    }
    if (!res || res->status != 202)
        return report_http_error("submit", res);
    json j = json::parse(res->body, nullptr, false);
    std::string id = cli::json_string(j, "id");
    if (id.empty()) {
        std::fprintf(stderr, "procbake: submit: the server answered without a job id\n");
        return kExitFailed;
    }
    std::printf("submitted %s as job %s (%s/v1/jobs/%s)\n", job_path.c_str(), id.c_str(), r.server.c_str(), id.c_str());
    std::fflush(stdout);
    if (!r.wait)
        return kExitOk;
    if (int rc = wait_for(r, id); rc != kExitOk)
        return rc;
    std::printf("job %s succeeded\n", id.c_str());
    if (r.out.empty())
        return kExitOk;
    return fetch_all(r, id, r.out);
}

int cmd_status(const std::vector<std::string>& args)
{
    s_command = "status";
    Remote r;
    int code = 0;
    if (!parse_remote(args, r, false, &code))
        return code;
    if (r.positional.size() != 1)
        return usage_error("status: exactly one job ID is required");
    auto c = client_for(r);
    auto res = c->Get(("/v1/jobs/" + r.positional[0]).c_str(), auth_headers(r));
    if (!res || res->status != 200)
        return report_http_error("status", res);
    json j = json::parse(res->body, nullptr, false);
    if (!job_object(j)) {
        std::fprintf(stderr, "procbake: status: the server sent no job (no JSON object with a state)\n");
        return kExitFailed;
    }
    std::string state = cli::json_string(j, "state");
    std::printf("%s %s %.0f%%\n", cli::json_string(j, "id").c_str(), state.c_str(),
                100 * cli::json_number(j, "progress", 0.0));
    if (j.contains("error") && j["error"].is_object())
        std::printf("error: %s\n", cli::json_string(j["error"], "message").c_str());
    return state == "failed" || state == "canceled" ? kExitFailed : kExitOk;
}

int cmd_fetch(const std::vector<std::string>& args)
{
    s_command = "fetch";
    Remote r;
    int code = 0;
    if (!parse_remote(args, r, false, &code))
        return code;
    if (r.positional.size() != 1 || r.out.empty())
        return usage_error("fetch: a job ID and --out DIR are required");
    return fetch_all(r, r.positional[0], r.out);
}

int cmd_cancel(const std::vector<std::string>& args)
{
    s_command = "cancel";
    Remote r;
    int code = 0;
    if (!parse_remote(args, r, false, &code))
        return code;
    if (r.positional.size() != 1)
        return usage_error("cancel: exactly one job ID is required");
    auto c = client_for(r);
    // ?keep=true: a cancel never removes a job that finished meanwhile (docs/api.md).
    auto res = c->Delete(("/v1/jobs/" + r.positional[0] + "?keep=true").c_str(), auth_headers(r));
    if (!res || (res->status != 200 && res->status != 202))
        return report_http_error("cancel", res);
    json j = json::parse(res->body, nullptr, false);
    if (!job_object(j)) {
        std::fprintf(stderr, "procbake: cancel: the server sent no job (no JSON object with a state)\n");
        return kExitFailed;
    }
    std::printf("%s %s%s\n", r.positional[0].c_str(), cli::json_string(j, "state").c_str(),
                res->status == 202 ? " (cancel requested; the bake stops at its next row block)" : "");
    return kExitOk;
}

int cmd_delete(const std::vector<std::string>& args)
{
    s_command = "delete";
    Remote r;
    int code = 0;
    if (!parse_remote(args, r, false, &code))
        return code;
    if (r.positional.size() != 1)
        return usage_error("delete: exactly one job ID is required");
    auto res = client_for(r)->Delete(("/v1/jobs/" + r.positional[0]).c_str(), auth_headers(r));
    if (res && res->status == 204) {
        std::printf("%s deleted\n", r.positional[0].c_str());
        return kExitOk;
    }
    if (!res || (res->status != 200 && res->status != 202))
        return report_http_error("delete", res);
    // An active job was canceled, not removed: a second delete removes it once it stopped.
    json j = json::parse(res->body, nullptr, false);
    std::printf("%s %s (canceled, not removed yet; delete it again once it stopped)\n", r.positional[0].c_str(),
                j.is_object() ? cli::json_string(j, "state").c_str() : "?");
    return kExitFailed;
}

// ---------------------------------------------------------------------------------------
// The library form (remote.h), on the same client and headers as the commands above.

namespace {

Remote remote_of(const RemoteEndpoint& ep)
{
    Remote r;
    r.server = ep.server;
    r.token = ep.token;
    return r;
}

Error http_error(const char* what, const httplib::Result& res)
{
    if (!res)
        return Error{ErrorKind::io, "server",
                     std::string(what) + ": cannot reach the server at " + t_server + " (" +
                         httplib::to_string(res.error()) + ")"};
    std::string detail = res->body;
    json j = json::parse(res->body, nullptr, false);
    if (j.is_object() && j.contains("detail") && j["detail"].is_string())
        detail = j["detail"].get<std::string>();
    ErrorKind kind = res->status >= 400 && res->status < 500 ? ErrorKind::invalid_input : ErrorKind::io;
    return Error{kind, "server",
                 std::string(what) + ": HTTP " + std::to_string(res->status) + " from " + t_server + ": " + detail};
}

}  // namespace

Result<std::string> remote_submit(const RemoteEndpoint& ep, const std::string& job_json,
                                  const std::vector<std::pair<std::string, std::string>>& images,
                                  const std::string& idempotency_key)
{
    Remote r = remote_of(ep);
    httplib::MultipartFormDataItems items;
    items.push_back({"job", job_json, "job.json", "application/json"});
    for (const auto& [name, bytes] : images)
        items.push_back({name, bytes, name, "application/octet-stream"});
    httplib::Headers h = auth_headers(r);
    h.emplace("Idempotency-Key", idempotency_key);
    auto c = client_for(r);
    httplib::Result res{nullptr, httplib::Error::Unknown};
    for (int attempt = 0;; ++attempt) {
        res = c->Post("/v1/jobs", h, items);
        bool retry = !res || res->status == 503 || res->status == 429;
        if (!retry || attempt >= 10)
            break;
        int wait_s = 2;
        if (res && res->has_header("Retry-After"))
            wait_s = std::clamp(std::atoi(res->get_header_value("Retry-After").c_str()), 1, 30);
        std::this_thread::sleep_for(std::chrono::seconds(wait_s));
    }
    if (!res || res->status != 202)
        return http_error("submit", res);
    json j = json::parse(res->body, nullptr, false);
    std::string id = cli::json_string(j, "id");
    if (id.empty())
        return Error{ErrorKind::io, "server", "submit: the server answered without a job id"};
    return id;
}

Result<json> remote_job(const RemoteEndpoint& ep, const std::string& id)
{
    Remote r = remote_of(ep);
    auto res = client_for(r)->Get(("/v1/jobs/" + id).c_str(), auth_headers(r));
    if (!res || res->status != 200)
        return http_error("status", res);
    json j = json::parse(res->body, nullptr, false);
    if (!job_object(j))
        return Error{ErrorKind::io, "server", "status: the server sent no job (no JSON object with a state)"};
    return j;
}

Status remote_cancel(const RemoteEndpoint& ep, const std::string& id)
{
    Remote r = remote_of(ep);
    auto res = client_for(r)->Delete(("/v1/jobs/" + id + "?keep=true").c_str(), auth_headers(r));
    if (!res || (res->status != 200 && res->status != 202 && res->status != 409))
        return http_error("cancel", res);
    return {};
}

Result<int> remote_fetch(const RemoteEndpoint& ep, const std::string& id, const std::string& out_dir)
{
    Remote r = remote_of(ep);
    auto c = client_for(r);
    auto res = c->Get(("/v1/jobs/" + id + "/artifacts").c_str(), auth_headers(r));
    if (!res || res->status != 200)
        return http_error("fetch", res);
    json list;
    if (!artifact_list(res->body, list))
        return Error{ErrorKind::io, "server", "fetch: the server sent an unexpected artifact list"};
    int n = 0;
    for (const auto& a : list["artifacts"]) {
        std::string name = cli::json_string(a, "name");
        if (!is_safe_relative(name))
            return Error{ErrorKind::io, "server", "fetch: refusing artifact name \"" + name + "\""};
        auto got = c->Get(("/v1/jobs/" + id + "/artifacts/" + name).c_str(), auth_headers(r));
        if (!got || got->status != 200)
            return http_error(("fetch " + name).c_str(), got);
        if (sha256_hex(got->body) != cli::json_string(a, "sha256"))
            return Error{ErrorKind::io, "server", "fetch " + name + ": sha256 does not match the listing"};
        if (Status st = write_file_atomic(out_dir, name, got->body); !st)
            return st.error();
        ++n;
    }
    return n;
}

}  // namespace procbake
