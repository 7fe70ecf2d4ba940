// Image I/O on bad input: refused arguments, non-finite texels, corrupt, truncated and
// empty files, size limits checked before decoding (engine/image_io.*).
#include <catch2/catch.hpp>

#include <OpenImageIO/imageio.h>

#include <cmath>
#include <cstdint>
#include <filesystem>
#include <limits>
#include <string>
#include <vector>

#include "engine/image_io.h"
#include "image_io_test_util.h"

using namespace procbake;
using namespace procbake::test;
namespace fs = std::filesystem;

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

TEST_CASE("a directory is not an image file", "[image_io]")
{
    TempDir tmp;
    auto r = read_image(tmp.dir(), "texture", Decode::automatic);
    REQUIRE_FALSE(r.ok());
    CHECK(r.error().kind == ErrorKind::io);
    CHECK(r.error().message.find(tmp.dir()) == std::string::npos);
}
