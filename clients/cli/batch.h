#pragma once
/// `procbake batch`: bakes the assets of a manifest, locally or through a procbaked server,
/// skipping every asset whose outputs are already there and intact (docs/clients.md).
///
/// Rules shared by every function below:
/// - An asset's outputs live in OUT/<name>/; they are baked into OUT/.<name>.partial-<pid>
///   and moved into place only when complete, so a folder under a final name is never
///   half-written (a crash leaves at most a .partial folder, removed by the next run).
/// - The content key of an asset is the sha256 of (key format, engine version, the job as
///   understood — every default filled in —, the sha256 of every input image). It is stored
///   in OUT/<name>/batch_stamp.json beside the report.json whose sha256 it names.
/// - An asset is skipped when its stamp holds the same key, report.json matches the stamp
///   and every artifact report.json lists has its recorded size and sha256.
/// - Nothing throws; messages name the asset, the field, the value and what is allowed.
#include <cstdint>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "engine/job.h"
#include "engine/status.h"

namespace procbake {

/// One asset of a manifest, resolved: its name and its job (paths absolute).
namespace batch_detail {
inline constexpr const char* kStampName = "batch_stamp.json";  ///< per-asset stamp file
inline constexpr const char* kKeyFormat = "procbake-batch-key 1";
inline constexpr const char* kImageKeys[] = {"texture", "heightfield", "labels"};
inline constexpr size_t kMaxReportedErrors = 20;
}  // namespace batch_detail

struct BatchAsset {
    std::string name;  ///< [A-Za-z0-9_.-]{1,64}, not starting with '.'; unique in the manifest
    Job job;
    nlohmann::json doc;  ///< the job document after template + overrides (paths absolute)
};

struct Manifest {
    std::vector<BatchAsset> assets;
    int jobs = 0;  ///< "jobs" of the manifest (0: not given)
};

/// Reads a manifest file. Paths inside it (template and job files, images) are relative to
/// the manifest's folder; paths inside a job file are relative to that file's folder.
/// Returns every asset's first error, at most 20, as one message per line.
Result<Manifest> load_manifest(const std::string& path);

/// The content key (lowercase hex sha256) of an asset baked by `engine_version`.
/// Fails (io) when an input image cannot be read.
Result<std::string> asset_key(const BatchAsset& asset, const std::string& engine_version);

/// Why the outputs in `dir` cannot be reused for `key`; empty when they are intact.
std::string outputs_stale_reason(const std::string& dir, const std::string& key);

/// `procbake batch MANIFEST.json (--local | --server URL [--token T]) --out DIR [--jobs N]
/// [--threads N] [--summary FILE] [--force]`. Exit codes: 0 every asset baked or skipped,
/// 1 some asset failed, 2 bad usage or manifest, 130 interrupted (Ctrl-C).
int cmd_batch(const std::vector<std::string>& args);

}  // namespace procbake
