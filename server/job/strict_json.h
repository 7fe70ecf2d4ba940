#pragma once
/// The strict JSON reader that job documents, submissions and batch manifests go through
/// before any schema: what nlohmann::json::parse accepts silently (duplicate keys, overflowing
/// numbers, unbounded nesting) is an error naming the field (job/messages.h quoting).
/// Nothing throws; deterministic and thread-safe (no shared state).
#include <string_view>

#include <nlohmann/json.hpp>

#include "engine/status.h"

namespace procbake {

/// Reads one JSON document strictly: no comments, no trailing data, no duplicate keys,
/// nesting at most max_depth levels, numbers finite. Errors (ErrorKind::invalid_input):
///   `job: malformed JSON at byte 9 (line 1, column 9): syntax error ...`
///   `lut.period 1e999: must be a finite number`
///   `output.scale: duplicate key`
/// `root_name` replaces "job" in messages about the document as a whole.
Result<nlohmann::json> parse_json_strict(std::string_view text, std::string_view root_name = "job", int max_depth = 64);

}  // namespace procbake
