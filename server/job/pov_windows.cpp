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

std::vector<PovWindow> verify_windows(const Job& job, const Plan& plan, const Image& texture, int count, bool full)
{
    const int W = plan.out_w, H = plan.out_h;
    if (full || count <= 0)
        return {{0, 0, W, H, "full"}};
    constexpr int kSide = 32;
    const int ww = std::min(kSide, W), wh = std::min(kSide, H);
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
                if (!plan.texel_material.empty() && plan.texel_material[a] != plan.texel_material[a + 1])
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
    auto a = read_image(render_path, "render", Decode::data);
    if (!a)
        return a.error();
    auto b = read_image(reference_path, "reference", Decode::data);
    if (!b)
        return b.error();
    return compare_images(*a, *b, kVerifyToleranceLsb16, 3);
}

Result<ImageDiff> compare_png16(const std::string& render_path, const std::string& reference_path, const PovWindow& w)
{
    auto a = read_image(render_path, "render", Decode::data);
    if (!a)
        return a.error();
    auto b = read_image(reference_path, "reference", Decode::data);
    if (!b)
        return b.error();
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
