#pragma once
// Internal to the engine: pieces of fractal.cpp that the batch paths reuse.
#include <cstddef>

#include "engine/fractal.h"

namespace procbake {

/// The fractal sum `kind` (fbm, turbulence, multifractal, hetero_terrain,
/// hybrid_multifractal, ridged_multifractal; 0 for any other kind) of table t from its
/// octave values already evaluated: octave i's value is v[i · stride]. The same operations
/// as fbm(t, …) and the others, so the same bits as they give for the same octave values.
double fractal_of_values(FunctionKind kind, const Octaves& t, const double* v, size_t stride);

}  // namespace procbake
