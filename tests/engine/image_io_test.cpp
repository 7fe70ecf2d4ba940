// Image I/O through OpenImageIO: round trips, decoding rules, limits and bad input.
// Reference PNGs are built byte by byte here (CRC-32 and Adler-32 computed by hand,
// deflate "stored" blocks), so the read side is checked independently of write_image.
#include <catch2/catch.hpp>

#include <OpenImageIO/imageio.h>

#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <filesystem>
#include <fstream>
#include <limits>
#include <random>
#include <string>
#include <vector>

#include "engine/color.h"
#include "engine/image_io.h"

using namespace procbake;
namespace fs = std::filesystem;

namespace {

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

std::string read_bytes(const std::string& path)
{
    std::ifstream f(path, std::ios::binary);
    return std::string(std::istreambuf_iterator<char>(f), std::istreambuf_iterator<char>());
}

void write_bytes(const std::string& path, const std::string& bytes)
{
    std::ofstream f(path, std::ios::binary);
    f.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
}

// --- A minimal PNG encoder (ISO/IEC 15948), for reference inputs -------------------

/// CRC-32 of ISO 3309 / ITU-T V.42 (polynomial 0xEDB88320, reflected), as PNG uses.
uint32_t crc32_of(const std::string& bytes)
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
uint32_t adler32_of(const std::string& bytes)
{
    uint32_t a = 1, b = 0;
    for (unsigned char c : bytes) {
        a = (a + c) % 65521u;
        b = (b + a) % 65521u;
    }
    return (b << 16) | a;
}

void put_be32(std::string& s, uint32_t v)
{
    for (int shift = 24; shift >= 0; shift -= 8)
        s.push_back(static_cast<char>((v >> shift) & 0xFF));
}

std::string chunk(const std::string& type, const std::string& data)
{
    std::string out;
    put_be32(out, static_cast<uint32_t>(data.size()));
    const std::string body = type + data;
    out += body;
    put_be32(out, crc32_of(body));
    return out;
}

/// zlib stream of uncompressed deflate blocks (RFC 1950/1951, BTYPE = 00).
std::string zlib_stored(const std::string& raw)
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

std::string ihdr(uint32_t w, uint32_t h, int bit_depth, int color_type)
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
std::string make_png(int w, int h, int bit_depth, int color_type, const std::vector<std::string>& rows,
                     const std::string& extra_chunks = "")
{
    std::string raw;
    for (const auto& r : rows)
        raw += std::string(1, '\0') + r;
    return kPngSignature + ihdr(static_cast<uint32_t>(w), static_cast<uint32_t>(h), bit_depth, color_type) +
           extra_chunks + chunk("IDAT", zlib_stored(raw)) + chunk("IEND", "");
}

std::string bytes_of(std::initializer_list<int> v)
{
    std::string s;
    for (int b : v)
        s.push_back(static_cast<char>(b));
    return s;
}

Image make_image(int w, int h, int c, uint32_t seed)
{
    Image img(w, h, c);
    std::mt19937 rng(seed);
    std::uniform_real_distribution<float> dist(0.0f, 1.0f);
    for (float& v : img.pixels)
        v = dist(rng);
    return img;
}

std::string oiio_attribute(const std::string& path, const std::string& name)
{
    auto in = OIIO::ImageInput::open(path);
    REQUIRE(in);
    const std::string v = in->spec().get_string_attribute(name);
    in->close();
    return v;
}

}  // namespace

TEST_CASE("hand-made PNG encoder produces known CRCs", "[image_io]")
{
    // Published check value of CRC-32: "123456789" → 0xCBF43926; Adler-32 of
    // "Wikipedia" → 0x11E60398 (RFC 1950 example on Wikipedia).
    CHECK(crc32_of("123456789") == 0xCBF43926u);
    CHECK(adler32_of("Wikipedia") == 0x11E60398u);
    // The IEND chunk of every PNG ends in AE 42 60 82.
    CHECK(chunk("IEND", "") == bytes_of({0, 0, 0, 0, 'I', 'E', 'N', 'D', 0xAE, 0x42, 0x60, 0x82}));
}

TEST_CASE("parse_decode accepts exactly the four names", "[image_io]")
{
    Decode d = Decode::data;
    CHECK(parse_decode("auto", &d));
    CHECK(d == Decode::automatic);
    CHECK(parse_decode("srgb", &d));
    CHECK(d == Decode::srgb);
    CHECK(parse_decode("linear", &d));
    CHECK(d == Decode::linear);
    CHECK(parse_decode("data", &d));
    CHECK(d == Decode::data);
    d = Decode::srgb;
    CHECK_FALSE(parse_decode("automatic", &d));
    CHECK_FALSE(parse_decode("AUTO", &d));
    CHECK_FALSE(parse_decode("", &d));
    CHECK(d == Decode::srgb);  // untouched on failure
}

