#include "job/pov.h"

#include <algorithm>
#include <charconv>
#include <cmath>
#include <limits>
#include <cstring>
#include <set>

#include "engine/image_io.h"
#include "engine/lut.h"
#include "engine/material.h"
#include "engine/noise.h"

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


// ---- Direct bakes: every function in SDL (functions.inc) ----

// %.17g of a finite double, in parentheses (so a negative number never follows an
// operator bare). Non-finite numbers cannot occur in a table; they fail the emission.
struct Sdl {
    std::string text;
    bool bad = false;
    std::string n(double v)
    {
        auto t = PovValue::number(v).text();
        if (!t) {
            bad = true;
            return "0";
        }
        return "(" + *t + ")";
    }
    std::string i(int64_t v) { return *PovValue::integer(v).text(); }
};

// The domain a pattern is evaluated on inside one window: [u0, u1] × [v0, v1] × [z0, z1]
// (pattern offset added), conservative.
struct DomainBox {
    double u0, u1, v0, v1, z0, z1;
};

// Worley's feature points cannot be computed in SDL (a 64-bit splitmix hash), so the scene
// reads them as exact data: worley.png (16-bit RGB, 4096 texels a row) holds, for every
// cell the windows can reach, the 53-bit hash fractions of its point as four 16-bit
// pieces per coordinate (worley_cell_bits). Cells are stored in boxes of unwrapped cell
// coordinates, one per Worley table and window; a periodic table stores the point of
// the wrapped cell, so the scene needs no wrap.
struct WorleyData {
    static constexpr int kRow = 4096;
    static constexpr int64_t kMaxTexels = int64_t(1) << 22;
    std::vector<uint16_t> values;  // RGB triples, one texel each
    bool too_large = false;

    // Appends a box of cells; returns its first texel index.
    int64_t add_box(uint64_t seed, const std::array<int64_t, 3>& period, int dims, int64_t x0, int64_t x1, int64_t y0,
                    int64_t y1, int64_t z0, int64_t z1)
    {
        const int T = dims == 3 ? 4 : 3;  // texels per cell: 4·dims 16-bit pieces, 3 a texel
        const int64_t cells = (x1 - x0) * (y1 - y0) * (z1 - z0);
        const int64_t base = static_cast<int64_t>(values.size() / 3);
        if (base + cells * T > kMaxTexels) {
            too_large = true;
            return base;
        }
        auto wrap = [&](int64_t c, int a) { return period[a] > 0 ? ((c % period[a]) + period[a]) % period[a] : c; };
        for (int64_t z = z0; z < z1; ++z)
            for (int64_t y = y0; y < y1; ++y)
                for (int64_t x = x0; x < x1; ++x) {
                    auto bits = worley_cell_bits(seed, wrap(x, 0), wrap(y, 1), dims == 3 ? wrap(z, 2) : 0);
                    uint16_t piece[12] = {};
                    for (int k = 0; k < dims; ++k)
                        for (int j = 0; j < 4; ++j)
                            piece[4 * k + j] = static_cast<uint16_t>((bits[k] >> (16 * (3 - j))) & 65535);
                    for (int q = 0; q < 3 * T; ++q)
                        values.push_back(piece[q]);
                }
        return base;
    }

    Image image() const
    {
        const int64_t texels = std::max<int64_t>(1, static_cast<int64_t>(values.size() / 3));
        const int h = static_cast<int>((texels + kRow - 1) / kRow);
        Image img(kRow, h, 3, ColorSpace::data);
        for (size_t i = 0; i < values.size(); ++i)
            img.pixels[i] = static_cast<float>(values[i] / 65535.0);
        return img;
    }
};

// SDL for the functions of one Pattern. Identifiers are PB_<id>_…, id from a fixed set.
class PatternSdl {
public:
    PatternSdl(Sdl& out, std::string id, const Pattern& p, int dims, WorleyData& wd,
               const std::vector<DomainBox>& boxes)
        : o(out), id(std::move(id)), p(p), dims(dims), wd(wd), boxes(boxes)
    {
    }

