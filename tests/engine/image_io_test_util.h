#pragma once
// Helpers of the image I/O tests: a temp folder, file bytes, and a hand-made PNG encoder
// (CRC-32 and Adler-32 computed by hand, deflate "stored" blocks), so the read side is
// checked independently of write_image; OIIO's own writer for other formats.
#include <catch2/catch.hpp>

#include <OpenImageIO/imageio.h>

#include <atomic>
#include <chrono>
#include <cstdint>
#include <filesystem>
#include <fstream>
#include <initializer_list>
#include <random>
#include <string>
#include <vector>

#include "engine/image.h"

namespace procbake::test {

namespace fs = std::filesystem;

/// A fresh folder under the system temp dir, removed with its contents at scope exit.
class TempDir {
public:
    TempDir()
    {
        static std::atomic<int> counter{0};
        const auto stamp = std::chrono::steady_clock::now().time_since_epoch().count();
        m_path =
            fs::temp_directory_path() / ("procbake_io_test_" + std::to_string(stamp) + "_" + std::to_string(counter++));
        fs::create_directories(m_path);
    }
    ~TempDir()
    {
        std::error_code ec;
        fs::remove_all(m_path, ec);
    }
    TempDir(const TempDir&) = delete;
    TempDir& operator=(const TempDir&) = delete;
    std::string file(const std::string& name) const { return (m_path / name).string(); }
    std::string dir() const { return m_path.string(); }

private:
    fs::path m_path;
};

inline std::string read_bytes(const std::string& path)
{
    std::ifstream f(path, std::ios::binary);
    return std::string(std::istreambuf_iterator<char>(f), std::istreambuf_iterator<char>());
}

inline void write_bytes(const std::string& path, const std::string& bytes)
{
    std::ofstream f(path, std::ios::binary);
    f.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
}

// --- A minimal PNG encoder (ISO/IEC 15948), for reference inputs -------------------

/// CRC-32 of ISO 3309 / ITU-T V.42 (polynomial 0xEDB88320, reflected), as PNG uses.
inline uint32_t crc32_of(const std::string& bytes)
{
    uint32_t crc = 0xFFFFFFFFu;
    for (unsigned char b : bytes) {
        crc ^= b;
        for (int i = 0; i < 8; ++i)
            crc = (crc >> 1) ^ (0xEDB88320u & (0u - (crc & 1u)));
    }
    return crc ^ 0xFFFFFFFFu;
}

/// Adler-32 of RFC 1950.
inline uint32_t adler32_of(const std::string& bytes)
{
    uint32_t a = 1, b = 0;
    for (unsigned char c : bytes) {
        a = (a + c) % 65521u;
        b = (b + a) % 65521u;
    }
    return (b << 16) | a;
}

inline void put_be32(std::string& s, uint32_t v)
{
    for (int shift = 24; shift >= 0; shift -= 8)
        s.push_back(static_cast<char>((v >> shift) & 0xFF));
}

inline std::string chunk(const std::string& type, const std::string& data)
{
    std::string out;
    put_be32(out, static_cast<uint32_t>(data.size()));
    const std::string body = type + data;
    out += body;
    put_be32(out, crc32_of(body));
    return out;
}

/// zlib stream of uncompressed deflate blocks (RFC 1950/1951, BTYPE = 00).
inline std::string zlib_stored(const std::string& raw)
{
    std::string out = "\x78\x01";
    size_t pos = 0;
    do {
        const size_t len = std::min<size_t>(65535, raw.size() - pos);
        const bool last = pos + len == raw.size();
        out.push_back(last ? 1 : 0);
        out.push_back(static_cast<char>(len & 0xFF));
        out.push_back(static_cast<char>(len >> 8));
        out.push_back(static_cast<char>(~len & 0xFF));
        out.push_back(static_cast<char>((~len >> 8) & 0xFF));
        out += raw.substr(pos, len);
        pos += len;
    } while (pos < raw.size());
    put_be32(out, adler32_of(raw));
    return out;
}

inline std::string ihdr(uint32_t w, uint32_t h, int bit_depth, int color_type)
{
    std::string d;
    put_be32(d, w);
    put_be32(d, h);
    d.push_back(static_cast<char>(bit_depth));
    d.push_back(static_cast<char>(color_type));
    d.append(3, '\0');  // compression, filter, interlace
    return chunk("IHDR", d);
}

const std::string kPngSignature = "\x89PNG\r\n\x1a\n";

/// A PNG from raw scanlines (each row given without its filter byte; filter 0 added).
inline std::string make_png(int w, int h, int bit_depth, int color_type, const std::vector<std::string>& rows,
                            const std::string& extra_chunks = "")
{
    std::string raw;
    for (const auto& r : rows)
        raw += std::string(1, '\0') + r;
    return kPngSignature + ihdr(static_cast<uint32_t>(w), static_cast<uint32_t>(h), bit_depth, color_type) +
           extra_chunks + chunk("IDAT", zlib_stored(raw)) + chunk("IEND", "");
}

inline std::string bytes_of(std::initializer_list<int> v)
{
    std::string s;
    for (int b : v)
        s.push_back(static_cast<char>(b));
    return s;
}

inline Image make_image(int w, int h, int c, uint32_t seed)
{
    Image img(w, h, c);
    std::mt19937 rng(seed);
    std::uniform_real_distribution<float> dist(0.0f, 1.0f);
    for (float& v : img.pixels)
        v = dist(rng);
    return img;
}

inline std::string oiio_attribute(const std::string& path, const std::string& name)
{
    auto in = OIIO::ImageInput::open(path);
    REQUIRE(in);
    const std::string v = in->spec().get_string_attribute(name);
    in->close();
    return v;
}


/// Writes `codes` (w×h×c, native type `type`) with OIIO's own writer for `plugin`.
template <typename T>
inline void oiio_write(const std::string& path, const char* plugin, int w, int h, int c, OIIO::TypeDesc type,
                       const std::vector<T>& values)
{
    auto out = OIIO::ImageOutput::create(plugin);
    REQUIRE(out);
    OIIO::ImageSpec spec(w, h, c, type);
    if (std::string(plugin) == "jpeg")
        spec.attribute("Compression", "jpeg:100");
    REQUIRE(out->open(path, spec));
    REQUIRE(out->write_image(type, values.data()));
    REQUIRE(out->close());
}

}  // namespace procbake::test
