#pragma once
/// Batch evaluation of improved noise, the fractal sums and the patterns over N points,
/// vectorised across points in double lanes (Google Highway, runtime dispatch between
/// AVX-512, AVX2, SSE4 and a portable scalar emulation).
///
/// Rules shared by every function here:
///  - Same operations as the scalar reference (noise.h, fractal.h, material.h), in the
///    same order, separate multiplies and adds (no FMA): every target gives the scalar
///    result bit for bit (tests/engine/noise_batch_test.cpp checks each target over 10⁶
///    points, lattice-aligned and huge coordinates included). SPEC §7 allows 1e-6
///    relative between instruction sets; these paths use none of that allowance.
///  - Arrays hold n points (x[i], y[i], z[i]); z may be null (z = 0). `out` receives n
///    values and may not alias the inputs. Thread-safe; nothing is allocated per point.
///  - Cases without a vector kernel (coordinates ≥ 2^51 in periodic noise) run the scalar
///    reference for those points, so every input is accepted. Worley noise (the worley_*
///    kinds and the Worley basis) runs the reference search per point with the feature
///    points of the cells the batch has met kept (worley2_batch below): the same bits.
///  - Precision: NoisePrecision::exact (the default) is everything above. ::fast is an
///    opt-in float32 path (see NoisePrecision); where it does not apply the exact path runs.
#include <cstddef>
#include <string>
#include <vector>

#include "engine/fractal.h"
#include "engine/material.h"
#include "engine/noise.h"

namespace procbake {

/// Which arithmetic the batch functions use.
///  - exact (default): the reference, bit for bit (the rules above).
///  - fast: Perlin noise in float32, 16 lanes of AVX-512 (F/BW/DQ/VL/VBMI, chosen at run
///    time; see fast_noise_target()). The octave's point P·freq + offset is the exact
///    path's double; its lattice cell and fraction come from it in int64 fixed point
///    (cell exact, fraction to 2^−25); fade, gradients, lerps and the octave sum are
///    float32 with FMA. Accuracy: |fast − exact|
///    ≤ 1e-6 · A, A = Σ|weight_i|/norm (the sum of the octave amplitudes, 1 without band
///    limit; 1 for plain noise), measured max ≈ 1.6e-7 over 10⁶ scattered points and 10⁶
///    points on rows (tests/engine/noise_fast_test.cpp, noise_fast_row_test.cpp)
///    — within SPEC §7's 1e-6 between instruction sets. Same range as the exact
///    function. Deterministic per point (the same bits on every run, thread, tile split
///    and batch size: rows of equal y and z share per-cell coefficients, computed by the
///    same operations as a lone point's), but not equal to exact. Applies to plain Perlin noise, fBm and
///    turbulence with the Perlin basis, dims 2 or 3, aperiodic or periodic (per-axis
///    periods as the exact periodic noise: the lattice cell pair is exact, so
///    f(x + P) = f(x) wherever x·freq + offset shifts by exactly the period in cells);
///    points where |P|·freq_max + 512 ≥ 2^38 (≈ 2.7e11, or not finite) take the exact
///    path per point. fast_coverage() says which functions of a job that covers.
///    Everything else (Worley basis, multifractals, a CPU without
///    AVX-512 VBMI, set_simd_enabled(false), a set_simd_target other than best/AVX3*)
///    runs the exact path.
// NoisePrecision { exact, fast } is declared in engine/job.h (a job chooses it).

/// perlin3(perm, x[i], y[i], z[i]) for i < n.
void perlin3_batch(const NoisePerm& perm, const double* x, const double* y, const double* z, size_t n, double* out,
                   NoisePrecision precision = NoisePrecision::exact);
/// perlin2(perm, x[i], y[i]) for i < n.
void perlin2_batch(const NoisePerm& perm, const double* x, const double* y, size_t n, double* out,
                   NoisePrecision precision = NoisePrecision::exact);

/// worley2(seed, x[i], y[i], px, py) for i < n, F1 and F2, bit for bit: the reference's
/// search per point, its cells' feature points computed once per batch and reused while
/// later points' neighbourhoods contain them (no hash per visited cell on a hit). Any
/// input, NaN, Inf and huge coordinates included. Allocates one small cache per call.
void worley2_batch(uint64_t seed, const double* x, const double* y, size_t n, int64_t px, int64_t py, Worley* out);
/// worley3(seed, x[i], y[i], z[i], px, py, pz) for i < n, as worley2_batch.
void worley3_batch(uint64_t seed, const double* x, const double* y, const double* z, size_t n, int64_t px, int64_t py,
                   int64_t pz, Worley* out);
/// worley2_f1 / worley3_f1 for i < n, as worley2_batch.
void worley2_f1_batch(uint64_t seed, const double* x, const double* y, size_t n, int64_t px, int64_t py, double* out);
void worley3_f1_batch(uint64_t seed, const double* x, const double* y, const double* z, size_t n, int64_t px,
                      int64_t py, int64_t pz, double* out);

/// eval_fractal(kind, t, x[i], y[i], z[i], dims) for i < n, any FunctionKind that
/// eval_fractal accepts.
void fractal_batch(FunctionKind kind, const Octaves& t, const double* x, const double* y, const double* z, size_t n,
                   int dims, double* out, NoisePrecision precision = NoisePrecision::exact);
/// fbm(t, …) for i < n.
inline void fbm_batch(const Octaves& t, const double* x, const double* y, const double* z, size_t n, int dims,
                      double* out, NoisePrecision precision = NoisePrecision::exact)
{
    fractal_batch(FunctionKind::fbm, t, x, y, z, n, dims, out, precision);
}

/// pattern_value(p, x[i], y[i], z[i], dims) for i < n. Range [0, 1]. `precision` is
/// passed to the fractal sums it evaluates (kinds without a fast kernel use exact).
void pattern_batch(const Pattern& p, const double* x, const double* y, const double* z, size_t n, int dims, double* out,
                   NoisePrecision precision = NoisePrecision::exact);

/// pattern_batch and fractal_batch keep per-thread scratch (a second fBm's values, the
/// Worley points), grown to the largest batch the thread has evaluated. This frees the
/// calling thread's scratch that has grown past `keep_samples` points (bake() calls it on
/// its pooled threads, which live as long as the process).
void release_batch_scratch(size_t keep_samples);

/// What NoisePrecision::fast evaluates of pattern_batch for f, where fast_noise_target()
/// has a kernel: "fast" (every noise sum on the float32 kernel), "partly fast (…)" or
/// "exact (no fast kernel for …)". Periodic and aperiodic tables alike.
std::string fast_coverage(const FunctionSpec& f);

/// The kernel NoisePrecision::fast runs now: "AVX512-VBMI float32x16", or
/// "none (exact fallback)" (CPU without it, SIMD off or restricted below AVX3).
std::string fast_noise_target();

/// Instruction sets the batch functions can dispatch to on this CPU, best first
/// (Highway's names: "AVX3_ZEN4", "AVX3_DL", "AVX3", "AVX2", "SSE4", "EMU128", …).
std::vector<std::string> simd_targets();
/// The instruction set the next batch call uses, or "off" (see set_simd_enabled).
std::string simd_target();
/// Restricts dispatch to one of simd_targets() ("best" lifts the restriction).
/// Returns false (and changes nothing) for an unknown or unsupported name. Process-wide;
/// call it before starting threads (tests and benchmarks).
bool set_simd_target(const std::string& name);
/// false: every batch function loops over the scalar reference instead (bench
/// `--simd off`). Default true. Process-wide, like set_simd_target.
void set_simd_enabled(bool on);
bool simd_enabled();

}  // namespace procbake
