#include "problem.h"

#include <cctype>

namespace procbake {

Problem problem(int status, std::string slug, std::string title, std::string field, std::string detail)
{
    return Problem{status, std::move(slug), std::move(title), std::move(detail), std::move(field), {}, false};
}

Problem from_error(const Error& e)
{
    switch (e.kind) {
        case ErrorKind::too_large:
            return problem(413, "too-large", "Over a limit", e.field, e.message);
        case ErrorKind::invalid_input:
            return problem(422, "invalid-input", "Invalid input", e.field, e.message);
        case ErrorKind::io:
            return problem(422, "invalid-input", "Invalid input", e.field, e.message);
        case ErrorKind::canceled:
            return problem(503, "canceled", "Canceled", e.field, e.message);
        default:
            return problem(500, "internal", "Internal error", e.field, "internal error; see the server log");
    }
}

std::string dump_json(const nlohmann::json& j, int indent)
{
    return j.dump(indent, ' ', false, nlohmann::json::error_handler_t::replace);
}

}  // namespace procbake
