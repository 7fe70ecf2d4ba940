#include "auth.h"

#include <fstream>
#include <sstream>

#include "job/durable_file.h"

namespace procbake {

Status TokenStore::load(const std::string& path)
{
    std::ifstream f(path);
    if (!f)
        return Error{ErrorKind::io, "tokens", "tokens \"" + path + "\": cannot be read"};
    std::map<std::string, std::string> table;
    std::string line;
    int n = 0;
    while (std::getline(f, line)) {
        ++n;
        if (auto hash = line.find('#'); hash != std::string::npos)
            line.resize(hash);
        std::istringstream in(line);
        std::string token, tenant, extra;
        if (!(in >> token))
            continue;
        std::string where = path + ":" + std::to_string(n) + ": ";
        if (!(in >> tenant) || (in >> extra))
            return invalid("tokens", where + "must be `token tenant`");
        if (token.size() < 16)
            return invalid("tokens", where + "token: must be at least 16 characters");
        if (!is_safe_name(tenant))
            return invalid("tokens", where + "tenant \"" + tenant + "\": must match [A-Za-z0-9_.-]{1,64}");
        table[sha256_hex(token)] = tenant;
    }
    std::unique_lock lock(m_mutex);
    m_tenant_by_digest = std::move(table);
    m_path = path;
    return {};
}

std::optional<std::string> TokenStore::tenant_of_header(const std::string& authorization) const
{
    const std::string prefix = "Bearer ";
    if (authorization.size() <= prefix.size() || authorization.compare(0, prefix.size(), prefix) != 0)
        return std::nullopt;
    std::string digest = sha256_hex(authorization.substr(prefix.size()));
    std::shared_lock lock(m_mutex);
    auto it = m_tenant_by_digest.find(digest);
    if (it == m_tenant_by_digest.end())
        return std::nullopt;
    return it->second;
}

size_t TokenStore::size() const
{
    std::shared_lock lock(m_mutex);
    return m_tenant_by_digest.size();
}

}  // namespace procbake
