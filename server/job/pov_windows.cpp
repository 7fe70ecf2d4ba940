#include <utility>
#include <algorithm>
#include <cmath>

#include "engine/image_io.h"
#include "engine/noise.h"
#include "job/pov.h"

// The verify render (pov.h): its command lines, its windows, and the 16-bit comparison.
namespace procbake {

std::vector<std::string> povray_verify_args(int width, int height)
{
    return {"-D",
            "-V",
            "+WT2",
            "-A",
            "+FN16",
            "File_Gamma=1.0",
            "+Iverify.pov",
            "+Overify.png",
            "+W" + std::to_string(width),
            "+H" + std::to_string(height)};
}

std::vector<std::string> povray_verify_args(int width, int height, const PovWindow& w, const std::string& output)
{
    auto a = povray_verify_args(width, height);
    a[7] = "+O" + output;
    // POV-Ray's partial render: 1-based, inclusive columns and rows.
    a.push_back("+SC" + std::to_string(w.x0 + 1));
    a.push_back("+EC" + std::to_string(w.x1));
    a.push_back("+SR" + std::to_string(w.y0 + 1));
    a.push_back("+ER" + std::to_string(w.y1));
    return a;
}

std::string povray_verify_command(int width, int height)
{
    std::string s = "LC_ALL=C povray";
    for (const auto& a : povray_verify_args(width, height))
        s += " " + a;
    return s;
}

std::string povray_verify_command(int width, int height, const PovWindow& w, const std::string& output)
{
    std::string s = "LC_ALL=C povray";
    for (const auto& a : povray_verify_args(width, height, w, output))
        s += " " + a;
    return s;
}

int verify_window_side(int out_w, int out_h)
{
    const double px = static_cast<double>(std::max(out_w, 1)) * std::max(out_h, 1);
    const int side = static_cast<int>(std::floor(std::sqrt(px / (4.0 * kVerifyPixelRatio))));
    return std::clamp(side, kVerifyMinSide, kVerifyMaxSide);
}

PovMosaic pov_mosaic(const std::vector<PovWindow>& windows)
{
    PovMosaic m;
    for (const PovWindow& w : windows) {
        m.x0.push_back(m.width);
        m.width += w.x1 - w.x0;
        m.height = std::max(m.height, w.y1 - w.y0);
    }
    return m;
}

std::vector<std::string> povray_windows_args(const PovMosaic& m)
{
    auto a = povray_verify_args(m.width, m.height);
    a[6] = "+Iverify_windows.pov";
    a[7] = "+Overify_windows.png";
    return a;
}

std::string povray_windows_command(const PovMosaic& m)
{
    std::string s = "LC_ALL=C povray";
    for (const auto& a : povray_windows_args(m))
        s += " " + a;
    return s;
}

// The render and the reference, decoded as data (no colour conversion), for the compares below.
static Result<std::pair<Image, Image>> read_render_and_reference(const std::string& render_path,
                                                                 const std::string& reference_path)
{
    auto a = read_image(render_path, "render", Decode::data);
    if (!a)
        return a.error();
    auto b = read_image(reference_path, "reference", Decode::data);
    if (!b)
        return b.error();
    return std::pair<Image, Image>{std::move(*a), std::move(*b)};
}

Result<std::vector<ImageDiff>> compare_mosaic_png16(const std::string& render_path, const std::string& reference_path,
                                                    const std::vector<PovWindow>& windows, const PovMosaic& m)
{
    auto ab = read_render_and_reference(render_path, reference_path);
    if (!ab)
        return ab.error();
    const Image *a = &ab->first, *b = &ab->second;
    if (a->width != m.width || a->height != m.height || windows.size() != m.x0.size())
        return Error{ErrorKind::invalid_input, "render",
                     render_path + ": " + std::to_string(a->width) + "x" + std::to_string(a->height) +
                         ", the mosaic is " + std::to_string(m.width) + "x" + std::to_string(m.height)};
    std::vector<ImageDiff> out;
    for (size_t k = 0; k < windows.size(); ++k) {
        const PovWindow& w = windows[k];
        if (w.x0 < 0 || w.y0 < 0 || w.x1 > b->width || w.y1 > b->height || w.x0 >= w.x1 || w.y0 >= w.y1)
            return Error{ErrorKind::invalid_input, "window", "window outside the reference"};
        const int ww = w.x1 - w.x0, wh = w.y1 - w.y0;
        Image ra(ww, wh, a->channels, a->colorspace), rb(ww, wh, b->channels, b->colorspace);
        for (int y = 0; y < wh; ++y)
            for (int x = 0; x < ww; ++x) {
                for (int c = 0; c < a->channels; ++c)
                    ra.at(x, y)[c] = a->at(m.x0[k] + x, y)[c];
                for (int c = 0; c < b->channels; ++c)
                    rb.at(x, y)[c] = b->at(w.x0 + x, w.y0 + y)[c];
            }
        auto d = compare_images(ra, rb, kVerifyToleranceLsb16, 3);
        if (!d)
            return d.error();
        d->max_x += w.x0;
        d->max_y += w.y0;
        out.push_back(*d);
    }
    return out;
}

std::vector<PovWindow> verify_windows(const Job& job, const Plan& plan, const Image& texture, int count, bool full)
{
    const int W = plan.out_w, H = plan.out_h;
    if (full || count <= 0)
        return {{0, 0, W, H, "full"}};
    const int side = verify_window_side(W, H);
    const int ww = std::min(side, W), wh = std::min(side, H);
    std::vector<PovWindow> out;
    auto add = [&](int cx, int cy, const char* role) {
        // A window of ww × wh around output pixel (cx, cy), kept inside the output.
        int x0 = std::clamp(cx - ww / 2, 0, W - ww), y0 = std::clamp(cy - wh / 2, 0, H - wh);
        out.push_back({x0, y0, x0 + ww, y0 + wh, role});
    };
    if (count >= 1)
        out.push_back({0, 0, ww, wh, "corner"});
    if (count >= 2) {
        // The seam: the horizontal texel pair whose materials differ (else whose colours
        // differ most), nearest the texture's centre; its shared edge at output pixels.
        const int tw = plan.tex_w, th = plan.tex_h;
        int best_x = tw / 2, best_y = th / 2;
        double best = -1;
        for (int y = 0; y < th; ++y)
            for (int x = 0; x + 1 < tw; ++x) {
                const size_t a = static_cast<size_t>(y) * tw + x;
                double score = 0;
                if (plan.texels && plan.texels->material[a] != plan.texels->material[a + 1])
                    score = 10;
                for (int c = 0; c < 3; ++c)
                    score += std::fabs(texture.at(x, y)[c] - texture.at(x + 1, y)[c]);
                const double d = std::hypot(x + 1 - tw / 2.0, y + 0.5 - th / 2.0);
                score -= 1e-6 * d;  // ties: nearest the centre
                if (score > best) {
                    best = score;
                    best_x = x;
                    best_y = y;
                }
            }
        add(static_cast<int>((best_x + 1.0) * W / tw), static_cast<int>((best_y + 0.5) * H / th), "seam");
    }
    uint64_t h = hash64(job.seed ^ 0x7e51f1e5ull);
    for (int k = 2; k < count; ++k) {
        h = hash64(h);
        add(static_cast<int>(hash_to_unit(h) * W), static_cast<int>(hash_to_unit(hash64(h)) * H), "random");
    }
    return out;
}

Image quantize_texture16(const Image& texture, bool* exact)
{
    Image q = texture;
    bool ok = true;
    for (float& v : q.pixels) {
        if (!(v >= 0.0f && v <= 1.0f))
            ok = false;
        v = static_cast<float>(quantize16(v) / 65535.0);
    }
    if (exact)
        *exact = ok;
    return q;
}

Result<ImageDiff> compare_png16(const std::string& render_path, const std::string& reference_path)
{
    auto ab = read_render_and_reference(render_path, reference_path);
    if (!ab)
        return ab.error();
    const Image *a = &ab->first, *b = &ab->second;
    return compare_images(*a, *b, kVerifyToleranceLsb16, 3);
}

Result<ImageDiff> compare_png16(const std::string& render_path, const std::string& reference_path, const PovWindow& w)
{
    auto ab = read_render_and_reference(render_path, reference_path);
    if (!ab)
        return ab.error();
    const Image *a = &ab->first, *b = &ab->second;
    if (a->width != b->width || a->height != b->height || w.x0 < 0 || w.y0 < 0 || w.x1 > a->width || w.y1 > a->height ||
        w.x0 >= w.x1 || w.y0 >= w.y1)
        return Error{ErrorKind::invalid_input, "window", "window outside the images compared"};
    auto crop = [&](const Image& im) {
        Image c(w.x1 - w.x0, w.y1 - w.y0, im.channels, im.colorspace);
        for (int y = w.y0; y < w.y1; ++y)
            for (int x = w.x0; x < w.x1; ++x)
                for (int k = 0; k < im.channels; ++k)
                    c.at(x - w.x0, y - w.y0)[k] = im.at(x, y)[k];
        return c;
    };
    auto d = compare_images(crop(*a), crop(*b), kVerifyToleranceLsb16, 3);
    if (d) {
        d->max_x += w.x0;
        d->max_y += w.y0;
    }
    return d;
}

}  // namespace procbake
