#pragma once
// Helpers shared by the POV-Ray tests (pov_test.cpp, sandbox_test.cpp).
#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>

namespace procbake::test {

/// An empty folder <tmp>/<prefix><pid>/<name>, made anew.
inline std::filesystem::path scratch(const std::string& prefix, const std::string& name)
{
    std::filesystem::path d = std::filesystem::temp_directory_path() / (prefix + std::to_string(::getpid())) / name;
    std::filesystem::remove_all(d);
    std::filesystem::create_directories(d);
    return d;
}

inline std::string read_text(const std::filesystem::path& p)
{
    std::ifstream f(p, std::ios::binary);
    std::stringstream s;
    s << f.rdbuf();
    return s.str();
}

}  // namespace procbake::test
