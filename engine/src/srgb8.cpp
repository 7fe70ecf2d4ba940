// 8-bit sRGB encoding by table (issue 17 item 4: previews spent ~7% of their CPU in pow).
#include <array>
#include <cstdint>
#include <cstring>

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
struct Srgb8Thresholds {
    std::array<float, 255> t{};
    Srgb8Thresholds()
    {
        auto code = [](uint32_t bits) {
            float v;
            std::memcpy(&v, &bits, sizeof v);
            return quantize(linear_to_srgb(v), 255.0);
        };
        for (int k = 1; k <= 255; ++k) {
            uint32_t lo = 0, hi = 0x3f800000u;  // code(0) = 0 < k <= 255 = code(1)
            while (hi - lo > 1) {
                const uint32_t mid = lo + (hi - lo) / 2;
                (code(mid) >= k ? hi : lo) = mid;
            }
            std::memcpy(&t[static_cast<size_t>(k - 1)], &hi, sizeof hi);
        }
    }
    uint8_t code(float v) const
    {
        size_t i = 0;  // thresholds ≤ v; NaN compares false everywhere: 0
        for (size_t step = 128; step; step >>= 1)
            if (v >= t[i + step - 1])
                i += step;
        return static_cast<uint8_t>(i);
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

}  // namespace procbake
