#pragma once
// Internal interface of the fast (float32) noise kernels, noise_fast.cpp. The public
// contract is NoisePrecision::fast in noise_batch.h; noise_dispatch.cpp decides when these
// kernels apply and builds the Kernel description from an Octaves table.
#include <cstddef>
#include <cstdint>

#include "engine/job.h"

namespace procbake::fastnoise {

/// A sum of Perlin octaves, Σ weight_i · n(P·freq_i + offset_i) (|n| with `absolute`),
/// which covers plain noise (one octave, weight 1), fBm and turbulence (weights
/// w_i / norm). The scaled point P·freq_i + offset_i is computed in double exactly as the
/// exact path computes it; only the noise itself and the sum are float32.
struct Kernel {
    int dims = 3;  ///< 2: (x, y); 3: (x, y, z)
    bool absolute = false;  ///< turbulence: Σ weight_i · |n_i|
    int count = 0;  ///< octaves, ≤ kMaxOctaves + 1
    double freq[kMaxOctaves + 1] = {};
    double offset[kMaxOctaves + 1][3] = {};
    float weight[kMaxOctaves + 1] = {};
    /// Points with max(|x|, |y|, |z|)·top_freq + 512 ≥ 2^38 (or not finite) are beyond the
    /// kernel's 2^24 fixed point in int64; they take `exact(ctx, x, y, z)` instead.
    double top_freq = 1.0;
    uint8_t perm[256] = {};  ///< the permutation (NoisePerm::p[0…255])
    double (*exact)(const void* ctx, double x, double y, double z) = nullptr;
    const void* ctx = nullptr;
};

/// Whether this CPU (and OS) runs the AVX-512 VBMI kernel.
bool cpu_supported();

/// out[i] = the kernel's sum at (x[i], y[i], z[i]) for i < n; z may be null (z = 0).
/// Requires cpu_supported().
void run(const Kernel& k, const double* x, const double* y, const double* z, size_t n, double* out);

}  // namespace procbake::fastnoise
