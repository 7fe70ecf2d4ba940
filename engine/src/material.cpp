#include "engine/material.h"

#include <algorithm>
#include <cmath>

namespace procbake {

namespace {

constexpr double kTwoPi = 6.283185307179586476925286766559;

inline double unit(double v)
{
    return std::clamp(v, 0.0, 1.0);
}
// Signed noise → [0, 1]. Gradient noise has a standard deviation of about 0.2, so
// 0.5 + 0.5·v would use only [0.4, 0.6]; 0.5 + v spans [0, 1] at ±2.5σ and clamps the
// rare excursions beyond (continuous, like the clamp POV-Ray applies).
inline double signed_to_unit(double v)
{
    return unit(0.5 + v);
}

FractalParams with(FractalParams p, double octaves, double scale_mul, Basis basis)
{
    p.octaves = octaves;
    p.scale *= scale_mul;
    p.basis = basis;
    return p;
}

}  // namespace

Pattern make_pattern(const FunctionSpec& f, uint64_t seed, uint64_t salt, double footprint,
                     std::array<double, 2> period)
{
    Pattern p;
    p.kind = f.kind;
    p.main = make_octaves(f.params, seed, salt, footprint, period);
    switch (f.kind) {
        case FunctionKind::sand:
            // Grain: one octave of noise eight times finer than the dunes.
            p.aux = make_octaves(with(f.params, 1, 8, Basis::perlin), seed, salt + 1000, footprint, period);
            break;
        case FunctionKind::grass:
            // Clumps: cellular F1 at twice the blades' frequency.
            p.aux = make_octaves(with(f.params, 1, 2, Basis::worley), seed, salt + 1000, footprint, period);
            break;
        default:
            break;
    }
    if (!is_material(f.kind))
        p.range = fractal_range(f.kind, p.main);
    return p;
}

double pattern_value(const Pattern& p, double x, double y, double z, int dims)
{
    const Octaves& t = p.main;
    switch (p.kind) {
        case FunctionKind::perlin:
        case FunctionKind::fbm:
            return signed_to_unit(eval_fractal(p.kind, t, x, y, z, dims));
        case FunctionKind::turbulence:
            return unit(turbulence(t, x, y, z, dims));
        case FunctionKind::multifractal:
        case FunctionKind::hetero_terrain:
        case FunctionKind::hybrid_multifractal:
        case FunctionKind::ridged_multifractal: {
            double v = eval_fractal(p.kind, t, x, y, z, dims);
            double span = p.range[1] - p.range[0];
            return span > 0 ? unit((v - p.range[0]) / span) : 0.0;
        }
        case FunctionKind::worley_f1:
        case FunctionKind::worley_f2_f1:
            return unit(eval_fractal(p.kind, t, x, y, z, dims));
        case FunctionKind::worley_f2:
            return unit(eval_fractal(p.kind, t, x, y, z, dims) / 1.5);

        // Materials (paper §3-4; recipes after Texturing & Modeling's examples).
        case FunctionKind::water:
            // Homogeneous fBm with 2-3 octaves gives water its soft ripples (paper §3).
            return signed_to_unit(fbm(t, x, y, z, dims));
        case FunctionKind::sand:
            return 0.75 * signed_to_unit(fbm(t, x, y, z, dims)) + 0.25 * signed_to_unit(fbm(p.aux, x, y, z, dims));
        case FunctionKind::grass: {
            double blades = signed_to_unit(fbm(t, x, y, z, dims));
            double clumps = unit(1.0 - 0.5 * (1.0 - fbm(p.aux, x, y, z, dims)));  // 1 − F1, see basis_value
            return 0.55 * blades + 0.45 * clumps;
        }
        case FunctionKind::rock: {
            // Ridged multifractal: sharp crests; divide by Σw (its bound for offset 1).
            double r = ridged_multifractal(t, x, y, z, dims);
            double hi = fractal_range(FunctionKind::ridged_multifractal, t)[1];
            return hi > 0 ? unit(r / hi) : 0.0;
        }
        case FunctionKind::earth: {
            // Heterogeneous terrain: smooth lowlands, rough highlands.
            double v = hetero_terrain(t, x, y, z, dims) - t.offset_param * t.fade[0];
            double s = 1.0;
            for (int i = 1; i < t.count; ++i)
                s += t.weight[i];
            return signed_to_unit(v / s);
        }
        case FunctionKind::marble: {
            // sin(x + turbulence): veins along x, distorted (Perlin 1985).
            double phase = kTwoPi * x * (t.count > 0 ? t.freq[0][0] : 0.0) + 5.0 * turbulence(t, x, y, z, dims);
            return 0.5 + 0.5 * std::sin(phase);
        }
        case FunctionKind::wood: {
            // Growth rings seen along a plank: bands across y, warped by fBm.
            double phase = kTwoPi * 4.0 * y * (t.count > 0 ? t.freq[0][1] : 0.0) + 3.0 * fbm(t, x, y, z, dims);
            double ring = 0.5 + 0.5 * std::sin(phase);
            return ring * ring;
        }
        case FunctionKind::snow:
            return 0.4 + 0.6 * signed_to_unit(fbm(t, x, y, z, dims));
    }
    return 0.0;
}

double eval_function(const FunctionSpec& f, uint64_t seed, double x, double y, double z, int dims)
{
    Pattern p = make_pattern(f, seed, 0, 0.0, {0.0, 0.0});
    if (is_material(f.kind))
        return pattern_value(p, x, y, z, dims);
    return eval_fractal(f.kind, p.main, x, y, z, dims);
}

}  // namespace procbake
