#include "engine/buffer.h"

#include <sys/mman.h>

#include <algorithm>
#include <atomic>
#include <cstdint>
#include <cstring>
#include <mutex>
#include <vector>

namespace procbake {

namespace {

std::atomic<bool> g_poison{false};

constexpr size_t kHugePage = size_t(2) << 20;
constexpr size_t kSmallPage = size_t(4) << 10;

size_t round_up(size_t bytes, size_t to)
{
    return (bytes + to - 1) / to * to;
}

// A kHugePage-aligned anonymous mapping of round_up(bytes, kHugePage) bytes: map one
// huge page more, unmap the unaligned head and the tail. The kernel hands out zeroed
// pages on first touch, in the touching thread.
void* map_huge(size_t bytes)
{
    const size_t len = round_up(bytes, kHugePage);
    const size_t span = len + kHugePage;
    void* m = mmap(nullptr, span, PROT_READ | PROT_WRITE, MAP_PRIVATE | MAP_ANONYMOUS, -1, 0);
    if (m == MAP_FAILED)
        throw std::bad_alloc();
    const auto base = reinterpret_cast<uintptr_t>(m);
    const uintptr_t aligned = round_up(base, kHugePage);
    if (aligned > base)
        munmap(m, aligned - base);
    if (const uintptr_t end = aligned + len; end < base + span)
        munmap(reinterpret_cast<void*>(end), base + span - end);
    void* p = reinterpret_cast<void*>(aligned);
    madvise(p, len, MADV_HUGEPAGE);  // advice only: without THP the buffer still works
    return p;
}

// A plain anonymous mapping of `len` bytes (a multiple of kSmallPage).
void* map_plain(size_t len)
{
    void* m = mmap(nullptr, len, PROT_READ | PROT_WRITE, MAP_PRIVATE | MAP_ANONYMOUS, -1, 0);
    if (m == MAP_FAILED)
        throw std::bad_alloc();
    return m;
}

// The mapped length of a buffer of `bytes` (≥ kMappedBufferBytes): whole 4 KiB pages
// while that stays below kHugeBufferBytes, else whole huge pages. A length that is a whole
// number of huge pages gets a huge mapping (is_huge): every one from kHugeBufferBytes up,
// and below it exactly 2 MiB (a 512² LUT tile of doubles), which huge pages hold with
// nothing to spare. So a length in the cache names its kind: a huge buffer never gets a
// plain mapping.
size_t mapped_length(size_t bytes)
{
    const size_t plain = round_up(bytes, kSmallPage);
    return plain < kHugeBufferBytes ? plain : round_up(bytes, kHugePage);
}

bool is_huge(size_t len)
{
    return len % kHugePage == 0;
}

// Freed mappings kept for the next allocation of the same mapped length (the next
// strip's planes, the next job's image). On this kind of VM a fresh page costs a guest
// fault, the kernel's zeroing and, once the guest has reported the freed memory back to
// the host (free page reporting), a host fault per 4 KiB: ~2-3.5 ms per 2 MiB measured.
// A reused mapping costs none of it. Bounded by kBufferCacheBytes; oldest out first.
struct MappingCache {
    std::mutex mutex;
    std::vector<std::pair<void*, size_t>> free;  // (mapping, length), oldest first
    size_t bytes = 0;
};

MappingCache& cache()
{
    static MappingCache* c = new MappingCache;  // never destroyed: threads may free late
    return *c;
}

void* take_cached(size_t len)
{
    MappingCache& c = cache();
    std::lock_guard<std::mutex> lock(c.mutex);
    for (size_t i = c.free.size(); i-- > 0;)
        if (c.free[i].second == len) {
            void* p = c.free[i].first;
            c.free.erase(c.free.begin() + static_cast<std::ptrdiff_t>(i));
            c.bytes -= len;
            return p;
        }
    return nullptr;
}

void release_mapping(void* p, size_t len) noexcept
{
    std::vector<std::pair<void*, size_t>> out;
    {
        MappingCache& c = cache();
        std::lock_guard<std::mutex> lock(c.mutex);
        if (len <= kBufferCacheBytes) {
            try {
                c.free.emplace_back(p, len);
                c.bytes += len;
                p = nullptr;
            } catch (...) {  // no memory for the list: unmap it instead
            }
        }
        while (c.bytes > kBufferCacheBytes) {
            out.push_back(c.free.front());
            c.bytes -= c.free.front().second;
            c.free.erase(c.free.begin());
        }
    }
    if (p)
        munmap(p, len);
    for (const auto& m : out)
        munmap(m.first, m.second);
}

}  // namespace

size_t buffer_cached_bytes()
{
    MappingCache& c = cache();
    std::lock_guard<std::mutex> lock(c.mutex);
    return c.bytes;
}

void buffer_cache_clear()
{
    std::vector<std::pair<void*, size_t>> out;
    {
        MappingCache& c = cache();
        std::lock_guard<std::mutex> lock(c.mutex);
        out.swap(c.free);
        c.bytes = 0;
    }
    for (const auto& m : out)
        munmap(m.first, m.second);
}

void set_buffer_poison(bool on)
{
    g_poison.store(on, std::memory_order_relaxed);
}

void* buffer_allocate(size_t bytes)
{
    bytes = std::max<size_t>(bytes, 1);
    void* p = nullptr;
    if (bytes >= kMappedBufferBytes) {
        const size_t len = mapped_length(bytes);
        p = take_cached(len);
        if (!p)
            p = is_huge(len) ? map_huge(len) : map_plain(len);
    } else {
        p = ::operator new(bytes);
    }
    if (g_poison.load(std::memory_order_relaxed)) {
        auto* w = static_cast<unsigned char*>(p);
        for (size_t i = 0; i + 4 <= bytes; i += 4)
            std::memcpy(w + i, &kBufferPoison, 4);
    }
    return p;
}

void buffer_prefault(const void* p, size_t bytes, int part, int parts) noexcept
{
#ifdef MADV_POPULATE_WRITE
    if (!p || bytes < kMappedBufferBytes || parts < 1 || part < 0 || part >= parts)
        return;
    const size_t len = mapped_length(bytes);
    const size_t page = is_huge(len) ? kHugePage : kSmallPage;
    const size_t pages = len / page;
    const size_t first = pages * static_cast<size_t>(part) / static_cast<size_t>(parts);
    const size_t last = pages * static_cast<size_t>(part + 1) / static_cast<size_t>(parts);
    if (last > first)
        madvise(const_cast<char*>(static_cast<const char*>(p)) + first * page, (last - first) * page,
                MADV_POPULATE_WRITE);
#else
    (void)p, (void)bytes, (void)part, (void)parts;
#endif
}

void buffer_deallocate(void* p, size_t bytes) noexcept
{
    if (!p)
        return;
    bytes = std::max<size_t>(bytes, 1);
    if (bytes >= kMappedBufferBytes)
        release_mapping(p, mapped_length(bytes));
    else
        ::operator delete(p);
}

}  // namespace procbake