TEST_CASE("quantize16 follows SPEC 8", "[image_io]")
{
    CHECK(quantize16(0.0) == 0);
    CHECK(quantize16(1.0) == 65535);
    CHECK(quantize16(-0.25) == 0);
    CHECK(quantize16(7.0) == 65535);
    CHECK(quantize16(std::numeric_limits<double>::quiet_NaN()) == 0);
    CHECK(quantize16(0.5) == 32768);  // 32767.5 + 0.5 floors to 32768: ties go up
    CHECK(quantize16(1000.0 / 65535.0) == 1000);
    CHECK(quantize16(1000.49 / 65535.0) == 1000);
    CHECK(quantize16(1000.51 / 65535.0) == 1001);
}

TEST_CASE("to_string of images and colour spaces", "[image_io]")
{
    CHECK(std::string(to_string(ColorSpace::linear)) == "linear");
    CHECK(std::string(to_string(ColorSpace::srgb)) == "srgb");
    CHECK(std::string(to_string(ColorSpace::data)) == "data");
    CHECK(to_string(Image(640, 480, 4)) == "640x480x4 linear");
    CHECK(to_string(Image(3, 2, 1, ColorSpace::data)) == "3x2x1 data");
}

TEST_CASE("16-bit PNG round trip is exact at every code", "[image_io]")
{
    TempDir tmp;
    Image img(256, 256, 1);
    for (int k = 0; k < 65536; ++k)
        img.pixels[static_cast<size_t>(k)] = static_cast<float>(k / 65535.0);
    const std::string path = tmp.file("codes.png");
    REQUIRE(write_image(path, img, FileFormat::png16, ColorSpace::data).ok());
    auto r = read_image(path, "texture", Decode::data);
    REQUIRE(r.ok());
    CHECK(r->colorspace == ColorSpace::data);
    REQUIRE(r->channels == 4);
    int mismatches = 0;
    for (int k = 0; k < 65536; ++k) {
        const float* p = r->at(k % 256, k / 256);
        const float expect = static_cast<float>(k / 65535.0);
        if (p[0] != expect || p[1] != expect || p[2] != expect || p[3] != 1.0f || quantize16(p[0]) != k)
            ++mismatches;
    }
    CHECK(mismatches == 0);
}

TEST_CASE("PNG write quantises with floor(v*max + 0.5) after clamping", "[image_io]")
{
    TempDir tmp;
    Image img(6, 1, 1);
    img.pixels = {0.5f, -1.0f, 2.0f, std::numeric_limits<float>::quiet_NaN(), 0.25f, 1.0f};
    const std::string p16 = tmp.file("q16.png");
    const std::string p8 = tmp.file("q8.png");
    REQUIRE(write_image(p16, img, FileFormat::png16, ColorSpace::data).ok());
    REQUIRE(write_image(p8, img, FileFormat::png8, ColorSpace::data).ok());
    // Read the stored codes with OIIO directly.
    auto in16 = OIIO::ImageInput::open(p16);
    REQUIRE(in16);
    std::vector<uint16_t> c16(6);
    REQUIRE(in16->read_image(0, 0, 0, 1, OIIO::TypeDesc::UINT16, c16.data()));
    CHECK(c16 == std::vector<uint16_t>{32768, 0, 65535, 0, 16384, 65535});  // 16383.75+0.5
    auto in8 = OIIO::ImageInput::open(p8);
    REQUIRE(in8);
    std::vector<uint8_t> c8(6);
    REQUIRE(in8->read_image(0, 0, 0, 1, OIIO::TypeDesc::UINT8, c8.data()));
    CHECK(c8 == std::vector<uint8_t>{128, 0, 255, 0, 64, 255});  // 127.5+0.5, 63.75+0.5
}

TEST_CASE("8-bit PNG decodes as sRGB: value = srgb_to_linear(k/255)", "[image_io]")
{
    TempDir tmp;
    Image img(256, 1, 3);
    for (int k = 0; k < 256; ++k)
        for (int c = 0; c < 3; ++c)
            img.at(k, 0)[c] = static_cast<float>(k / 255.0);
    const std::string path = tmp.file("ramp8.png");
    REQUIRE(write_image(path, img, FileFormat::png8, ColorSpace::linear).ok());

    auto a = read_image(path, "texture", Decode::automatic);
    REQUIRE(a.ok());
    CHECK(a->colorspace == ColorSpace::linear);
    auto lin = read_image(path, "texture", Decode::linear);
    REQUIRE(lin.ok());
    int bad_auto = 0, bad_linear = 0;
    for (int k = 0; k < 256; ++k) {
        const float expect = static_cast<float>(srgb_to_linear(k / 255.0));
        for (int c = 0; c < 3; ++c) {
            bad_auto += a->at(k, 0)[c] != expect;
            bad_linear += lin->at(k, 0)[c] != static_cast<float>(k / 255.0);
        }
        bad_auto += a->at(k, 0)[3] != 1.0f;
    }
    CHECK(bad_auto == 0);
    CHECK(bad_linear == 0);
}

