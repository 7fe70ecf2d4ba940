#pragma once
/// A validator for the subset of JSON Schema (draft 2020-12) that server/job/job.schema.json
/// uses, with messages fit for HTTP clients. The job library's message rules are in
/// job/messages.h (how values and paths are quoted, "did you mean") and the strict reader
/// that comes before validation in job/strict_json.h; both are included here, so a caller
/// of the validator has the whole family.
///
/// Rules shared by every function below:
/// - Errors name the dotted field path, the value and what is allowed, e.g.
///   `interpolation.mode "cubic": must be one of nearest, bilinear, fractal` or
///   `materials[1].coef 1.5: must be in [0, 1]`. The document root is called `job`.
/// - Nothing throws; validate() is deterministic and thread-safe (no shared state).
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
#include "job/messages.h"
#include "job/strict_json.h"

namespace procbake {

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

}  // namespace procbake
