#pragma once
/// Image: a W×H grid of float texels, interleaved channels, row 0 at the top.
/// Texel (i, j) holds the value at texture-space point (i + 0.5, j + 0.5) (SPEC §1).
/// Values are linear light unless `colorspace` says otherwise; they are not clamped.
#include <algorithm>
#include <cstddef>
#include <cstdint>
#include <string>

#include "engine/buffer.h"

namespace procbake {

/// How the numbers of an image are to be read.
enum class ColorSpace {
    linear,  ///< scene-linear colour
    srgb,  ///< sRGB-encoded colour (decoded to linear on read)
    data  ///< not a colour: heights, normals, LUT values, labels
};
const char* to_string(ColorSpace c);

struct Image {
    int width = 0;
    int height = 0;
    int channels = 0;
    ColorSpace colorspace = ColorSpace::linear;
    FloatBuffer pixels;  ///< width*height*channels floats

    /// Tag of the constructor that leaves the pixels unset (see engine/buffer.h).
    struct Uninitialized {};
    static constexpr Uninitialized uninitialized{};

    Image() = default;
    /// Every pixel 0.
    Image(int w, int h, int c, ColorSpace cs = ColorSpace::linear) : Image(w, h, c, cs, uninitialized)
    {
        std::fill(pixels.begin(), pixels.end(), 0.0f);
    }
    /// Pixels unset: for writers that set every value (the bake's output, heights,
    /// normals), so no thread zero-fills and the writers first-touch the pages.
    Image(int w, int h, int c, ColorSpace cs, Uninitialized)
        : width(w),
          height(h),
          channels(c),
          colorspace(cs),
          pixels(static_cast<size_t>(w) * static_cast<size_t>(h) * static_cast<size_t>(c))
    {
    }
    bool empty() const { return width <= 0 || height <= 0 || channels <= 0; }
    size_t index(int x, int y) const
    {
        return (static_cast<size_t>(y) * static_cast<size_t>(width) + static_cast<size_t>(x)) *
               static_cast<size_t>(channels);
    }
    float* at(int x, int y) { return pixels.data() + index(x, y); }
    const float* at(int x, int y) const { return pixels.data() + index(x, y); }
};

/// "640x480x4 linear"
std::string to_string(const Image& img);

}  // namespace procbake