    // Emits PB_<id>(px, py, pz) ∈ [0, 1], pattern_value's formula for p.kind. Returns
    // the name of what SDL cannot compute, or "" when everything is exact.
    std::string emit()
    {
        const Octaves& t = p.main;
        std::string body;
        auto S = [&](const std::string& v) { return "PB_Unit(0.5 + " + v + ")"; };
        const std::string P = "(px, py, pz)";
        switch (p.kind) {
            case FunctionKind::perlin:
                body = S(perlin_raw(t, "m"));
                break;
            case FunctionKind::fbm:
            case FunctionKind::water:
                body = S(fbm(t, "m"));
                break;
            case FunctionKind::turbulence:
                body = "PB_Unit(" + turbulence(t, "m") + ")";
                break;
            case FunctionKind::multifractal:
            case FunctionKind::hetero_terrain:
            case FunctionKind::hybrid_multifractal:
            case FunctionKind::ridged_multifractal: {
                const std::string v = p.kind == FunctionKind::multifractal          ? multifractal(t, "m")
                                      : p.kind == FunctionKind::hetero_terrain      ? hetero(t, "m")
                                      : p.kind == FunctionKind::hybrid_multifractal ? hybrid(t, "m")
                                                                                    : ridged(t, "m");
                const double span = p.range[1] - p.range[0];
                body = span > 0 ? "PB_Unit((" + v + " - " + o.n(p.range[0]) + ") / " + o.n(span) + ")" : "0";
                break;
            }
            case FunctionKind::sand:
                body = "0.75 * " + S(fbm(t, "m")) + " + 0.25 * " + S(fbm(p.aux, "a"));
                break;
            case FunctionKind::rock: {
                const double hi = fractal_range(FunctionKind::ridged_multifractal, t)[1];
                body = hi > 0 ? "PB_Unit(" + ridged(t, "m") + " / " + o.n(hi) + ")" : "0";
                break;
            }
            case FunctionKind::earth: {
                double sum = 1.0;
                for (int i = 1; i < t.count; ++i)
                    sum += t.weight[i];
                body = S("(" + hetero(t, "m") + " - " + o.n(t.offset_param * t.fade[0]) + ") / " + o.n(sum));
                break;
            }
            case FunctionKind::marble: {
                const double f0 = t.count > 0 ? t.freq[0][0] : 0.0;  // material.cpp: x's frequency
                body = "0.5 + 0.5 * sin(" + o.n(6.283185307179586476925286766559) + " * px * " + o.n(f0) + " + 5 * " +
                       turbulence(t, "m") + ")";
                break;
            }
            case FunctionKind::wood: {
                const double f0 = t.count > 0 ? t.freq[0][1] : 0.0;  // material.cpp: y's frequency
                o.text += "#declare PB_" + id + "_ring = function(rg) { rg * rg }\n";
                body = "PB_" + id + "_ring(0.5 + 0.5 * sin(" + o.n(6.283185307179586476925286766559 * 4.0) +
                       " * py * " + o.n(f0) + " + 3 * " + fbm(t, "m") + "))";
                break;
            }
            case FunctionKind::snow:
                body = "0.4 + 0.6 * " + S(fbm(t, "m"));
                break;
            case FunctionKind::worley_f1:
            case FunctionKind::worley_f2:
            case FunctionKind::worley_f2_f1: {
                if (t.count == 0) {
                    body = "0";
                    break;
                }
                // eval_fractal: fade_0 · F(P·freq_0), no octave offset; patterns: F1, F2/1.5, F2 − F1.
                const char* what = p.kind == FunctionKind::worley_f1   ? "sqrt(wf1)"
                                   : p.kind == FunctionKind::worley_f2 ? "sqrt(wf2)"
                                                                       : "(sqrt(wf2) - sqrt(wf1))";
                std::string v = "(" + o.n(t.fade[0]) + " * " + worley(t, "m", 0, false, what) + ")";
                body = p.kind == FunctionKind::worley_f2 ? "PB_Unit(" + v + " / 1.5)" : "PB_Unit(" + v + ")";
                break;
            }
            case FunctionKind::grass:
                // Blades: fBm; clumps: 1 − F1 through the Worley basis (material.cpp).
                body = "0.55 * " + S(fbm(t, "m")) + " + 0.45 * PB_Unit(1 - 0.5 * (1 - " + fbm(p.aux, "a") + "))";
                break;
        }
        if (wd.too_large)
            unsupported = std::string(to_string(p.kind)) + ": Worley feature points of these windows exceed " +
                          std::to_string(WorleyData::kMaxTexels) + " texels";
        o.text += "#declare PB_" + id + " = function(px, py, pz) { " + body + " }\n";
        (void)P;
        return unsupported;
    }

private:
    Sdl& o;
    std::string id;
    const Pattern& p;
    int dims;
    WorleyData& wd;
    const std::vector<DomainBox>& boxes;
    std::string unsupported;

