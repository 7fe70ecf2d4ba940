// fan_out (engine/src/parallel.h) on its pool of threads: every id runs exactly once and
// the call returns only after all have; fan-outs may run at once from several threads and
// inside one another; the pool's threads are reused, not added per fan-out.
#include <catch2/catch.hpp>

#include <atomic>
#include <chrono>
#include <dirent.h>
#include <mutex>
#include <set>
#include <stdexcept>
#include <string>
#include <thread>
#include <vector>

#include <sys/syscall.h>
#include <sys/wait.h>
#include <unistd.h>

#include "../../engine/src/parallel.h"

using namespace procbake;

namespace {

// Threads of this process now (/proc/self/task).
int thread_count()
{
    int n = 0;
    if (DIR* d = opendir("/proc/self/task")) {
        while (dirent* e = readdir(d))
            n += e->d_name[0] != '.';
        closedir(d);
    }
    return n;
}

}  // namespace

TEST_CASE("fan_out runs every id once, each on its own thread, and returns after all", "[parallel]")
{
    for (int threads : {1, 2, 3, 8}) {
        std::vector<std::atomic<int>> calls(static_cast<size_t>(threads));
        std::vector<std::thread::id> who(static_cast<size_t>(threads));
        std::atomic<int> running{0}, most{0};
        fan_out(threads, [&](int id) {
            const int now = running.fetch_add(1) + 1;
            for (int m = most.load(); now > m && !most.compare_exchange_weak(m, now);) {
            }
            // Wait until every id has started, so all are shown to run at once (bounded).
            for (int spin = 0; spin < 20000000 && most.load() < threads; ++spin)
                std::this_thread::yield();
            calls[static_cast<size_t>(id)].fetch_add(1);
            who[static_cast<size_t>(id)] = std::this_thread::get_id();
            running.fetch_sub(1);
        });
        INFO("threads " << threads);
        for (auto& c : calls)
            CHECK(c.load() == 1);
        CHECK(most.load() == threads);
        CHECK(who[0] == std::this_thread::get_id());
        CHECK(std::set<std::thread::id>(who.begin(), who.end()).size() == static_cast<size_t>(threads));
    }
}

TEST_CASE("ids that return at once still run on threads of their own, one each", "[parallel]")
{
    // A worker that has returned from its id must not be taken again for a later id of the
    // same fan-out (ids that wait for one another would then wait for ever).
    int shared = 0;
    for (int k = 0; k < 200; ++k) {
        std::mutex m;
        std::set<long> tids;
        fan_out(12, [&](int) {
            const long tid = syscall(SYS_gettid);
            std::lock_guard<std::mutex> lock(m);
            tids.insert(tid);
        });
        shared += tids.size() != 12;
    }
    CHECK(shared == 0);
}

TEST_CASE("fan_outs run at once from several threads and inside one another", "[parallel]")
{
    std::atomic<long> sum{0};
    std::vector<std::thread> callers;
    for (int c = 0; c < 4; ++c)
        callers.emplace_back([&] {
            for (int k = 0; k < 200; ++k)
                fan_out(3, [&](int id) {
                    // A nested fan-out from a pooled thread and from the caller.
                    fan_out(2, [&](int inner) { sum.fetch_add(1 + id * 2 + inner); });
                });
        });
    for (auto& t : callers)
        t.join();
    // Per outer fan-out: ids 0..2, each adding (1 + 2 id) + (2 + 2 id) = 3 + 4 id → 21.
    CHECK(sum.load() == 4L * 200 * 21);
}

TEST_CASE("the pool's threads are reused: a thousand fan-outs run on a handful of threads", "[parallel]")
{
    fan_out(4, [](int) {});
    const int before = thread_count();
    std::mutex m;
    std::set<long> tids;  // kernel thread ids: a fresh thread gets a new one
    for (int k = 0; k < 1000; ++k)
        fan_out(4, [&](int) {
            const long tid = syscall(SYS_gettid);
            std::lock_guard<std::mutex> lock(m);
            tids.insert(tid);
        });
    // The caller and the pool's threads (those earlier tests added included), not 3000.
    CHECK(tids.size() <= static_cast<size_t>(before));
    CHECK(thread_count() <= before);
}

TEST_CASE("an exception from any id reaches the caller once every id has returned", "[parallel]")
{
    for (int thrower : {0, 1}) {
        INFO("id " << thrower << " throws");
        std::atomic<int> finished{0};
        bool thrown = false;
        try {
            fan_out(3, [&](int id) {
                if (id == thrower)
                    throw std::runtime_error("id " + std::to_string(id));
                // The others take a while: the caller must still wait for them.
                std::this_thread::sleep_for(std::chrono::milliseconds(30));
                finished.fetch_add(1);
            });
        } catch (const std::runtime_error& e) {
            thrown = true;
            CHECK(std::string(e.what()) == "id " + std::to_string(thrower));
            CHECK(finished.load() == 2);
        }
        CHECK(thrown);
    }
    // The pool still works afterwards.
    std::atomic<int> n{0};
    fan_out(3, [&](int) { n.fetch_add(1); });
    CHECK(n.load() == 3);
}

TEST_CASE("reserve_fan_out starts the threads a fan-out will need, once, and a forked child gets its own", "[parallel]")
{
    // More threads than the process has, so the pool cannot hold enough idle ones yet.
    const int n = thread_count() + 4;
    reserve_fan_out(n);
    const int after = thread_count();
    CHECK(after >= n);  // the caller and at least n - 1 pooled threads
    reserve_fan_out(n);  // all idle now: nothing to start
    CHECK(thread_count() == after);
    std::atomic<int> ran{0};
    fan_out(n, [&](int) { ++ran; });
    CHECK(ran == n);
    CHECK(thread_count() == after);  // the fan-out found its threads started

    // A forked child has none of the pool's threads: reserving there starts its own.
    const pid_t pid = fork();
    REQUIRE(pid >= 0);
    if (pid == 0) {
        const int before = thread_count();  // 1: fork copies the calling thread only
        reserve_fan_out(3);
        std::atomic<int> ran{0};
        fan_out(3, [&](int) { ++ran; });
        _exit(before == 1 && thread_count() == 3 && ran == 3 ? 0 : 1);
    }
    int status = 0;
    REQUIRE(waitpid(pid, &status, 0) == pid);
    CHECK(WIFEXITED(status));
    CHECK(WEXITSTATUS(status) == 0);
}