TEST_CASE("sRGB PNG write encodes linear values back to the same codes", "[image_io]")
{
    TempDir tmp;
    Image img(256, 1, 4);
    for (int k = 0; k < 256; ++k) {
        float* p = img.at(k, 0);
        p[0] = p[1] = p[2] = static_cast<float>(srgb_to_linear(k / 255.0));
        p[3] = static_cast<float>(k / 255.0);  // alpha is never encoded
    }
    const std::string path = tmp.file("srgb.png");
    REQUIRE(write_image(path, img, FileFormat::png8, ColorSpace::srgb).ok());
    CHECK(oiio_attribute(path, "procbake:colorspace") == "srgb");
    // OIIO would premultiply the stored codes on read without this hint.
    OIIO::ImageSpec config;
    config.attribute("oiio:UnassociatedAlpha", 1);
    auto in = OIIO::ImageInput::open(path, &config);
    REQUIRE(in);
    std::vector<uint8_t> codes(256 * 4);
    REQUIRE(in->read_image(0, 0, 0, 4, OIIO::TypeDesc::UINT8, codes.data()));
    int bad = 0;
    for (int k = 0; k < 256; ++k)
        for (int c = 0; c < 4; ++c)
            bad += codes[static_cast<size_t>(k * 4 + c)] != k;
    CHECK(bad == 0);
}

TEST_CASE("grey PNG expands to RGB with alpha 1", "[image_io]")
{
    // 2x1, 8-bit grey (colour type 0), codes 0 and 200.
    const std::string png = make_png(2, 1, 8, 0, {bytes_of({0, 200})});
    auto r = read_image_memory(png, "texture", Decode::automatic);
    REQUIRE(r.ok());
    REQUIRE(r->width == 2);
    REQUIRE(r->height == 1);
    REQUIRE(r->channels == 4);
    const float g = static_cast<float>(srgb_to_linear(200.0 / 255.0));
    const float* p = r->at(1, 0);
    CHECK(p[0] == g);
    CHECK(p[1] == g);
    CHECK(p[2] == g);
    CHECK(p[3] == 1.0f);
    CHECK(r->at(0, 0)[0] == 0.0f);
}

TEST_CASE("16-bit grey PNG is read big-endian and exact", "[image_io]")
{
    const std::string png = make_png(1, 1, 16, 0, {bytes_of({0x12, 0x34})});
    auto r = read_image_memory(png, "heightfield", Decode::data);
    REQUIRE(r.ok());
    CHECK(r->at(0, 0)[0] == static_cast<float>(0x1234 / 65535.0));
    CHECK(r->at(0, 0)[2] == static_cast<float>(0x1234 / 65535.0));
    CHECK(r->at(0, 0)[3] == 1.0f);
    auto info = probe_image_memory(png, "heightfield");
    REQUIRE(info.ok());
    CHECK(info->bits == 16);
    CHECK(info->channels == 1);
    CHECK_FALSE(info->is_float);
}

TEST_CASE("grey+alpha PNG: grey decoded, alpha kept straight", "[image_io]")
{
    const std::string png = make_png(1, 1, 8, 4, {bytes_of({200, 100})});
    auto r = read_image_memory(png, "texture", Decode::automatic);
    REQUIRE(r.ok());
    const float g = static_cast<float>(srgb_to_linear(200.0 / 255.0));
    const float* p = r->at(0, 0);
    CHECK(p[0] == g);
    CHECK(p[1] == g);
    CHECK(p[2] == g);
    CHECK(p[3] == static_cast<float>(100.0 / 255.0));
}

TEST_CASE("RGBA PNG alpha is straight, not premultiplied", "[image_io]")
{
    // Hand-made 8-bit RGBA: (255,0,0,128) and (51,102,153,0).
    const std::string png = make_png(2, 1, 8, 6, {bytes_of({255, 0, 0, 128, 51, 102, 153, 0})});
    auto r = read_image_memory(png, "texture", Decode::data);
    REQUIRE(r.ok());
    const float* red = r->at(0, 0);
    CHECK(red[0] == 1.0f);  // OIIO's default would give 128/255 here
    CHECK(red[1] == 0.0f);
    CHECK(red[2] == 0.0f);
    CHECK(red[3] == static_cast<float>(128.0 / 255.0));
    const float* clear = r->at(1, 0);
    CHECK(clear[0] == static_cast<float>(51.0 / 255.0));  // colour survives alpha 0
    CHECK(clear[1] == static_cast<float>(102.0 / 255.0));
    CHECK(clear[2] == static_cast<float>(153.0 / 255.0));
    CHECK(clear[3] == 0.0f);

    // And through write_image → read_image (the writer must not divide by alpha).
    TempDir tmp;
    Image img(2, 1, 4);
    img.pixels = {1.0f, 0.0f, 0.0f, 0.5f, 0.2f, 0.4f, 0.6f, 0.0f};
    const std::string path = tmp.file("rgba.png");
    REQUIRE(write_image(path, img, FileFormat::png16, ColorSpace::linear).ok());
    auto back = read_image(path, "texture", Decode::linear);
    REQUIRE(back.ok());
    CHECK(back->at(0, 0)[0] == 1.0f);
    CHECK(back->at(0, 0)[1] == 0.0f);
    CHECK(back->at(0, 0)[3] == static_cast<float>(32768 / 65535.0));
    CHECK(quantize16(back->at(1, 0)[0]) == quantize16(0.2));
    CHECK(quantize16(back->at(1, 0)[1]) == quantize16(0.4));
    CHECK(quantize16(back->at(1, 0)[2]) == quantize16(0.6));
    CHECK(back->at(1, 0)[3] == 0.0f);
}