    // A Worley table: F1/F2 of the point P·freq_k (+ offset_k) with seed and period of
    // octave k, exact over every cell of the 5×5(×5) neighbourhood (the engine's search
    // visits fewer cells but returns the same minimum, noise.cpp). `result` is an SDL
    // expression of the squared distances wf1, wf2. Returns the call at (px, py, pz).
    std::string worley(const Octaves& t, const std::string& tag, int k, bool with_offset, const std::string& result)
    {
        const std::string name = "PB_" + id + "_" + tag + "w" + std::to_string(k) + (with_offset ? "" : "r") +
                                 (result == "sqrt(wf1)"   ? ""
                                  : result == "sqrt(wf2)" ? "b"
                                                          : "c");
        if (!declared.insert(name).second)
            return name + "(px, py, pz)";
        const auto& f = t.freq[k];
        const auto& off = t.offset[k];
        const uint64_t seed = with_offset ? t.worley_seed + static_cast<uint64_t>(k) : t.worley_seed;
        const std::array<int64_t, 3>& per = t.period[k];
        const int D = dims == 3 ? 3 : 2;
        const int T = D == 3 ? 4 : 3;
        // Boxes: the cells the windows reach, ±2 for the neighbourhood, ±1 for rounding.
        std::string index = "0";
        for (auto it = boxes.rbegin(); it != boxes.rend(); ++it) {
            const DomainBox& b = *it;
            auto cell = [&](double a, int axis) {
                return static_cast<int64_t>(std::floor(a * f[axis] + (with_offset ? off[axis] : 0.0)));
            };
            const int64_t x0 = cell(b.u0, 0) - 3, x1 = cell(b.u1, 0) + 4;
            const int64_t y0 = cell(b.v0, 1) - 3, y1 = cell(b.v1, 1) + 4;
            const int64_t z0 = D == 3 ? cell(b.z0, 2) - 3 : 0, z1 = D == 3 ? cell(b.z1, 2) + 4 : 1;
            const int64_t base = wd.add_box(seed, per, D, x0, x1, y0, y1, z0, z1);
            const int64_t nx = x1 - x0, ny = y1 - y0;
            index = "select(min(ux - " + o.i(x0) + ", " + o.i(x1 - 1) + " - ux, uy - " + o.i(y0) + ", " + o.i(y1 - 1) +
                    " - uy, uz - " + o.i(z0) + ", " + o.i(z1 - 1) + " - uz), " + index + ", " + o.i(base) + " + " +
                    o.i(T) + " * (((uz - " + o.i(z0) + ") * " + o.i(ny) + " + uy - " + o.i(y0) + ") * " + o.i(nx) +
                    " + ux - " + o.i(x0) + "))";
        }
        o.text += "#declare " + name + "_i = function(ux, uy, uz) { " + index + " }\n";
        // Coordinate c's fraction: pieces 4c … 4c + 3, piece q in texel q / 3, channel q % 3.
        auto frac = [&](int c) {
            std::string v[4];
            for (int j = 0; j < 4; ++j) {
                const int q = 4 * c + j;
                const char* ch = q % 3 == 0 ? "PB_WR" : q % 3 == 1 ? "PB_WG" : "PB_WB";
                v[j] = std::string(ch) + "(wb + " + std::to_string(q / 3) + ")";
            }
            return "((((" + v[0] + " * 65536 + " + v[1] + ") * 65536 + " + v[2] + ") * 65536 + " + v[3] + ") * " +
                   o.n(1.0 / 9007199254740992.0) + ")";
        };
        std::string d2 = "PB_Sq(dx + " + frac(0) + " - fx) + PB_Sq(dy + " + frac(1) + " - fy)";
        if (D == 3)
            d2 += " + PB_Sq(dz + " + frac(2) + " - fz)";
        o.text += "#declare " + name + "_d = function(wb, dx, dy, dz, fx, fy, fz) { " + d2 + " }\n";
        // The cells nearest first (noise.cpp's CellOrder: by the lower bound of their gap,
        // then by non-zero offsets), each skipped when its gap² exceeds the current bound
        // by a relative 1e-12, as the engine does: the result is the minimum (second
        // minimum) over all cells either way, so the same bits.
        const std::vector<std::array<int, 3>> cells = worley_cell_order(D);
        const bool f2_needed = result != "sqrt(wf1)";
        const std::string bound = f2_needed ? "wf2" : "wf1";
        const std::string args = "cx, cy, cz, fx, fy, fz";
        o.text += "#declare " + name + "_s" + std::to_string(cells.size()) + " = function(wf1, wf2, " + args + ") { " +
                  result + " }\n";
        auto gap = [](int d, const char* fr) -> std::string {
            if (d < 0)
                return std::string("(") + fr + " + " + std::to_string(-d - 1) + ")";
            if (d > 0)
                return "(" + std::to_string(d - 1) + " + (1 - " + fr + "))";
            return "0";
        };
        for (int c = static_cast<int>(cells.size()) - 1; c >= 0; --c) {
            const auto& d = cells[c];
            const std::string dx = std::to_string(d[0]), dy = std::to_string(d[1]), dz = std::to_string(d[2]);
            const std::string next = name + "_s" + std::to_string(c + 1);
            // keep_two: d2 < f1 → (d2, f1); else (f1, min(f2, d2)).
            o.text += "#declare " + name + "_t" + std::to_string(c) + " = function(wf1, wf2, wd, " + args + ") { " +
                      next + "(min(wf1, wd), select(wd - wf1, wf1, min(wf2, wd)), " + args + ") }\n";
            const std::string gx = gap(d[0], "fx"), gy = gap(d[1], "fy"), gz = D == 3 ? gap(d[2], "fz") : "0";
            const std::string g2 = "PB_Sq(" + gx + ") + PB_Sq(" + gy + ")" + (D == 3 ? " + PB_Sq(" + gz + ")" : "");
            o.text += "#declare " + name + "_s" + std::to_string(c) + " = function(wf1, wf2, " + args + ") { select(" +
                      bound + " * (1 + 1e-12) - (" + g2 + "), " + next + "(wf1, wf2, " + args + "), " + name + "_t" +
                      std::to_string(c) + "(wf1, wf2, " + name + "_d(" + name + "_i(cx + (" + dx + "), cy + (" + dy +
                      "), cz + (" + dz + ")), " + dx + ", " + dy + ", " + dz + ", fx, fy, fz), " + args + ")) }\n";
        }
        auto coord = [&](const char* c, int axis) {
            std::string v = std::string(c) + " * " + o.n(f[axis]);
            if (with_offset)
                v += " + " + o.n(off[axis]);
            return v;
        };
        o.text += "#declare " + name + "_p = function(qx, qy, qz) { " + name +
                  "_s0(1e300, 1e300, floor(qx), floor(qy), " + (D == 3 ? "floor(qz)" : "0") +
                  ", qx - floor(qx), qy - floor(qy), " + (D == 3 ? "qz - floor(qz)" : "0") + ") }\n";
        o.text += "#declare " + name + " = function(px, py, pz) { " + name + "_p(" + coord("px", 0) + ", " +
                  coord("py", 1) + ", " + (D == 3 ? coord("pz", 2) : "0") + ") }\n";
        return name + "(px, py, pz)";
    }

