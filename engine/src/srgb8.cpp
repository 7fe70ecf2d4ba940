// 8-bit sRGB encoding by table (issue 17 item 4: previews spent ~7% of their CPU in pow).
#include <array>
#include <cstdint>
#include <cstring>
#include <limits>
#include <vector>

#include "engine/color.h"
#include "engine/image_io.h"

namespace procbake {

namespace {

// The 8-bit sRGB codes of SPEC §8 without a pow per value: the 255 linear values where
// quantize(linear_to_srgb(v), 255) steps up, found once from that very function by
// bisection over the bit patterns of non-negative floats (ordered like the floats).
// The function is nondecreasing in v, so a value's code is the count of thresholds ≤ v:
// the same byte for every float, NaN (0) and ±Inf included (tests/engine/image_io_test.cpp
// checks every float around every threshold and a sweep of all others).
// Look-up: the top 16 bits of v ∈ [0, 1) pick one of 16256 buckets (2^16 floats each,
// 1/128 of an octave); `base` holds the thresholds ≤ the bucket's first float. A bucket
// spans at most 0.88 codes (sRGB slope · width ≤ 255 · 1.055/2.4 · 2^-7), so at most one
// threshold lies inside: code = base + (v ≥ t[base]), two loads and no branch on v.
// The constructor checks that; where it would not hold, the binary search answers.
struct Srgb8Thresholds {
    static constexpr uint32_t kOne = 0x3f800000u;  // the bits of 1.0f
    static constexpr uint32_t kBuckets = kOne >> 16;
    std::array<float, 256> t{};  // t[255] = +Inf: never reached by a value < 1
    std::vector<uint8_t> base = std::vector<uint8_t>(kBuckets);
    bool one_step = true;  // at most one threshold inside every bucket

    Srgb8Thresholds()
    {
        auto code = [](uint32_t bits) { return quantize(linear_to_srgb(float_of(bits)), 255.0); };
        for (int k = 1; k <= 255; ++k) {
            uint32_t lo = 0, hi = kOne;  // code(0) = 0 < k <= 255 = code(1)
            while (hi - lo > 1) {
                const uint32_t mid = lo + (hi - lo) / 2;
                (code(mid) >= k ? hi : lo) = mid;
            }
            t[static_cast<size_t>(k - 1)] = float_of(hi);
        }
        t[255] = std::numeric_limits<float>::infinity();
        for (uint32_t b = 0; b < kBuckets; ++b) {
            const size_t n = search(float_of(b << 16));
            base[b] = static_cast<uint8_t>(n);
            if (n + 1 < 255 && t[n + 1] <= float_of((b << 16) | 0xffffu))
                one_step = false;
        }
    }
    static float float_of(uint32_t bits)
    {
        float v;
        std::memcpy(&v, &bits, sizeof v);
        return v;
    }
    size_t search(float v) const
    {
        size_t i = 0;  // thresholds ≤ v; NaN compares false everywhere: 0
        for (size_t step = 128; step; step >>= 1)
            if (v >= t[i + step - 1])
                i += step;
        return i;
    }
    uint8_t code(float v) const
    {
        uint32_t bits;
        std::memcpy(&bits, &v, sizeof bits);
        if (bits >= kOne)  // 1 and above, +Inf: 255; negative, -0 and NaN: 0
            return bits <= 0x7f800000u ? 255 : 0;
        if (!one_step)
            return static_cast<uint8_t>(search(v));
        const uint8_t n = base[bits >> 16];
        return static_cast<uint8_t>(n + (v >= t[n]));
    }
};

const Srgb8Thresholds& srgb8_thresholds()
{
    static const Srgb8Thresholds table;  // built once, thread-safe (C++11 statics)
    return table;
}

}  // namespace

uint8_t srgb8_code(float v)
{
    return srgb8_thresholds().code(v);
}

void srgb8_codes(const float* src, size_t n, uint8_t* out)
{
    const Srgb8Thresholds& t = srgb8_thresholds();  // once, not per value
    for (size_t i = 0; i < n; ++i)
        out[i] = t.code(src[i]);
}

}  // namespace procbake
