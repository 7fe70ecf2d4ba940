// Image I/O through OpenImageIO: round trips, decoding rules, metadata and probing; bad input
// and limits are in image_io_bad_input_test.cpp.
// Reference PNGs are built byte by byte (image_io_test_util.h: CRC-32 and Adler-32 by hand,
// deflate "stored" blocks), so the read side is checked independently of write_image.
#include <catch2/catch.hpp>

#include <OpenImageIO/imageio.h>

#include <atomic>
#include <chrono>
#include <cmath>
#include <algorithm>
#include <cstdint>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <limits>
#include <random>
#include <string>
#include <vector>

#include "engine/color.h"
#include "engine/image_io.h"
#include "image_io_test_util.h"

using namespace procbake;
using namespace procbake::test;
namespace fs = std::filesystem;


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

namespace {
// SPEC §8's 8-bit sRGB code written out from IEC 61966-2-1 (not through the engine's
// colour functions): floor(clamp(encode(v), 0, 1) * 255 + 0.5), NaN: 0.
int srgb8_reference(float f)
{
    double v = f;
    if (std::isnan(v))
        return 0;
    const double a = std::fabs(v);
    double e = a <= 0.0031308 ? 12.92 * a : 1.055 * std::pow(a, 1 / 2.4) - 0.055;
    e = std::clamp(std::copysign(e, v), 0.0, 1.0);
    return static_cast<int>(std::floor(e * 255 + 0.5));
}
float float_of(uint32_t bits)
{
    float f;
    std::memcpy(&f, &bits, sizeof f);
    return f;
}
uint32_t bits_of(float f)
{
    uint32_t b;
    std::memcpy(&b, &f, sizeof b);
    return b;
}
}  // namespace

TEST_CASE("srgb8_code equals the pow formula on every float near every code step and on a sweep", "[image_io]")
{
    int bad = 0;
    auto check = [&](float f) {
        if (srgb8_code(f) != srgb8_reference(f) && ++bad <= 5)
            WARN("float " << f << ": srgb8_code " << int(srgb8_code(f)) << ", formula " << srgb8_reference(f));
    };
    // Around each step: the linear value where the code turns from k-1 to k, ±4096 floats.
    for (int k = 1; k <= 255; ++k) {
        const double s = (k - 0.5) / 255;
        const double x = s <= 0.04045 ? s / 12.92 : std::pow((s + 0.055) / 1.055, 2.4);
        const uint32_t b = bits_of(static_cast<float>(x));
        for (uint32_t d = b - 4096; d <= b + 4096; ++d)
            check(float_of(d));
    }
    // Every 211th float of [0, 2] (about 5 million), denormals included.
    for (uint32_t b = 0; b <= bits_of(2.0f); b += 211)
        check(float_of(b));
    for (float f :
         {0.0f, -0.0f, -1e-30f, -1.0f, 1.0f, std::nextafter(1.0f, 0.0f), 1e30f, std::numeric_limits<float>::infinity(),
          -std::numeric_limits<float>::infinity(), std::numeric_limits<float>::quiet_NaN(),
          -std::numeric_limits<float>::quiet_NaN(), std::numeric_limits<float>::denorm_min()})
        check(f);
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
