#include "job/pov_sdl.h"

#include <cmath>
#include <cstring>

// SDL for the noise, fractal and material functions of a direct bake (functions.inc).
namespace procbake::pov_detail {

namespace {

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

std::string emit_pattern_sdl(Sdl& out, const std::string& id, const Pattern& p, int dims, WorleyData& wd,
                             const std::vector<DomainBox>& boxes)
{
    return PatternSdl(out, id, p, dims, wd, boxes).emit();
}

}  // namespace procbake::pov_detail
