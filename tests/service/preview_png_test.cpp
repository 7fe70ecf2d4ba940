// The preview PNG writer (server/preview_png.h): every file it writes must decode, through
// OpenImageIO's PNG reader (libpng), to exactly the pixels of the file write_image's path
// (encode_image, the artifacts' writer) gives for the same image — for 1-4 channels, 8 and
// 16 bits, every row filter and zlib strategy, 1×1 and odd sizes, and values outside
// [0, 1], NaN and Inf. The sample codes themselves are checked against SPEC §8's formula.
#include <catch2/catch.hpp>

#include <zlib.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <random>
#include <string>
#include <vector>

#include "engine/color.h"
#include "engine/image_io.h"
#include "huffman_deflate.h"
#include "preview_png.h"

using namespace procbake;

namespace {

// w × h × channels values: mostly in [0, 1], some far outside, NaN and ±Inf; the same
// texel value in runs, so the filters and matches see both noise and repetition.
Image test_image(int w, int h, int channels, uint32_t seed)
{
    Image img(w, h, channels, ColorSpace::linear);
    std::mt19937 rng(seed);
    std::uniform_real_distribution<float> u(0.0f, 1.0f);
    const float specials[] = {-0.5f,
                              1.5f,
                              std::numeric_limits<float>::quiet_NaN(),
                              std::numeric_limits<float>::infinity(),
                              -std::numeric_limits<float>::infinity(),
                              0.0f,
                              1.0f};
    for (size_t i = 0; i < img.pixels.size(); ++i) {
        const uint32_t r = rng() % 16;
        img.pixels[i] = r == 0 ? specials[rng() % 7] : r < 4 && i > 0 ? img.pixels[i - 1] : u(rng);
    }
    return img;
}

// Decoded with Decode::data: the stored codes / (2^bits − 1), no colour conversion.
std::vector<float> decoded(const std::string& png)
{
    auto img = read_image_memory(png, "preview", Decode::data);
    REQUIRE(img.ok());
    return std::vector<float>(img->pixels.begin(), img->pixels.end());
}

}  // namespace

TEST_CASE("a preview PNG decodes to the pixels of the artifacts' PNG writer, for every layout and filter",
          "[preview_png]")
{
    const PngRowFilter filters[] = {PngRowFilter::none, PngRowFilter::sub, PngRowFilter::up, PngRowFilter::paeth};
    const int strategies[] = {-1, Z_DEFAULT_STRATEGY, Z_HUFFMAN_ONLY, Z_RLE};  // -1: huffman_deflate.h
    const int sizes[][2] = {{1, 1}, {1, 5}, {7, 1}, {37, 19}};
    uint32_t seed = 1;
    for (int channels = 1; channels <= 4; ++channels)
        for (bool sixteen : {false, true})
            for (ColorSpace cs : {ColorSpace::srgb, ColorSpace::data})
                for (auto [w, h] : sizes) {
                    const Image img = test_image(w, h, channels, seed++);
                    auto ref = encode_image(img, sixteen ? FileFormat::png16 : FileFormat::png8, cs);
                    REQUIRE(ref.ok());
                    const std::vector<float> want = decoded(*ref);
                    for (PngRowFilter f : filters)
                        for (int strategy : strategies) {
                            INFO(channels << " channels, " << (sixteen ? 16 : 8) << " bit, " << w << "x" << h
                                          << ", filter " << static_cast<int>(f) << ", strategy " << strategy);
                            PreviewPngOptions o;
                            o.sixteen_bit = sixteen;
                            o.filter = f;
                            o.deflate = strategy < 0 ? PngDeflate::huffman : PngDeflate::zlib;
                            o.strategy = std::max(strategy, 0);
                            auto png = encode_preview_png(img, cs, o);
                            REQUIRE(png.ok());
                            CHECK(decoded(*png) == want);
                        }
                }
}

