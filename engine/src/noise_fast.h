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
/// w_i / norm). The scaled point P·freq_i + offset_i (per axis) is computed in double
/// exactly as the exact path computes it; only the noise itself and the sum are float32.
/// With `periodic`, octave i's lattice repeats every period[i][a] cells on axis a (0:
/// aperiodic on that axis), as perlin3_periodic / perlin2_periodic: the cell pair
/// (⌊p⌋ mod P, (⌊p⌋ mod P + 1) mod P) is exact (int64 floor, double remainder).
struct Kernel {
    int dims = 3;  ///< 2: (x, y); 3: (x, y, z)
    bool absolute = false;  ///< turbulence: Σ weight_i · |n_i|
    int count = 0;  ///< octaves, ≤ kMaxOctaves + 1
    double freq[kMaxOctaves + 1][3] = {};  ///< per axis (x, y, z)
    bool periodic = false;
    int64_t period[kMaxOctaves + 1][3] = {};  ///< cells per period, ≥ 0 (used with `periodic`)
    double offset[kMaxOctaves + 1][3] = {};
    float weight[kMaxOctaves + 1] = {};
    /// Points with max(|x|, |y|, |z|)·top_freq + 512 ≥ 2^38 (or not finite) are beyond the
    /// kernel's 2^24 fixed point in int64; they take `exact(ctx, x, y, z)` instead.
    double top_freq = 1.0;  ///< max(1, every |freq[i][a]|)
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
