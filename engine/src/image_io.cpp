/// Image files through OpenImageIO 2.4 (see image_io.h for the contract).
///
/// Things OIIO 2.4 does by default that we must undo or avoid:
///  - PNG input premultiplies alpha (a plain multiply, even on sRGB values) unless the
///    open config has "oiio:UnassociatedAlpha" = 1; PNG output divides by alpha unless
///    the output spec has it. PNG stores straight alpha, so we set it both ways.
///  - uint8 → float conversion inside OIIO multiplies by a float 1/255 and is not
///    always the correctly rounded k/255; integer files are therefore read in their
///    native type and normalised here in double precision.
///  - Error messages quote the file name; the engine must not leak server paths, so
///    messages are scrubbed and name the field instead.
///  - Format detection by extension would fail for temporary names and would let any
///    installed plugin parse untrusted bytes; we sniff the signature and only ever
///    create the png, jpeg, tiff and openexr plugins by name.
#include "engine/image_io.h"

#include <OpenImageIO/filesystem.h>
#include <OpenImageIO/imageio.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <memory>
#include <system_error>
#include <vector>

#include "engine/color.h"

namespace procbake {

namespace {

using OIIO::ImageInput;
using OIIO::ImageOutput;
using OIIO::ImageSpec;
using OIIO::TypeDesc;

constexpr const char* kReadableFormats = "PNG, JPEG, TIFF, EXR";

/// OIIO plugin name for a file signature, or nullptr when it is none we accept.
const char* sniff_format(std::string_view head)
{
    auto starts = [&](std::string_view magic) {
        return head.size() >= magic.size() && head.substr(0, magic.size()) == magic;
    };
    using namespace std::string_view_literals;
    if (starts("\x89PNG\r\n\x1a\n"sv))
        return "png";
    if (starts("\xff\xd8\xff"sv))
        return "jpeg";
    if (starts("II*\0"sv) || starts("MM\0*"sv) || starts("II+\0"sv) || starts("MM\0+"sv))
        return "tiff";  // classic and BigTIFF, both byte orders
    if (starts("\x76\x2f\x31\x01"sv))
        return "openexr";
    return nullptr;
}

/// Makes an OIIO message safe to return: no path, one line, bounded length.
std::string scrub(std::string msg, const std::string& path, const std::string& field)
{
    auto replace_all = [&](const std::string& needle) {
        if (needle.empty())
            return;
        for (size_t pos = msg.find(needle); pos != std::string::npos; pos = msg.find(needle, pos + field.size()))
            msg.replace(pos, needle.size(), field);
    };
    replace_all(path);
    std::error_code ec;
    const std::string abs = std::filesystem::absolute(path, ec).string();
    if (!ec && abs != path)
        replace_all(abs);
    // One printable ASCII line: decoders quote raw bytes of corrupt files, and the
    // message may end up in JSON or a log line.
    for (char& c : msg) {
        const auto u = static_cast<unsigned char>(c);
        if (c == '\n' || c == '\r' || c == '\t')
            c = ' ';
        else if (u < 0x20 || u >= 0x7f)
            c = '?';
    }
    while (!msg.empty() && msg.back() == ' ')
        msg.pop_back();
    constexpr size_t kMax = 300;
    if (msg.size() > kMax)
        msg = msg.substr(0, kMax) + "...";
    if (msg.empty())
        msg = "no details from the decoder";
    return msg;
}

/// Where the bytes come from. Exactly one of the two is used.
struct Source {
    const std::string* m_path = nullptr;
    std::string_view m_bytes;
};

/// An open ImageInput and, for memory sources, the proxy it reads through.
/// Member order matters: the input must be destroyed before the proxy it points to.
struct OpenedInput {
    std::unique_ptr<OIIO::Filesystem::IOMemReader> m_proxy;
    std::unique_ptr<ImageInput> m_input;
    ImageSpec m_spec;
    std::string m_path;  ///< what OIIO was given as a name; scrubbed out of messages
};

Error not_readable(const std::string& field, const std::string& detail)
{
    return invalid(field, field + ": not a readable image (" + kReadableFormats + "): " + detail);
}

Result<std::unique_ptr<OpenedInput>> open_input(const Source& src, const std::string& field)
{
    auto opened = std::make_unique<OpenedInput>();
    std::string head;
    if (src.m_path) {
        opened->m_path = *src.m_path;
        std::error_code ec;
        std::ifstream f(*src.m_path, std::ios::binary);
        if (!f || !std::filesystem::is_regular_file(*src.m_path, ec))
            return Error{ErrorKind::io, field, field + ": the file cannot be opened"};
        char buf[8] = {};
        f.read(buf, sizeof buf);
        head.assign(buf, static_cast<size_t>(f.gcount()));
    } else {
        head.assign(src.m_bytes.substr(0, 8));
    }
    if (head.empty())
        return not_readable(field, "the file is empty");
    const char* format = sniff_format(head);
    if (!format)
        return not_readable(field, "unrecognised file signature");

    opened->m_input = ImageInput::create(format);
    if (!opened->m_input) {
        OIIO::geterror();  // clear this thread's pending message
        return Error{ErrorKind::internal, field, field + ": OpenImageIO has no '" + format + "' reader"};
    }
    ImageSpec config;
    // PNG stores straight alpha; without this OIIO premultiplies it on read.
    config.attribute("oiio:UnassociatedAlpha", 1);
    if (!src.m_path) {
        if (!opened->m_input->supports("ioproxy"))
            return Error{ErrorKind::internal, field,
                         field + ": the OpenImageIO '" + format + "' reader cannot read memory"};
        opened->m_proxy = std::make_unique<OIIO::Filesystem::IOMemReader>(src.m_bytes.data(), src.m_bytes.size());
        void* proxy = opened->m_proxy.get();
        config.attribute("oiio:ioproxy", TypeDesc::PTR, &proxy);
        // A name with the right extension; never opened as a file (the proxy is used).
        opened->m_path = std::string("memory.") + format;
    }
    if (!opened->m_input->open(opened->m_path, opened->m_spec, config)) {
        std::string msg = opened->m_input->geterror();
        const std::string global = OIIO::geterror();
        if (msg.empty())
            msg = global;
        return not_readable(field, scrub(msg, opened->m_path, field));
    }
    const ImageSpec& spec = opened->m_spec;
    if (spec.width <= 0 || spec.height <= 0 || spec.nchannels <= 0)
        return invalid(field, field + ": the image is " + std::to_string(spec.width) + "x" +
                                  std::to_string(spec.height) + "x" + std::to_string(spec.nchannels) +
                                  ": it must have at least one texel and one channel");
    if (spec.depth > 1 || spec.deep)
        return invalid(field, field + ": volume and deep images are not supported");
    return opened;
}

ImageInfo info_of(const OpenedInput& in)
{
    ImageInfo info;
    info.width = in.m_spec.width;
    info.height = in.m_spec.height;
    info.channels = in.m_spec.nchannels;
    // The decoded sample type (1/2/4-bit PNGs and palettes decode to 8 bits).
    info.bits = static_cast<int>(in.m_spec.format.size() * 8);
    info.is_float = in.m_spec.format.is_floating_point();
    info.format = in.m_input->format_name();
    return info;
}

Result<ImageInfo> probe(const Source& src, const std::string& field)
{
    auto opened = open_input(src, field);
    if (!opened)
        return opened.error();
    return info_of(**opened);
}

/// Normalised values of every code of an integer type, decoded as asked; computed in
/// double so that code k gives exactly (float)(k / max) or (float)srgb_to_linear(k / max).
std::vector<float> code_table(size_t codes, bool srgb)
{
    std::vector<float> table(codes);
    const double max_code = static_cast<double>(codes - 1);
    for (size_t k = 0; k < codes; ++k) {
        const double v = static_cast<double>(k) / max_code;
        table[k] = static_cast<float>(srgb ? srgb_to_linear(v) : v);
    }
    return table;
}

/// Expands texels that hold `k` channels at the start of each 4-float slot to RGBA.
void expand_to_rgba(FloatBuffer& px, int k)
{
    for (size_t i = 0; i < px.size(); i += 4) {
        float* p = &px[i];
        switch (k) {
            case 1:
                p[1] = p[2] = p[0];
                p[3] = 1.0f;
                break;
            case 2:
                p[3] = p[1];
                p[1] = p[2] = p[0];
                break;
            case 3:
                p[3] = 1.0f;
                break;
            default:
                break;
        }
    }
}

/// Finds the first non-finite value among the first `k` channels of each 4-float slot.
bool find_non_finite(const FloatBuffer& px, int width, int k, const std::string& field, const char* what, Error* err)
{
    for (size_t i = 0; i < px.size(); i += 4) {
        for (int c = 0; c < k; ++c) {
            const float v = px[i + static_cast<size_t>(c)];
            if (std::isfinite(v))
                continue;
            const size_t texel = i / 4;
            const size_t x = texel % static_cast<size_t>(width);
            const size_t y = texel / static_cast<size_t>(width);
            const char* kind = std::isnan(v) ? "NaN" : (v > 0 ? "+Inf" : "-Inf");
            *err = invalid(field, field + ": texel (" + std::to_string(x) + ", " + std::to_string(y) + ") channel " +
                                      std::to_string(c) + " is " + kind + what + ": image values must be finite");
            return true;
        }
    }
    return false;
}

Result<Image> read(const Source& src, const std::string& field, Decode decode, const ReadLimits& limits)
{
    auto opened_r = open_input(src, field);
    if (!opened_r)
        return opened_r.error();
    OpenedInput& in = **opened_r;
    const ImageSpec& spec = in.m_spec;

    // The size check uses only the header: a decompression bomb never allocates.
    const int64_t w = spec.width;
    const int64_t h = spec.height;
    if (w > limits.max_width || h > limits.max_height || w * h > limits.max_pixels)
        return Error{ErrorKind::too_large, field,
                     field + ": " + std::to_string(w) + "x" + std::to_string(h) + " exceeds the limit of " +
                         std::to_string(limits.max_width) + "x" + std::to_string(limits.max_height) + " (or " +
                         std::to_string(limits.max_pixels) + " pixels)"};

    // Channels beyond the fourth (EXR/TIFF extras; OIIO orders R, G, B, A first) are ignored.
    const int k = std::min(spec.nchannels, 4);
    const bool uniform = spec.channelformats.empty();
    const TypeDesc::BASETYPE base = static_cast<TypeDesc::BASETYPE>(spec.format.basetype);
    const bool native_int = uniform && (base == TypeDesc::UINT8 || base == TypeDesc::UINT16);
    const bool is_float = spec.format.is_floating_point();

    bool to_linear = false;  // apply srgb_to_linear to the colour channels
    switch (decode) {
        case Decode::automatic:
            to_linear = !is_float;
            break;
        case Decode::srgb:
            to_linear = true;
            break;
        case Decode::linear:
        case Decode::data:
            to_linear = false;
            break;
    }
    const int colour_channels = (k == 2) ? 1 : std::min(k, 3);  // alpha is never decoded

    Image img(spec.width, spec.height, 4, decode == Decode::data ? ColorSpace::data : ColorSpace::linear);
    const size_t texels = static_cast<size_t>(w) * static_cast<size_t>(h);
    const OIIO::stride_t xstride = 4 * sizeof(float);
    const OIIO::stride_t ystride = xstride * spec.width;

    auto decode_error = [&]() {
        std::string msg = in.m_input->geterror();
        const std::string global = OIIO::geterror();
        if (msg.empty())
            msg = global;
        return invalid(field, field + ": the image data is corrupt or truncated: " + scrub(msg, in.m_path, field));
    };

    if (native_int) {
        // Read the stored codes and normalise them here (exact k/max, see file comment).
        const size_t codes = base == TypeDesc::UINT8 ? 256 : 65536;
        const std::vector<float> raw_table = code_table(codes, false);
        const std::vector<float> lin_table = to_linear ? code_table(codes, true) : raw_table;
        auto convert = [&](const auto* stored) {
            for (size_t t = 0; t < texels; ++t) {
                float* out = &img.pixels[t * 4];
                for (int c = 0; c < k; ++c) {
                    const auto code = stored[t * static_cast<size_t>(k) + static_cast<size_t>(c)];
                    out[c] = c < colour_channels ? lin_table[code] : raw_table[code];
                }
            }
        };
        if (base == TypeDesc::UINT8) {
            std::vector<uint8_t> stored(texels * static_cast<size_t>(k));
            if (!in.m_input->read_image(0, 0, 0, k, TypeDesc::UINT8, stored.data()))
                return decode_error();
            convert(stored.data());
        } else {
            std::vector<uint16_t> stored(texels * static_cast<size_t>(k));
            if (!in.m_input->read_image(0, 0, 0, k, TypeDesc::UINT16, stored.data()))
                return decode_error();
            convert(stored.data());
        }
    } else {
        // Float, half, and the rarer integer types (OIIO normalises those to [0,1]):
        // read straight into the RGBA slots.
        if (!in.m_input->read_image(0, 0, 0, k, TypeDesc::FLOAT, img.pixels.data(), xstride, ystride))
            return decode_error();
        Error err;
        if (find_non_finite(img.pixels, spec.width, k, field, "", &err))
            return err;
        if (to_linear) {
            for (size_t t = 0; t < texels; ++t)
                for (int c = 0; c < colour_channels; ++c) {
                    float& v = img.pixels[t * 4 + static_cast<size_t>(c)];
                    v = static_cast<float>(srgb_to_linear(v));
                }
            // A huge finite value can overflow float once decoded.
            if (find_non_finite(img.pixels, spec.width, k, field, " after sRGB decoding", &err))
                return err;
        }
    }
    in.m_input->close();
    expand_to_rgba(img.pixels, k);
    return img;
}

const char* oiio_colorspace_name(ColorSpace cs)
{
    switch (cs) {
        case ColorSpace::srgb:
            return "sRGB";
        case ColorSpace::linear:
            return "Linear";
        case ColorSpace::data:
            return "raw";
    }
    return "raw";
}

}  // namespace

bool parse_decode(std::string_view name, Decode* out)
{
    if (name == "auto")
        *out = Decode::automatic;
    else if (name == "srgb")
        *out = Decode::srgb;
    else if (name == "linear")
        *out = Decode::linear;
    else if (name == "data")
        *out = Decode::data;
    else
        return false;
    return true;
}

Result<ImageInfo> probe_image(const std::string& path, const std::string& field)
{
    return probe(Source{&path, {}}, field);
}

Result<ImageInfo> probe_image_memory(std::string_view bytes, const std::string& field)
{
    return probe(Source{nullptr, bytes}, field);
}

Result<Image> read_image(const std::string& path, const std::string& field, Decode decode, const ReadLimits& limits)
{
    return read(Source{&path, {}}, field, decode, limits);
}

Result<Image> read_image_memory(std::string_view bytes, const std::string& field, Decode decode,
                                const ReadLimits& limits)
{
    return read(Source{nullptr, bytes}, field, decode, limits);
}

double quantize(double v, double max_code)
{
    if (std::isnan(v))
        return 0.0;
    v = std::clamp(v, 0.0, 1.0);
    return std::floor(v * max_code + 0.5);
}

uint16_t quantize16(double v)
{
    return static_cast<uint16_t>(quantize(v, 65535.0));
}

namespace {
// The colour channels of an interleaved PNG pixel: alpha (channel 1 of 2, 3 of 4) is never
// sRGB-encoded.
size_t colour_channels(int channels)
{
    return channels == 2 ? 1 : static_cast<size_t>(std::min(channels, 3));
}
}  // namespace

void png_codes8(const float* src, size_t n, int channels, ColorSpace colorspace, uint8_t* out)
{
    const size_t nc = static_cast<size_t>(channels), cc = colour_channels(channels);
    if (colorspace != ColorSpace::srgb) {
        for (size_t i = 0; i < n; ++i)
            out[i] = static_cast<uint8_t>(quantize(src[i], 255.0));
        return;
    }
    srgb8_codes(src, n, out);
    for (size_t i = cc; cc < nc && i < n; i += nc)  // alpha stays linear
        out[i] = static_cast<uint8_t>(quantize(src[i], 255.0));
}

void png_codes16(const float* src, size_t n, int channels, ColorSpace colorspace, uint16_t* out)
{
    const size_t nc = static_cast<size_t>(channels), cc = colour_channels(channels);
    const bool srgb = colorspace == ColorSpace::srgb;
    for (size_t i = 0; i < n; ++i) {
        double v = src[i];
        if (srgb && i % nc < cc)
            v = linear_to_srgb(v);
        out[i] = static_cast<uint16_t>(quantize(v, 65535.0));
    }
}

struct ImageStreamWriter::Impl {
    std::unique_ptr<ImageOutput> out;
    std::string path;
    int w = 0, h = 0, channels = 0, next_row = 0;
    FileFormat format = FileFormat::exr_half;
    ColorSpace cs = ColorSpace::linear;
    bool png = false;
    bool in_memory = false;
    std::vector<uint8_t> buf8;
    std::vector<uint16_t> buf16;
};

ImageStreamWriter::ImageStreamWriter() = default;
ImageStreamWriter::~ImageStreamWriter()
{
    abandon();
}
ImageStreamWriter::ImageStreamWriter(ImageStreamWriter&&) noexcept = default;
ImageStreamWriter& ImageStreamWriter::operator=(ImageStreamWriter&& o) noexcept
{
    if (this != &o) {
        abandon();  // an open target's partial file must not stay behind
        m = std::move(o.m);
    }
    return *this;
}

namespace {
constexpr const char* kField = "output";

Error write_error(const std::string& plugin, const std::string& msg, const std::string& path)
{
    OIIO::geterror();  // clear this thread's pending message
    return Error{ErrorKind::io, kField,
                 std::string(kField) + ": cannot write the " + plugin + " image: " + scrub(msg, path, kField)};
}
}  // namespace

Status ImageStreamWriter::open(const std::string& path, int width, int height, int channels, FileFormat format,
                               ColorSpace colorspace)
{
    return open_impl(path, nullptr, width, height, channels, format, colorspace);
}

Status ImageStreamWriter::open_impl(const std::string& path, void* proxy, int width, int height, int channels,
                                    FileFormat format, ColorSpace colorspace)
{
    abandon();
    if (width < 1 || height < 1 || channels < 1 || channels > 4)
        return Error{ErrorKind::internal, kField,
                     "write_image: invalid image " + std::to_string(width) + "x" + std::to_string(height) + "x" +
                         std::to_string(channels) + " (at least 1x1, 1-4 channels allowed)"};
    const bool png = format == FileFormat::png8 || format == FileFormat::png16;
    if (colorspace == ColorSpace::srgb && !png)
        return Error{ErrorKind::internal, kField,
                     "write_image: sRGB encoding is for PNG only; EXR holds linear or data values"};
    TypeDesc type = TypeDesc::FLOAT;
    switch (format) {
        case FileFormat::exr_half:
            type = TypeDesc::HALF;
            break;
        case FileFormat::exr_float:
            type = TypeDesc::FLOAT;
            break;
        case FileFormat::png8:
            type = TypeDesc::UINT8;
            break;
        case FileFormat::png16:
            type = TypeDesc::UINT16;
            break;
    }
    ImageSpec spec(width, height, channels, type);
    // Grey for 1 channel, grey + alpha for 2 (what PNG stores and what read_image expects).
    switch (channels) {
        case 1:
            spec.channelnames = {"Y"};
            spec.alpha_channel = -1;
            break;
        case 2:
            spec.channelnames = {"Y", "A"};
            spec.alpha_channel = 1;
            break;
        case 3:
            spec.channelnames = {"R", "G", "B"};
            spec.alpha_channel = -1;
            break;
        default:
            spec.channelnames = {"R", "G", "B", "A"};
            spec.alpha_channel = 3;
            break;
    }
    spec.attribute("procbake:colorspace", to_string(colorspace));
    spec.attribute("oiio:ColorSpace", oiio_colorspace_name(colorspace));
    if (png) {
        spec.attribute("oiio:UnassociatedAlpha", 1);  // values are straight alpha: no division
        spec.attribute("png:compressionLevel", kPngCompressionLevel);
        spec.attribute("png:filter", kPngFilterUp);
    } else {
        spec.attribute("compression", "zip");
    }
    // OIIO's EXR writer stamps the current time unless DateTime is set; a fixed value
    // keeps artifacts bit-identical between runs (SPEC §7).
    spec.attribute("DateTime", "1970:01:01 00:00:00");

    const char* plugin = png ? "png" : "openexr";
    // Created by format name: the path may be a temporary name with any extension.
    auto out = ImageOutput::create(plugin);
    if (!out)
        return write_error(plugin, OIIO::geterror(), path);
    if (proxy && !out->set_ioproxy(static_cast<OIIO::Filesystem::IOProxy*>(proxy)))
        return write_error(plugin, "no in-memory output", path);
    if (!out->open(path, spec)) {
        Error e = write_error(plugin, out->geterror(), path);
        if (!proxy) {  // in memory, `path` is only a label: there is no file to remove
            std::error_code ec;
            std::filesystem::remove(path, ec);
        }
        return e;
    }
    m = std::make_unique<Impl>();
    m->out = std::move(out);
    m->path = path;
    m->w = width;
    m->h = height;
    m->channels = channels;
    m->format = format;
    m->cs = colorspace;
    m->png = png;
    m->in_memory = proxy != nullptr;
    return Status();
}

Status ImageStreamWriter::write_rows(int y0, int y1, const float* rows)
{
    if (!m)
        return Error{ErrorKind::internal, kField, "write_image: write_rows on a closed writer"};
    if (y0 != m->next_row || y1 <= y0 || y1 > m->h)
        return Error{ErrorKind::internal, kField,
                     "write_image: rows [" + std::to_string(y0) + ", " + std::to_string(y1) +
                         ") out of order; next is " + std::to_string(m->next_row) + " of " + std::to_string(m->h)};
    const size_t row_values = static_cast<size_t>(m->w) * static_cast<size_t>(m->channels);
    const char* plugin = m->png ? "png" : "openexr";
    // Quantise here, not in OIIO, so the rounding is exactly SPEC §8's. Converted in
    // chunks of at most kChunkValues, so the buffers stay small for any image.
    constexpr size_t kChunkValues = size_t(1) << 22;
    const int chunk_rows = static_cast<int>(std::max<size_t>(1, kChunkValues / row_values));
    for (int a = y0; a < y1; a += chunk_rows) {
        const int b = std::min(y1, a + chunk_rows);
        const float* src = rows + static_cast<size_t>(a - y0) * row_values;
        const size_t n = static_cast<size_t>(b - a) * row_values;
        bool ok;
        if (m->png) {
            if (m->format == FileFormat::png8) {
                m->buf8.resize(n);
                png_codes8(src, n, m->channels, m->cs, m->buf8.data());
                ok = m->out->write_scanlines(a, b, 0, TypeDesc::UINT8, m->buf8.data());
            } else {
                m->buf16.resize(n);
                png_codes16(src, n, m->channels, m->cs, m->buf16.data());
                ok = m->out->write_scanlines(a, b, 0, TypeDesc::UINT16, m->buf16.data());
            }
        } else {
            // Several EXR line blocks per call: OpenEXR compresses them on its thread pool.
            ok = m->out->write_scanlines(a, b, 0, TypeDesc::FLOAT, src);
        }
        if (!ok) {
            Error e = write_error(plugin, m->out->geterror(), m->path);
            abandon();
            return e;
        }
    }
    m->next_row = y1;
    return Status();
}

Status ImageStreamWriter::close()
{
    if (!m)
        return Error{ErrorKind::internal, kField, "write_image: close of a closed writer"};
    const char* plugin = m->png ? "png" : "openexr";
    if (m->next_row != m->h) {
        abandon();
        return Error{ErrorKind::internal, kField, "write_image: closed before every row was written"};
    }
    bool ok = m->out->close();
    if (!ok) {
        Error e = write_error(plugin, m->out->geterror(), m->path);
        abandon();
        return e;
    }
    m.reset();
    return Status();
}

void ImageStreamWriter::abandon()
{
    if (!m)
        return;
    m->out->close();
    OIIO::geterror();
    if (!m->in_memory) {
        std::error_code ec;
        std::filesystem::remove(m->path, ec);  // the file is ours and incomplete
    }
    m.reset();
}

size_t ImageStreamWriter::buffer_bytes() const
{
    return m ? m->buf8.capacity() + m->buf16.capacity() * sizeof(uint16_t) : 0;
}

static Status check_image(const Image& img)
{
    if (img.empty() || img.channels > 4 ||
        img.pixels.size() !=
            static_cast<size_t>(img.width) * static_cast<size_t>(img.height) * static_cast<size_t>(img.channels))
        return Error{ErrorKind::internal, kField,
                     "write_image: invalid image " + to_string(img) + " with " + std::to_string(img.pixels.size()) +
                         " values (1-4 channels allowed)"};
    return Status();
}

Status write_image(const std::string& path, const Image& img, FileFormat format, ColorSpace colorspace)
{
    if (Status s = check_image(img); !s)
        return s;
    ImageStreamWriter w;
    if (Status s = w.open(path, img.width, img.height, img.channels, format, colorspace); !s)
        return s;
    if (Status s = w.write_rows(0, img.height, img.pixels.data()); !s)
        return s;
    return w.close();
}

Result<std::string> encode_image(const Image& img, FileFormat format, ColorSpace colorspace)
{
    if (Status s = check_image(img); !s)
        return s.error();
    std::vector<unsigned char> bytes;
    OIIO::Filesystem::IOVecOutput proxy(bytes);
    ImageStreamWriter w;
    if (Status s = w.open_impl("memory", &proxy, img.width, img.height, img.channels, format, colorspace); !s)
        return s.error();
    if (Status s = w.write_rows(0, img.height, img.pixels.data()); !s)
        return s.error();
    if (Status s = w.close(); !s)
        return s.error();
    return std::string(bytes.begin(), bytes.end());
}

}  // namespace procbake
