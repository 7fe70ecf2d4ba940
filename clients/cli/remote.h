#pragma once
/// The CLI's remote mode: talks to procbaked over HTTP (docs/api.md).
///   procbake submit JOB.json --server URL [--token T] [--wait] [--out DIR] [--idempotency-key K]
///   procbake status ID   [--server URL] [--token T]
///   procbake fetch ID --out DIR [--server URL] [--token T]
///   procbake cancel ID   [--server URL] [--token T]
///   procbake delete ID   [--server URL] [--token T]
/// The server comes from --server or PROCBAKE_SERVER, the token from --token or
/// PROCBAKE_TOKEN. Exit codes: 0 ok (job succeeded), 1 job failed or canceled, or a
/// server/network failure, 2 bad input (usage, or the server refused the job with a 4xx).
#include <string>
#include <utility>
#include <vector>

#include <nlohmann/json.hpp>

#include "engine/status.h"

namespace procbake {

int cmd_submit(const std::vector<std::string>& args);
int cmd_status(const std::vector<std::string>& args);
int cmd_fetch(const std::vector<std::string>& args);
int cmd_cancel(const std::vector<std::string>& args);
int cmd_delete(const std::vector<std::string>& args);

/// Usage lines for the remote commands.
const char* remote_usage();

/// The same calls as functions that print nothing, for `procbake batch --server`
/// (clients/cli/batch.h). Errors carry the server's problem detail; ErrorKind::invalid_input
/// for a 4xx refusal, io when the server cannot be reached or answers 5xx.
struct RemoteEndpoint {
    std::string server;  ///< http(s)://host:port, no trailing slash
    std::string token;  ///< empty: no Authorization header
};
/// POST /v1/jobs: the job JSON and its images as (part name, bytes). Returns the job id.
Result<std::string> remote_submit(const RemoteEndpoint& ep, const std::string& job_json,
                                  const std::vector<std::pair<std::string, std::string>>& images,
                                  const std::string& idempotency_key);
/// GET /v1/jobs/{id}: the job's JSON (state, progress, error, ...).
Result<nlohmann::json> remote_job(const RemoteEndpoint& ep, const std::string& id);
/// DELETE /v1/jobs/{id}.
Status remote_cancel(const RemoteEndpoint& ep, const std::string& id);
/// Every artifact of a succeeded job into `out_dir`, each checked against its listed sha256
/// and written atomically. Returns the number of files.
Result<int> remote_fetch(const RemoteEndpoint& ep, const std::string& id, const std::string& out_dir);

}  // namespace procbake
