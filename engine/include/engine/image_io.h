#pragma once
/// Image files through OpenImageIO 2.4: the edge of the engine.
/// Reading: PNG (8/16-bit, palette, grey, grey+alpha, RGB, RGBA), JPEG, TIFF, EXR.
/// Every image is returned as 4-channel RGBA float (grey is expanded, a missing
/// alpha becomes 1). Colour is decoded to linear on read when the file is sRGB.
/// Threads: every function is reentrant. Errors name the file's role (`field`),
/// never a server path unless the caller passes one.
#include <cstdint>
#include <memory>
#include <string>
#include <string_view>

#include "engine/image.h"
#include "engine/status.h"

namespace procbake {

struct ImageInfo {
    int width = 0;
    int height = 0;
    int channels = 0;
    int bits = 0;  ///< bits per channel of the stored data (8, 16, 32 for float, 16 for half)
    bool is_float = false;  ///< half/float storage
    std::string format;  ///< OIIO format name: "png", "openexr", "jpeg", "tiff"
};

struct ReadLimits {
    int64_t max_width = 65536;
    int64_t max_height = 65536;
    int64_t max_pixels = int64_t(1) << 28;  ///< checked from the header, before decoding
};

/// How stored values become engine values.
/// "auto": 8/16-bit integer files are sRGB, half/float files are linear.
/// "srgb", "linear": forced. "data": no conversion at all (heights, labels).
enum class Decode {
    automatic,
    srgb,
    linear,
    data
};
bool parse_decode(std::string_view name, Decode* out);  ///< "auto", "srgb", "linear", "data"

/// Reads only the header. `field` names the input in messages ("texture", "heightfield").
Result<ImageInfo> probe_image(const std::string& path, const std::string& field);
Result<ImageInfo> probe_image_memory(std::string_view bytes, const std::string& field);

/// Reads and decodes. Refuses dimensions above `limits` from the header, before
/// decoding (a decompression bomb never allocates), 0×0 images, corrupt files, and
/// NaN/Inf texels (the message gives the first bad texel's coordinates).
/// The result has 4 channels; `colorspace` is linear (colour) or data.
Result<Image> read_image(const std::string& path, const std::string& field, Decode decode,
                         const ReadLimits& limits = {});
Result<Image> read_image_memory(std::string_view bytes, const std::string& field, Decode decode,
                                const ReadLimits& limits = {});

enum class FileFormat {
    exr_half,
    exr_float,
    png8,
    png16
};

/// PNG settings of every PNG we write: zlib level 3 with the "up" filter writes 16-bit
/// noise about 3.6x faster than libpng's defaults (level 6, adaptive filters) for
/// files about 11% larger (measured on a 2048² refined bake; docs/performance.md).
inline constexpr int kPngCompressionLevel = 3;
inline constexpr int kPngFilterUp = 32;  ///< PNG_FILTER_UP

/// Writes `img` (1–4 channels). `colorspace` is what the file's numbers mean and is
/// recorded in its metadata ("procbake:colorspace" and "oiio:ColorSpace"):
///  - ColorSpace::srgb: img holds linear values, they are sRGB-encoded on write (PNG only);
///  - ColorSpace::linear / data: values are written as they are.
/// PNG values are clamped to [0, 1] and quantised as floor(v·(2^bits − 1) + 0.5) (SPEC §8).
/// EXR is ZIP-compressed (on OpenEXR's thread pool). The format is given explicitly so
/// that temporary names work. On error the file at `path` is removed.
Status write_image(const std::string& path, const Image& img, FileFormat format, ColorSpace colorspace);

/// The bytes write_image would write, in memory (no file at all). (Previews have a
/// writer of their own: server/preview_png.h.)
Result<std::string> encode_image(const Image& img, FileFormat format, ColorSpace colorspace);

/// The same file written strip by strip, rows in order: open, write_rows for
/// consecutive [y0, y1) ranges until every row is written, close. The bytes equal
/// write_image's for the same pixels whatever the strips. Memory: the strip the caller
/// holds plus at most 4 Mi converted values. An error, or destruction before close(),
/// removes the file. Not thread-safe; one writer per file.
class ImageStreamWriter {
public:
    ImageStreamWriter();
    ~ImageStreamWriter();
    ImageStreamWriter(ImageStreamWriter&&) noexcept;
    ImageStreamWriter& operator=(ImageStreamWriter&&) noexcept;

    Status open(const std::string& path, int width, int height, int channels, FileFormat format, ColorSpace colorspace);
    /// `rows`: (y1 − y0)·width·channels floats; y0 must be the first row not yet written.
    Status write_rows(int y0, int y1, const float* rows);
    Status close();
    void abandon();  ///< closes and removes the file (no-op when closed)
    bool is_open() const { return m != nullptr; }
    size_t buffer_bytes() const;  ///< conversion buffers held now

private:
    friend Result<std::string> encode_image(const Image&, FileFormat, ColorSpace);
    Status open_impl(const std::string& path, void* proxy, int width, int height, int channels, FileFormat format,
                     ColorSpace colorspace);
    struct Impl;
    std::unique_ptr<Impl> m;
};

/// The quantisation of SPEC §8 to `max_code` = 2^bits − 1: floor(clamp(v, 0, 1)·max_code
/// + 0.5); NaN becomes 0. Range: [0, max_code], integral.
double quantize(double v, double max_code);

/// The 16-bit quantisation of SPEC §8, for comparisons: floor(clamp(v, 0, 1)·65535 + 0.5).
uint16_t quantize16(double v);

/// The PNG sample codes write_image writes for `n` interleaved values of `channels`-channel
/// pixels (1–4): colour channels sRGB-encoded when `colorspace` is srgb (alpha never),
/// then quantize to 255 / 65535 (SPEC §8). For writers of their own (previews).
/// Threads: any. Deterministic.
void png_codes8(const float* src, size_t n, int channels, ColorSpace colorspace, uint8_t* out);
void png_codes16(const float* src, size_t n, int channels, ColorSpace colorspace, uint16_t* out);

/// The 8-bit sRGB code of SPEC §8 of a linear value, quantize(linear_to_srgb(v), 255)
/// exactly (NaN: 0), from a table of the 255 steps (no pow per value; engine/src/srgb8.cpp).
/// Threads: any.
uint8_t srgb8_code(float v);
/// srgb8_code of src[0..n) into out[0..n) (a row at a time: previews convert 0.8 M values).
void srgb8_codes(const float* src, size_t n, uint8_t* out);

}  // namespace procbake
