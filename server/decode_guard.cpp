#include "decode_guard.h"

#include <zlib.h>

#include <algorithm>
#include <vector>

namespace procbake {

namespace {

uint32_t be32(const unsigned char* p)
{
    return (uint32_t(p[0]) << 24) | (uint32_t(p[1]) << 16) | (uint32_t(p[2]) << 8) | uint32_t(p[3]);
}

// Bytes of filtered image data a PNG header promises (PNG spec §7.2, §8.2 Adam7): each
// row is one filter byte plus ceil(width·bits per pixel / 8); an interlaced image is seven
// reduced images. 0 for a header the decoder will refuse anyway.
uint64_t expected_png_bytes(uint32_t w, uint32_t h, int bit_depth, int color_type, int interlace)
{
    int channels = 0;
    switch (color_type) {
        case 0:
            channels = 1;
            break;
        case 2:
            channels = 3;
            break;
        case 3:
            channels = 1;
            break;
        case 4:
            channels = 2;
            break;
        case 6:
            channels = 4;
            break;
        default:
            return 0;
    }
    const uint64_t bpp = uint64_t(channels) * uint64_t(bit_depth);
    auto rows = [&](uint64_t pw, uint64_t ph) { return pw == 0 || ph == 0 ? 0 : ph * (1 + (pw * bpp + 7) / 8); };
    if (interlace == 0)
        return rows(w, h);
    // Adam7 passes: (x0, y0, dx, dy).
    static const int pass[7][4] = {{0, 0, 8, 8}, {4, 0, 8, 8}, {0, 4, 4, 8}, {2, 0, 4, 4},
                                   {0, 2, 2, 4}, {1, 0, 2, 2}, {0, 1, 1, 2}};
    uint64_t total = 0;
    for (const auto& p : pass) {
        uint64_t pw = w > uint32_t(p[0]) ? (w - p[0] + p[2] - 1) / p[2] : 0;
        uint64_t ph = h > uint32_t(p[1]) ? (h - p[1] + p[3] - 1) / p[3] : 0;
        total += rows(pw, ph);
    }
    return total;
}

}  // namespace

std::optional<std::string> check_png_data(std::string_view bytes, const std::string& field)
{
    static const unsigned char sig[8] = {0x89, 'P', 'N', 'G', '\r', '\n', 0x1a, '\n'};
    const auto* b = reinterpret_cast<const unsigned char*>(bytes.data());
    if (bytes.size() < 33 || !std::equal(sig, sig + 8, b) || std::string_view(bytes.data() + 12, 4) != "IHDR")
        return std::nullopt;
    const uint32_t w = be32(b + 16), h = be32(b + 20);
    const uint64_t expected = expected_png_bytes(w, h, b[24], b[25], b[28]);
    if (expected == 0)
        return std::nullopt;

    z_stream z{};
    if (inflateInit(&z) != Z_OK)
        return std::nullopt;
    std::vector<unsigned char> out(1 << 16);
    uint64_t produced = 0;
    bool stream_end = false, corrupt = false;
    size_t pos = 8;
    // Inflate the IDAT chunks in order, discarding the output, until the header's bytes
    // are all there.
    while (pos + 12 <= bytes.size() && produced < expected && !stream_end && !corrupt) {
        const uint32_t len = be32(b + pos);
        std::string_view type(bytes.data() + pos + 4, 4);
        if (uint64_t(len) > bytes.size() - pos - 12)
            break;  // a chunk cut short: what came before it is all there is
        if (type == "IDAT") {
            z.next_in = const_cast<Bytef*>(b + pos + 8);
            z.avail_in = len;
            while (z.avail_in > 0 && produced < expected) {
                z.next_out = out.data();
                z.avail_out = uInt(out.size());
                int rc = inflate(&z, Z_NO_FLUSH);
                produced += out.size() - z.avail_out;
                if (rc == Z_STREAM_END) {
                    stream_end = true;
                    break;
                }
                if (rc != Z_OK) {
                    corrupt = rc != Z_BUF_ERROR;
                    break;
                }
            }
        } else if (type == "IEND") {
            break;
        }
        pos += 12 + size_t(len);
    }
    inflateEnd(&z);
    if (corrupt)
        return field + ": the PNG's compressed image data is corrupt; send an intact file";
    if (produced >= expected)
        return std::nullopt;
    // Each row is 1 + rowbytes long for a non-interlaced image; the count is indicative
    // for an interlaced one.
    uint64_t row = h ? expected / h : 1;
    return field + " " + std::to_string(w) + "x" + std::to_string(h) + ": the PNG's image data ends after row " +
           std::to_string(produced / std::max<uint64_t>(1, row)) + " of " + std::to_string(h) +
           " (truncated); send the whole file";
}

DecodeBudget::Ticket DecodeBudget::acquire(int64_t pixels, const std::string& field, std::chrono::milliseconds wait,
                                           Problem& refused)
{
    pixels = std::max<int64_t>(1, pixels);
    std::unique_lock lock(m_mutex);
    if (pixels > m_max) {
        ++m_refused;
        refused = problem(413, "too-large", "Image too large", field,
                          field + ": " + std::to_string(pixels) + " pixels to decode; the server decodes at most " +
                              std::to_string(m_max) + " pixels at once (max-decode-pixels)");
        return nullptr;
    }
    if (!m_room.wait_for(lock, wait, [&] { return m_in_flight + pixels <= m_max; })) {
        ++m_refused;
        refused =
            problem(503, "busy", "Busy", field,
                    field + ": " + std::to_string(pixels) + " pixels to decode while " + std::to_string(m_in_flight) +
                        " of max-decode-pixels " + std::to_string(m_max) + " are being decoded; retry after 1 s");
        refused.headers.push_back({"Retry-After", "1"});
        return nullptr;
    }
    m_in_flight += pixels;
    m_high_water = std::max(m_high_water, m_in_flight);
    return Ticket(static_cast<void*>(this), [this, pixels](void*) {
        {
            std::lock_guard l(m_mutex);
            m_in_flight -= pixels;
        }
        m_room.notify_all();
    });
}

int64_t DecodeBudget::in_flight() const
{
    std::lock_guard l(m_mutex);
    return m_in_flight;
}

int64_t DecodeBudget::high_water() const
{
    std::lock_guard l(m_mutex);
    return m_high_water;
}

uint64_t DecodeBudget::refused() const
{
    std::lock_guard l(m_mutex);
    return m_refused;
}

}  // namespace procbake