    // Octave k of table `tag`: n_k = basis at (P·freq_k + offset_k), per-axis periods
    // (0 → 256: the permutation's own period, i.e. not periodic).
    std::string noise(const Octaves& t, const std::string& tag, int k, bool with_offset)
    {
        if (t.basis == Basis::worley)  // basis_value: 1 − 2·min(F1, 1)
            return "(1 - 2 * min(" + worley(t, tag, k, with_offset, "sqrt(wf1)") + ", 1))";
        const std::string name = "PB_" + id + "_" + tag + std::to_string(k) + (with_offset ? "" : "r");
        if (declared.insert(name).second) {
            const auto& f = t.freq[k];
            const auto& off = t.offset[k];
            auto per = [&](int axis) { return o.i(t.period[k][axis] > 0 ? t.period[k][axis] : 256); };
            auto coord = [&](const char* c, int axis) {
                std::string s = std::string(c) + " * " + o.n(f[axis]);
                if (with_offset)
                    s += " + " + o.n(off[axis]);
                return s;
            };
            std::string call =
                dims == 3 ? "PB_N3(" + coord("px", 0) + ", " + coord("py", 1) + ", " + coord("pz", 2) + ", " + per(0) +
                                ", " + per(1) + ", " + per(2) + ")"
                          : "PB_N2(" + coord("px", 0) + ", " + coord("py", 1) + ", " + per(0) + ", " + per(1) + ")";
            o.text += "#declare " + name + " = function(px, py, pz) { " + call + " }\n";
        }
        return name + "(px, py, pz)";
    }