TEST_CASE("palette PNG with tRNS comes out as straight RGBA", "[image_io]")
{
    // 2x1, 8-bit indices: palette 0 = red (opaque), 1 = blue (fully transparent).
    const std::string extra = chunk("PLTE", bytes_of({255, 0, 0, 0, 0, 255})) + chunk("tRNS", bytes_of({255, 0}));
    const std::string png = make_png(2, 1, 8, 3, {bytes_of({0, 1})}, extra);
    auto r = read_image_memory(png, "texture", Decode::automatic);
    REQUIRE(r.ok());
    const float* a = r->at(0, 0);
    CHECK(a[0] == 1.0f);
    CHECK(a[1] == 0.0f);
    CHECK(a[2] == 0.0f);
    CHECK(a[3] == 1.0f);
    const float* b = r->at(1, 0);
    CHECK(b[0] == 0.0f);
    CHECK(b[2] == 1.0f);
    CHECK(b[3] == 0.0f);

    // Without tRNS: RGB, alpha 1.
    const std::string opaque =
        make_png(2, 1, 8, 3, {bytes_of({1, 0})}, chunk("PLTE", bytes_of({255, 0, 0, 0, 0, 255})));
    auto o = read_image_memory(opaque, "texture", Decode::automatic);
    REQUIRE(o.ok());
    CHECK(o->at(0, 0)[2] == 1.0f);
    CHECK(o->at(0, 0)[3] == 1.0f);
    CHECK(o->at(1, 0)[0] == 1.0f);
}

TEST_CASE("EXR half round trip within half precision, float exact", "[image_io]")
{
    TempDir tmp;
    Image img = make_image(7, 5, 4, 42);
    img.pixels[0] = 3.75f;  // HDR values pass untouched
    img.pixels[1] = -0.125f;  // so do negatives
    img.pixels[2] = 1000.5f;
    const std::string ph = tmp.file("half.exr");
    const std::string pf = tmp.file("float.exr");
    REQUIRE(write_image(ph, img, FileFormat::exr_half, ColorSpace::linear).ok());
    REQUIRE(write_image(pf, img, FileFormat::exr_float, ColorSpace::linear).ok());

    auto h = read_image(ph, "texture", Decode::automatic);
    auto f = read_image(pf, "texture", Decode::automatic);
    REQUIRE(h.ok());
    REQUIRE(f.ok());
    CHECK(h->colorspace == ColorSpace::linear);
    int bad_half = 0, bad_float = 0;
    for (size_t i = 0; i < img.pixels.size(); ++i) {
        const float v = img.pixels[i];
        // Half has an 11-bit significand: relative rounding error ≤ 2^-11 for normals;
        // below 2^-14 the spacing is a fixed 2^-24.
        const float tol = std::max(std::fabs(v) * 0.00048828125f, 5.96e-8f);
        bad_half += std::fabs(h->pixels[i] - v) > tol;
        bad_float += f->pixels[i] != v;
    }
    CHECK(bad_half == 0);
    CHECK(bad_float == 0);
    CHECK(h->pixels[0] == 3.75f);
    CHECK(h->pixels[2] == 1000.5f);

    auto ih = probe_image(ph, "texture");
    REQUIRE(ih.ok());
    CHECK(ih->format == "openexr");
    CHECK(ih->bits == 16);
    CHECK(ih->is_float);
    auto iff = probe_image(pf, "texture");
    REQUIRE(iff.ok());
    CHECK(iff->bits == 32);
    CHECK(iff->is_float);
    CHECK(oiio_attribute(pf, "compression") == "zip");
}

