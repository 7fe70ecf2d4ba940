// engine/util.h: the one copy of the small helpers (times, case folding, names).
#include <catch2/catch.hpp>

#include "engine/util.h"

using namespace procbake;

TEST_CASE("iso_time writes UTC with or without milliseconds, and nothing for an unset time", "[util]")
{
    // 1e9 s after the epoch is 2001-09-09 01:46:40 UTC (the "billennium").
    CHECK(iso_time(1e9) == "2001-09-09T01:46:40.000Z");
    CHECK(iso_time(1e9 + 0.25) == "2001-09-09T01:46:40.250Z");
    CHECK(iso_time(1e9 + 0.999, false) == "2001-09-09T01:46:40Z");  // truncated, not rounded
    CHECK(iso_time(86400.0 * 365, false) == "1971-01-01T00:00:00Z");
    CHECK(iso_time(0).empty());
    CHECK(iso_time(-5).empty());
}

TEST_CASE("ascii_lower lowers A-Z only", "[util]")
{
    CHECK(ascii_lower("Content-TYPE") == "content-type");
    CHECK(ascii_lower("#3F5FBF") == "#3f5fbf");
    CHECK(ascii_lower("\xC3\x89t\xC3\xA9") == "\xC3\x89t\xC3\xA9");  // UTF-8 bytes untouched
    CHECK(ascii_lower("").empty());
}

TEST_CASE("is_safe_name takes 1 to 64 of [A-Za-z0-9_.-], never starting with a dot", "[util]")
{
    CHECK(is_safe_name("j0a1b2c3"));
    CHECK(is_safe_name("team_a-1.v2"));
    CHECK(is_safe_name(std::string(64, 'a')));
    CHECK_FALSE(is_safe_name(std::string(65, 'a')));
    CHECK_FALSE(is_safe_name(""));
    CHECK_FALSE(is_safe_name("."));
    CHECK_FALSE(is_safe_name(".."));
    CHECK_FALSE(is_safe_name(".hidden"));
    CHECK_FALSE(is_safe_name("a/b"));
    CHECK_FALSE(is_safe_name("a b"));
    CHECK_FALSE(is_safe_name("a'b"));
    CHECK_FALSE(is_safe_name("caf\xC3\xA9"));
}

TEST_CASE("seconds_since is non-negative and unix_now_s is after 2020", "[util]")
{
    auto t0 = Clock::now();
    CHECK(seconds_since(t0) >= 0.0);
    CHECK(unix_now_s() > 1577836800.0);  // 2020-01-01T00:00:00Z
}
