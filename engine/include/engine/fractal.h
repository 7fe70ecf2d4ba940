#pragma once
/// Fractal sums of a noise basis (paper §3; F. K. Musgrave, "Procedural fractal
/// terrains", in Ebert et al., Texturing & Modeling, 1994/2003).
///
/// Rules shared by every function here:
///  - An `Octaves` table is built once per function and bake (`make_octaves`) and
///    evaluation only reads it, so functions are thread-safe and deterministic.
///  - Octave i has spectral weight w_i = λ^(−i·H) (erratum: the paper prints +H),
///    frequency scale·λ^i, and its own offset (octave 0 has none) so octaves never
///    share lattice zeros. A fractional octave count o weighs octave ⌊o⌋ by o − ⌊o⌋.
///  - Band limit (SPEC §3): given the output pixel's footprint in domain units, an
///    octave whose lattice cells per pixel c = freq·footprint exceeds 0.25 is faded by
///    clamp((0.5 − c)/0.25, 0, 1): full at ≥ 4 pixels per cell, gone at ≤ 2.
///    Normalisation uses the unfaded weights, so removing detail keeps the amplitude.
///  - Periodic tables (SPEC §5: every function of a job is periodic with the job's
///    period P_x × P_y, direct and LUT alike) round each octave's frequency per axis to
///    n/P with n ≥ 1 a whole number of lattice cells per period, and use periodic noise
///    with period n on that axis. z (heightfields) stays aperiodic at the unrounded
///    frequency.
///  - Dimension: `dims` 2 evaluates (x, y); 3 evaluates (x, y, z).
#include <array>
#include <cstdint>
#include <string>

#include "engine/job.h"
#include "engine/noise.h"

namespace procbake {

/// One function's octave table. Plain data, so other renderers (POV-Ray scenes) can
/// print it: octave i < count is evaluated as basis(P·freq[i] + offset[i]) per axis
/// (x, y, z), periodic with period[i] cells on each axis where that is > 0.
struct Octaves {
    int count = 0;  ///< octaves evaluated (faded-out octaves are dropped)
    std::array<double, kMaxOctaves + 1> weight{};  ///< λ^(−iH) · fraction · fade
    std::array<double, kMaxOctaves + 1> fade{};  ///< band-limit factor alone, [0, 1]
    /// Lattice cells per domain unit, per axis (x, y, z): equal on every axis unless
    /// periodic, where x and y are rounded to period[i][a] / tile[a].
    std::array<std::array<double, 3>, kMaxOctaves + 1> freq{};
    /// Lattice cells per period per axis (x, y, z), ≥ 1; 0 = aperiodic on that axis.
    std::array<std::array<int64_t, 3>, kMaxOctaves + 1> period{};
    std::array<std::array<double, 3>, kMaxOctaves + 1> offset{};  ///< added after scaling, in cells
    std::array<double, 2> tile{};  ///< the function's period (P_x, P_y) in domain units; 0: none
    double norm = 0;  ///< Σ λ^(−iH)·fraction over the requested octaves (unfaded)
    double offset_param = 1.0;  ///< Musgrave's offset
    double gain = 2.0;  ///< Musgrave's gain
    Basis basis = Basis::perlin;
    uint64_t worley_seed = 0;
    NoisePerm perm{};
};

/// Whether any axis of the table is periodic.
inline bool is_periodic(const Octaves& t)
{
    return t.tile[0] > 0 || t.tile[1] > 0;
}

/// Builds the table. `footprint`: domain units per output pixel (≤ 0: no band limit).
/// `period`: (P_x, P_y) in domain units; an axis ≤ 0 is aperiodic. `seed` picks the
/// permutation (0: Perlin's) and the octave offsets; `salt` decorrelates functions
/// that share a seed.
Octaves make_octaves(const FractalParams& p, uint64_t seed, uint64_t salt, double footprint,
                     std::array<double, 2> period);

/// One octave's basis value at a point already scaled to that octave. Perlin range
/// [−1.04, 1.04]; Worley basis is mapped to 1 − 2·clamp(F1, 0, 1) ∈ [−1, 1].
double basis_value(const Octaves& t, int octave, double x, double y, double z, int dims);

/// fBm: Σ w_i·n(λ^i P) / norm. Range [−1.04, 1.04] (a convex combination of noise).
/// Returns 0 when the table has no octaves.
double fbm(const Octaves& t, double x, double y, double z, int dims);
/// Turbulence: Σ w_i·|n(λ^i P)| / norm. Range [0, 1.04].
double turbulence(const Octaves& t, double x, double y, double z, int dims);
/// Musgrave's multifractal in the form Blender's Musgrave node computes: Π (offset + w_i·n_i),
/// starting from 1. Musgrave's book (Texturing & Modeling) and SPEC §3's first reading print
/// Π ((n_i + offset)·w_i), which shrinks toward 0 as octaves are added because w_i < 1;
/// procbake keeps Blender's form so a job looks alike in both (pinned by the closed-form
/// test in tests/engine/fractal_test.cpp, and recomputed by the POV scene, docs/pov.md).
/// Range [Π(offset − 1.04·w_i), Π(offset + 1.04·w_i)] (the products of the extreme factors).
double multifractal(const Octaves& t, double x, double y, double z, int dims);
/// Heterogeneous terrain: v = offset + n_0; v += (n_i + offset)·w_i·v. Range: see fractal_range.
double hetero_terrain(const Octaves& t, double x, double y, double z, int dims);
/// Hybrid multifractal: r = (n_0 + offset)·w_0, weight = r; per octave
/// weight = min(weight, 1), s = (n_i + offset)·w_i, r += weight·s, weight *= s.
double hybrid_multifractal(const Octaves& t, double x, double y, double z, int dims);
/// Ridged multifractal: s = (offset − |n_0|)², r = s; per octave
/// weight = clamp(s·gain, 0, 1), s = (offset − |n_i|)²·weight, r += s·w_i. Range [0, Σ offset²·w_i].
double ridged_multifractal(const Octaves& t, double x, double y, double z, int dims);

/// Bounds [lo, hi] that contain every value of `kind` for this table (conservative,
/// from the noise bound 1.04). Used to remap a function to [0, 1].
std::array<double, 2> fractal_range(FunctionKind kind, const Octaves& t);

/// Evaluates any non-material FunctionKind (perlin: raw noise at P·scale, no offset;
/// worley_*: F1, F2, F2 − F1 of P·scale). Range: the function's own (see above).
double eval_fractal(FunctionKind kind, const Octaves& t, double x, double y, double z, int dims);

}  // namespace procbake
