#pragma once
/// Small helpers every layer uses (engine, job library, daemon, clients), one copy each:
/// clocks, ISO 8601 times, ASCII case folding and the one name checker. Thread-safe,
/// no global state.
#include <chrono>
#include <ctime>
#include <string>

namespace procbake {

using Clock = std::chrono::steady_clock;

/// Seconds elapsed since `t0` on the monotonic clock (≥ 0).
inline double seconds_since(Clock::time_point t0)
{
    return std::chrono::duration<double>(Clock::now() - t0).count();
}

/// CPU time of the whole process (every thread), seconds (≥ 0): a stage's cost that the
/// load of other processes on the machine disturbs less than its wall time.
inline double process_cpu_seconds()
{
    timespec ts{};
    clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &ts);
    return static_cast<double>(ts.tv_sec) + 1e-9 * static_cast<double>(ts.tv_nsec);
}

/// The wall clock as seconds since the Unix epoch (fractional).
inline double unix_now_s()
{
    return std::chrono::duration<double>(std::chrono::system_clock::now().time_since_epoch()).count();
}

/// `unix_s` (seconds since the epoch) as ISO 8601 UTC: "2026-12-17T05:30:00.123Z" with
/// `millis`, "2026-12-17T05:30:00Z" without (truncated, not rounded); "" for unix_s ≤ 0
/// (a time not set).
std::string iso_time(double unix_s, bool millis = true);

/// `s` with ASCII A–Z lowered (other bytes, UTF-8 included, unchanged; no locale).
std::string ascii_lower(std::string s);

/// The one checker for names that become paths, URL segments or shell words (job ids,
/// tenant names): 1 to 64 of [A-Za-z0-9_.-], not starting with '.' (so never "." or
/// ".." or a hidden file).
bool is_safe_name(const std::string& s);

}  // namespace procbake
