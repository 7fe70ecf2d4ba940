#pragma once
/// Server mode of `procbake batch` (clients/cli/batch.h): submit, poll, fetch and cancel
/// one asset's job through procbaked (docs/api.md). Split from batch.cpp (issue 12).
/// Threads: one BatchServer is shared by every batch worker; its calls keep no state
/// between them beyond the endpoint, so concurrent bake() calls are safe.
#include <atomic>
#include <functional>
#include <string>

#include <nlohmann/json.hpp>

#include "engine/status.h"
#include "remote.h"

namespace procbake {

class BatchServer {
public:
    /// `url`: http(s)://host:port (trailing slashes dropped); `token` empty: none;
    /// `force`: every submission under a fresh idempotency key.
    BatchServer(std::string url, std::string token, bool force);

    /// The key's engine version: the daemon bakes with its own engine, so a version it
    /// reports at /healthz ("version") wins; otherwise this client's (the same build when
    /// the daemon is too old to report one).
    Result<std::string> engine_version();

    /// Submit (idempotent on the content key), poll, fetch into `dir`; `stop` cancels the job.
    /// Returns the number of files fetched; `job_id` is the last job submitted.
    Result<int> bake(const nlohmann::json& doc, const std::string& key, const std::string& dir,
                     const std::function<void(double)>& progress, const std::atomic<bool>& stop, std::string& job_id);

private:
    Result<std::string> wait(const std::string& id, const std::function<void(double)>& progress,
                             const std::atomic<bool>& stop, std::string& last_error);

    RemoteEndpoint m_ep;
    bool m_force = false;
};

}  // namespace procbake
