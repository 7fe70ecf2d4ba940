#pragma once
// The arithmetic passes of refine_row (refine_row.cpp) across SIMD lanes: the samples'
// bilinear placement and eq. 5's composition, compiled per instruction set with Highway
// (refine_row_simd.cpp). Internal to the engine.
#include <cstddef>

#include "engine/job.h"

namespace procbake {

/// One corner U_k shared by a run of samples: its texel (linear RGBA as doubles), and
/// when it blends (material m ≥ 0 with coef c > 0) the coef, the material's ramp and
/// the material's pattern values p of the run's samples (p[j] for sample j of the run).
struct RunCorner {
    double t[4];
    bool blends;
    double c;
    const Ramp* ramp;
    const double* p;
};

/// A run of n samples sharing their 4 corners, no weight of which is 0: per sample j,
/// rgba[4j + ch] = Σ_k ŵ_k·T_k[ch] (alpha: Σ_k ŵ_k·t_k[3]) with T_k the texel blended with
/// ramp_color(p) by eq. 3 (`uniform`) or eq. 4 (f2[j]), and bump[j] = Σ_k ŵ_k·c_k·f2·(p −
/// 0.5) over blending corners (only when bump is not null). w: 4 per sample (corner k of
/// sample j at 4j + k). The scalar composition's operations in its order on every lane,
/// no FMA: bit-identical to it (refine_row.cpp compose_sample) on every instruction set.
void compose_run(const RunCorner corner[4], const double* w, const double* f2, size_t n, bool uniform, double* rgba,
                 double* bump);

/// The bilinear weights and cells of n samples at texture-space (u[i], v[i]) (finite or
/// not): per sample i, w[4i + k] = bilinear_weights(tx, ty)[k] and fx[i] = ⌊u[i] − 0.5⌋,
/// fy[i] = ⌊v[i] − 0.5⌋ as doubles, with tx = (u[i] − 0.5) − fx[i] (sample.h's
/// lattice_coord). The scalar operations on every lane, no FMA: bit-identical to
/// lattice_coord and bilinear_weights on every instruction set.
void bilinear_row(const double* u, const double* v, size_t n, double* w, double* fx, double* fy);

}  // namespace procbake
