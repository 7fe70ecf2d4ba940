// The pool behind fan_out (parallel.h): threads created on demand, parked on their own
// atomic between fan-outs, never destroyed (the pool outlives main's statics, so a
// fan-out during shutdown still finds it).
#include "parallel.h"

#include <atomic>
#include <condition_variable>
#include <mutex>
#include <thread>
#include <vector>

namespace procbake::detail {

namespace {

// One fan-out: what to run, and how many pooled threads have not finished it yet.
struct Task {
    void (*fn)(void*, int);
    void* ctx;
    std::mutex mutex;
    std::condition_variable done;
    int pending;
};

struct Worker {
    std::atomic<Task*> task{nullptr};
    int id = 0;  // written before `task` is published, read after it is taken
};

class Pool {
public:
    // An idle worker, or a new one.
    Worker* take()
    {
        {
            std::lock_guard<std::mutex> lock(mutex_);
            if (!idle_.empty()) {
                Worker* w = idle_.back();
                idle_.pop_back();
                return w;
            }
        }
        auto* w = new Worker;  // never freed: its thread runs until the process ends
        std::thread([this, w] { loop(w); }).detach();
        return w;
    }

private:
    void loop(Worker* w)
    {
        for (;;) {
            Task* t;
            while (!(t = w->task.load(std::memory_order_acquire)))
                w->task.wait(nullptr, std::memory_order_acquire);
            w->task.store(nullptr, std::memory_order_relaxed);
            t->fn(t->ctx, w->id);
            {
                std::lock_guard<std::mutex> lock(mutex_);
                idle_.push_back(w);
            }
            // Under the task's lock: the caller cannot return (and destroy *t) before
            // this thread has let go of it.
            std::lock_guard<std::mutex> lock(t->mutex);
            if (--t->pending == 0)
                t->done.notify_one();
        }
    }

    std::mutex mutex_;
    std::vector<Worker*> idle_;
};

Pool& pool()
{
    static Pool* p = new Pool;  // never destroyed, like its threads
    return *p;
}

}  // namespace

void run_on_pool(int threads, void (*fn)(void*, int), void* ctx)
{
    Task t{fn, ctx, {}, {}, threads - 1};
    for (int id = 1; id < threads; ++id) {
        Worker* w = pool().take();
        w->id = id;
        w->task.store(&t, std::memory_order_release);
        w->task.notify_one();
    }
    fn(ctx, 0);
    std::unique_lock<std::mutex> lock(t.mutex);
    t.done.wait(lock, [&] { return t.pending == 0; });
}

}  // namespace procbake::detail
