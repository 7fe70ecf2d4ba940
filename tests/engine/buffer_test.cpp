// The float buffer allocator (engine/buffer.h): no zero fill, huge-page mappings above
// the threshold, the poison fill the bake tests use to find values nobody wrote.
#include <catch2/catch.hpp>

#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <set>
#include <sstream>
#include <string>
#include <vector>

#include <sys/resource.h>

#include "engine/buffer.h"
#include "engine/image.h"

using namespace procbake;

namespace {

uint32_t bits(float v)
{
    uint32_t b;
    std::memcpy(&b, &v, 4);
    return b;
}

long minor_faults()
{
    rusage u{};
    getrusage(RUSAGE_THREAD, &u);
    return u.ru_minflt;
}

// Writes one float per 4 KiB page of b; returns the minor page faults that took.
long faults_writing(FloatBuffer& b)
{
    const long f0 = minor_faults();
    for (size_t i = 0; i < b.size(); i += 1024)
        b[i] = 1.0f;
    return minor_faults() - f0;
}

// The VmFlags of the mapping that holds p (/proc/self/smaps), e.g. {"rd", "wr", "hg"};
// empty if no mapping holds it.
std::set<std::string> vm_flags_of(const void* p)
{
    const auto a = reinterpret_cast<uintptr_t>(p);
    std::ifstream f("/proc/self/smaps");
    std::string line;
    bool inside = false;
    while (std::getline(f, line)) {
        unsigned long lo = 0, hi = 0;
        if (std::sscanf(line.c_str(), "%lx-%lx ", &lo, &hi) == 2 && line.find(' ') > line.find('-')) {
            inside = a >= lo && a < hi;
            continue;
        }
        if (inside && line.rfind("VmFlags:", 0) == 0) {
            std::istringstream in(line.substr(8));
            std::set<std::string> out;
            for (std::string w; in >> w;)
                out.insert(w);
            return out;
        }
    }
    return {};
}

struct Poison {
    Poison() { set_buffer_poison(true); }
    ~Poison() { set_buffer_poison(false); }
};

}  // namespace

TEST_CASE("the poison pattern is a NaN that arithmetic does not produce", "[buffer]")
{
    float p;
    std::memcpy(&p, &kBufferPoison, 4);
    CHECK(std::isnan(p));
    const float zero = 0.0f;
    CHECK(bits(zero / zero) != kBufferPoison);
    CHECK(bits(std::nanf("")) != kBufferPoison);
}

TEST_CASE("a poisoned new buffer holds the poison in every value, small and huge", "[buffer]")
{
    Poison on;
    for (size_t n : {size_t(1), size_t(1000), kHugeBufferBytes / 4 - 1, kHugeBufferBytes / 4 + 12345}) {
        INFO("floats " << n);
        FloatBuffer b(n);
        size_t poisoned = 0;
        for (float v : b)
            poisoned += bits(v) == kBufferPoison;
        CHECK(poisoned == n);
    }
    // An Image built with the zero-filling constructor is all zeros all the same.
    Image z(700, 600, 4, ColorSpace::linear);
    size_t zeros = 0;
    for (float v : z.pixels)
        zeros += bits(v) == 0;
    CHECK(zeros == z.pixels.size());
}

TEST_CASE("huge buffers are 2 MiB-aligned and hold what is written to them", "[buffer]")
{
    const size_t n = kHugeBufferBytes / 4 * 3 + 7;  // 12 MiB and a bit: not a whole number of huge pages
    FloatBuffer b(n);
    CHECK(reinterpret_cast<uintptr_t>(b.data()) % (size_t(2) << 20) == 0);
    for (size_t i = 0; i < n; ++i)
        b[i] = static_cast<float>(i % 4099);
    size_t same = 0;
    for (size_t i = 0; i < n; ++i)
        same += b[i] == static_cast<float>(i % 4099);
    CHECK(same == n);
    // Copies and moves keep the values (the allocator is stateless).
    FloatBuffer c = b;
    CHECK(c == b);
    FloatBuffer d = std::move(c);
    CHECK(d == b);
}

namespace {

// Frees a buffer of n floats after writing it, then allocates n again: the second one
// must get the first's mapping (same address, taken out of the cache) and write without
// a fault, the first having faulted at least min_fresh times. Returns the second.
FloatBuffer check_reused(size_t n, long min_fresh)
{
    buffer_cache_clear();
    const float* first = nullptr;
    long fresh = 0;
    {
        FloatBuffer a(n);
        first = a.data();
        fresh = faults_writing(a);
    }
    CHECK(buffer_cached_bytes() == n * 4);
    FloatBuffer b(n);
    CHECK(b.data() == first);
    CHECK(buffer_cached_bytes() == 0);
    const long reused = faults_writing(b);
    INFO("faults: fresh " << fresh << ", reused " << reused);
    CHECK(fresh >= min_fresh);
    CHECK(reused == 0);
    return b;
}

}  // namespace

