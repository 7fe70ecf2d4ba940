#pragma once
// Internal to the engine: pieces of fractal.cpp that the batch paths reuse.
#include <cstddef>

#include "engine/fractal.h"

namespace procbake {

/// The kinds that are a sum over octaves (fractal_of_values' kinds): each octave one
/// evaluation of the table's basis.
inline bool is_octave_sum(FunctionKind k)
{
    switch (k) {
        case FunctionKind::fbm:
        case FunctionKind::turbulence:
        case FunctionKind::multifractal:
        case FunctionKind::hetero_terrain:
        case FunctionKind::hybrid_multifractal:
        case FunctionKind::ridged_multifractal:
            return true;
        default:
            return false;
    }
}

/// worley_f1, worley_f2, worley_f2_f1: one Worley evaluation, no octave sum.
inline bool is_worley_kind(FunctionKind k)
{
    return k == FunctionKind::worley_f1 || k == FunctionKind::worley_f2 || k == FunctionKind::worley_f2_f1;
}

/// The fractal sum `kind` (fbm, turbulence, multifractal, hetero_terrain,
/// hybrid_multifractal, ridged_multifractal; 0 for any other kind) of table t from its
/// octave values already evaluated: octave i's value is v[i · stride]. The same operations
/// as fbm(t, …) and the others, so the same bits as they give for the same octave values.
double fractal_of_values(FunctionKind kind, const Octaves& t, const double* v, size_t stride);

}  // namespace procbake
