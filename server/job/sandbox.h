#pragma once
/// Running POV-Ray on an emitted scene inside a sandbox (SPEC §8 "Safety"): POV-Ray's own
/// file-I/O restrictions are not enforced on Linux, so a scene could read and write
/// anywhere. The render runs under bubblewrap with a read-only system (/usr and POV-Ray's
/// configuration only), the scene folder as the only writable path, every namespace
/// unshared (no network), all capabilities dropped, a clean environment (LC_ALL=C), and
/// wall-time, CPU-time, memory and file-size limits.
///
/// Threads: run_sandboxed blocks the calling thread; several may run at once.
#include <cstdint>
#include <string>
#include <vector>

namespace procbake {

enum class SandboxOutcome {
    ok,  ///< the program ran and exited with status 0
    failed,  ///< it ran and failed (non-zero exit, signal, limit)
    timed_out,  ///< killed at the wall-time limit
    unavailable  ///< bwrap or the program is missing, or the sandbox cannot start here
};
const char* to_string(SandboxOutcome o);

struct SandboxLimits {
    double wall_seconds = 300;  ///< killed after this
    int64_t memory_bytes = int64_t(4) << 30;  ///< RLIMIT_AS of the sandboxed tree
    int64_t file_bytes = int64_t(1) << 30;  ///< RLIMIT_FSIZE: largest file it may write
};

struct SandboxResult {
    SandboxOutcome outcome = SandboxOutcome::unavailable;
    int exit_code = -1;  ///< exit status, or 128 + signal
    double seconds = 0;
    std::string message;  ///< why, for anything but ok
    std::string log_tail;  ///< last lines of the program's stdout + stderr (≤ 8 KiB)
};

/// Path of an executable found on PATH (then /usr/bin, /bin); empty when missing.
/// `name` is a fixed program name ("povray", "bwrap"), never user text.
std::string find_executable(const std::string& name);

/// Runs `program` (an absolute path found by find_executable) with `args` inside the
/// sandbox, its working directory the folder `work_dir`, bound read-write as /job.
/// Nothing outside /job is writable inside; /tmp does not exist.
SandboxResult run_sandboxed(const std::string& program, const std::vector<std::string>& args,
                            const std::string& work_dir, const SandboxLimits& limits = {});

}  // namespace procbake
