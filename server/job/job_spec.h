#pragma once
/// The job file: JSON text ⇄ procbake::Job. The only code besides routes.* that sees JSON.
///
/// Rules shared by every function below:
/// - A job is checked in three steps: strict JSON reading (no duplicate keys, finite
///   numbers), the embedded schema server/job/job.schema.json, then the rules a schema cannot
///   state (cross-field rules and the service's ParseLimits). docs/job.md lists them all.
/// - Errors name the dotted field, the value and what is allowed (see schema_validate.h);
///   ErrorKind::invalid_input for a wrong job, ErrorKind::too_large for a job over a limit.
/// - Nothing throws; every function is deterministic and thread-safe.
#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

#include <nlohmann/json.hpp>

#include "engine/job.h"
#include "engine/status.h"

namespace procbake {

/// Resource limits of whoever runs the job (CLI: the defaults; the daemon: its config).
/// They may only tighten the schema's ranges.
struct ParseLimits {
    int64_t max_output_pixels = int64_t(1) << 30;  ///< W'·H' of the refined bake
    int max_lut_size = 8192;  ///< lut.size
    double max_octaves = 16;  ///< every octaves key
    int max_materials = 64;  ///< materials array length
};

/// Parses and checks a job file. Relative paths are resolved against `base_dir` (the job
/// file's folder; empty: left as written); absolute paths are kept. Returns the first error.
/// An output given by scale is only checked against the scale range here: its pixel count
/// depends on the texture, see check_output_size().
Result<Job> parse_job(std::string_view json_text, const std::string& base_dir, const ParseLimits& limits = {});

/// As parse_job, for a document already read (e.g. with parse_json_strict()).
Result<Job> parse_job_value(const nlohmann::json& doc, const std::string& base_dir, const ParseLimits& limits = {});

/// Every error of a job file (at most max_errors): the JSON error, or all schema errors,
/// or (for a schema-valid job) all cross-field and limit errors. Empty: parse_job succeeds.
std::vector<Error> validate_job_json(std::string_view json_text, const ParseLimits& limits = {},
                                     std::size_t max_errors = 20);
/// As validate_job_json, for a document already read.
std::vector<Error> validate_job_value(const nlohmann::json& doc, const ParseLimits& limits = {},
                                      std::size_t max_errors = 20);

/// Checks the output size of `job` for a tex_w × tex_h texture: width × height when given,
/// else W' = max(1, round(W·scale)), H' = max(1, round(H·scale)), as the engine's
/// output_size() (plan.h) computes it. Fails (too_large) when a side exceeds kMaxDimension
/// or W'·H' exceeds limits.max_output_pixels. Call it once the texture's size is known
/// (from its header), before anything is allocated.
Status check_output_size(const Job& job, int tex_w, int tex_h, const ParseLimits& limits = {});

/// The job as understood, every default filled in, in the schema's shape (so it parses
/// back to the same Job). Paths are reduced to their file name, so a report or an API
/// response never reveals a server's folders; `match` and ramp colours are written as
/// 8-bit sRGB hex (exact for colours that came from a job file).
nlohmann::json job_to_json(const Job& job);

/// The JSON Schema the service publishes at GET /v1/schema (server/job/job.schema.json).
std::string job_schema_text();

}  // namespace procbake
