#pragma once
/// Storage for large float buffers (images, heights, normals): an allocator that does not
/// zero-fill, so the threads that write a buffer are the first to touch its pages.
/// Allocations of kHugeBufferBytes or more, and those of exactly 2 MiB (a 512² LUT tile of
/// doubles: one huge page with nothing to spare), are 2 MiB-aligned anonymous mappings with
/// madvise(MADV_HUGEPAGE): on a system with transparent huge pages in `madvise` mode a
/// 64 MiB output then takes ~32 page faults instead of ~16384, a 512² tile 1 instead of 512
/// (each 4 KiB fault cost ~10 µs on this kind of VM: a third of a LUT job's "luts" stage).
/// Freed mappings are kept (up to kBufferCacheBytes, oldest unmapped first) and handed to
/// the next allocation of the same length in 2 MiB pages, so strip after strip and job
/// after job reuse pages that are already there instead of faulting fresh ones. Other
/// buffers from kMappedBufferBytes up to kHugeBufferBytes are plain (4 KiB-page) mappings
/// kept the same way (a preview's 3 MiB output reuses the last preview's pages: the
/// daemon's malloc would map and unmap it afresh each time, issue 15). Smaller ones use
/// operator new.
/// Threads: allocate/deallocate are thread-safe. Contents after allocation are unspecified:
/// zeros or a freed buffer's values from kMappedBufferBytes up, whatever the heap held before
/// below it (in the daemon, possibly another request's pixels either way), the poison NaN
/// while set_buffer_poison(true): the writer must set every value.
#include <cstddef>
#include <cstdint>
#include <new>
#include <utility>
#include <vector>

namespace procbake {

/// Buffers of at least this many bytes (or within 4 KiB below it) get their own
/// huge-page mapping; below it, only those of 2 MiB (or within 4 KiB below it).
inline constexpr size_t kHugeBufferBytes = size_t(4) << 20;
/// Buffers of at least this many bytes whose length in 4 KiB pages stays below
/// kHugeBufferBytes (2 MiB excepted) get their own 4 KiB-page mapping, kept for reuse like
/// the huge ones.
inline constexpr size_t kMappedBufferBytes = size_t(1) << 20;

/// At most this many bytes of freed mappings (huge and plain) are kept for reuse.
inline constexpr size_t kBufferCacheBytes = size_t(128) << 20;

/// Bytes of freed mappings held for reuse now (≤ kBufferCacheBytes).
size_t buffer_cached_bytes();
/// Unmaps every held mapping (tests; a daemon that wants its memory back).
void buffer_cache_clear();

/// The bit pattern new buffers are filled with while poisoning is on: a NaN no
/// arithmetic produces (quiet NaNs from arithmetic carry payload 0).
inline constexpr uint32_t kBufferPoison = 0x7fa0deadu;

/// Test hook: while on, every buffer allocated is filled with kBufferPoison words (so a
/// value nobody wrote shows as a NaN with that payload). Off by default; costs one
/// relaxed load per allocation.
void set_buffer_poison(bool on);

/// Raw storage behind BufferAllocator; `bytes` > 0. Throws std::bad_alloc when the system
/// has no memory, as operator new does.
void* buffer_allocate(size_t bytes);
void buffer_deallocate(void* p, size_t bytes) noexcept;

/// Faults in, without changing its contents, part `part` (0 ≤ part < parts) of a buffer
/// from buffer_allocate of `bytes` bytes: the parts are runs of whole pages (2 MiB ones for
/// huge buffers), so threads that call it for different parts at once fault different
/// pages side by side. Threads that first-touch a huge buffer row by row instead meet in
/// the same 2 MiB page, and one waits while the other faults it (2–3.5 ms a page on this
/// kind of VM). Only mapped buffers (kMappedBufferBytes and up) are touched; pages already
/// there cost a page-table walk. Advice only: where the kernel has no MADV_POPULATE_WRITE
/// (before Linux 5.14) it does nothing. Thread-safe.
void buffer_prefault(const void* p, size_t bytes, int part, int parts) noexcept;

/// A std::allocator replacement whose value-less construct() default-initialises: for a
/// float, vector(n) and resize(n) leave the values unset instead of writing zeros.
/// construct with a value (vector(n, 0.0f), assign, push_back) behaves as usual.
template <typename T>
struct BufferAllocator {
    using value_type = T;
    BufferAllocator() = default;
    template <typename U>
    BufferAllocator(const BufferAllocator<U>&) noexcept
    {
    }
    T* allocate(size_t n) { return static_cast<T*>(buffer_allocate(n * sizeof(T))); }
    void deallocate(T* p, size_t n) noexcept { buffer_deallocate(p, n * sizeof(T)); }
    template <typename U>
    void construct(U* p) noexcept
    {
        ::new (static_cast<void*>(p)) U;
    }
    template <typename U, typename... A>
    void construct(U* p, A&&... a)
    {
        ::new (static_cast<void*>(p)) U(std::forward<A>(a)...);
    }
    friend bool operator==(const BufferAllocator&, const BufferAllocator&) { return true; }
};

/// The pixels of an Image.
using FloatBuffer = std::vector<float, BufferAllocator<float>>;

}  // namespace procbake
