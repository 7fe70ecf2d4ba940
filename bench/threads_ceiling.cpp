// What this machine gives two threads that share nothing: each thread runs the same chain
// of 64-bit multiply-adds (Knuth's MMIX LCG constants) in registers, touching no memory
// and no shared state, so a 2-thread run's time over a 1-thread run's is what the two
// cores (vCPUs on a VM, whose speed moves with what the host runs beside them) give a
// perfectly parallel loop at that moment. bench/peers.py runs it next to each 1- and
// 2-thread bake of its threads table.
//   procbake_threads_ceiling [--threads N] [--iterations N]
// Prints "seconds S" (wall time, all threads done) and "iterations_per_thread N".
#include <chrono>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <string>
#include <thread>
#include <vector>

namespace {

volatile uint64_t g_sink;

void chain(long n)
{
    uint64_t x = 0x9e3779b97f4a7c15ull;
    for (long i = 0; i < n; ++i)
        x = x * 6364136223846793005ull + 1442695040888963407ull;
    g_sink = x;
}

}  // namespace

int main(int argc, char** argv)
{
    long threads = 1, iterations = 300000000;
    for (int i = 1; i < argc; ++i) {
        const std::string a = argv[i];
        long* to = a == "--threads" ? &threads : a == "--iterations" ? &iterations : nullptr;
        if (!to || i + 1 >= argc) {
            std::fprintf(stderr, "usage: procbake_threads_ceiling [--threads N] [--iterations N]\n");
            return 2;
        }
        const long hi = to == &threads ? 256 : 100000000000L;
        const char* v = argv[++i];
        char* end = nullptr;
        *to = std::strtol(v, &end, 10);
        if (end == v || *end != '\0' || *to < 1 || *to > hi) {
            std::fprintf(stderr, "procbake_threads_ceiling: %s \"%s\": must be an integer in [1, %ld]\n", a.c_str(), v,
                         hi);
            return 2;
        }
    }
    const auto t0 = std::chrono::steady_clock::now();
    std::vector<std::thread> pool;
    for (long t = 1; t < threads; ++t)
        pool.emplace_back(chain, iterations);
    chain(iterations);
    for (auto& t : pool)
        t.join();
    const double s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    std::printf("seconds %.6f\niterations_per_thread %ld\n", s, iterations);
    return 0;
}
