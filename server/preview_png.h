#pragma once
/// The PNG of POST /v1/preview (issue 17 item 4), written with zlib directly instead of
/// through OIIO/libpng: the pixel codes are write_image's (png_codes8/16, SPEC §8), so a
/// decoder reads the very pixels of refined.png; only the bytes differ (previews are no
/// artifacts). One IDAT chunk, an sRGB chunk when the codes are sRGB, no text chunks.
///  - Filter and zlib settings: PreviewPngOptions; the defaults were chosen by measuring
///    the sample preview (512², 8-bit RGB, see preview_png.cpp).
///  - Input: 1–4 channels (grey, grey+alpha, RGB, RGBA), width and height ≥ 1, the
///    filtered image below 2^31 − 1 bytes (one IDAT chunk; previews are at most
///    preview-max-side² pixels, far below).
///  - Threads: any (no shared state). Deterministic: same image and options, same bytes.
#include <string>

#include "engine/image.h"
#include "engine/status.h"

namespace procbake {

/// The PNG row filter applied to every row (PNG spec §9.2: 0 none, 1 sub, 2 up, 4 paeth).
enum class PngRowFilter {
    none = 0,
    sub = 1,
    up = 2,
    paeth = 4
};

/// Who deflates: zlib (with `level` and `strategy`) or huffman_deflate.h (literals only).
enum class PngDeflate {
    zlib,
    huffman
};

struct PreviewPngOptions {
    bool sixteen_bit = false;  ///< 16-bit samples, else 8-bit
    PngRowFilter filter = PngRowFilter::up;
    PngDeflate deflate = PngDeflate::huffman;
    int level = 1;  ///< zlib level, [0, 9]
    /// zlib strategy: Z_DEFAULT_STRATEGY (0), Z_FILTERED (1), Z_HUFFMAN_ONLY (2), Z_RLE (3).
    int strategy = 2;
};

/// The PNG file of `img` (linear values). `colorspace` as in write_image: srgb encodes the
/// colour channels to sRGB (and writes the sRGB chunk), linear / data writes the values as
/// they are. Errors: an empty image or more than 4 channels (invalid_input), zlib
/// failure (internal).
Result<std::string> encode_preview_png(const Image& img, ColorSpace colorspace, const PreviewPngOptions& opt = {});

}  // namespace procbake
