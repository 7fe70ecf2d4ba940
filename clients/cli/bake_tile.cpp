#include "bake_tile.h"

#include <cerrno>
#include <cstdio>
#include <cstdlib>

#include "job/tiles.h"

namespace procbake {

namespace {

bool parse_int(const std::string& s, int lo, int hi, int* out)
{
    if (s.empty())
        return false;
    errno = 0;
    char* end = nullptr;
    long v = std::strtol(s.c_str(), &end, 10);
    if (*end != '\0' || errno != 0 || v < lo || v > hi)
        return false;
    *out = int(v);
    return true;
}

int usage_error(const std::string& msg)
{
    std::fprintf(stderr,
                 "procbake bake-tile: %s\nusage: procbake bake-tile JOB_DIR "
                 "--tile INDEX [--threads N]\n",
                 msg.c_str());
    return 2;
}

}  // namespace

int bake_tile_main(const std::vector<std::string>& args)
{
    std::string dir;
    int index = -1, threads = 0;
    for (size_t i = 0; i < args.size(); ++i) {
        if (args[i] == "--tile" && i + 1 < args.size()) {
            if (!parse_int(args[++i], 0, 1 << 30, &index))
                return usage_error("--tile \"" + args[i] + "\": must be an integer in [0, 2^30]");
        } else if (args[i] == "--threads" && i + 1 < args.size()) {
            if (!parse_int(args[++i], 1, 256, &threads))
                return usage_error("--threads \"" + args[i] + "\": must be an integer in [1, 256]");
        } else if (dir.empty() && args[i].rfind("--", 0) != 0) {
            dir = args[i];
        } else {
            return usage_error("unexpected argument \"" + args[i] + "\"");
        }
    }
    if (dir.empty() || index < 0)
        return usage_error("JOB_DIR and --tile INDEX are required");
    if (threads == 0) {
        const char* env = std::getenv("SLURM_CPUS_PER_TASK");
        if (!env || !parse_int(env, 1, 256, &threads))
            threads = 1;
    }
    auto t = bake_tile(dir, index, threads);
    if (!t) {
        std::fprintf(stderr, "procbake bake-tile: tile %d: %s\n", index, t.error().message.c_str());
        return t.error().kind == ErrorKind::invalid_input ? 2 : 1;
    }
    std::printf("tile %d [%d, %d) x [%d, %d) %lld bytes sha256 %s %.3f s\n", t->index, t->region.x0, t->region.x1,
                t->region.y0, t->region.y1, static_cast<long long>(t->bytes), t->sha256.c_str(), t->seconds);
    return 0;
}

}  // namespace procbake