    std::string perlin_raw(const Octaves& t, const std::string& tag)
    {
        if (t.count == 0)
            return "0";
        return "(" + o.n(t.fade[0]) + " * " + noise(t, tag, 0, false) + ")";
    }

    std::string fbm(const Octaves& t, const std::string& tag)
    {
        if (t.count == 0 || !(t.norm > 0))
            return "0";
        std::string s = "(0";
        for (int k = 0; k < t.count; ++k)
            s += " + " + o.n(t.weight[k]) + " * " + noise(t, tag, k, true);
        return "((" + s + ")) / " + o.n(t.norm) + ")";
    }

    std::string turbulence(const Octaves& t, const std::string& tag)
    {
        if (t.count == 0 || !(t.norm > 0))
            return "0";
        std::string s = "(0";
        for (int k = 0; k < t.count; ++k)
            s += " + " + o.n(t.weight[k]) + " * abs(" + noise(t, tag, k, true) + ")";
        return "((" + s + ")) / " + o.n(t.norm) + ")";
    }

    // Π (offset + w_i·n_i), from 1 (Blender's Musgrave-node form, fractal.h).
    std::string multifractal(const Octaves& t, const std::string& tag)
    {
        std::string s = "(1";
        for (int k = 0; k < t.count; ++k)
            s += " * (" + o.n(t.offset_param) + " + " + o.n(t.weight[k]) + " * " + noise(t, tag, k, true) + ")";
        return s + ")";
    }

    // v = (offset + n_0)·fade_0; v += (n_i + offset)·w_i·v: a chain, v is used twice.
    std::string hetero(const Octaves& t, const std::string& tag)
    {
        if (t.count == 0)
            return "0";
        const std::string base = "PB_" + id + "_" + tag + "het";
        if (declared.insert(base).second) {
            for (int k = t.count - 1; k >= 1; --k) {
                std::string next = k + 1 < t.count
                                       ? base + std::to_string(k + 1) + "(hv + (" + noise(t, tag, k, true) + " + " +
                                             o.n(t.offset_param) + ") * " + o.n(t.weight[k]) + " * hv, px, py, pz)"
                                       : "hv + (" + noise(t, tag, k, true) + " + " + o.n(t.offset_param) + ") * " +
                                             o.n(t.weight[k]) + " * hv";
                o.text += "#declare " + base + std::to_string(k) + " = function(hv, px, py, pz) { " + next + " }\n";
            }
        }
        const std::string v0 = "(" + o.n(t.offset_param) + " + " + noise(t, tag, 0, true) + ") * " + o.n(t.fade[0]);
        return t.count > 1 ? base + "1(" + v0 + ", px, py, pz)" : "(" + v0 + ")";
    }

    // r = (n_0 + offset)·w_0, weight = r; per octave weight = min(weight, 1),
    // s = (n_i + offset)·w_i, r += weight·s, weight *= s.
    std::string hybrid(const Octaves& t, const std::string& tag)
    {
        if (t.count == 0)
            return "0";
        const std::string base = "PB_" + id + "_" + tag + "hyb";
        if (declared.insert(base).second) {
            for (int k = t.count - 1; k >= 1; --k) {
                // _k(r, wt): wm = min(wt, 1), s_k; _kb(r, wm, s) → _{k+1}(r + wm·s, wm·s).
                std::string next = k + 1 < t.count
                                       ? base + std::to_string(k + 1) + "(hr + wm * hs, wm * hs, px, py, pz)"
                                       : "hr + wm * hs";
                o.text +=
                    "#declare " + base + std::to_string(k) + "b = function(hr, wm, hs, px, py, pz) { " + next + " }\n";
                o.text += "#declare " + base + std::to_string(k) + " = function(hr, wt, px, py, pz) { " + base +
                          std::to_string(k) + "b(hr, min(wt, 1), (" + noise(t, tag, k, true) + " + " +
                          o.n(t.offset_param) + ") * " + o.n(t.weight[k]) + ", px, py, pz) }\n";
            }
            o.text += "#declare " + base + "0 = function(hr, px, py, pz) { " +
                      (t.count > 1 ? base + "1(hr, hr, px, py, pz)" : std::string("hr")) + " }\n";
        }
        return base + "0((" + noise(t, tag, 0, true) + " + " + o.n(t.offset_param) + ") * " + o.n(t.weight[0]) +
               ", px, py, pz)";
    }