TEST_CASE("preview PNG codes follow SPEC §8: sRGB-encoded colour, alpha as it is, NaN as 0", "[preview_png]")
{
    // One RGBA pixel per value; alpha carries the same value unencoded.
    const float values[] = {0.0f,  1e-4f, 0.0031308f, 0.2f,  0.5f,
                            0.99f, 1.0f,  2.0f,       -1.0f, std::numeric_limits<float>::quiet_NaN()};
    const int n = static_cast<int>(std::size(values));
    Image img(n, 1, 4, ColorSpace::linear);
    for (int i = 0; i < n; ++i)
        for (int c = 0; c < 4; ++c)
            img.at(i, 0)[c] = values[i];
    auto png = encode_preview_png(img, ColorSpace::srgb, {});
    REQUIRE(png.ok());
    const std::vector<float> got = decoded(*png);
    REQUIRE(got.size() == static_cast<size_t>(4 * n));
    for (int i = 0; i < n; ++i) {
        const double v = values[i];
        const double colour = std::isnan(v) ? 0.0 : std::floor(std::clamp(linear_to_srgb(v), 0.0, 1.0) * 255 + 0.5);
        const double alpha = std::isnan(v) ? 0.0 : std::floor(std::clamp(v, 0.0, 1.0) * 255 + 0.5);
        INFO("value " << v);
        CHECK(std::lround(got[4 * i] * 255.0) == colour);
        CHECK(std::lround(got[4 * i + 3] * 255.0) == alpha);
    }
    // The sRGB chunk says what the codes mean; a data image has none.
    CHECK(png->find("sRGB") != std::string::npos);
    auto data = encode_preview_png(img, ColorSpace::data, {});
    REQUIRE(data.ok());
    CHECK(data->find("sRGB") == std::string::npos);
}

TEST_CASE("the Huffman-only zlib stream inflates to its input, also when the code must be length-limited",
          "[preview_png]")
{
    std::vector<std::vector<uint8_t>> inputs;
    inputs.push_back({});  // nothing: the end-of-block code alone
    inputs.push_back({42});  // one symbol
    inputs.push_back(std::vector<uint8_t>(1000, 7));  // one symbol, many times
    std::vector<uint8_t> all;
    for (int k = 0; k < 3 * 256; ++k)
        all.push_back(static_cast<uint8_t>(k));
    inputs.push_back(all);  // every byte value, equally often
    // Symbol k occurring 2^k times (k < 20): an unlimited Huffman tree is 20 deep, over
    // deflate's 15 bits.
    std::vector<uint8_t> deep;
    for (int k = 0; k < 20; ++k)
        deep.insert(deep.end(), size_t(1) << k, static_cast<uint8_t>(k));
    inputs.push_back(deep);
    // The same after 1–15 bytes of its commonest symbol: the run of its rarest, 15-bit codes
    // then meets every bit alignment of the writer (four such codes fill 60 of its 64 bits).
    for (size_t shift = 1; shift < 16; ++shift) {
        std::vector<uint8_t> shifted(shift, 19);
        shifted.insert(shifted.end(), deep.begin(), deep.end());
        inputs.push_back(shifted);
    }
    std::mt19937 rng(5);
    std::vector<uint8_t> noise(100000);
    for (auto& v : noise)
        v = static_cast<uint8_t>(rng() % 64 + rng() % 64);  // a skewed, noisy histogram
    inputs.push_back(noise);
    for (const auto& in : inputs) {
        INFO(in.size() << " bytes");
        std::string z;
        huffman_zlib(in.data(), in.size(), z);
        std::vector<uint8_t> back(in.size() + 1);
        uLongf back_len = static_cast<uLongf>(back.size());
        REQUIRE(uncompress(back.data(), &back_len, reinterpret_cast<const Bytef*>(z.data()),
                           static_cast<uLong>(z.size())) == Z_OK);
        back.resize(back_len);
        CHECK(back == in);
        if (in.size() >= 1000)
            CHECK(z.size() < in.size());  // every one of these histograms is skewed or small
    }
}

TEST_CASE("a preview PNG of an empty or 5-channel image is refused, naming the image", "[preview_png]")
{
    auto empty = encode_preview_png(Image{}, ColorSpace::srgb, {});
    REQUIRE_FALSE(empty.ok());
    CHECK(empty.error().kind == ErrorKind::invalid_input);
    Image five(2, 2, 4, ColorSpace::linear);
    five.channels = 5;
    five.pixels.resize(2 * 2 * 5);
    auto wide = encode_preview_png(five, ColorSpace::srgb, {});
    REQUIRE_FALSE(wide.ok());
    CHECK(wide.error().message.find("2x2x5") != std::string::npos);
}