TEST_CASE("decode modes on float files", "[image_io]")
{
    TempDir tmp;
    Image img(1, 1, 4);
    img.pixels = {0.5f, 0.25f, 2.0f, 0.5f};
    const std::string path = tmp.file("modes.exr");
    REQUIRE(write_image(path, img, FileFormat::exr_float, ColorSpace::data).ok());
    auto d = read_image(path, "lut", Decode::data);
    REQUIRE(d.ok());
    CHECK(d->colorspace == ColorSpace::data);
    CHECK(d->pixels == img.pixels);
    auto s = read_image(path, "texture", Decode::srgb);
    REQUIRE(s.ok());
    CHECK(s->colorspace == ColorSpace::linear);
    CHECK(s->pixels[0] == static_cast<float>(srgb_to_linear(0.5)));
    CHECK(s->pixels[1] == static_cast<float>(srgb_to_linear(0.25)));
    CHECK(s->pixels[2] == static_cast<float>(srgb_to_linear(2.0)));
    CHECK(s->pixels[3] == 0.5f);  // alpha is never decoded
}

TEST_CASE("metadata records the colour space", "[image_io]")
{
    TempDir tmp;
    Image img = make_image(2, 2, 3, 7);
    const std::string exr = tmp.file("m.exr");
    const std::string png = tmp.file("m.png");
    const std::string dat = tmp.file("d.png");
    REQUIRE(write_image(exr, img, FileFormat::exr_half, ColorSpace::linear).ok());
    REQUIRE(write_image(png, img, FileFormat::png16, ColorSpace::srgb).ok());
    REQUIRE(write_image(dat, img, FileFormat::png16, ColorSpace::data).ok());
    CHECK(oiio_attribute(exr, "procbake:colorspace") == "linear");
    CHECK(oiio_attribute(exr, "oiio:ColorSpace") == "Linear");
    CHECK(oiio_attribute(png, "procbake:colorspace") == "srgb");
    CHECK(oiio_attribute(png, "oiio:ColorSpace") == "sRGB");
    CHECK(oiio_attribute(dat, "procbake:colorspace") == "data");
}

TEST_CASE("write_image uses the given format whatever the file name", "[image_io]")
{
    TempDir tmp;
    Image img = make_image(3, 2, 2, 11);
    const std::string e = tmp.file("x.exr.tmp1");
    const std::string p = tmp.file("y.png.tmp2");
    const std::string q = tmp.file("wrong.exr");  // a PNG with an .exr name
    REQUIRE(write_image(e, img, FileFormat::exr_float, ColorSpace::data).ok());
    REQUIRE(write_image(p, img, FileFormat::png16, ColorSpace::data).ok());
    REQUIRE(write_image(q, img, FileFormat::png8, ColorSpace::data).ok());
    CHECK(read_bytes(e).substr(0, 4) == "\x76\x2f\x31\x01");
    CHECK(read_bytes(p).substr(0, 8) == kPngSignature);
    CHECK(read_bytes(q).substr(0, 8) == kPngSignature);
    auto pe = probe_image(e, "texture");
    REQUIRE(pe.ok());
    CHECK(pe->format == "openexr");
    CHECK(pe->channels == 2);
    auto pq = probe_image(q, "texture");
    REQUIRE(pq.ok());
    CHECK(pq->format == "png");
    CHECK(pq->bits == 8);
    // Two channels read back as grey + alpha.
    auto r = read_image(e, "texture", Decode::data);
    REQUIRE(r.ok());
    CHECK(r->at(2, 1)[0] == img.at(2, 1)[0]);
    CHECK(r->at(2, 1)[1] == img.at(2, 1)[0]);
    CHECK(r->at(2, 1)[2] == img.at(2, 1)[0]);
    CHECK(r->at(2, 1)[3] == img.at(2, 1)[1]);
}

TEST_CASE("1x1 images and every channel count", "[image_io]")
{
    TempDir tmp;
    for (int c = 1; c <= 4; ++c) {
        Image img(1, 1, c);
        for (int i = 0; i < c; ++i)
            img.pixels[static_cast<size_t>(i)] = 0.25f * static_cast<float>(i + 1);
        for (auto fmt : {FileFormat::exr_float, FileFormat::png16}) {
            const std::string path = tmp.file("one_" + std::to_string(c) + ".img");
            REQUIRE(write_image(path, img, fmt, ColorSpace::data).ok());
            auto r = read_image(path, "texture", Decode::data);
            REQUIRE(r.ok());
            REQUIRE(r->width == 1);
            REQUIRE(r->height == 1);
            const float* p = r->at(0, 0);
            const float grey = img.pixels[0];
            const float expect_rgb[3] = {grey, c >= 3 ? img.pixels[1] : grey, c >= 3 ? img.pixels[2] : grey};
            const float expect_a = c == 2 ? img.pixels[1] : (c == 4 ? img.pixels[3] : 1.0f);
            for (int i = 0; i < 3; ++i)
                CHECK(quantize16(p[i]) == quantize16(expect_rgb[i]));
            CHECK(quantize16(p[3]) == quantize16(expect_a));
        }
    }
}