    // s = (offset − |n_0|)², r = s·w_0; per octave weight = clamp(s·gain, 0, 1),
    // s = (offset − |n_i|)²·weight, r += s·w_i.
    std::string ridged(const Octaves& t, const std::string& tag)
    {
        if (t.count == 0)
            return "0";
        const std::string base = "PB_" + id + "_" + tag + "rid";
        if (declared.insert(base).second) {
            for (int k = t.count - 1; k >= 1; --k) {
                std::string s = "hd * hd * wg";
                std::string next = k + 1 < t.count ? base + std::to_string(k + 1) + "(" + s + ", hr + " + s + " * " +
                                                         o.n(t.weight[k]) + ", px, py, pz)"
                                                   : "hr + " + s + " * " + o.n(t.weight[k]);
                o.text +=
                    "#declare " + base + std::to_string(k) + "b = function(hr, wg, hd, px, py, pz) { " + next + " }\n";
                o.text += "#declare " + base + std::to_string(k) + " = function(hs, hr, px, py, pz) { " + base +
                          std::to_string(k) + "b(hr, min(max(hs * " + o.n(t.gain) + ", 0), 1), " + o.n(t.offset_param) +
                          " - abs(" + noise(t, tag, k, true) + "), px, py, pz) }\n";
            }
            o.text += "#declare " + base + "0 = function(hd, px, py, pz) { " +
                      (t.count > 1 ? base + "1(hd * hd, hd * hd * " + o.n(t.weight[0]) + ", px, py, pz)"
                                   : "hd * hd * " + o.n(t.weight[0])) +
                      " }\n";
        }
        return base + "0(" + o.n(t.offset_param) + " - abs(" + noise(t, tag, 0, true) + "), px, py, pz)";
    }

    std::set<std::string> declared;
};

}  // namespace

const char* to_string(PovKeyword k)
{
    switch (k) {
        case PovKeyword::red:
            return "red";
        case PovKeyword::green:
            return "green";
        case PovKeyword::blue:
            return "blue";
        case PovKeyword::repeat:
            return "repeat";
        case PovKeyword::clamp:
            return "clamp";
        case PovKeyword::mirror:
            return "mirror";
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
        case Kind::keyword:
            return std::string(to_string(m_keyword));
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
    // Every tile of a bake has the same N_x × N_y over one period of its function: the
    // job's (P_x, P_y), R's scaled by s_r (its domain is q = P·s_r + o).
    const std::array<double, 2> L = plan.period;
    const std::array<double, 2> LR = {plan.period[0] * job.interpolation.scale,
                                      plan.period[1] * job.interpolation.scale};
    const bool hf = in.heightfield && !in.heightfield->empty();
    const bool height3d = direct && plan.dims == 3 && hf;

    // Direct bakes: functions.inc, the SDL library and every function's tables.
    if (direct) {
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
        const double sxr = static_cast<double>(plan.tex_w) / plan.out_w,
                     syr = static_cast<double>(plan.tex_h) / plan.out_h;
        auto boxes_at = [&](std::array<double, 2> off) {
            std::vector<DomainBox> b;
            for (const PovWindow& w : wins)
                b.push_back(
                    {w.x0 * sxr + off[0], w.x1 * sxr + off[0], w.y0 * syr + off[1], w.y1 * syr + off[1], zlo, zhi});
            return b;
        };
        auto add = [&](const std::string& id, const Pattern& p, int dims, std::array<double, 2> off) {
            if (std::memcmp(p.main.perm.p, perm.p, sizeof perm.p) != 0 ||
                (p.aux.count > 0 && std::memcmp(p.aux.perm.p, perm.p, sizeof perm.p) != 0))
                missing = "a permutation other than the job seed's";
            const auto boxes = boxes_at(off);
            std::string u = PatternSdl(sdl, id, p, dims, wd, boxes).emit();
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
    }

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
