#include "engine/util.h"

#include <cmath>
#include <cstdio>
#include <ctime>

namespace procbake {

std::string iso_time(double unix_s, bool millis)
{
    if (unix_s <= 0)
        return "";
    std::time_t t = std::time_t(unix_s);
    std::tm tm{};
    gmtime_r(&t, &tm);
    char buf[96];
    if (millis)
        std::snprintf(buf, sizeof buf, "%04d-%02d-%02dT%02d:%02d:%02d.%03dZ", tm.tm_year + 1900, tm.tm_mon + 1,
                      tm.tm_mday, tm.tm_hour, tm.tm_min, tm.tm_sec, int(std::fmod(unix_s, 1.0) * 1000));
    else
        std::strftime(buf, sizeof buf, "%Y-%m-%dT%H:%M:%SZ", &tm);
    return buf;
}

std::string ascii_lower(std::string s)
{
    for (auto& c : s)
        if (c >= 'A' && c <= 'Z')
            c = char(c - 'A' + 'a');
    return s;
}

bool is_safe_name(const std::string& s)
{
    if (s.empty() || s.size() > 64 || s[0] == '.')
        return false;
    for (char c : s) {
        const bool alnum = (c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') || (c >= '0' && c <= '9');
        if (!(alnum || c == '_' || c == '-' || c == '.'))
            return false;
    }
    return true;
}

}  // namespace procbake