TEST_CASE("write_image refuses bad arguments", "[image_io]")
{
    TempDir tmp;
    Image five(1, 1, 5);
    CHECK_FALSE(write_image(tmp.file("a.exr"), five, FileFormat::exr_float, ColorSpace::data).ok());
    Image empty;
    CHECK_FALSE(write_image(tmp.file("b.exr"), empty, FileFormat::exr_float, ColorSpace::data).ok());
    Image img(1, 1, 3);
    CHECK_FALSE(write_image(tmp.file("c.exr"), img, FileFormat::exr_half, ColorSpace::srgb).ok());
    const Status s = write_image(tmp.file("no/such/dir/d.png"), img, FileFormat::png8, ColorSpace::linear);
    REQUIRE_FALSE(s.ok());
    CHECK(s.error().kind == ErrorKind::io);
    CHECK_FALSE(s.error().message.empty());
}

TEST_CASE("non-finite texels are refused with the texel named", "[image_io]")
{
    TempDir tmp;
    Image img(4, 3, 4);
    img.at(2, 1)[1] = std::numeric_limits<float>::quiet_NaN();
    img.at(3, 2)[0] = std::numeric_limits<float>::infinity();  // later in scan order
    const std::string path = tmp.file("nan.exr");
    REQUIRE(write_image(path, img, FileFormat::exr_float, ColorSpace::linear).ok());
    auto r = read_image(path, "texture", Decode::automatic);
    REQUIRE_FALSE(r.ok());
    CHECK(r.error().kind == ErrorKind::invalid_input);
    CHECK(r.error().field == "texture");
    CHECK(r.error().message == "texture: texel (2, 1) channel 1 is NaN: image values must be finite");

    Image inf(2, 2, 1);
    inf.at(1, 1)[0] = -std::numeric_limits<float>::infinity();
    const std::string pinf = tmp.file("inf.exr");
    REQUIRE(write_image(pinf, inf, FileFormat::exr_half, ColorSpace::data).ok());
    auto ri = read_image(pinf, "heightfield", Decode::data);
    REQUIRE_FALSE(ri.ok());
    CHECK(ri.error().message == "heightfield: texel (1, 1) channel 0 is -Inf: image values must be finite");
}

TEST_CASE("corrupt, truncated and empty files fail cleanly", "[image_io]")
{
    TempDir tmp;
    std::string noise(4096, '\0');
    std::mt19937 rng(1234);
    for (char& c : noise)
        c = static_cast<char>(rng() & 0xFF);
    noise[0] = 'x';  // never a known signature by chance
    const std::string corrupt = tmp.file("corrupt.png");
    write_bytes(corrupt, noise);
    auto r = read_image(corrupt, "texture", Decode::automatic);
    REQUIRE_FALSE(r.ok());
    CHECK(r.error().kind == ErrorKind::invalid_input);
    CHECK(r.error().field == "texture");
    CHECK(r.error().message.rfind("texture: not a readable image (PNG, JPEG, TIFF, EXR)", 0) == 0);
    CHECK(r.error().message.find(tmp.dir()) == std::string::npos);
    CHECK_FALSE(probe_image(corrupt, "texture").ok());

    // A PNG signature followed by noise: OIIO's reader itself must fail.
    const std::string fake = tmp.file("fake.png");
    write_bytes(fake, kPngSignature + noise);
    auto rf = read_image(fake, "texture", Decode::automatic);
    REQUIRE_FALSE(rf.ok());
    CHECK(rf.error().kind == ErrorKind::invalid_input);
    CHECK(rf.error().message.rfind("texture: ", 0) == 0);
    CHECK(rf.error().message.find(tmp.dir()) == std::string::npos);

    // Truncated: a real PNG cut after 60% of its bytes (inside IDAT).
    Image img = make_image(64, 64, 3, 99);
    const std::string good = tmp.file("good.png");
    REQUIRE(write_image(good, img, FileFormat::png8, ColorSpace::linear).ok());
    const std::string bytes = read_bytes(good);
    REQUIRE(bytes.size() > 1000);
    const std::string cut = bytes.substr(0, bytes.size() * 6 / 10);
    auto rt = read_image_memory(cut, "texture", Decode::automatic);
    REQUIRE_FALSE(rt.ok());
    CHECK(rt.error().kind == ErrorKind::invalid_input);
    CHECK(rt.error().message.rfind("texture: ", 0) == 0);
    const std::string cut_path = tmp.file("cut.png");
    write_bytes(cut_path, cut);
    auto rtf = read_image(cut_path, "texture", Decode::automatic);
    REQUIRE_FALSE(rtf.ok());
    CHECK(rtf.error().kind == ErrorKind::invalid_input);
    CHECK(rtf.error().message.find(tmp.dir()) == std::string::npos);
    // Cut inside the header.
    auto rh = read_image_memory(bytes.substr(0, 20), "texture", Decode::automatic);
    REQUIRE_FALSE(rh.ok());
    CHECK(rh.error().kind == ErrorKind::invalid_input);

    const std::string empty = tmp.file("empty.png");
    write_bytes(empty, "");
    auto re = read_image(empty, "texture", Decode::automatic);
    REQUIRE_FALSE(re.ok());
    CHECK(re.error().kind == ErrorKind::invalid_input);
    CHECK(re.error().message.rfind("texture: ", 0) == 0);
    auto rm = read_image_memory("", "texture", Decode::automatic);
    REQUIRE_FALSE(rm.ok());
    CHECK(rm.error().kind == ErrorKind::invalid_input);

    auto missing = read_image(tmp.file("missing.png"), "texture", Decode::automatic);
    REQUIRE_FALSE(missing.ok());
    CHECK(missing.error().kind == ErrorKind::io);
    CHECK(missing.error().message.find(tmp.dir()) == std::string::npos);
}

