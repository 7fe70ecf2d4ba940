#include "slurm_backend.h"

#include <fcntl.h>
#include <poll.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <cctype>
#include <chrono>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <optional>
#include <sstream>
#include <thread>

#include <spdlog/spdlog.h>

#include "engine/util.h"
#include "job/tiles.h"

namespace procbake {

namespace fs = std::filesystem;

namespace {

// Single-quoted for /bin/sh; config.cpp allows no quote in these paths, this is
// belt and braces.
std::string sh_quote(const std::string& s)
{
    std::string q = "'";
    for (char c : s)
        q += c == '\'' ? std::string("'\\''") : std::string(1, c);
    return q + "'";
}

// Tasks in these states will not write their tile any more.
bool finished_state(const std::string& s)
{
    static const char* done[] = {"COMPLETED", "FAILED",    "CANCELLED",     "TIMEOUT",  "NODE_FAIL",
                                 "PREEMPTED", "BOOT_FAIL", "OUT_OF_MEMORY", "DEADLINE", "SPECIAL_EXIT"};
    for (const char* d : done)
        if (s.rfind(d, 0) == 0)
            return true;
    return false;
}

// Copies the uploads to shared storage (temp → rename), skipping files already
// there.
Status stage_inputs(const std::string& from, const fs::path& to)
{
    std::error_code ec;
    fs::create_directories(to, ec);
    for (const auto& e : fs::directory_iterator(from, ec)) {
        if (!e.is_regular_file())
            continue;
        fs::path dst = to / e.path().filename();
        std::error_code ec2;
        if (fs::exists(dst, ec2) && fs::file_size(dst, ec2) == e.file_size())
            continue;
        fs::path tmp = to / ("." + e.path().filename().string() + ".tmp-stage");
        fs::copy_file(e.path(), tmp, fs::copy_options::overwrite_existing, ec2);
        if (!ec2)
            fs::rename(tmp, dst, ec2);
        if (ec2)
            return Error{ErrorKind::io, "",
                         "cannot copy the job's input " + e.path().filename().string() + " to shared storage"};
    }
    if (ec)
        return Error{ErrorKind::io, "", "cannot list the job's inputs"};
    return {};
}

}  // namespace

CommandResult run_command(const std::vector<std::string>& argv, int timeout_s)
{
    CommandResult r;
    int out_pipe[2], err_pipe[2];
    if (::pipe2(out_pipe, O_CLOEXEC) != 0)
        return r;
    if (::pipe2(err_pipe, O_CLOEXEC) != 0) {
        ::close(out_pipe[0]);
        ::close(out_pipe[1]);
        return r;
    }
    std::vector<char*> args;
    for (const auto& a : argv)
        args.push_back(const_cast<char*>(a.c_str()));
    args.push_back(nullptr);
    pid_t pid = ::fork();
    if (pid == 0) {
        ::dup2(out_pipe[1], 1);
        ::dup2(err_pipe[1], 2);
        int devnull = ::open("/dev/null", O_RDONLY);
        if (devnull >= 0)
            ::dup2(devnull, 0);
        // The daemon blocks its signals for sigwait; the child must not inherit
        // that.
        sigset_t none;
        sigemptyset(&none);
        pthread_sigmask(SIG_SETMASK, &none, nullptr);
        ::execvp(args[0], args.data());
        ::_exit(127);
    }
    ::close(out_pipe[1]);
    ::close(err_pipe[1]);
    if (pid < 0) {
        ::close(out_pipe[0]);
        ::close(err_pipe[0]);
        return r;
    }
    auto deadline = Clock::now() + std::chrono::seconds(timeout_s);
    pollfd fds[2] = {{out_pipe[0], POLLIN, 0}, {err_pipe[0], POLLIN, 0}};
    std::string* bufs[2] = {&r.out, &r.err};
    int open_fds = 2;
    bool timed_out = false;
    while (open_fds > 0) {
        int ms = int(std::chrono::duration_cast<std::chrono::milliseconds>(deadline - Clock::now()).count());
        if (ms <= 0) {
            timed_out = true;
            break;
        }
        if (::poll(fds, 2, ms) < 0 && errno != EINTR)
            break;
        for (int i = 0; i < 2; ++i) {
            if (fds[i].fd < 0 || !(fds[i].revents & (POLLIN | POLLHUP | POLLERR)))
                continue;
            char buf[4096];
            ssize_t n = ::read(fds[i].fd, buf, sizeof buf);
            if (n > 0) {
                bufs[i]->append(buf, size_t(n));
            } else {
                ::close(fds[i].fd);
                fds[i].fd = -1;
                --open_fds;
            }
        }
    }
    for (auto& f : fds)
        if (f.fd >= 0)
            ::close(f.fd);
    if (timed_out)
        ::kill(pid, SIGKILL);
    int status = 0;
    ::waitpid(pid, &status, 0);
    r.status = timed_out ? -1 : WIFEXITED(status) ? WEXITSTATUS(status) : -1;
    return r;
}

std::string array_ranges(const std::vector<int>& v)
{
    std::string s;
    for (size_t i = 0; i < v.size();) {
        size_t j = i;
        while (j + 1 < v.size() && v[j + 1] == v[j] + 1)
            ++j;
        if (!s.empty())
            s += ",";
        s += std::to_string(v[i]);
        if (j > i)
            s += "-" + std::to_string(v[j]);
        i = j + 1;
    }
    return s;
}

SlurmBackend::SlurmBackend(const ServerConfig& cfg) : m_cfg(cfg)
{
    m_procbake = cfg.slurm_procbake;
    if (m_procbake.empty()) {
        std::error_code ec;
        fs::path self = fs::read_symlink("/proc/self/exe", ec);
        // Build tree: build/server/procbaked next to build/clients/cli/procbake;
        // installed: same bin/.
        for (fs::path p : {self.parent_path() / "procbake", self.parent_path().parent_path() / "clients/cli/procbake"})
            if (!ec && fs::exists(p)) {
                m_procbake = p.string();
                break;
            }
    }
}

Status SlurmBackend::check()
{
    if (m_procbake.empty() || !fs::exists(m_procbake))
        return Error{ErrorKind::invalid_input, "slurm-procbake",
                     "slurm-procbake \"" + m_procbake + "\": procbake not found; set --slurm-procbake PATH"};
    std::error_code ec;
    fs::create_directories(fs::path(m_cfg.shared_dir) / "jobs", ec);
    if (ec)
        return Error{ErrorKind::io, "shared", "shared \"" + m_cfg.shared_dir + "\": cannot create jobs/ there"};
    CommandResult r = run_command({"scontrol", "show", "config"}, 20);
    if (r.status != 0)
        return Error{ErrorKind::io, "backend",
                     "scontrol show config failed (is slurmctld reachable? SLURM_CONF?): " + r.err.substr(0, 300)};
    std::istringstream in(r.out);
    std::string line;
    while (std::getline(in, line))
        if (line.rfind("MaxArraySize", 0) == 0) {
            auto eq = line.find('=');
            if (eq != std::string::npos)
                m_max_array = std::atoll(line.c_str() + eq + 1);
        }
    spdlog::info(
        "slurm backend: shared {} procbake {} tile {} max tasks {} "
        "MaxArraySize {}",
        m_cfg.shared_dir, m_procbake, m_cfg.tile_size, m_cfg.slurm_max_tasks, m_max_array);
    return {};
}

SlurmBackend::Tasks SlurmBackend::query(const std::string& slurm_name) const
{
    Tasks t;
    CommandResult r = run_command({"squeue", "--noheader", "--array", "--name=" + slurm_name, "--format=%F %K %T"}, 30);
    if (r.status != 0) {
        spdlog::warn("squeue failed ({}): {}", r.status, r.err.substr(0, 200));
        return t;
    }
    t.ok = true;
    std::istringstream in(r.out);
    std::string array_id, index, state;
    while (in >> array_id >> index >> state) {
        t.array_ids.insert(array_id);
        if (finished_state(state))
            continue;
        char* end = nullptr;
        long i = std::strtol(index.c_str(), &end, 10);
        if (*end == '\0' && i >= 0)
            t.state[int(i)] = state;
    }
    return t;
}

std::string SlurmBackend::task_detail(const std::string& array_id, int index) const
{
    CommandResult r = run_command({"scontrol", "show", "job", "-o", array_id + "_" + std::to_string(index)}, 10);
    if (r.status != 0)
        return "no record";
    std::string d;
    for (const char* key : {"JobState=", "ExitCode=", "Reason="}) {
        auto p = r.out.find(key);
        if (p != std::string::npos)
            d += (d.empty() ? "" : " ") + r.out.substr(p, r.out.find(' ', p) - p);
    }
    return d;
}

Result<std::string> SlurmBackend::submit(const std::string& id, const std::string& dir,
                                         const std::vector<int>& indices) const
{
    std::vector<std::string> argv = {"sbatch",
                                     "--parsable",
                                     "--array=" + array_ranges(indices) + "%" + std::to_string(m_cfg.slurm_max_tasks),
                                     "--requeue",
                                     "--job-name=procbake-" + id,
                                     "--output=" + dir + "/slurm/task-%A_%a.log",
                                     "--chdir=" + dir,
                                     "--cpus-per-task=" + std::to_string(m_cfg.slurm_cpus_per_task),
                                     "--mem=" + std::to_string(m_cfg.slurm_mem_mb)};
    if (m_cfg.slurm_time_limit_min > 0)
        argv.push_back("--time=" + std::to_string(m_cfg.slurm_time_limit_min));
    if (!m_cfg.slurm_partition.empty())
        argv.push_back("--partition=" + m_cfg.slurm_partition);
    if (!m_cfg.slurm_account.empty())
        argv.push_back("--account=" + m_cfg.slurm_account);
    argv.push_back(dir + "/slurm/bake-tile.sh");
    CommandResult r = run_command(argv, 60);
    std::string jid;
    for (char c : r.out) {
        if (!std::isdigit(static_cast<unsigned char>(c)))
            break;
        jid += c;
    }
    if (r.status != 0 || jid.empty())
        return Error{ErrorKind::io, "", "sbatch refused the tile tasks: " + r.err.substr(0, 300)};
    return jid;
}

void SlurmBackend::cancel_all(const std::string& slurm_name) const
{
    run_command({"scancel", "--name=" + slurm_name}, 30);
    // Wait until Slurm has let go of the tasks, so none writes after we clean up.
    auto t0 = Clock::now();
    while (seconds_since(t0) < 60) {
        Tasks t = query(slurm_name);
        if (t.ok && t.state.empty())
            return;
        std::this_thread::sleep_for(std::chrono::milliseconds(300));
    }
    spdlog::warn("{}: tasks still listed 60 s after scancel", slurm_name);
}

/// What the poll loop knows of each tile and what it did, for the report.
struct SlurmBackend::Watch {
    explicit Watch(int n) : done(size_t(n), false), absent(size_t(n), 0), attempts(size_t(n), 0) {}
    std::vector<bool> done;
    std::vector<int> absent, attempts;
    std::vector<std::string> array_ids;
    int done_count = 0, submissions = 0, resubmitted_tiles = 0, corrupt_tiles = 0;
    bool first = true;
    // The planes the tiles hold, from the first tile's header (a one-pixel bake
    // would cost the LUTs again); the assembly verifies every tile against the
    // job's own planes.
    std::optional<TilePlanes> planes;
};

Result<TileManifest> SlurmBackend::stage_job(const BackendJob& j, const std::string& sdir) const
{
    const fs::path dir = sdir;
    std::error_code ec;
    fs::create_directories(dir / "slurm", ec);
    fs::create_directories(dir / "tiles", ec);
    if (Status s = stage_inputs(j.input_dir, dir / "input"); !s)
        return s.error();
    if (Status s = write_file_atomic(sdir, "job.json", j.job_json); !s)
        return s.error();

    // The grid: kept from an earlier attempt (a restart must not change it), else
    // new. The job is checked here (inputs, plan, error budget) with a one-pixel
    // bake, so an invalid job fails with its field named before anything is
    // submitted.
    auto manifest = read_manifest(sdir);
    if (!manifest) {
        auto ji = read_job_inputs(*j.job, j.opt);
        if (!ji)
            return ji.error();
        BakeOptions bo;
        bo.region = Region{0, 0, 1, 1};
        bo.threads = j.opt.threads;
        auto probe = bake_measured(*j.job, ji->view(), bo, j.opt.parse_limits.max_lut_size);
        if (!probe)
            return probe.error();
        TileManifest m;
        m.job_id = j.id;
        m.grid = {probe->result.plan.out_w, probe->result.plan.out_h, m_cfg.tile_size};
        m.read_limits = j.opt.read_limits;
        m.parse_limits = j.opt.parse_limits;
        if (Status s = write_manifest(sdir, m); !s)
            return s.error();
        manifest = m;
    }
    const TileGrid grid = manifest->grid;
    const int n = grid.count();
    if (n > m_max_array - 1)
        return Error{ErrorKind::too_large, "tile-size",
                     "job " + grid.to_string() + ": " + std::to_string(n) + " tiles, the cluster's MaxArraySize is " +
                         std::to_string(m_max_array) + "; raise tile-size or MaxArraySize"};
    const std::string script =
        "#!/bin/sh\n# Written by procbaked (docs/cluster.md): array task i bakes "
        "tile i.\nexec " +
        sh_quote(m_procbake) + " bake-tile " + sh_quote(sdir) + " --tile \"$SLURM_ARRAY_TASK_ID\" --threads " +
        std::to_string(m_cfg.slurm_cpus_per_task) + "\n";
    if (Status s = write_file_atomic(sdir, "slurm/bake-tile.sh", script); !s)
        return s.error();
    fs::permissions(dir / "slurm/bake-tile.sh",
                    fs::perms::owner_all | fs::perms::group_read | fs::perms::group_exec | fs::perms::others_read |
                        fs::perms::others_exec,
                    ec);
    return manifest;
}

void SlurmBackend::collect_tiles(const BackendJob& j, const std::string& sdir, const TileManifest& manifest,
                                 const Tasks& tasks, Watch& w) const
{
    for (int i = 0; i < manifest.grid.count(); ++i) {
        if (w.done[size_t(i)] || !tile_present(sdir, i))
            continue;
        if (!w.planes)
            w.planes = tile_header_planes(sdir, i);
        auto t = w.planes ? verify_tile(sdir, manifest, i, *w.planes) : Result<TileInfo>(Error{ErrorKind::io, "", ""});
        if (t) {
            w.done[size_t(i)] = true;
            ++w.done_count;
        } else if (!tasks.state.count(i)) {
            spdlog::warn("job {}: {}; removed, it will be baked again", j.id, t.error().message);
            remove_tile(sdir, i);
            ++w.corrupt_tiles;
        }
    }
}

Status SlurmBackend::submit_lost(const BackendJob& j, const std::string& slurm_name, const std::string& sdir,
                                 const Tasks& tasks, Watch& w) const
{
    // Tiles neither done nor queued: lost after two polls in a row (a task
    // killed or failed; Slurm's --requeue covers node failures, not these).
    std::vector<int> lost;
    for (int i = 0; i < int(w.done.size()); ++i) {
        if (w.done[size_t(i)] || tasks.state.count(i)) {
            w.absent[size_t(i)] = 0;
            continue;
        }
        if (w.first && tasks.state.empty())
            w.absent[size_t(i)] = 2;  // nothing of this job on the cluster: submit at once
        else
            ++w.absent[size_t(i)];
        if (w.absent[size_t(i)] >= 2)
            lost.push_back(i);
    }
    if (lost.empty())
        return {};
    for (int i : lost) {
        if (w.attempts[size_t(i)] >= m_cfg.slurm_tile_attempts) {
            std::string detail = w.array_ids.empty() ? "" : task_detail(w.array_ids.back(), i);
            cancel_all(slurm_name);
            spdlog::warn("job {}: tile {} failed {} times ({}); task logs in {}/slurm", j.id, i, w.attempts[size_t(i)],
                         detail, sdir);
            return Error{ErrorKind::internal, "",
                         "tile " + std::to_string(i) + " failed on Slurm " + std::to_string(w.attempts[size_t(i)]) +
                             " times" + (detail.empty() ? "" : " (" + detail + ")")};
        }
        if (w.attempts[size_t(i)] > 0 && !w.array_ids.empty())
            spdlog::warn("job {}: tile {} lost ({}); submitting it again", j.id, i, task_detail(w.array_ids.back(), i));
        if (w.attempts[size_t(i)] > 0)
            ++w.resubmitted_tiles;
        ++w.attempts[size_t(i)];
        w.absent[size_t(i)] = 0;
    }
    auto jid = submit(j.id, sdir, lost);
    if (!jid)
        return jid.error();
    w.array_ids.push_back(*jid);
    ++w.submissions;
    spdlog::info("job {}: slurm array job {} ({}), tiles {}", j.id, *jid, slurm_name, array_ranges(lost));
    return {};
}

Status SlurmBackend::wait_for_tiles(const BackendJob& j, const std::string& slurm_name, const std::string& sdir,
                                    const TileManifest& manifest, Watch& w) const
{
    const int n = manifest.grid.count();
    const auto poll_every = std::chrono::milliseconds(m_cfg.slurm_poll_ms);
    for (;;) {
        BackendSignal sig = j.poll(0.95 * w.done_count / n);
        if (sig == BackendSignal::cancel) {
            cancel_all(slurm_name);
            std::error_code ec;
            fs::remove_all(sdir, ec);
            spdlog::info("job {}: slurm tasks canceled", j.id);
            return Error{ErrorKind::canceled, "", "bake canceled"};
        }
        if (sig == BackendSignal::stop) {
            spdlog::info(
                "job {}: daemon stopping, {} of {} tiles done; slurm job {} "
                "keeps running",
                j.id, w.done_count, n, slurm_name);
            return Error{ErrorKind::canceled, "", "daemon stopping"};
        }
        // squeue first, then the tiles: a task that ends in between has written its
        // tile.
        Tasks tasks = query(slurm_name);
        collect_tiles(j, sdir, manifest, tasks, w);
        if (w.done_count == n)
            return {};
        if (!tasks.ok) {
            std::this_thread::sleep_for(poll_every);
            continue;
        }
        if (w.first && !tasks.state.empty())
            spdlog::info(
                "job {}: adopted slurm job {} ({} tasks pending or running, "
                "{} of {} tiles done)",
                j.id, slurm_name, tasks.state.size(), w.done_count, n);
        if (Status s = submit_lost(j, slurm_name, sdir, tasks, w); !s)
            return s;
        w.first = false;
        std::this_thread::sleep_for(poll_every);
    }
}

Result<RunResult> SlurmBackend::run(const BackendJob& j)
{
    // The id becomes a folder of the shared directory and part of the Slurm job name;
    // the daemon makes it ("j" and 24 hex digits), and the one name checker keeps it plain.
    if (!is_safe_name(j.id))
        return Error{ErrorKind::internal, "", "job id is not a plain name"};
    const auto t_start = Clock::now();
    const std::string slurm_name = "procbake-" + j.id;
    const std::string sdir = (fs::path(m_cfg.shared_dir) / "jobs" / j.id).string();
    auto manifest = stage_job(j, sdir);
    if (!manifest)
        return manifest.error();
    const TileGrid grid = manifest->grid;
    const int n = grid.count();
    Watch w(n);
    if (Status s = wait_for_tiles(j, slurm_name, sdir, *manifest, w); !s)
        return s.error();
    const double tiles_s = seconds_since(t_start);

    // Every tile is there and verified: assemble.
    RunOptions opt = j.opt;
    opt.progress = nullptr;
    opt.report_extra["cluster"] = {{"backend", "slurm"},
                                   {"slurm_job_name", slurm_name},
                                   {"grid",
                                    {{"width", grid.out_w},
                                     {"height", grid.out_h},
                                     {"tile", grid.tile},
                                     {"columns", grid.cols()},
                                     {"rows", grid.rows()},
                                     {"tiles", n}}},
                                   {"submissions", w.submissions},
                                   {"tiles_resubmitted", w.resubmitted_tiles},
                                   {"tiles_corrupt_rebaked", w.corrupt_tiles},
                                   {"max_parallel_tasks", m_cfg.slurm_max_tasks},
                                   {"tiles_seconds", tiles_s}};
    AssemblyStats st;
    auto r = assemble_tiles(sdir, j.out_dir, opt, &st);
    if (!r)
        return r.error();
    spdlog::info(
        "job {}: assembled {} tiles ({} bytes) in {:.2f} s after {:.2f} "
        "s on slurm",
        j.id, n, st.tile_bytes, st.prepare_s + st.stream_s + st.write_s, tiles_s);
    std::error_code ec;
    fs::remove_all(sdir, ec);
    return r;
}

}  // namespace procbake
