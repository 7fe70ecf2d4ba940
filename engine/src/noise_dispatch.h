#pragma once
// The exact vector kernels of noise_batch.cpp, dispatched at run time to the best
// instruction set Highway allows (hwy::SupportedTargets, set_simd_target). Internal: the
// public functions are in noise_batch.h (noise_dispatch.cpp). Same contracts as those.
#include <cstddef>

#include "engine/lut.h"
#include "noise_tables.h"

namespace procbake::batch {

void fractal_simd(const FractalArgs& a);
void perlin3_simd(const Tables& tb, const double* x, const double* y, const double* z, size_t n, double* out);
void perlin2_simd(const Tables& tb, const double* x, const double* y, size_t n, double* out);
void sample_lut_simd(const LutTile& t, const double* x, const double* y, size_t n, double* out);

}  // namespace procbake::batch