TEST_CASE("a PNG claiming 100000x100000 is refused before decoding", "[image_io]")
{
    // A valid signature, IHDR (correct CRC) and a tiny IDAT: decoding it would fail
    // as truncated, and allocating it would need 160 GB; the header check must win.
    const std::string bomb = make_png(100000, 100000, 8, 6, {bytes_of({1, 2, 3, 4})});
    auto r = read_image_memory(bomb, "texture", Decode::automatic);
    REQUIRE_FALSE(r.ok());
    CHECK(r.error().kind == ErrorKind::too_large);
    CHECK(r.error().field == "texture");
    CHECK(r.error().message == "texture: 100000x100000 exceeds the limit of 65536x65536 (or 268435456 pixels)");

    TempDir tmp;
    const std::string path = tmp.file("bomb.png");
    write_bytes(path, bomb);
    auto rf = read_image(path, "texture", Decode::automatic);
    REQUIRE_FALSE(rf.ok());
    CHECK(rf.error().kind == ErrorKind::too_large);

    // probe reports the claimed size without decoding.
    auto info = probe_image_memory(bomb, "texture");
    REQUIRE(info.ok());
    CHECK(info->width == 100000);
    CHECK(info->height == 100000);
    CHECK(info->channels == 4);
    CHECK(info->bits == 8);
    CHECK(info->format == "png");
    auto infof = probe_image(path, "texture");
    REQUIRE(infof.ok());
    CHECK(infof->width == 100000);

    // Within the width limit but over the pixel budget.
    const std::string wide = make_png(60000, 60000, 8, 0, {bytes_of({1})});
    auto rw = read_image_memory(wide, "texture", Decode::automatic);
    REQUIRE_FALSE(rw.ok());
    CHECK(rw.error().kind == ErrorKind::too_large);

    // The same tiny IDAT under a small header is merely truncated: a different error,
    // which shows that the refusals above did not come from decoding.
    const std::string small = make_png(64, 64, 8, 6, {bytes_of({1, 2, 3, 4})});
    auto rs = read_image_memory(small, "texture", Decode::automatic);
    REQUIRE_FALSE(rs.ok());
    CHECK(rs.error().kind == ErrorKind::invalid_input);
}

TEST_CASE("custom read limits apply to width, height and pixel count", "[image_io]")
{
    const std::string row(4, '\x80');
    const std::string png = make_png(4, 3, 8, 0, {row, row, row});
    CHECK(read_image_memory(png, "texture", Decode::data, ReadLimits{4, 3, 12}).ok());
    auto w = read_image_memory(png, "texture", Decode::data, ReadLimits{3, 3, 100});
    REQUIRE_FALSE(w.ok());
    CHECK(w.error().kind == ErrorKind::too_large);
    CHECK(w.error().message == "texture: 4x3 exceeds the limit of 3x3 (or 100 pixels)");
    auto h = read_image_memory(png, "texture", Decode::data, ReadLimits{4, 2, 100});
    REQUIRE_FALSE(h.ok());
    CHECK(h.error().kind == ErrorKind::too_large);
    auto p = read_image_memory(png, "texture", Decode::data, ReadLimits{10, 10, 11});
    REQUIRE_FALSE(p.ok());
    CHECK(p.error().kind == ErrorKind::too_large);
}

TEST_CASE("a zero-sized PNG header is refused", "[image_io]")
{
    const std::string png = make_png(0, 0, 8, 0, {});
    auto r = read_image_memory(png, "texture", Decode::automatic);
    REQUIRE_FALSE(r.ok());
    CHECK(r.error().kind == ErrorKind::invalid_input);
    CHECK(r.error().message.rfind("texture: ", 0) == 0);
}

TEST_CASE("probe_image reads the header only", "[image_io]")
{
    TempDir tmp;
    Image img = make_image(5, 3, 3, 5);
    const std::string path = tmp.file("p.png");
    REQUIRE(write_image(path, img, FileFormat::png16, ColorSpace::linear).ok());
    auto info = probe_image(path, "texture");
    REQUIRE(info.ok());
    CHECK(info->width == 5);
    CHECK(info->height == 3);
    CHECK(info->channels == 3);
    CHECK(info->bits == 16);
    CHECK_FALSE(info->is_float);
    CHECK(info->format == "png");
    auto mem = probe_image_memory(read_bytes(path), "texture");
    REQUIRE(mem.ok());
    CHECK(mem->width == 5);
    CHECK(mem->height == 3);
}

