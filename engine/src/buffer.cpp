#include "engine/buffer.h"

#include <sys/mman.h>

#include <algorithm>
#include <atomic>
#include <cstdint>
#include <cstring>

namespace procbake {

namespace {

std::atomic<bool> g_poison{false};

constexpr size_t kHugePage = size_t(2) << 20;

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

}  // namespace

void set_buffer_poison(bool on)
{
    g_poison.store(on, std::memory_order_relaxed);
}

void* buffer_allocate(size_t bytes)
{
    bytes = std::max<size_t>(bytes, 1);
    void* p = bytes >= kHugeBufferBytes ? map_huge(bytes) : ::operator new(bytes);
    if (g_poison.load(std::memory_order_relaxed)) {
        auto* w = static_cast<unsigned char*>(p);
        for (size_t i = 0; i + 4 <= bytes; i += 4)
            std::memcpy(w + i, &kBufferPoison, 4);
    }
    return p;
}

void buffer_deallocate(void* p, size_t bytes) noexcept
{
    if (!p)
        return;
    bytes = std::max<size_t>(bytes, 1);
    if (bytes >= kHugeBufferBytes)
        munmap(p, round_up(bytes, kHugePage));
    else
        ::operator delete(p);
}

}  // namespace procbake
