#include "config.h"

#include <cctype>
#include <cerrno>
#include <cmath>
#include <cstdlib>
#include <fstream>
#include <functional>
#include <tuple>
#include <vector>

namespace procbake {

namespace {

// One option: its key (`--key` on the command line, `key = value` in a file).
struct Option {
    const char* key;
    const char* help;
    enum Kind {
        text,
        flag,
        integer
    } kind;
    std::string* s = nullptr;
    bool* b = nullptr;
    std::function<void(int64_t)> set_int;
    int64_t lo = 0, hi = 0;
    std::function<int64_t()> get_int;
};

std::vector<Option> options(ServerConfig& c)
{
    auto i32 = [](int& v) {
        return std::pair{std::function<void(int64_t)>([&v](int64_t x) { v = int(x); }),
                         std::function<int64_t()>([&v] { return int64_t(v); })};
    };
    auto i64 = [](int64_t& v) {
        return std::pair{std::function<void(int64_t)>([&v](int64_t x) { v = x; }),
                         std::function<int64_t()>([&v] { return v; })};
    };
    std::vector<Option> o;
    auto text = [&](const char* k, const char* h, std::string& v) {
        o.push_back({k, h, Option::text, &v, nullptr, {}, 0, 0, {}});
    };
    auto flag = [&](const char* k, const char* h, bool& v) {
        o.push_back({k, h, Option::flag, nullptr, &v, {}, 0, 0, {}});
    };
    auto num = [&](const char* k, const char* h, auto acc, int64_t lo, int64_t hi) {
        o.push_back({k, h, Option::integer, nullptr, nullptr, acc.first, lo, hi, acc.second});
    };
    text("data", "folder for jobs.sqlite and job folders (required)", c.data_dir);
    text("tokens", "token file: one `token tenant` per line, reloaded on SIGHUP", c.tokens_file);
    flag("insecure-no-auth", "no tokens: every caller is tenant `local` (local demo only)", c.insecure_no_auth);
    flag("no-verify", "skip the sandboxed POV-Ray render + compare of jobs asking for `pov` (on by default)",
         c.no_verify);
    text("log-level", "trace, debug, info, warn, error", c.log_level);
    num("http-threads", "HTTP connection threads", i32(c.http_threads), 1, 256);
    num("workers", "jobs baked at once", i32(c.workers), 1, 64);
    num("bake-threads", "threads per bake", i32(c.bake_threads), 1, 256);
    num("max-upload-bytes", "request body limit (413)", i64(c.max_upload_bytes), 1024, int64_t(1) << 34);
    num("max-job-bytes", "the job part, refused before parsing (413)", i64(c.max_job_bytes), 1024, int64_t(1) << 34);
    num("max-header-count", "headers per request (431)", i32(c.max_header_count), 8, 1000);
    num("max-header-bytes", "header bytes per request (431)", i64(c.max_header_bytes), 1024, 1 << 20);
    num("read-timeout", "seconds per read on a connection", i32(c.read_timeout_s), 1, 300);
    num("header-timeout", "seconds for a whole request head (slow clients are cut off)", i32(c.header_timeout_s), 1,
        300);
    num("write-timeout", "seconds per write on a connection", i32(c.write_timeout_s), 1, 300);
    num("max-request-seconds", "a whole upload (408)", i32(c.max_request_s), 1, 3600);
    num("body-grace-seconds", "seconds a body may lag before min-body-rate applies (408)", i32(c.body_grace_s), 1,
        3600);
    num("min-body-rate", "bytes/s an upload body must keep up after the grace (408)", i64(c.min_body_rate), 1,
        int64_t(1) << 34);
    num("reserved-http-threads", "HTTP threads uploads never take (/healthz, /metrics, GETs stay answered)",
        i32(c.reserved_http_threads), 0, 255);
    num("keep-alive-max", "requests per connection", i32(c.keep_alive_max), 1, 10000);
    num("max-queue", "queued jobs (503 + Retry-After)", i32(c.max_queue), 1, 1000000);
    num("max-jobs-per-tenant", "queued + running jobs of one tenant (429)", i32(c.max_jobs_per_tenant), 1, 1000000);
    num("retry-after", "seconds sent in Retry-After", i32(c.retry_after_s), 1, 3600);
    num("max-attempts", "restarts a running job may survive", i32(c.max_attempts), 1, 100);
    num("min-free-bytes", "free bytes on --data below which no job starts and submits get 507", i64(c.min_free_bytes),
        0, int64_t(1) << 50);
    num("retain-days", "finished jobs are removed this many days after they finished (0: kept)", i32(c.retain_days), 0,
        36500);
    num("max-tenant-bytes", "artifact bytes one tenant may keep (507 beyond; 0: no quota)", i64(c.max_tenant_bytes), 0,
        int64_t(1) << 50);
    num("max-image-side", "width or height of an uploaded image (413)", i64(c.read_limits.max_width), 1, 65536);
    num("max-image-pixels", "pixels of an uploaded image (413)", i64(c.read_limits.max_pixels), 1, int64_t(1) << 32);
    num("max-decode-pixels", "uploaded pixels decoded at once across all requests (wait, then 503)",
        i64(c.max_decode_pixels), 1, int64_t(1) << 34);
    num("max-output-pixels", "pixels of a bake (413)", i64(c.parse_limits.max_output_pixels), 1, int64_t(1) << 32);
    num("max-lut-size", "lut.size (power of two)", i32(c.parse_limits.max_lut_size), 16, 8192);
    num("max-materials", "materials per job", i32(c.parse_limits.max_materials), 1, 64);
    text("backend", "where bakes run: local (worker threads) or slurm (array jobs, docs/cluster.md)", c.backend);
    text("shared", "slurm: folder on storage every node sees, for job inputs and tiles", c.shared_dir);
    text("slurm-partition", "slurm: partition (default: the cluster's)", c.slurm_partition);
    text("slurm-account", "slurm: account to charge", c.slurm_account);
    num("slurm-time-limit", "slurm: minutes per tile task (0: the partition's limit)", i32(c.slurm_time_limit_min), 0,
        525600);
    num("slurm-mem", "slurm: memory per task in MB", i32(c.slurm_mem_mb), 16, 1 << 24);
    num("slurm-cpus-per-task", "slurm: CPUs (bake threads) per tile task", i32(c.slurm_cpus_per_task), 1, 256);
    num("slurm-max-tasks", "slurm: tile tasks of one job running at once (--array=…%K)", i32(c.slurm_max_tasks), 1,
        100000);
    num("slurm-tile-attempts", "slurm: submissions of one tile before the job fails", i32(c.slurm_tile_attempts), 1,
        100);
    num("slurm-poll-ms", "slurm: milliseconds between squeue polls", i32(c.slurm_poll_ms), 50, 60000);
    text("slurm-procbake", "slurm: path of procbake on the nodes (default: next to procbaked)", c.slurm_procbake);
    num("tile-size", "slurm: tile side in pixels", i32(c.tile_size), 16, 65536);
    num("preview-max-side", "preview output side", i32(c.preview_max_side), 16, 512);
    num("max-previews", "previews at once (503)", i32(c.max_previews), 1, 64);
    num("preview-timeout", "seconds a preview may bake", i32(c.preview_timeout_s), 1, 600);
    num("preview-cache-mb", "MiB of decoded preview inputs kept for the next preview (0: off)", i32(c.preview_cache_mb),
        0, 65536);
    num("preview-cache-entries", "decoded preview inputs kept at most (least recently used go first)",
        i32(c.preview_cache_entries), 1, 4096);
    num("preview-value-cache-mb", "MiB of function values at preview rows kept for the next slider move (0: off)",
        i32(c.preview_value_cache_mb), 0, 65536);
    num("preview-value-cache-entries", "rows and function values kept at most (least recently used go first)",
        i32(c.preview_value_cache_entries), 1, 1 << 20);
    num("preview-response-cache-mb", "MiB of preview PNGs kept for an identical request (0: off)",
        i32(c.preview_response_cache_mb), 0, 65536);
    num("preview-response-cache-entries", "preview PNGs kept at most (least recently used go first)",
        i32(c.preview_response_cache_entries), 1, 4096);
    return o;
}

bool parse_i64(const std::string& s, int64_t* out)
{
    if (s.empty())
        return false;
    errno = 0;
    char* end = nullptr;
    long long v = std::strtoll(s.c_str(), &end, 10);
    if (*end != '\0' || errno != 0)
        return false;
    *out = v;
    return true;
}

bool parse_listen(const std::string& v, ServerConfig& c)
{
    auto colon = v.rfind(':');
    if (colon == std::string::npos || colon == 0)
        return false;
    int64_t port;
    if (!parse_i64(v.substr(colon + 1), &port) || port < 0 || port > 65535)
        return false;
    c.host = v.substr(0, colon);
    c.port = int(port);
    return true;
}

// Applies one key. `value` is empty for flags given on the command line.
bool apply(ServerConfig& c, const std::string& key, const std::string& value, bool has_value, std::string& msg,
           const std::string& where)
{
    if (key == "listen") {
        if (!parse_listen(value, c)) {
            msg = where + "listen \"" + value + "\": must be HOST:PORT with PORT in [0, 65535]";
            return false;
        }
        return true;
    }
    if (key == "max-octaves") {
        int64_t v;
        if (!parse_i64(value, &v) || v < 0 || v > 16) {
            msg = where + "max-octaves \"" + value + "\": must be an integer in [0, 16]";
            return false;
        }
        c.parse_limits.max_octaves = double(v);
        return true;
    }
    for (auto& o : options(c)) {
        if (key != o.key)
            continue;
        switch (o.kind) {
            case Option::text:
                if (!has_value || value.empty()) {
                    msg = where + key + ": needs a value";
                    return false;
                }
                *o.s = value;
                return true;
            case Option::flag:
                if (!has_value || value == "true" || value == "1" || value == "yes")
                    *o.b = true;
                else if (value == "false" || value == "0" || value == "no")
                    *o.b = false;
                else {
                    msg = where + key + " \"" + value + "\": must be one of true, false";
                    return false;
                }
                return true;
            case Option::integer: {
                int64_t v;
                if (!has_value || !parse_i64(value, &v) || v < o.lo || v > o.hi) {
                    msg = where + key + " \"" + value + "\": must be an integer in [" + std::to_string(o.lo) + ", " +
                          std::to_string(o.hi) + "]";
                    return false;
                }
                o.set_int(v);
                return true;
            }
        }
    }
    msg = where + "unknown option \"" + key + "\"; see --help";
    return false;
}

bool load_file(ServerConfig& c, const std::string& path, std::string& msg)
{
    std::ifstream f(path);
    if (!f) {
        msg = "config \"" + path + "\": cannot be read";
        return false;
    }
    std::string line;
    int n = 0;
    while (std::getline(f, line)) {
        ++n;
        auto hash = line.find('#');
        if (hash != std::string::npos)
            line.resize(hash);
        auto trim = [](std::string s) {
            size_t a = s.find_first_not_of(" \t\r"), b = s.find_last_not_of(" \t\r");
            return a == std::string::npos ? std::string() : s.substr(a, b - a + 1);
        };
        line = trim(line);
        if (line.empty())
            continue;
        auto eq = line.find('=');
        std::string where = path + ":" + std::to_string(n) + ": ";
        if (eq == std::string::npos) {
            msg = where + "\"" + line + "\": must be `key = value`";
            return false;
        }
        if (!apply(c, trim(line.substr(0, eq)), trim(line.substr(eq + 1)), true, msg, where))
            return false;
    }
    return true;
}

}  // namespace

std::string usage_text()
{
    ServerConfig defaults;
    std::string s =
        "usage: procbaked --listen HOST:PORT --data DIR [--config FILE] [--tokens FILE | --insecure-no-auth] "
        "[options]\n"
        "  --listen HOST:PORT          address to listen on (default 127.0.0.1:8080)\n"
        "  --config FILE               `key = value` lines with the keys below (the command line wins)\n"
        "  --max-octaves N             every octaves key of a job (default 12)\n";
    for (auto& o : options(defaults)) {
        std::string line = std::string("  --") + o.key;
        if (o.kind == Option::integer)
            line += " N";
        else if (o.kind == Option::text)
            line += " VALUE";
        line.resize(std::max<size_t>(line.size() + 1, 30), ' ');
        line += o.help;
        if (o.kind == Option::integer)
            line += " (default " + std::to_string(o.get_int()) + ")";
        else if (o.kind == Option::text && !o.s->empty())
            line += " (default " + *o.s + ")";
        s += line + "\n";
    }
    return s;
}

ParseOutcome parse_command_line(int argc, char** argv, ServerConfig& cfg, std::string& message)
{
    std::vector<std::string> args(argv + 1, argv + argc);
    // The config file first, so the command line overrides it.
    for (size_t i = 0; i < args.size(); ++i) {
        if (args[i] == "-h" || args[i] == "--help")
            return ParseOutcome::help;
        if (args[i] == "--config") {
            if (i + 1 >= args.size()) {
                message = "--config: needs a FILE";
                return ParseOutcome::error;
            }
            cfg.config_file = args[i + 1];
            if (!load_file(cfg, cfg.config_file, message))
                return ParseOutcome::error;
        }
    }
    ServerConfig probe;
    for (size_t i = 0; i < args.size(); ++i) {
        const std::string& a = args[i];
        if (a.rfind("--", 0) != 0) {
            message = "unexpected argument \"" + a + "\"; see --help";
            return ParseOutcome::error;
        }
        std::string key = a.substr(2), value;
        bool has_value = false;
        if (auto eq = key.find('='); eq != std::string::npos) {
            value = key.substr(eq + 1);
            key.resize(eq);
            has_value = true;
        } else {
            bool is_flag = false;
            for (auto& o : options(probe))
                if (key == o.key && o.kind == Option::flag)
                    is_flag = true;
            if (!is_flag && i + 1 < args.size()) {
                value = args[++i];
                has_value = true;
            }
        }
        if (key == "config")
            continue;
        if (!apply(cfg, key, value, has_value, message, "--"))
            return ParseOutcome::error;
    }
    cfg.read_limits.max_height = cfg.read_limits.max_width;
    if (cfg.data_dir.empty()) {
        message = "--data DIR is required";
        return ParseOutcome::error;
    }
    if (!cfg.insecure_no_auth && cfg.tokens_file.empty()) {
        message = "--tokens FILE is required (or --insecure-no-auth for a local demo)";
        return ParseOutcome::error;
    }
    const char* levels[] = {"trace", "debug", "info", "warn", "error"};
    bool level_ok = false;
    for (const char* l : levels)
        level_ok |= cfg.log_level == l;
    if (!level_ok) {
        message = "log-level \"" + cfg.log_level + "\": must be one of trace, debug, info, warn, error";
        return ParseOutcome::error;
    }
    if (cfg.backend != "local" && cfg.backend != "slurm") {
        message = "backend \"" + cfg.backend + "\": must be one of local, slurm";
        return ParseOutcome::error;
    }
    if (cfg.backend == "slurm" && cfg.shared_dir.empty()) {
        message = "--shared DIR is required with --backend slurm";
        return ParseOutcome::error;
    }
    // These reach sbatch's argv and the batch script: plain names and paths only.
    auto plain = [](const std::string& v, bool path) {
        for (char ch : v)
            if (!(std::isalnum(static_cast<unsigned char>(ch)) || ch == '_' || ch == '-' || ch == '.' ||
                  (path && (ch == '/' || ch == '+' || ch == ',' || ch == '='))))
                return false;
        return true;
    };
    for (auto [key, value, path] :
         {std::tuple{"slurm-partition", &cfg.slurm_partition, false},
          std::tuple{"slurm-account", &cfg.slurm_account, false}, std::tuple{"shared", &cfg.shared_dir, true},
          std::tuple{"slurm-procbake", &cfg.slurm_procbake, true}})
        if (!plain(*value, path)) {
            message = std::string(key) + " \"" + *value + "\": may hold only letters, digits and _ - ." +
                      (path ? " / + , =" : "");
            return ParseOutcome::error;
        }
    if (cfg.parse_limits.max_lut_size & (cfg.parse_limits.max_lut_size - 1)) {
        message = "max-lut-size " + std::to_string(cfg.parse_limits.max_lut_size) + ": must be a power of two";
        return ParseOutcome::error;
    }
    return ParseOutcome::ok;
}

}  // namespace procbake