namespace {

/// Writes `codes` (w×h×c, native type `type`) with OIIO's own writer for `plugin`.
template <typename T>
void oiio_write(const std::string& path, const char* plugin, int w, int h, int c, OIIO::TypeDesc type,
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

}  // namespace

TEST_CASE("TIFF inputs: 8-bit, 16-bit and float", "[image_io]")
{
    TempDir tmp;
    const std::string t8 = tmp.file("a.tif");
    oiio_write(t8, "tiff", 2, 1, 3, OIIO::TypeDesc::UINT8, std::vector<uint8_t>{0, 128, 255, 10, 20, 30});
    auto r8 = read_image(t8, "texture", Decode::automatic);
    REQUIRE(r8.ok());
    CHECK(r8->at(0, 0)[1] == static_cast<float>(srgb_to_linear(128.0 / 255.0)));
    CHECK(r8->at(1, 0)[2] == static_cast<float>(srgb_to_linear(30.0 / 255.0)));
    CHECK(r8->at(1, 0)[3] == 1.0f);

    const std::string t16 = tmp.file("b.tiff");
    oiio_write(t16, "tiff", 1, 2, 2, OIIO::TypeDesc::UINT16, std::vector<uint16_t>{1, 65535, 40000, 12345});
    auto r16 = read_image(t16, "texture", Decode::data);
    REQUIRE(r16.ok());
    CHECK(r16->at(0, 0)[0] == static_cast<float>(1 / 65535.0));
    CHECK(r16->at(0, 1)[2] == static_cast<float>(40000 / 65535.0));
    CHECK(r16->at(0, 1)[3] == static_cast<float>(12345 / 65535.0));

    const std::string tf = tmp.file("c.tif");
    oiio_write(tf, "tiff", 1, 1, 1, OIIO::TypeDesc::FLOAT, std::vector<float>{0.3f});
    auto rf = read_image_memory(read_bytes(tf), "texture", Decode::automatic);
    REQUIRE(rf.ok());
    CHECK(rf->at(0, 0)[0] == 0.3f);  // float storage is linear under "auto"
    CHECK(rf->at(0, 0)[1] == 0.3f);
    auto info = probe_image(tf, "texture");
    REQUIRE(info.ok());
    CHECK(info->format == "tiff");
    CHECK(info->bits == 32);
    CHECK(info->is_float);
}

TEST_CASE("JPEG input is decoded as sRGB", "[image_io]")
{
    TempDir tmp;
    const std::string path = tmp.file("flat.jpg");
    // A flat 16x16 grey of code 128 survives JPEG at quality 100 to within a code.
    oiio_write(path, "jpeg", 16, 16, 3, OIIO::TypeDesc::UINT8, std::vector<uint8_t>(16 * 16 * 3, 128));
    for (const bool memory : {false, true}) {
        auto r = memory ? read_image_memory(read_bytes(path), "texture", Decode::automatic)
                        : read_image(path, "texture", Decode::automatic);
        REQUIRE(r.ok());
        CHECK(r->width == 16);
        const float* p = r->at(7, 9);
        CHECK(p[0] >= static_cast<float>(srgb_to_linear(127.0 / 255.0)));
        CHECK(p[0] <= static_cast<float>(srgb_to_linear(129.0 / 255.0)));
        CHECK(p[3] == 1.0f);
    }
    auto info = probe_image(path, "texture");
    REQUIRE(info.ok());
    CHECK(info->format == "jpeg");
    CHECK(info->bits == 8);
}

TEST_CASE("EXR from memory", "[image_io]")
{
    TempDir tmp;
    Image img = make_image(3, 4, 3, 3);
    const std::string path = tmp.file("mem.exr");
    REQUIRE(write_image(path, img, FileFormat::exr_float, ColorSpace::linear).ok());
    auto r = read_image_memory(read_bytes(path), "texture", Decode::automatic);
    REQUIRE(r.ok());
    CHECK(r->at(2, 3)[0] == img.at(2, 3)[0]);
    CHECK(r->at(2, 3)[2] == img.at(2, 3)[2]);
    CHECK(r->at(2, 3)[3] == 1.0f);
    // Cut short: a clean error, not a crash.
    const std::string bytes = read_bytes(path);
    auto cut = read_image_memory(std::string_view(bytes).substr(0, bytes.size() / 2), "texture", Decode::automatic);
    CHECK_FALSE(cut.ok());
}

TEST_CASE("a directory is not an image file", "[image_io]")
{
    TempDir tmp;
    auto r = read_image(tmp.dir(), "texture", Decode::automatic);
    REQUIRE_FALSE(r.ok());
    CHECK(r.error().kind == ErrorKind::io);
    CHECK(r.error().message.find(tmp.dir()) == std::string::npos);
}
