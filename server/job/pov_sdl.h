#pragma once
/// Internal to the POV emitter (pov.cpp, pov_sdl.cpp, pov_template.cpp): SDL text for the
/// procedural functions of a direct bake (functions.inc), Worley feature points as exact
/// data, and the quoted-string guard. Not a public interface; deterministic, no globals.
#include <array>
#include <cstdint>
#include <set>
#include <string>
#include <vector>

#include "engine/image.h"
#include "engine/noise.h"
#include "engine/refine.h"
#include "engine/status.h"
#include "job/pov.h"

namespace procbake::pov_detail {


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

/// Emits PB_<id>(px, py, pz) ∈ [0, 1] into `out`: the engine's pattern_value formula for
/// p.kind on `dims`-D points, with Worley points for the cells `boxes` reach added to `wd`.
/// Returns the name of what SDL cannot compute exactly, or "" when everything is exact.
std::string emit_pattern_sdl(Sdl& out, const std::string& id, const Pattern& p, int dims, WorleyData& wd,
                             const std::vector<DomainBox>& boxes);

/// Every quoted string of a generated file must be one of the fixed file names the
/// emitter writes: a last line of defence should a template ever change.
Status check_strings(const std::string& text, const std::set<std::string>& allowed, const std::string& file);

}  // namespace procbake::pov_detail
