#include "job/pov.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <set>

#include "engine/lut.h"
#include "engine/material.h"
#include "engine/noise.h"
#include "job/pov_sdl.h"

// The emitter of a job's pov/ folder (pov.h): the scene's slots, its data files, and for
// direct bakes functions.inc (SDL from pov_sdl.h).
namespace procbake {

using namespace pov_detail;

namespace {

PovValue num(double v)
{
    return PovValue::number(v);
}
PovValue integer(int64_t v)
{
    return PovValue::integer(v);
}

// A k-channel image of `texture`'s first k channels.
Image channels_of(const Image& src, int k, ColorSpace cs)
{
    Image img(src.width, src.height, k, cs);
    for (int y = 0; y < src.height; ++y)
        for (int x = 0; x < src.width; ++x)
            for (int c = 0; c < k; ++c)
                img.at(x, y)[c] = src.at(x, y)[std::min(c, src.channels - 1)];
    return img;
}

PovFile image_file(const std::string& name, Image img, ColorSpace cs)
{
    PovFile f;
    f.name = name;
    f.image = std::move(img);
    f.colorspace = cs;
    f.is_image = true;
    return f;
}
// What every part of the emission reads: the inputs and the plan's effects.
struct EmitContext {
    const PovInputs& in;
    const Job& job;
    const BakeResult& rb;
    const Plan& plan;
    bool direct, fractal, any_material, f2, hf, height3d;
    // LUT bakes: the tiles of used materials (by material index), f2 and R.
    std::vector<const LutTile*> tile_m;
    const LutTile* tile_f2 = nullptr;
    const LutTile* tile_r = nullptr;
};

// Direct bakes: functions.inc (the SDL library and every function's tables), perm.png
// and worley.png; `unsupported` receives what SDL cannot compute exactly.
Status emit_functions_inc(const PovInputs& in, bool height3d, std::vector<PovFile>& files, std::string* unsupported)
{
    const Job& job = *in.job;
    const Plan& plan = in.bake->plan;
    const bool f2 = plan.eval_f2;
    const bool fractal = plan.interp == InterpMode::fractal && plan.eval_r;
    const PlanFunctions& fn = *in.functions;
    std::string_view lib = pov_template_source("functions.inc.in");
    if (lib.empty())
        return Error{ErrorKind::internal, "pov", "missing template functions.inc.in"};
    Sdl sdl;
    WorleyData wd;
    std::string missing;
    const NoisePerm perm = make_perm(job.seed);
    // The windows' domains: texture-space u, v of every sample of the window's pixels,
    // and the height range (3-D) over the whole heightfield.
    std::vector<PovWindow> wins =
        in.windows ? *in.windows : std::vector<PovWindow>{{0, 0, plan.out_w, plan.out_h, "full"}};
    double zlo = 0, zhi = 0;
    if (height3d) {
        zlo = HUGE_VAL;
        zhi = -HUGE_VAL;
        for (float h : in.heightfield->pixels) {
            zlo = std::min(zlo, static_cast<double>(h));
            zhi = std::max(zhi, static_cast<double>(h));
        }
        const double a = zlo * job.height_scale, b = zhi * job.height_scale;
        zlo = std::min(a, b);
        zhi = std::max(a, b);
    }
    const double sxr = static_cast<double>(plan.tex_w) / plan.out_w, syr = static_cast<double>(plan.tex_h) / plan.out_h;
    auto boxes_at = [&](std::array<double, 2> off) {
        std::vector<DomainBox> b;
        for (const PovWindow& w : wins)
            b.push_back({w.x0 * sxr + off[0], w.x1 * sxr + off[0], w.y0 * syr + off[1], w.y1 * syr + off[1], zlo, zhi});
        return b;
    };
    auto add = [&](const std::string& id, const Pattern& p, int dims, std::array<double, 2> off) {
        if (std::memcmp(p.main.perm.p, perm.p, sizeof perm.p) != 0 ||
            (p.aux.count > 0 && std::memcmp(p.aux.perm.p, perm.p, sizeof perm.p) != 0))
            missing = "a permutation other than the job seed's";
        const auto boxes = boxes_at(off);
        std::string u = emit_pattern_sdl(sdl, id, p, dims, wd, boxes);
        if (missing.empty())
            missing = u;
    };
    for (int m : plan.materials_used)
        add("M" + std::to_string(m), fn.material[m], plan.dims, fn.material_offset[m]);
    if (f2)
        add("F2x", fn.f2, plan.dims, fn.f2_offset);
    if (fractal)
        add("Rx", fn.r, 2, {0.0, 0.0});
    if (sdl.bad)
        return Error{ErrorKind::internal, "pov", "emit_pov: a function table holds a non-finite number"};
    if (unsupported)
        *unsupported = missing;
    std::string text(lib);
    if (!wd.values.empty()) {
        const Image wimg = wd.image();
        text += "\n// Worley feature points (worley.png, " + std::to_string(wimg.height) +
                " rows of 4096 texels): texel q at ((q mod 4096) + 0.5)/4096, row floor(q/4096).\n"
                "#declare PB_WImg = function { pigment { image_map { png \"worley.png\" gamma 1.0 } } }\n"
                "#declare PB_WH = " +
                std::to_string(wimg.height) +
                ";\n"
                "#declare PB_WU = function(q) { (mod(q, 4096) + 0.5) / 4096 }\n"
                "#declare PB_WV = function(q) { 1 - (floor(q / 4096) + 0.5) / PB_WH }\n"
                "#declare PB_WR = function(q) { floor(PB_WImg(PB_WU(q), PB_WV(q), 0).red * 65535 + 0.5) }\n"
                "#declare PB_WG = function(q) { floor(PB_WImg(PB_WU(q), PB_WV(q), 0).green * 65535 + 0.5) }\n"
                "#declare PB_WB = function(q) { floor(PB_WImg(PB_WU(q), PB_WV(q), 0).blue * 65535 + 0.5) }\n"
                "#declare PB_Sq = function(a) { a * a }\n";
        files.push_back(image_file("worley.png", wimg, ColorSpace::data));
    }
    text += "\n// ---- This job's functions (engine Octaves tables) ----\n" + sdl.text;
    if (Status st = check_strings(text, {"perm.png", "worley.png"}, "functions.inc"); !st)
        return st.error();
    PovFile f;
    f.name = "functions.inc";
    f.text = std::move(text);
    files.push_back(std::move(f));
    Image pi(512, 1, 1, ColorSpace::data);
    for (int k = 0; k < 512; ++k)
        pi.pixels[k] = static_cast<float>(perm.p[k] / 65535.0);
    files.push_back(image_file("perm.png", std::move(pi), ColorSpace::data));
    return {};
}

// The scene's slots; `code` receives each material's slot code (0 keeps the texture,
// k + 1 the k-th used material).
PovScope scene_scope(const EmitContext& c, std::vector<int>& code)
{
    const PovInputs& in = c.in;
    const Job& job = c.job;
    const Plan& plan = c.plan;
    const bool direct = c.direct, fractal = c.fractal, any_material = c.any_material, f2 = c.f2, hf = c.hf,
               height3d = c.height3d;
    const int nm = static_cast<int>(job.materials.size());
    // Every tile of a bake has the same N_x × N_y over one period of its function: the
    // job's (P_x, P_y), R's scaled by s_r (its domain is q = P·s_r + o).
    const std::array<double, 2> L = plan.period;
    const std::array<double, 2> LR = {plan.period[0] * job.interpolation.scale,
                                      plan.period[1] * job.interpolation.scale};
    PovScope root;
    root.slots["tex_w"] = integer(plan.tex_w);
    root.slots["tex_h"] = integer(plan.tex_h);
    root.slots["out_w"] = integer(plan.out_w);
    root.slots["out_h"] = integer(plan.out_h);
    root.slots["sx"] = num(static_cast<double>(plan.tex_w) / plan.out_w);
    root.slots["sy"] = num(static_cast<double>(plan.tex_h) / plan.out_h);
    const PovKeyword wrap = plan.wrap == WrapMode::repeat  ? PovKeyword::repeat
                            : plan.wrap == WrapMode::clamp ? PovKeyword::clamp
                                                           : PovKeyword::mirror;
    root.slots["wrap"] = PovValue::keyword(wrap);
    root.flags["wrap_repeat"] = plan.wrap == WrapMode::repeat;
    root.flags["wrap_clamp"] = plan.wrap == WrapMode::clamp;
    root.flags["wrap_mirror"] = plan.wrap == WrapMode::mirror;
    root.flags["direct"] = direct;
    root.flags["tiles"] = !direct && (any_material || f2 || fractal);
    root.flags["height3d"] = height3d;
    root.slots["hf_w"] = integer(hf ? in.heightfield->width : 1);
    root.slots["hf_h"] = integer(hf ? in.heightfield->height : 1);
    root.slots["height_scale"] = num(job.height_scale);
    root.flags["f2"] = f2;
    root.flags["fractal"] = fractal;
    root.flags["any_material"] = any_material;
    root.flags["nearest"] = plan.interp == InterpMode::nearest;
    root.flags["uniform"] = plan.blend == BlendMode::uniform;
    root.slots["lut_period_x"] = num(L[0] > 0 ? L[0] : 1.0);
    root.slots["lut_period_y"] = num(L[1] > 0 ? L[1] : 1.0);
    root.slots["lut_r_period_x"] = num(LR[0] > 0 ? LR[0] : 1.0);
    root.slots["lut_r_period_y"] = num(LR[1] > 0 ? LR[1] : 1.0);
    root.slots["lut_size_x"] = integer(plan.lut_nx);
    root.slots["lut_size_y"] = integer(plan.lut_ny);
    auto f2o = pattern_offset(job.seed, -1);
    root.slots["f2_offset_x"] = num(f2o[0]);
    root.slots["f2_offset_y"] = num(f2o[1]);
    root.slots["r_min"] = num(job.interpolation.r_min);
    root.slots["amplitude"] = num(job.interpolation.amplitude);
    root.slots["r_scale"] = num(job.interpolation.scale);

    // Material slot codes: 0 keeps the texture, k + 1 is the k-th used material.
    code.assign(nm, 0);
    auto& mats = root.lists["materials"];
    for (size_t k = 0; k < plan.materials_used.size(); ++k) {
        const int m = plan.materials_used[k];
        code[m] = static_cast<int>(k) + 1;
        PovScope s;
        s.slots["index"] = integer(m);
        auto o = pattern_offset(job.seed, m);
        s.slots["offset_x"] = num(o[0]);
        s.slots["offset_y"] = num(o[1]);
        mats.push_back(std::move(s));
    }
    const PovKeyword chans[3] = {PovKeyword::red, PovKeyword::green, PovKeyword::blue};
    for (int c = 0; c < 3; ++c) {
        PovScope ch;
        ch.slots["ch"] = PovValue::keyword(chans[c]);
        auto& cm = ch.lists["materials"];
        for (size_t k = 0; k < plan.materials_used.size(); ++k) {
            const int m = plan.materials_used[k];
            const MaterialSpec& ms = job.materials[m];
            PovScope s = mats[k];
            s.slots["code_hi"] = num(static_cast<double>(k) + 1.5);
            s.slots["code"] = integer(static_cast<int64_t>(k) + 1);
            s.slots["coef"] = num(ms.coef);
            s.flags["tinted"] = ms.ramp.tinted;
            // The engine's own subtractions, done here in the same double arithmetic.
            s.slots["ramp_lo"] = num(ms.ramp.lo);
            s.slots["ramp_span"] = num(ms.ramp.hi - ms.ramp.lo);
            s.slots["ramp_c0"] = num(ms.ramp.c0[c]);
            s.slots["ramp_dc"] = num(ms.ramp.c1[c] - ms.ramp.c0[c]);
            cm.push_back(std::move(s));
        }
        root.lists["channels"].push_back(std::move(ch));
    }
    const int n = std::max(1, plan.sample_grid);
    auto& subs = root.lists["subsamples"];
    for (int b = 0; b < n; ++b)
        for (int a = 0; a < n; ++a) {
            PovScope s;
            s.slots["du"] = num((a + 0.5) / n);
            s.slots["dv"] = num((b + 0.5) / n);
            subs.push_back(std::move(s));
        }
    root.slots["sample_count"] = integer(static_cast<int64_t>(n) * n);
    root.slots["sample_weight"] = num(n == 1 ? 1.0 : 1.0 / (n * n));
    // The windows as one mosaic (verify_windows.pov).
    const std::vector<PovWindow> wins =
        in.windows ? *in.windows : std::vector<PovWindow>{{0, 0, plan.out_w, plan.out_h, "full"}};
    const PovMosaic mosaic = pov_mosaic(wins);
    root.slots["mosaic_w"] = integer(mosaic.width);
    root.slots["mosaic_h"] = integer(mosaic.height);
    for (size_t k = 0; k < wins.size(); ++k) {
        PovScope s;
        s.slots["mx0"] = integer(mosaic.x0[k]);
        s.slots["mx1"] = integer(mosaic.x0[k] + wins[k].x1 - wins[k].x0);
        s.slots["x0"] = integer(wins[k].x0);
        s.slots["y0"] = integer(wins[k].y0);
        s.slots["h"] = integer(wins[k].y1 - wins[k].y0);
        root.lists["mosaic"].push_back(std::move(s));
    }
    return root;
}

// The data files: reference.png, texture.png, materials.png, tiles, offsets, height.
void data_files(const EmitContext& c, const std::vector<int>& code, std::vector<PovFile>& files)
{
    const PovInputs& in = c.in;
    const BakeResult& rb = c.rb;
    const Plan& plan = c.plan;
    const bool direct = c.direct, fractal = c.fractal, any_material = c.any_material, f2 = c.f2, hf = c.hf;
    const auto& tile_m = c.tile_m;
    const LutTile* tile_f2 = c.tile_f2;
    const LutTile* tile_r = c.tile_r;
    files.push_back(image_file("reference.png", channels_of(*in.reference, 3, ColorSpace::linear), ColorSpace::linear));
    files.push_back(image_file("texture.png", channels_of(*in.texture, 3, ColorSpace::linear), ColorSpace::linear));
    if (any_material) {
        Image mi(plan.tex_w, plan.tex_h, 1, ColorSpace::data);
        const std::vector<int>& material = plan.texels->material;
        for (size_t i = 0; i < material.size(); ++i) {
            int m = material[i];
            mi.pixels[i] = static_cast<float>((m >= 0 ? code[m] : 0) / 65535.0);
        }
        files.push_back(image_file("materials.png", std::move(mi), ColorSpace::data));
        if (!direct)
            for (int m : plan.materials_used)
                files.push_back(
                    image_file("lut_f_" + std::to_string(m) + ".png", lut_image(*tile_m[m]), ColorSpace::data));
    }
    if (f2 && !direct)
        files.push_back(image_file("lut_f2.png", lut_image(*tile_f2), ColorSpace::data));
    if (fractal) {
        if (!direct)
            files.push_back(image_file("lut_r.png", lut_image(*tile_r), ColorSpace::data));
        // R, G hold 4·k (as luts/offsets.png); the offset is k/256.
        Image off(plan.tex_w, plan.tex_h, 3, ColorSpace::data);
        for (int y = 0; y < plan.tex_h; ++y)
            for (int x = 0; x < plan.tex_w; ++x) {
                off.at(x, y)[0] = static_cast<float>(4.0 * rb.offsets.at(x, y)[0] / 65535.0);
                off.at(x, y)[1] = static_cast<float>(4.0 * rb.offsets.at(x, y)[1] / 65535.0);
            }
        files.push_back(image_file("offsets.png", std::move(off), ColorSpace::data));
    }
    if (hf)
        files.push_back(image_file("height.png", channels_of(*in.heightfield, 1, ColorSpace::data), ColorSpace::data));
}

}  // namespace

Result<std::vector<PovFile>> emit_pov(const PovInputs& in, std::string* unsupported)
{
    if (!in.job || !in.bake || !in.texture || !in.reference)
        return Error{ErrorKind::internal, "pov", "emit_pov: missing input"};
    const Job& job = *in.job;
    const BakeResult& rb = *in.bake;
    const Plan& plan = rb.plan;
    const bool direct = !plan.use_lut;
    if (direct && !in.functions)
        return Error{ErrorKind::internal, "pov", "emit_pov: a direct bake needs its functions"};
    if (in.texture->width != plan.tex_w || in.texture->height != plan.tex_h)
        return Error{ErrorKind::internal, "pov", "emit_pov: texture size differs from the plan"};
    if (!plan.texels)
        return Error{ErrorKind::internal, "pov", "emit_pov: the plan has no texel table"};
    if (in.reference->width != plan.out_w || in.reference->height != plan.out_h)
        return Error{ErrorKind::internal, "pov", "emit_pov: reference size differs from the plan"};

    const int nm = static_cast<int>(job.materials.size());
    const bool fractal = plan.interp == InterpMode::fractal && plan.eval_r;
    const bool any_material = !plan.materials_used.empty();
    const bool f2 = plan.eval_f2;
    std::vector<PovFile> files;

    // LUT bakes: tiles in the engine's order: used materials, then f2, then R (refine.cpp).
    const LutTile* tile_r = nullptr;
    const LutTile* tile_f2 = nullptr;
    std::vector<const LutTile*> tile_m(nm, nullptr);
    if (!direct) {
        size_t li = 0;
        for (int m : plan.materials_used)
            tile_m[m] = li < rb.luts.size() ? rb.luts[li++].get() : nullptr;
        if (f2)
            tile_f2 = li < rb.luts.size() ? rb.luts[li++].get() : nullptr;
        if (fractal)
            tile_r = li < rb.luts.size() ? rb.luts[li++].get() : nullptr;
        for (int m : plan.materials_used)
            if (!tile_m[m] || tile_m[m]->name.rfind("lut_f_" + std::to_string(m) + "_", 0) != 0)
                return Error{ErrorKind::internal, "pov", "emit_pov: LUT tiles out of order"};
        if ((f2 && (!tile_f2 || tile_f2->name != "lut_f2")) || (fractal && (!tile_r || tile_r->name != "lut_r")))
            return Error{ErrorKind::internal, "pov", "emit_pov: LUT tiles out of order"};
    }
    const bool hf = in.heightfield && !in.heightfield->empty();
    const bool height3d = direct && plan.dims == 3 && hf;

    EmitContext c{in, job, rb, plan, direct, fractal, any_material, f2, hf, height3d, tile_m, tile_f2, tile_r};
    if (direct)
        if (Status st = emit_functions_inc(in, height3d, files, unsupported); !st)
            return st.error();
    std::vector<int> code;
    const PovScope root = scene_scope(c, code);
    data_files(c, code, files);

    std::set<std::string> names;
    for (const auto& f : files)
        names.insert(f.name);
    names.insert("verify.pov");  // verify_windows.pov includes it

    PovScope show;
    show.flags["heightfield"] = hf;
    show.slots["relief"] = num(std::clamp(job.height_scale / std::max(plan.tex_w, plan.tex_h), 0.02, 0.4));

    struct Text {
        const char* file;
        const char* tpl;
        const PovScope* scope;
    };
    const Text texts[] = {{"verify.pov", "verify.pov.in", &root},
                          {"verify.ini", "verify.ini.in", &root},
                          {"verify_windows.pov", "verify_windows.pov.in", &root},
                          {"verify_windows.ini", "verify_windows.ini.in", &root},
                          {"verify_srgb.ini", "verify_srgb.ini.in", &root},
                          {"showcase.pov", "showcase.pov.in", &show},
                          {"showcase.ini", "showcase.ini.in", &show}};
    std::vector<PovFile> scenes;
    for (const Text& t : texts) {
        std::string_view src = pov_template_source(t.tpl);
        if (src.empty())
            return Error{ErrorKind::internal, "pov", std::string("missing template ") + t.tpl};
        auto text = render_pov_template(src, *t.scope);
        if (!text)
            return text.error();
        if (Status s = check_strings(*text, names, t.file); !s)
            return s.error();
        PovFile f;
        f.name = t.file;
        f.text = std::move(*text);
        scenes.push_back(std::move(f));
    }
    scenes.insert(scenes.end(), std::make_move_iterator(files.begin()), std::make_move_iterator(files.end()));
    return scenes;
}

}  // namespace procbake