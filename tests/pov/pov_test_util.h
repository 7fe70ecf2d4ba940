#pragma once
// Helpers shared by the POV-Ray tests (pov_test.cpp, sandbox_test.cpp).
#include <unistd.h>

#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>

namespace procbake::test {

/// CTest's SKIP_RETURN_CODE for the POV suites (tests/CMakeLists.txt).
inline constexpr int kSkipExitCode = 77;

/// The POV render tests need povray and bubblewrap: without them they FAIL (CI and
/// scripts/deps.sh install both). The only way to skip is asking for it: with
/// PROCBAKE_SKIP_POV=1 this prints SKIPPED and exits with kSkipExitCode, which CTest
/// counts as skipped. Returns "" when the tools are there, else what is missing.
inline std::string pov_tools_missing(bool have_povray, bool have_bwrap)
{
    if (const char* e = std::getenv("PROCBAKE_SKIP_POV"); e && std::string(e) == "1") {
        std::printf("SKIPPED: PROCBAKE_SKIP_POV=1 (POV-Ray render tests deliberately not run)\n");
        std::fflush(stdout);
        std::_Exit(kSkipExitCode);
    }
    std::string missing;
    if (!have_povray)
        missing += "povray (POV-Ray 3.7) ";
    if (!have_bwrap)
        missing += "bwrap (bubblewrap) ";
    return missing.empty() ? missing
                           : missing + "not installed: run scripts/deps.sh, or set PROCBAKE_SKIP_POV=1 to skip";
}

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
