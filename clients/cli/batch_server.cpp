#include "batch_server.h"
#include "batch.h"
#include "cli_util.h"

#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <filesystem>
#include <random>
#include <thread>
#include <utility>
#include <vector>

#include <httplib.h>

// Server mode of `procbake batch`, split from batch.cpp (issue 12: files under ~700 lines).

namespace procbake {

namespace fs = std::filesystem;
using json = nlohmann::json;
using Clock = std::chrono::steady_clock;

using namespace batch_detail;

namespace {

std::string random_suffix()
{
    std::random_device rd;
    char buf[40];
    std::snprintf(buf, sizeof buf, "%d-%08x%08x", int(::getpid()), rd(), rd());
    return buf;
}

}  // namespace

BatchServer::BatchServer(std::string url, std::string token, bool force) : m_force(force)
{
    while (!url.empty() && url.back() == '/')
        url.pop_back();
    m_ep = RemoteEndpoint{std::move(url), std::move(token)};
}

Result<std::string> BatchServer::engine_version()
{
    // Any authenticated call proves the URL and token before the first asset.
    auto probe = remote_job(m_ep, "batch-probe");
    if (!probe && probe.error().message.find("HTTP 404") == std::string::npos)
        return probe.error();
    httplib::Client c(m_ep.server);
    c.set_connection_timeout(5, 0);
    c.set_read_timeout(10, 0);
    if (auto res = c.Get("/healthz"); res && res->status == 200) {
        std::string v = cli::json_string(json::parse(res->body, nullptr, false), "version");
        if (!v.empty() && v.size() <= 64)
            return v;
    }
    return std::string(PROCBAKE_VERSION);
}

Result<int> BatchServer::bake(const json& doc, const std::string& key, const std::string& dir,
                              const std::function<void(double)>& progress, const std::atomic<bool>& stop,
                              std::string& job_id)
{
    json sent = doc;
    std::vector<std::pair<std::string, std::string>> images;
    for (const char* k : kImageKeys) {
        if (!sent.contains(k) || !sent[k].is_string())
            continue;
        std::string bytes;
        if (!cli::read_file(sent[k].get<std::string>(), bytes))
            return Error{
                ErrorKind::io, k,
                std::string(k) + " \"" + fs::path(sent[k].get<std::string>()).filename().string() + "\": cannot read"};
        sent[k] = std::string(k) + ".png";
        images.emplace_back(k, std::move(bytes));
    }
    // The same key for the same content: a re-run after a crash finds the job it
    // submitted. A key whose job ended badly (failed or canceled: a replay would only
    // return that job again) gets a fresh one; --force always uses a fresh one.
    std::string idem = "batch-" + key.substr(0, 40);
    bool fresh = m_force;
    if (fresh)
        idem += "-" + random_suffix();
    for (int round = 0; round < 2; ++round) {
        auto id = remote_submit(m_ep, sent.dump(), images, idem);
        if (!id)
            return id.error();
        job_id = *id;
        std::string last_error;
        auto outcome = wait(*id, progress, stop, last_error);
        if (!outcome)
            return outcome.error();
        if (*outcome == "succeeded")
            return remote_fetch(m_ep, *id, dir);
        if (stop.load())
            return Error{ErrorKind::canceled, "", "canceled on the server (job " + *id + ")"};
        // A failure of a job submitted under a fresh key is the job's own: reported, not
        // baked again. One under the content key may be an old run's, replayed.
        if (round == 0 && (*outcome == "canceled" || (*outcome == "failed" && !fresh))) {
            idem = "batch-" + key.substr(0, 40) + "-" + random_suffix();
            fresh = true;
            continue;
        }
        return Error{ErrorKind::invalid_input, "",
                     "job " + *id + " " + *outcome + (last_error.empty() ? "" : ": " + last_error)};
    }
    return Error{ErrorKind::internal, "", "job did not succeed"};
}

Result<std::string> BatchServer::wait(const std::string& id, const std::function<void(double)>& progress,
                                      const std::atomic<bool>& stop, std::string& last_error)
{
    bool cancel_sent = false;
    int failures = 0;
    auto deadline_after_cancel = Clock::now();
    for (;;) {
        if (stop.load() && !cancel_sent) {
            if (Status st = remote_cancel(m_ep, id); !st)
                return st.error();
            cancel_sent = true;
            deadline_after_cancel = Clock::now() + std::chrono::seconds(20);
        }
        auto j = remote_job(m_ep, id);
        if (!j) {
            // The daemon may be restarting: an acknowledged job is never lost.
            if (j.error().kind != ErrorKind::io || ++failures > 60)
                return j.error();
            std::this_thread::sleep_for(std::chrono::milliseconds(500));
            continue;
        }
        failures = 0;
        std::string state = cli::json_string(*j, "state");
        if (j->contains("progress") && (*j)["progress"].is_number())
            progress((*j)["progress"].get<double>());
        if (state == "failed" && j->contains("error"))
            last_error = cli::json_string((*j)["error"], "message");
        if (state == "succeeded" || state == "failed" || state == "canceled")
            return state;
        if (cancel_sent && Clock::now() > deadline_after_cancel)
            return Error{ErrorKind::canceled, "", "cancel requested; job " + id + " still " + state};
        std::this_thread::sleep_for(std::chrono::milliseconds(200));
    }
}


}  // namespace procbake
