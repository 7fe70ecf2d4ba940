#pragma once
// Internal: the Worley part of fractal_batch (noise_dispatch.cpp calls it).
#include <cstddef>

#include "engine/fractal.h"

namespace procbake {

/// True when eval_fractal(kind, t, …) evaluates Worley noise: the worley_* kinds, and the
/// fractal sums with the Worley basis. worley_fractal_batch serves exactly these.
bool worley_batch_kind(FunctionKind kind, const Octaves& t);

/// eval_fractal(kind, t, x[i], y[i], z[i], dims) for i < n, for a kind worley_batch_kind
/// accepts, bit for bit; z may be null (z = 0). The octaves run one after another over the
/// whole batch (worley*_f1_batch), then the sum per point (fractal_of_values). Scratch is
/// per thread and kept (release_worley_scratch).
void worley_fractal_batch(FunctionKind kind, const Octaves& t, const double* x, const double* y, const double* z,
                          size_t n, int dims, double* out);

/// Frees the calling thread's worley_fractal_batch scratch if it has grown past
/// `keep_samples` points.
void release_worley_scratch(size_t keep_samples);

}  // namespace procbake
