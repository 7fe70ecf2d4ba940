#include "job/pov.h"

#include <algorithm>
#include <charconv>
#include <cmath>
#include <limits>
#include <set>

#include "engine/image_io.h"
#include "engine/lut.h"

namespace procbake {

namespace {

Error template_error(const std::string& what)
{
    return Error{ErrorKind::internal, "pov", "pov template: " + what};
}

using Chain = std::vector<const PovScope*>;

const PovValue* find_slot(const Chain& chain, const std::string& name)
{
    for (auto it = chain.rbegin(); it != chain.rend(); ++it)
        if (auto f = (*it)->slots.find(name); f != (*it)->slots.end())
            return &f->second;
    return nullptr;
}

const std::vector<PovScope>* find_list(const Chain& chain, const std::string& name)
{
    for (auto it = chain.rbegin(); it != chain.rend(); ++it)
        if (auto f = (*it)->lists.find(name); f != (*it)->lists.end())
            return &f->second;
    return nullptr;
}

const bool* find_flag(const Chain& chain, const std::string& name)
{
    for (auto it = chain.rbegin(); it != chain.rend(); ++it)
        if (auto f = (*it)->flags.find(name); f != (*it)->flags.end())
            return &f->second;
    return nullptr;
}

bool valid_name(std::string_view s)
{
    if (s.empty())
        return false;
    for (char c : s)
        if (!((c >= 'a' && c <= 'z') || (c >= '0' && c <= '9') || c == '_'))
            return false;
    return true;
}

// A section tag alone on its line takes its line break with it, so the output has no
// blank lines where sections were.
bool standalone(std::string_view src, size_t open, size_t close_end)
{
    bool line_start = open == 0 || src[open - 1] == '\n';
    return line_start && close_end < src.size() && src[close_end] == '\n';
}

Status render_into(std::string_view src, Chain& chain, std::string& out)
{
    size_t pos = 0;
    for (;;) {
        size_t open = src.find("{{", pos);
        if (open == std::string_view::npos) {
            out.append(src.substr(pos));
            return {};
        }
        out.append(src.substr(pos, open - pos));
        size_t close = src.find("}}", open + 2);
        if (close == std::string_view::npos)
            return template_error("unterminated tag");
        std::string_view tag = src.substr(open + 2, close - open - 2);
        size_t after = close + 2;
        if (tag.empty())
            return template_error("empty tag");
        const char kind = tag[0];
        if (kind == '/')
            return template_error("unbalanced {{" + std::string(tag) + "}}");
        if (kind != '#' && kind != '^') {
            std::string name(tag);
            const PovValue* v = valid_name(name) ? find_slot(chain, name) : nullptr;
            if (!v)
                return template_error("unknown slot \"" + name + "\"");
            auto t = v->text();
            if (!t)
                return template_error("slot " + name + ": " + t.error().message);
            out += *t;
            pos = after;
            continue;
        }
        std::string name(tag.substr(1));
        if (!valid_name(name))
            return template_error("bad section name");
        size_t body_begin = standalone(src, open, after) ? after + 1 : after;
        // Find the matching {{/name}}, counting nested sections of the same name.
        int depth = 1;
        size_t scan = after, end_open = 0, end_after = 0;
        while (depth > 0) {
            size_t o = src.find("{{", scan);
            if (o == std::string_view::npos)
                return template_error("section " + name + " is not closed");
            size_t c = src.find("}}", o + 2);
            if (c == std::string_view::npos)
                return template_error("unterminated tag");
            std::string_view t = src.substr(o + 2, c - o - 2);
            if ((t[0] == '#' || t[0] == '^') && t.substr(1) == name)
                ++depth;
            else if (t[0] == '/' && t.substr(1) == name && --depth == 0) {
                end_open = o;
                end_after = c + 2;
            }
            scan = c + 2;
        }
        std::string_view body = src.substr(body_begin, end_open - body_begin);
        pos = standalone(src, end_open, end_after) ? end_after + 1 : end_after;

        const std::vector<PovScope>* list = find_list(chain, name);
        const bool* flag = list ? nullptr : find_flag(chain, name);
        if (!list && !flag)
            return template_error("unknown section \"" + name + "\"");
        if (kind == '^') {
            if ((list && list->empty()) || (flag && !*flag))
                if (Status s = render_into(body, chain, out); !s)
                    return s;
            continue;
        }
        if (flag) {
            if (*flag)
                if (Status s = render_into(body, chain, out); !s)
                    return s;
            continue;
        }
        for (const PovScope& item : *list) {
            chain.push_back(&item);
            Status s = render_into(body, chain, out);
            chain.pop_back();
            if (!s)
                return s;
        }
    }
}

// Every quoted string of a generated file must be one of the fixed file names the
// emitter writes: a last line of defence should a template ever change.
Status check_strings(const std::string& text, const std::set<std::string>& allowed, const std::string& file)
{
    size_t pos = 0;
    for (;;) {
        size_t a = text.find('"', pos);
        if (a == std::string::npos)
            return {};
        size_t b = text.find('"', a + 1);
        if (b == std::string::npos)
            return Error{ErrorKind::internal, "pov", file + ": unbalanced quote"};
        std::string s = text.substr(a + 1, b - a - 1);
        if (!allowed.count(s))
            return Error{ErrorKind::internal, "pov", file + ": quoted text that is not an emitted file name"};
        pos = b + 1;
    }
}

PovValue num(double v) { return PovValue::number(v); }
PovValue integer(int64_t v) { return PovValue::integer(v); }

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

}  // namespace

const char* to_string(PovKeyword k)
{
    switch (k) {
    case PovKeyword::red: return "red";
    case PovKeyword::green: return "green";
    case PovKeyword::blue: return "blue";
    case PovKeyword::repeat: return "repeat";
    case PovKeyword::clamp: return "clamp";
    case PovKeyword::mirror: return "mirror";
    }
    return "red";
}

PovValue PovValue::number(double v)
{
    PovValue p;
    p.m_kind = Kind::number;
    p.m_number = v;
    return p;
}

PovValue PovValue::integer(int64_t v)
{
    PovValue p;
    p.m_kind = Kind::integer;
    p.m_integer = v;
    return p;
}

PovValue PovValue::keyword(PovKeyword k)
{
    PovValue p;
    p.m_kind = Kind::keyword;
    p.m_keyword = k;
    return p;
}

Result<std::string> PovValue::text() const
{
    char buf[64];
    switch (m_kind) {
    case Kind::number: {
        if (!std::isfinite(m_number))
            return Error{ErrorKind::internal, "pov", "not a finite number"};
        // to_chars ignores the locale; 17 significant digits round-trip a double.
        auto r = std::to_chars(buf, buf + sizeof buf, m_number, std::chars_format::general, 17);
        return std::string(buf, r.ptr);
    }
    case Kind::integer: {
        auto r = std::to_chars(buf, buf + sizeof buf, m_integer);
        return std::string(buf, r.ptr);
    }
    case Kind::keyword: return std::string(to_string(m_keyword));
    }
    return std::string();
}

Result<std::string> render_pov_template(std::string_view source, const PovScope& root)
{
    std::string out;
    Chain chain{&root};
    if (Status s = render_into(source, chain, out); !s)
        return s.error();
    return out;
}

std::vector<std::string> povray_verify_args(int width, int height)
{
    return {"-D",           "-V",           "+WT2",
            "-A",           "+FN16",        "File_Gamma=1.0",
            "+Iverify.pov", "+Overify.png", "+W" + std::to_string(width),
            "+H" + std::to_string(height)};
}

std::string povray_verify_command(int width, int height)
{
    std::string s = "LC_ALL=C povray";
    for (const auto& a : povray_verify_args(width, height))
        s += " " + a;
    return s;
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
    return compare_images(*a, *b, 1, 3);
}

Result<std::vector<PovFile>> emit_pov(const PovInputs& in)
{
    if (!in.job || !in.rebuild || !in.texture || !in.reference)
        return Error{ErrorKind::internal, "pov", "emit_pov: missing input"};
    const Job& job = *in.job;
    const BakeResult& rb = *in.rebuild;
    const Plan& plan = rb.plan;
    if (!plan.use_lut)
        return Error{ErrorKind::internal, "pov", "emit_pov: the rebuild must be a LUT bake"};
    if (in.texture->width != plan.tex_w || in.texture->height != plan.tex_h)
        return Error{ErrorKind::internal, "pov", "emit_pov: texture size differs from the plan"};
    if (in.reference->width != plan.out_w || in.reference->height != plan.out_h)
        return Error{ErrorKind::internal, "pov", "emit_pov: reference size differs from the plan"};

    const int nm = static_cast<int>(job.materials.size());
    const bool fractal = plan.interp == InterpMode::fractal && plan.eval_r;
    const bool any_material = !plan.materials_used.empty();
    const bool f2 = plan.eval_f2;
    std::vector<PovFile> files;

    // Tiles in the engine's order: used materials, then f2, then R (refine.cpp).
    size_t li = 0;
    const LutTile* tile_r = nullptr;
    const LutTile* tile_f2 = nullptr;
    std::vector<const LutTile*> tile_m(nm, nullptr);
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
    // Every tile of a bake has the same N_x × N_y over one period of its function: the
    // job's (P_x, P_y), R's scaled by s_r (its domain is q = P·s_r + o).
    const std::array<double, 2> L = plan.period;
    const std::array<double, 2> LR = {plan.period[0] * job.interpolation.scale, plan.period[1] * job.interpolation.scale};

    // The scene's slots.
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
    root.flags["tiles"] = any_material || f2 || fractal;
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
    std::vector<int> code(nm, 0);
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

    // Data files.
    files.push_back(image_file("reference.png", channels_of(*in.reference, 3, ColorSpace::linear), ColorSpace::linear));
    files.push_back(image_file("texture.png", channels_of(*in.texture, 3, ColorSpace::linear), ColorSpace::linear));
    if (any_material) {
        Image mi(plan.tex_w, plan.tex_h, 1, ColorSpace::data);
        for (size_t i = 0; i < plan.texel_material.size(); ++i) {
            int m = plan.texel_material[i];
            mi.pixels[i] = static_cast<float>((m >= 0 ? code[m] : 0) / 65535.0);
        }
        files.push_back(image_file("materials.png", std::move(mi), ColorSpace::data));
        for (int m : plan.materials_used)
            files.push_back(image_file("lut_f_" + std::to_string(m) + ".png", lut_image(*tile_m[m]), ColorSpace::data));
    }
    if (f2)
        files.push_back(image_file("lut_f2.png", lut_image(*tile_f2), ColorSpace::data));
    if (fractal) {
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
    const bool hf = in.heightfield && !in.heightfield->empty();
    if (hf)
        files.push_back(image_file("height.png", channels_of(*in.heightfield, 1, ColorSpace::data), ColorSpace::data));

    std::set<std::string> names;
    for (const auto& f : files)
        names.insert(f.name);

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
