#pragma once
/// A validator for the subset of JSON Schema (draft 2020-12) that server/job/job.schema.json
/// uses, plus a strict JSON reader, both with messages fit for HTTP clients.
///
/// Rules shared by every function below:
/// - Errors name the dotted field path, the value and what is allowed, e.g.
///   `interpolation.mode "cubic": must be one of nearest, bilinear, fractal` or
///   `materials[1].coef 1.5: must be in [0, 1]`. The document root is called `job`.
/// - Values quoted in messages are truncated to about 60 characters, cut at UTF-8
///   boundaries, with control, C1, bidi-override and invalid bytes escaped, so a message
///   is always valid UTF-8 and safe to echo in a problem+json body or a log line.
/// - Nothing throws; all functions are deterministic and thread-safe (no shared state).
///
/// Supported keywords: type (object, array, string, number, integer, boolean, null, or
/// a list of them), properties, required, additionalProperties (false/true only), enum,
/// const, minimum, maximum, exclusiveMinimum, exclusiveMaximum, minLength, maxLength,
/// pattern (ECMAScript, searched as JSON Schema says), minItems, maxItems, uniqueItems,
/// items, $ref (local "#/$defs/NAME" only) and the annotations $schema, $id, $defs,
/// $comment, title, description, default, examples. A schema using anything else is
/// refused when compiled, so a schema edit can never be silently ignored.
#include <cstddef>
#include <map>
#include <regex>
#include <string>
#include <string_view>
#include <vector>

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

/// A compiled schema. Copyable and movable; validate() is const and may run on many
/// threads at once.
class SchemaValidator {
public:
    /// Compiles `schema_text`. Fails with ErrorKind::internal when the text is not JSON,
    /// uses an unsupported keyword, has a bad pattern or a $ref that does not resolve.
    static Result<SchemaValidator> compile(std::string_view schema_text);

    /// Every error of `doc` against the schema, in document order, at most max_errors
    /// (a flood of errors helps nobody and costs the server). Empty: valid.
    std::vector<Error> validate(const nlohmann::json& doc, std::size_t max_errors = 20) const;

    /// The schema as compiled, keys in file order.
    const nlohmann::ordered_json& schema() const { return m_schema; }

private:
    SchemaValidator() = default;

    nlohmann::ordered_json m_schema;
    std::map<std::string, std::regex> m_patterns;  ///< compiled once: std::regex is costly to build
};

// Formatting helpers shared with job_spec.cpp, so every message reads the same.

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