TEST_CASE("a freed huge buffer's pages serve the next buffer of that size without a page fault", "[buffer]")
{
    // 12 MiB: six huge pages (a fresh mapping faults at least once per huge page).
    FloatBuffer b = check_reused((size_t(12) << 20) / 4, 6);
    // Another length does not take it: 14 MiB is seven huge pages, not six.
    FloatBuffer c((size_t(14) << 20) / 4);
    CHECK(c.data() != b.data());
}

TEST_CASE("a freed 3 MiB buffer (a 512² RGB preview) serves the next one of that size without a page fault", "[buffer]")
{
    // 3 MiB: 768 small pages (faulted one by one, or per fault-around block).
    FloatBuffer b = check_reused(size_t(512) * 512 * 3, 100);
    // Below kMappedBufferBytes: operator new, nothing cached.
    {
        FloatBuffer small((kMappedBufferBytes - 4096) / 4);
    }
    CHECK(buffer_cached_bytes() == 0);
}

TEST_CASE("a buffer of exactly 2 MiB (a 512² LUT tile) is a huge-page mapping; 4 KiB less is a plain one", "[buffer]")
{
    buffer_cache_clear();  // fresh mappings
    {
        FloatBuffer tile((size_t(2) << 20) / 4);
        CHECK(reinterpret_cast<uintptr_t>(tile.data()) % (size_t(2) << 20) == 0);
        // The kind, from the kernel: madvise(MADV_HUGEPAGE) shows as "hg" in its VmFlags,
        // whatever the system's THP settings give the mapping afterwards.
        CHECK(vm_flags_of(tile.data()).count("hg") == 1);
        // How many faults the writes take depends on THP (1 with a huge page, 512 without).
        const long faults = faults_writing(tile);
        INFO("faults writing 2 MiB: " << faults);
        CHECK(faults >= 1);
    }
    CHECK(buffer_cached_bytes() == (size_t(2) << 20));
    {
        FloatBuffer plain(((size_t(2) << 20) - 4096) / 4);
        const auto flags = vm_flags_of(plain.data());
        CHECK(flags.count("rd") == 1);  // the mapping was found
        CHECK(flags.count("hg") == 0);
    }
    // Two lengths, two entries: the 2 MiB mapping did not serve the plain request.
    CHECK(buffer_cached_bytes() == (size_t(4) << 20) - 4096);
    buffer_cache_clear();
}

TEST_CASE("the mapping cache holds at most kBufferCacheBytes, and a reused buffer is poisoned too", "[buffer]")
{
    buffer_cache_clear();
    {
        std::vector<FloatBuffer> live;
        for (size_t mib = 4; mib <= 40; mib += 2)  // 418 MiB in 19 lengths
            live.emplace_back((mib << 20) / 4);
    }
    CHECK(buffer_cached_bytes() > 0);
    CHECK(buffer_cached_bytes() <= kBufferCacheBytes);
    {
        FloatBuffer a((size_t(40) << 20) / 4);  // the newest freed length is still held
        for (float& v : a)
            v = 2.0f;
    }
    Poison on;
    FloatBuffer b((size_t(40) << 20) / 4);
    size_t poisoned = 0;
    for (float v : b)
        poisoned += bits(v) == kBufferPoison;
    CHECK(poisoned == b.size());
    buffer_cache_clear();
    CHECK(buffer_cached_bytes() == 0);
}

TEST_CASE("buffer_prefault faults in its part's pages, and only those, without changing a value", "[buffer]")
{
    buffer_cache_clear();  // a fresh mapping: no page there yet
    // 12 MiB: six huge pages, three per part. Not poisoned (the fill would touch them all).
    FloatBuffer c((size_t(12) << 20) / 4);
    const size_t half = c.size() / 2;
    buffer_prefault(c.data(), c.size() * sizeof(float), 0, 2);
    // The first part's pages are there: writing them faults nothing (allow a stray one).
    long f0 = minor_faults();
    for (size_t i = 0; i < half; i += 1024)
        c[i] = 1.0f;
    CHECK(minor_faults() - f0 <= 1);
    // The second part's are not: at least one fault per huge page.
    f0 = minor_faults();
    for (size_t i = half; i < c.size(); i += 1024)
        c[i] = 1.0f;
    CHECK(minor_faults() - f0 >= 3);
    // The contents of a buffer are left alone: a poisoned one with some values written.
    FloatBuffer b = [] {
        Poison poison;
        return FloatBuffer((size_t(12) << 20) / 4);
    }();
    for (size_t i = 0; i < b.size(); i += 4096)
        b[i] = static_cast<float>(i);
    buffer_prefault(b.data(), b.size() * sizeof(float), 0, 1);
    size_t changed = 0;
    for (size_t i = 0; i < b.size(); ++i)
        changed += i % 4096 == 0 ? b[i] != static_cast<float>(i) : bits(b[i]) != kBufferPoison;
    CHECK(changed == 0);
    // Out-of-range parts and small buffers are ignored.
    buffer_prefault(b.data(), b.size() * sizeof(float), 2, 2);
    buffer_prefault(b.data(), 64, 0, 1);
    buffer_prefault(nullptr, 0, 0, 1);
}
