#include "preview_png.h"

#include <zlib.h>

#include <algorithm>
#include <cstdint>
#include <cstring>
#include <mutex>
#include <vector>

#include "engine/image_io.h"
#include "huffman_deflate.h"

namespace procbake {

// The defaults (preview_png.h), measured on the sample preview (512² 8-bit RGB: noise that
// deflates to a third at best; best of 9 runs' thread CPU time, one core, loaded machine,
// issue 17 item 4): OIIO/libpng at level 1, adaptive filters 11.2 ms, 268 KB. Written here:
// level 1 with filter none / sub / up / paeth 11.0 / 11.2 / 10.8 / 14.0 ms (328 / 287 /
// 268 / 263 KB); Z_RLE 8.3 / 10.6 / 9.8 / 13.1 ms (577 / 264 / 250 / 212 KB); Z_HUFFMAN_ONLY
// 8.0 / 8.1 / 7.5 / 10.9 ms (577 / 266 / 262 / 204 KB); stored (level 0) 2.4 ms, 787 KB.
// So Huffman coding only (the noise leaves LZ77 matches little to find), and zlib's own
// Huffman-only pass still costs ~5 ms of bookkeeping per symbol: huffman_deflate.h codes
// the whole image with one table, "up" 4.6 ms for 268 KB (none / sub / paeth: 3.9 / 4.6 /
// 8.2 ms, 606 / 267 / 204 KB), of which ~2.2 ms are the sRGB codes and the filter.
// libdeflate 1.14 level 1 (sub) took 6.4 ms for 261 KB: not worth a dependency.
// The file layout is the PNG specification's (W3C PNG, 2nd edition: signature, IHDR, sRGB,
// IDAT, IEND; each chunk length, type, data, CRC-32 of type and data), reimplemented from it.
static_assert(Z_HUFFMAN_ONLY == 2 && Z_RLE == 3 && Z_FILTERED == 1 && Z_DEFAULT_STRATEGY == 0);

namespace {

void put32(std::string& out, uint32_t v)
{
    const char b[4] = {static_cast<char>(v >> 24), static_cast<char>(v >> 16), static_cast<char>(v >> 8),
                       static_cast<char>(v)};
    out.append(b, 4);
}

// Appends one chunk whose data are already in `out` from `data_at` on (after a 4-byte
// length placeholder and the 4-byte type at data_at − 8): fills the length, adds the CRC.
void close_chunk(std::string& out, size_t data_at)
{
    const uint32_t len = static_cast<uint32_t>(out.size() - data_at);
    for (int k = 0; k < 4; ++k)
        out[data_at - 8 + k] = static_cast<char>(len >> (24 - 8 * k));
    const auto* type = reinterpret_cast<const Bytef*>(out.data() + data_at - 4);
    put32(out, static_cast<uint32_t>(crc32(crc32(0L, Z_NULL, 0), type, static_cast<uInt>(len + 4))));
}

size_t open_chunk(std::string& out, const char type[4])
{
    put32(out, 0);
    out.append(type, 4);
    return out.size();
}

// PNG §9.4's Paeth predictor.
inline uint8_t paeth(int a, int b, int c)
{
    const int p = a + b - c;
    const int pa = std::abs(p - a), pb = std::abs(p - b), pc = std::abs(p - c);
    return static_cast<uint8_t>(pa <= pb && pa <= pc ? a : pb <= pc ? b : c);
}

// Row `cur` (raw bytes, `bpp` bytes per pixel) filtered against `prev` (the previous raw
// row, zeros for the first) into out[1..], out[0] = the filter type.
void filter_row(PngRowFilter f, const uint8_t* cur, const uint8_t* prev, size_t n, size_t bpp, uint8_t* out)
{
    out[0] = static_cast<uint8_t>(f);
    uint8_t* o = out + 1;
    switch (f) {
        case PngRowFilter::none:
            std::memcpy(o, cur, n);
            break;
        case PngRowFilter::sub:
            std::memcpy(o, cur, std::min(bpp, n));
            for (size_t i = bpp; i < n; ++i)
                o[i] = static_cast<uint8_t>(cur[i] - cur[i - bpp]);
            break;
        case PngRowFilter::up:
            for (size_t i = 0; i < n; ++i)
                o[i] = static_cast<uint8_t>(cur[i] - prev[i]);
            break;
        case PngRowFilter::paeth:
            for (size_t i = 0; i < n; ++i) {
                const int a = i >= bpp ? cur[i - bpp] : 0, c = i >= bpp ? prev[i - bpp] : 0;
                o[i] = static_cast<uint8_t>(cur[i] - paeth(a, prev[i], c));
            }
            break;
    }
}

// One image row as PNG sample bytes (16-bit big-endian).
void row_bytes(const Image& img, int y, ColorSpace cs, bool sixteen, std::vector<uint16_t>& codes16, uint8_t* out)
{
    const size_t n = static_cast<size_t>(img.width) * static_cast<size_t>(img.channels);
    const float* src = img.at(0, y);
    if (!sixteen)
        return png_codes8(src, n, img.channels, cs, out);
    codes16.resize(n);
    png_codes16(src, n, img.channels, cs, codes16.data());
    for (size_t i = 0; i < n; ++i) {
        out[2 * i] = static_cast<uint8_t>(codes16[i] >> 8);
        out[2 * i + 1] = static_cast<uint8_t>(codes16[i]);
    }
}

// The filtered rows' buffers, kept between previews: a fresh 0.8 MB buffer per 512²
// preview cost its zero-fill and page faults, ~1.6 ms of CPU (issue 17 item 4). At most
// kKept buffers of at most kKeptBytes each stay (≤ 6 MiB idle, whatever the HTTP threads);
// a larger image gets a buffer of its own. Contents are never read before being written.
class ScratchPool {
public:
    static constexpr size_t kKept = 4, kKeptBytes = size_t(3) << 19;
    std::vector<uint8_t> take(size_t n)
    {
        std::vector<uint8_t> b;
        if (n <= kKeptBytes) {
            std::lock_guard<std::mutex> lock(mu_);
            if (!free_.empty()) {
                b = std::move(free_.back());
                free_.pop_back();
            }
        }
        if (b.size() < n) {
            b.reserve(n);  // exactly n: resize alone may double the capacity
            b.resize(n);
        }
        return b;
    }
    void give(std::vector<uint8_t> b)
    {
        if (b.capacity() > kKeptBytes)
            return;
        std::lock_guard<std::mutex> lock(mu_);
        if (free_.size() < kKept)
            free_.push_back(std::move(b));
    }

private:
    std::mutex mu_;
    std::vector<std::vector<uint8_t>> free_;
};

ScratchPool& scratch_pool()
{
    static ScratchPool pool;
    return pool;
}

// Appends the zlib stream of `data` (zlib's deflate, opt.level and opt.strategy) to `out`.
Status zlib_deflate(const uint8_t* data, size_t n, const PreviewPngOptions& opt, std::string& out)
{
    z_stream z{};
    if (deflateInit2(&z, std::clamp(opt.level, 0, 9), Z_DEFLATED, 15, 8, opt.strategy) != Z_OK)
        return Error{ErrorKind::internal, "", "preview PNG: deflateInit2 failed"};
    const size_t at = out.size();
    out.resize(at + deflateBound(&z, static_cast<uLong>(n)));
    z.next_in = const_cast<Bytef*>(data);
    z.avail_in = static_cast<uInt>(n);
    z.next_out = reinterpret_cast<Bytef*>(out.data() + at);
    z.avail_out = static_cast<uInt>(out.size() - at);
    const int rc = deflate(&z, Z_FINISH);
    out.resize(out.size() - z.avail_out);
    deflateEnd(&z);
    if (rc != Z_STREAM_END)
        return Error{ErrorKind::internal, "", "preview PNG: deflate failed (" + std::to_string(rc) + ")"};
    return {};
}

}  // namespace

Result<std::string> encode_preview_png(const Image& img, ColorSpace colorspace, const PreviewPngOptions& opt)
{
    if (img.width < 1 || img.height < 1 || img.channels < 1 || img.channels > 4 ||
        img.pixels.size() != static_cast<size_t>(img.width) * img.height * img.channels)
        return invalid("image", "preview PNG: " + std::to_string(img.width) + "x" + std::to_string(img.height) + "x" +
                                    std::to_string(img.channels) + " image: must be non-empty with 1-4 channels");
    static constexpr uint8_t kColourType[5] = {0, 0, 4, 2, 6};  // grey, grey+alpha, RGB, RGBA
    const size_t bpp = static_cast<size_t>(img.channels) * (opt.sixteen_bit ? 2 : 1);
    const size_t row = static_cast<size_t>(img.width) * bpp;

    // Every row filtered into one buffer (raw rows alternate between two: the filters look
    // at the previous raw row), then deflated at once.
    const size_t raw = (row + 1) * static_cast<size_t>(img.height);
    std::vector<uint8_t> rows(2 * row, 0), filtered = scratch_pool().take(raw);
    std::vector<uint16_t> codes16;
    for (int y = 0; y < img.height; ++y) {
        uint8_t* cur = rows.data() + (y % 2) * row;
        const uint8_t* prev = rows.data() + ((y + 1) % 2) * row;  // zeros for row 0
        row_bytes(img, y, colorspace, opt.sixteen_bit, codes16, cur);
        filter_row(opt.filter, cur, prev, row, bpp, filtered.data() + static_cast<size_t>(y) * (row + 1));
    }

    // huffman_zlib reserves the stream and the 16 bytes after it (one allocation).
    constexpr size_t kAfterIdat = 4 + 12;  // IDAT's CRC, IEND
    std::string out;
    out.reserve(opt.deflate == PngDeflate::huffman ? 64 : raw + raw / 8 + 1024);
    out.append("\x89PNG\r\n\x1a\n", 8);
    size_t at = open_chunk(out, "IHDR");
    put32(out, static_cast<uint32_t>(img.width));
    put32(out, static_cast<uint32_t>(img.height));
    const char ihdr[5] = {static_cast<char>(opt.sixteen_bit ? 16 : 8), static_cast<char>(kColourType[img.channels]), 0,
                          0, 0};
    out.append(ihdr, 5);
    close_chunk(out, at);
    if (colorspace == ColorSpace::srgb) {
        at = open_chunk(out, "sRGB");
        out.push_back(0);  // rendering intent: perceptual
        close_chunk(out, at);
    }
    at = open_chunk(out, "IDAT");
    if (opt.deflate == PngDeflate::huffman) {
        huffman_zlib(filtered.data(), raw, out, kAfterIdat);
    } else if (auto st = zlib_deflate(filtered.data(), raw, opt, out); !st) {
        scratch_pool().give(std::move(filtered));
        return st.error();
    }
    scratch_pool().give(std::move(filtered));
    close_chunk(out, at);
    at = open_chunk(out, "IEND");
    close_chunk(out, at);
    return out;
}

}  // namespace procbake
