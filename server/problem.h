#pragma once
/// Problems (RFC 9457): every error the HTTP API returns, as a plain value. No httplib
/// here: the submission parser builds them too, and http_guard.cpp writes them out.
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include <nlohmann/json.hpp>

#include "engine/status.h"
#include "engine/util.h"

namespace procbake {

struct Problem {
    int status = 500;
    std::string slug;  ///< last part of `type`
    std::string title;
    std::string detail;  ///< names the field, the value and what is allowed
    std::string field;
    std::vector<std::pair<std::string, std::string>> headers;
    bool close = false;  ///< the connection cannot be reused (unread body)
};

Problem problem(int status, std::string slug, std::string title, std::string field, std::string detail);

/// The problem for an engine or job-library error: too_large 413, invalid_input/io 422,
/// canceled 503, anything else 500 with no detail beyond "see the server log".
Problem from_error(const Error& e);

/// Every JSON answer is written with this: invalid UTF-8 is replaced, never thrown.
std::string dump_json(const nlohmann::json& j, int indent = -1);

// ascii_lower (header names and values): engine/util.h.

}  // namespace procbake
