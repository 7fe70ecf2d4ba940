#pragma once
/// How every message of the job library quotes what a client sent: values, field paths,
/// numbers, and the "did you mean" hint for a mistyped name. job_spec.cpp, the schema
/// validator, the strict JSON reader, the daemon and the CLI all build their messages
/// from these, so every message reads the same.
///
/// Rules shared by every function below:
/// - Values quoted in messages are truncated to about 60 characters, cut at UTF-8
///   boundaries, with control, C1, bidi-override and invalid bytes escaped, so a message
///   is always valid UTF-8 and safe to echo in a problem+json body or a log line.
/// - Paths are dotted member names with [i] for array elements; the root is `job`.
/// - Nothing throws; all functions are deterministic and thread-safe (no shared state).
#include <cstddef>
#include <string>
#include <string_view>
#include <vector>

#include <nlohmann/json.hpp>

namespace procbake {

/// `s` as a JSON-like quoted string for a message: escaped, truncated to about
/// max_chars code points with "..." marking the cut.
std::string quote_for_message(std::string_view s, std::size_t max_chars = 60);
/// `s` escaped as above but not quoted, its own double quotes left as they are (for keys
/// inside a dotted path and for free text such as a JSON reader's diagnostic).
std::string escape_for_message(std::string_view s, std::size_t max_chars = 60);
/// A compact, bounded rendering of any JSON value: strings quoted, numbers shortest
/// round-trip ("0.1", "2", non-finite as "inf"/"nan"), containers abbreviated.
std::string describe_value(const nlohmann::json& v, std::size_t max_chars = 60);
/// A number for a message: integral values without exponent up to 1e15, else the
/// shortest form that reads back exactly; non-finite as %.17g ("inf", "-inf", "nan").
std::string format_number(double x);
/// Path of a member: join_path("", "lut") == "lut", join_path("lut", "size") == "lut.size".
std::string join_path(const std::string& parent, std::string_view key);
/// Path of an array element: index_path("materials", 1) == "materials[1]".
std::string index_path(const std::string& parent, std::size_t index);
/// The path as shown in a message: "job" for the root.
std::string display_path(const std::string& path);
/// The one name of `names` closest to a mistyped `word` (edit distance, ASCII case
/// ignored) for a "did you mean" hint: at most 1 edit for words up to 4 characters, 2 up
/// to 8, 3 beyond; "" when none is that close or two are equally close.
std::string closest_name(std::string_view word, const std::vector<std::string>& names);

}  // namespace procbake
