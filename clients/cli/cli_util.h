#pragma once
// Small helpers shared by the CLI's commands (remote mode, batches).
#include <cstdint>
#include <fstream>
#include <sstream>
#include <string>

#include <nlohmann/json.hpp>

namespace procbake::cli {

/// Whole file into `out`; false when it cannot be read.
inline bool read_file(const std::string& path, std::string& out)
{
    std::ifstream f(path, std::ios::binary);
    if (!f)
        return false;
    std::stringstream ss;
    ss << f.rdbuf();
    out = ss.str();
    return !f.bad();
}

// Reading JSON that came from a server or a file: a missing key, a wrong type or a
// document that is no object gives the fallback (json::value() would throw type_error).
inline std::string json_string(const nlohmann::json& j, const char* key)
{
    if (!j.is_object())
        return "";
    auto it = j.find(key);
    return it != j.end() && it->is_string() ? it->get<std::string>() : std::string();
}

inline double json_number(const nlohmann::json& j, const char* key, double fallback)
{
    if (!j.is_object())
        return fallback;
    auto it = j.find(key);
    return it != j.end() && it->is_number() ? it->get<double>() : fallback;
}

inline int64_t json_integer(const nlohmann::json& j, const char* key, int64_t fallback)
{
    if (!j.is_object())
        return fallback;
    auto it = j.find(key);
    return it != j.end() && it->is_number_integer() ? it->get<int64_t>() : fallback;
}

}  // namespace procbake::cli
