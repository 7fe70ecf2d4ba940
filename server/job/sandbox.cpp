#include "job/sandbox.h"

#include <fcntl.h>
#include <poll.h>
#include <signal.h>
#include <sys/resource.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <filesystem>

namespace procbake {

namespace fs = std::filesystem;

namespace {

bool is_executable(const std::string& p)
{
    struct stat st;
    return ::stat(p.c_str(), &st) == 0 && S_ISREG(st.st_mode) && ::access(p.c_str(), X_OK) == 0;
}

void keep_tail(std::string& log, const char* data, size_t n)
{
    constexpr size_t kMax = 8192;
    log.append(data, n);
    if (log.size() > 2 * kMax)
        log.erase(0, log.size() - kMax);
}

// The bubblewrap command line: read-only /usr (and the merged-/usr links or folders),
// POV-Ray's configuration and the loader cache from /etc, fresh /dev and /proc, the
// work folder read-write at /job, everything else absent; the root itself read-only.
std::vector<std::string> bwrap_args(const std::string& bwrap, const std::string& program,
                                    const std::vector<std::string>& args, const std::string& work_dir)
{
    std::vector<std::string> a = {
        bwrap, "--unshare-all", "--die-with-parent", "--new-session", "--cap-drop", "ALL", "--ro-bind", "/usr", "/usr"};
    for (const char* top : {"/bin", "/sbin", "/lib", "/lib32", "/lib64", "/libx32"}) {
        std::error_code ec;
        auto st = fs::symlink_status(top, ec);
        if (ec)
            continue;
        if (fs::is_symlink(st)) {
            auto target = fs::read_symlink(top, ec);
            if (!ec)
                a.insert(a.end(), {"--symlink", target.string(), top});
        } else if (fs::is_directory(st)) {
            a.insert(a.end(), {"--ro-bind", top, top});
        }
    }
    for (const char* etc : {"/etc/povray", "/etc/ld.so.cache", "/etc/ld.so.conf", "/etc/ld.so.conf.d"})
        a.insert(a.end(), {"--ro-bind-try", etc, etc});
    // A program outside /usr (a local build) needs its folder too, read-only.
    std::string dir = fs::path(program).parent_path().string();
    if (dir.rfind("/usr/", 0) != 0)
        a.insert(a.end(), {"--ro-bind", dir, dir});
    a.insert(a.end(),
             {"--dev", "/dev",          "--proc",   "/proc",      "--bind",       work_dir, "/job", "--remount-ro",
              "/",     "--chdir",       "/job",     "--clearenv", "--setenv",     "LC_ALL", "C",    "--setenv",
              "PATH",  "/usr/bin:/bin", "--setenv", "HOME",       "/nonexistent", "--",     program});
    a.insert(a.end(), args.begin(), args.end());
    return a;
}

// The forked child: its own process group, stdin from /dev/null, stdout and stderr into
// the pipe, no other descriptors, the limits, then exec. Only exec-safe calls.
[[noreturn]] void exec_child(int out_fd, rlim_t mem, rlim_t fsize, rlim_t cpu, char** argv, char** envp)
{
    ::setpgid(0, 0);
    int devnull = ::open("/dev/null", O_RDONLY);
    if (devnull >= 0)
        ::dup2(devnull, 0);
    ::dup2(out_fd, 1);
    ::dup2(out_fd, 2);
    ::close_range(3, ~0U, 0);
    struct rlimit r;
    r.rlim_cur = r.rlim_max = mem;
    ::setrlimit(RLIMIT_AS, &r);
    r.rlim_cur = r.rlim_max = fsize;
    ::setrlimit(RLIMIT_FSIZE, &r);
    r.rlim_cur = r.rlim_max = cpu;
    ::setrlimit(RLIMIT_CPU, &r);
    r.rlim_cur = r.rlim_max = 0;
    ::setrlimit(RLIMIT_CORE, &r);
    ::execve(argv[0], argv, envp);
    ::_exit(127);
}

}  // namespace

const char* to_string(SandboxOutcome o)
{
    switch (o) {
        case SandboxOutcome::ok:
            return "ok";
        case SandboxOutcome::failed:
            return "failed";
        case SandboxOutcome::timed_out:
            return "timed_out";
        case SandboxOutcome::unavailable:
            return "unavailable";
    }
    return "unavailable";
}

std::string find_executable(const std::string& name)
{
    if (name.empty() || name.find('/') != std::string::npos)
        return {};
    std::string path = std::getenv("PATH") ? std::getenv("PATH") : "";
    path += ":/usr/bin:/bin";
    size_t pos = 0;
    while (pos <= path.size()) {
        size_t end = path.find(':', pos);
        if (end == std::string::npos)
            end = path.size();
        std::string dir = path.substr(pos, end - pos);
        if (!dir.empty() && dir[0] == '/') {
            std::error_code ec;
            std::string p = fs::weakly_canonical(fs::path(dir) / name, ec).string();
            if (!ec && is_executable(p))
                return p;
        }
        pos = end + 1;
    }
    return {};
}

namespace {

/// Waits for the child `pid` (its own process group), reading its output from `fd` into
/// the bounded `log_tail`; kills the group with SIGKILL once `deadline` passes (then
/// `timed_out`). Closes `fd`; returns the waitpid status.
int wait_collecting(pid_t pid, int fd,
                    std::chrono::time_point<std::chrono::steady_clock, std::chrono::duration<double>> deadline,
                    std::string& log_tail, bool& timed_out)
{
    using Clock = std::chrono::steady_clock;
    bool eof = false;
    int status = 0;
    bool exited = false;
    char buf[4096];
    while (!exited) {
        if (!eof) {
            struct pollfd p {
                fd, POLLIN, 0
            };
            if (::poll(&p, 1, 100) > 0) {
                ssize_t k = ::read(fd, buf, sizeof buf);
                if (k > 0)
                    keep_tail(log_tail, buf, static_cast<size_t>(k));
                else if (k == 0)
                    eof = true;
            }
        } else {
            ::usleep(20000);
        }
        pid_t w = ::waitpid(pid, &status, WNOHANG);
        if (w == pid)
            exited = true;
        else if (Clock::now() > deadline && !timed_out) {
            timed_out = true;
            ::kill(-pid, SIGKILL);
        }
    }
    // Drain what is left (bounded: the writers are gone).
    for (int i = 0; i < 64 && !eof; ++i) {
        ssize_t k = ::read(fd, buf, sizeof buf);
        if (k <= 0)
            break;
        keep_tail(log_tail, buf, static_cast<size_t>(k));
    }
    ::close(fd);
    if (log_tail.size() > 8192)
        log_tail.erase(0, log_tail.size() - 8192);
    return status;
}

}  // namespace

SandboxResult run_sandboxed(const std::string& program, const std::vector<std::string>& args,
                            const std::string& work_dir, const SandboxLimits& limits)
{
    using Clock = std::chrono::steady_clock;
    SandboxResult res;
    const std::string bwrap = find_executable("bwrap");
    if (bwrap.empty()) {
        res.message = "bwrap (bubblewrap) is not installed: renders run only inside its sandbox";
        return res;
    }
    if (program.empty() || program[0] != '/' || !is_executable(program)) {
        res.message = "the renderer is not installed";
        return res;
    }
    std::error_code ec;
    std::string dir = fs::canonical(work_dir, ec).string();
    if (ec || !fs::is_directory(dir)) {
        res.outcome = SandboxOutcome::failed;
        res.message = "the scene folder does not exist";
        return res;
    }

    // Everything the child needs is built before fork: after it, only exec-safe calls.
    std::vector<std::string> argv_s = bwrap_args(bwrap, program, args, dir);
    std::vector<char*> argv;
    for (auto& s : argv_s)
        argv.push_back(s.data());
    argv.push_back(nullptr);
    char env_locale[] = "LC_ALL=C";
    char env_path[] = "PATH=/usr/bin:/bin";
    char* envp[] = {env_locale, env_path, nullptr};
    const rlim_t mem = static_cast<rlim_t>(limits.memory_bytes);
    const rlim_t fsize = static_cast<rlim_t>(limits.file_bytes);
    // CPU time adds up over threads: allow a few busy threads for the whole wall time.
    const rlim_t cpu = static_cast<rlim_t>(std::ceil(limits.wall_seconds * 4 + 5));

    int pipefd[2];
    if (::pipe2(pipefd, O_CLOEXEC) != 0) {
        res.outcome = SandboxOutcome::failed;
        res.message = "cannot create a pipe";
        return res;
    }
    auto t0 = Clock::now();
    pid_t pid = ::fork();
    if (pid < 0) {
        ::close(pipefd[0]);
        ::close(pipefd[1]);
        res.outcome = SandboxOutcome::failed;
        res.message = "cannot fork";
        return res;
    }
    if (pid == 0)
        exec_child(pipefd[1], mem, fsize, cpu, argv.data(), envp);
    ::setpgid(pid, pid);  // both sides set it: no race with the kill below
    ::close(pipefd[1]);

    bool timed_out = false;
    const int status = wait_collecting(pid, pipefd[0], t0 + std::chrono::duration<double>(limits.wall_seconds),
                                       res.log_tail, timed_out);
    res.seconds = std::chrono::duration<double>(Clock::now() - t0).count();
    res.exit_code = WIFEXITED(status) ? WEXITSTATUS(status) : 128 + (WIFSIGNALED(status) ? WTERMSIG(status) : 0);
    if (timed_out) {
        res.outcome = SandboxOutcome::timed_out;
        res.message = "killed at the time limit";
    } else if (WIFEXITED(status) && WEXITSTATUS(status) == 0) {
        res.outcome = SandboxOutcome::ok;
    } else if (res.log_tail.rfind("bwrap:", 0) == 0) {
        // bwrap itself could not build the sandbox (no namespaces here, say).
        res.outcome = SandboxOutcome::unavailable;
        res.message = "the sandbox cannot start here: " + res.log_tail.substr(0, res.log_tail.find('\n'));
    } else {
        res.outcome = SandboxOutcome::failed;
        res.message = "the renderer failed (exit status " + std::to_string(res.exit_code) + ")";
    }
    return res;
}

}  // namespace procbake
