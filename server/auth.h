#pragma once
/// Bearer tokens → tenants, from a token file (`token tenant` per line, `#` comments).
/// Tokens are kept only as sha256 digests, so a lookup's timing says nothing about
/// how much of a guess was right. Thread-safe; reload() swaps the table atomically
/// (SIGHUP), keeping the old one when the new file is bad.
#include <map>
#include <mutex>
#include <optional>
#include <shared_mutex>
#include <string>

#include "engine/status.h"
#include "engine/util.h"

namespace procbake {

class TokenStore {
public:
    /// Reads `path`. Errors name the file's line; the token itself is never printed.
    Status load(const std::string& path);
    Status reload() { return load(m_path); }
    /// The tenant of an `Authorization` header value ("Bearer TOKEN"), if any.
    std::optional<std::string> tenant_of_header(const std::string& authorization) const;
    size_t size() const;

private:
    mutable std::shared_mutex m_mutex;
    std::map<std::string, std::string> m_tenant_by_digest;
    std::string m_path;
};

// Tenant names and job ids are checked by is_safe_name (engine/util.h).

}  // namespace procbake
