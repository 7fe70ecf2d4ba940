// The pool behind fan_out (parallel.h): threads created on demand, parked on their own
// futex word between fan-outs, never destroyed (the pool outlives main's statics, so a
// fan-out during shutdown still finds it). A forked child starts with an empty pool.
#include "parallel.h"

#include <pthread.h>

#include <atomic>
#include <condition_variable>
#include <exception>
#include <mutex>
#include <thread>
#include <vector>

namespace procbake::detail {

namespace {

thread_local bool t_pooled = false;  // set once by a pooled thread (on_pool_thread)

// One fan-out: what to run, how many pooled threads have not finished it yet, and the
// first exception one of them threw.
struct Task {
    void (*fn)(void*, int);
    void* ctx;
    std::mutex mutex;
    std::condition_variable done;
    int pending;
    std::exception_ptr error;
};

struct Worker {
    // 1 while a task is posted. A 32-bit word, so waiting on it is a futex of its own
    // (libstdc++ pools the waiters of wider atomics, and wakes them all).
    std::atomic<int> posted{0};
    Task* task = nullptr;  // written before `posted` is set, read after it is seen
    int id = 0;
};

class Pool {
public:
    // n workers into `out`, idle ones or new ones, none of them posted yet. Throws
    // (std::system_error, std::bad_alloc) when a thread cannot start, the workers taken
    // by then back in the idle list.
    void take(int n, std::vector<Worker*>& out)
    {
        out.clear();
        out.reserve(static_cast<size_t>(n));  // push_back below cannot throw
        {
            std::lock_guard<std::mutex> lock(mutex_);
            while (static_cast<int>(out.size()) < n && !idle_.empty()) {
                out.push_back(idle_.back());
                idle_.pop_back();
            }
        }
        try {
            while (static_cast<int>(out.size()) < n)
                out.push_back(start());
        } catch (...) {
            std::lock_guard<std::mutex> lock(mutex_);
            idle_.insert(idle_.end(), out.begin(), out.end());
            out.clear();
            throw;
        }
    }

    // Starts idle workers until `n` are idle. Throws (std::system_error, std::bad_alloc)
    // when a thread cannot start; every worker started by then is idle and usable.
    // Concurrent callers may each start some: the pool then holds what the fan-outs
    // running at once need, as take() would make it.
    void reserve(int n)
    {
        int missing;
        {
            std::lock_guard<std::mutex> lock(mutex_);
            missing = n - static_cast<int>(idle_.size());
            // Room first, so push_back below does not allocate with a thread started (a
            // failing allocation there would leave that thread parked where nobody posts).
            // Concurrent reserves, and a take() that fails, may still grow the list past it.
            if (missing > 0)
                idle_.reserve(idle_.size() + static_cast<size_t>(missing));
        }
        for (; missing > 0; --missing) {
            Worker* w = start();
            std::lock_guard<std::mutex> lock(mutex_);
            idle_.push_back(w);
        }
    }

private:
    // A new worker, its thread started and waiting for a task.
    Worker* start()
    {
        auto w = std::make_unique<Worker>();
        std::thread([this, w = w.get()] { loop(w); }).detach();
        return w.release();  // never freed: its thread runs until the process ends
    }

    void loop(Worker* w)
    {
        t_pooled = true;
        for (;;) {
            while (w->posted.load(std::memory_order_acquire) == 0)
                w->posted.wait(0, std::memory_order_acquire);
            Task* t = w->task;
            w->posted.store(0, std::memory_order_relaxed);
            std::exception_ptr error;
            try {
                t->fn(t->ctx, w->id);
            } catch (...) {
                error = std::current_exception();
            }
            {
                std::lock_guard<std::mutex> lock(mutex_);
                idle_.push_back(w);
            }
            // Under the task's lock: the caller cannot return (and destroy *t) before
            // this thread has let go of it.
            std::lock_guard<std::mutex> lock(t->mutex);
            if (error && !t->error)
                t->error = error;
            if (--t->pending == 0)
                t->done.notify_one();
        }
    }

    std::mutex mutex_;
    std::vector<Worker*> idle_;
};

Pool* g_pool = nullptr;

Pool& pool()
{
    static std::once_flag once;
    std::call_once(once, [] {
        g_pool = new Pool;  // never destroyed, like its threads
        // The child of a fork has none of the pool's threads (and maybe a held lock).
        pthread_atfork(nullptr, nullptr, [] { g_pool = new Pool; });
    });
    return *g_pool;
}

}  // namespace

void run_on_pool(int threads, void (*fn)(void*, int), void* ctx)
{
    // Every worker is taken before any is posted, so each id runs on a thread of its own,
    // all at once. Posted as they were taken, a worker that had returned from its id could
    // be taken again for a later id (seen: 25 threads for 26 ids), and ids that wait for
    // one another would then wait for ever.
    std::vector<Worker*> workers;
    pool().take(threads - 1, workers);  // throws before any id runs
    Task t{fn, ctx, {}, {}, threads - 1, nullptr};
    // Whatever happens below, return only once every posted worker has let go of t.
    auto wait_posted = [&] {
        std::unique_lock<std::mutex> lock(t.mutex);
        t.done.wait(lock, [&] { return t.pending == 0; });
    };
    for (int id = 1; id < threads; ++id) {
        Worker* w = workers[static_cast<size_t>(id - 1)];
        w->id = id;
        w->task = &t;
        w->posted.store(1, std::memory_order_release);
        w->posted.notify_one();
    }
    try {
        fn(ctx, 0);
    } catch (...) {
        wait_posted();
        throw;
    }
    wait_posted();
    if (t.error)
        std::rethrow_exception(t.error);
}

}  // namespace procbake::detail

namespace procbake {

void reserve_fan_out(int threads) noexcept
{
    if (threads <= 1)
        return;
    try {
        detail::pool().reserve(threads - 1);
    } catch (...) {  // no thread or no memory: fan_out starts its threads itself, and throws there
    }
}

bool on_pool_thread()
{
    return detail::t_pooled;
}

}  // namespace procbake
