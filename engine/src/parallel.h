#pragma once
// The engine's one thread fan-out: every parallel loop (a bake's row blocks, the normal
// map, LUT tiles) runs through fan_out.

#include <algorithm>
#include <atomic>
#include <type_traits>

namespace procbake {

namespace detail {
/// Runs fn(ctx, id) for id in [1, threads) on pooled threads and fn(ctx, 0) on the caller,
/// returning when all have returned (parallel.cpp).
void run_on_pool(int threads, void (*fn)(void*, int), void* ctx);
}  // namespace detail

/// Creates the pooled threads a fan_out over `threads` would need now and not find idle,
/// without waiting for them to run, so a first fan-out does not wait for its threads to
/// start (the first fan-out of a fresh process waited 0.7-0.9 ms for its thread on this
/// kind of VM, measured). The creation itself runs on the caller; bake() calls it before it
/// plans, so the threads' start-up overlaps the plan. Best effort, never throws: where a
/// thread cannot start, fan_out tries again (and throws there).
void reserve_fan_out(int threads) noexcept;

/// True on one of fan_out's pooled threads (which live as long as the process), false on
/// any other thread (a caller of fan_out runs id 0 itself).
bool on_pool_thread();

/// Calls work(id) for every id in [0, threads) at once, id 0 on the calling thread, and
/// returns when all have returned. threads < 1 counts as 1. `work` decides what id
/// does. If ids throw, the first exception is rethrown here once every id has returned
/// (so nothing `work` refers to goes away under a running id). The other ids run on a
/// process-wide pool of threads that wait, parked, between fan-outs: a bake fans out a
/// few times per strip, and a fresh thread per fan-out cost its start (0.1–3 ms on this
/// kind of VM before it ran), its exit (its thread-local row scratch unmapped, ~0.8 ms
/// with the caller waiting) and the page faults of a new scratch per strip. Concurrent
/// and nested fan-outs each take idle pool threads or add new ones, so none waits for
/// another. Thread-local state of a pool thread (row scratch) persists between fan-outs.
template <typename F>
void fan_out(int threads, F&& work)
{
    if (threads <= 1) {
        work(0);
        return;
    }
    using W = std::remove_reference_t<F>;
    detail::run_on_pool(
        threads, [](void* ctx, int id) { (*static_cast<W*>(ctx))(id); },
        const_cast<void*>(static_cast<const void*>(&work)));
}

/// item(i) for every i in [0, items), handed out one at a time from a shared counter to
/// `threads` threads (fewer when there are fewer items): for items of uneven cost, or a
/// machine that slows one thread down, the threads finish together. The result must not
/// depend on which thread runs an item.
/// With `start`: each of the n threads that take part first calls start(id, n), id in
/// [0, n) (e.g. to fault in its share of the memory the items write).
template <typename S, typename F>
void fan_out_items(int items, int threads, S&& start, F&& item)
{
    std::atomic<int> next{0};
    const int n = std::max(1, std::min(threads, items));
    fan_out(n, [&](int id) {
        start(id, n);
        for (int i; (i = next.fetch_add(1, std::memory_order_relaxed)) < items;)
            item(i);
    });
}
template <typename F>
void fan_out_items(int items, int threads, F&& item)
{
    auto no_start = [](int, int) {};
    fan_out_items(items, threads, no_start, item);
}

/// Rows [0, rows) split by stride across `threads` threads: row(y) for every y, each
/// on one thread. For loops whose rows cost about the same and depend on nothing
/// shared that changes (the result does not depend on the split).
template <typename F>
void fan_out_rows(int rows, int threads, F&& row)
{
    const int nt = std::max(1, std::min(threads, rows));
    fan_out(nt, [&](int id) {
        for (int y = id; y < rows; y += nt)
            row(y);
    });
}

}  // namespace procbake
