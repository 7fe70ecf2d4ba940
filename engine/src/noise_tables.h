#pragma once
// Internal to the batch noise (noise_batch.cpp, noise_simd-inl.h, noise_dispatch.cpp): the
// per-seed permutation tables the exact vector kernels gather from, and the arguments of
// one fractal batch. See noise_batch.cpp for the table layout.
#include <cstddef>
#include <cstdint>
#include <memory>
#include <vector>

#include "engine/buffer.h"
#include "engine/fractal.h"
#include "engine/noise.h"

namespace procbake::batch {

// Permutation tables shared by every target (see the top of the file).
struct Tables {
    alignas(64) int64_t p[512];  // p[i] (periodic kernels)
    alignas(64) int64_t qq[512];  // p[p[i]] (periodic 2-D kernel)
    // ab, h3 and h2, 65536 entries each, in one buffer of exactly 2 MiB: a huge page
    // (engine/buffer.h), so building them takes one page fault. As three vectors they took
    // 192 faults of 4 KiB, 2.3-3.2 ms a build on this kind of VM (measured), paid before the
    // first batch of every fresh process; the buffer's last 1.25 MiB are not used.
    static constexpr size_t kEntries = 65536;  // per table
    std::vector<uint32_t, BufferAllocator<uint32_t>> storage;
    const uint32_t* ab() const { return storage.data(); }
    const uint32_t* h3() const { return storage.data() + kEntries; }
    const uint32_t* h2() const { return storage.data() + 2 * kEntries; }
};

/// The tables of `perm` (2 MiB), built on first use and cached (a bake uses one or
/// two seeds; at most 8 are kept process-wide). Thread-safe. Each thread also keeps the
/// tables of the last kThreadTables permutations it asked for (so up to 4 × 2 MiB per
/// thread, for as long as it lives: fan_out's pooled threads live as long as the
/// process), looked up without a lock or a reference count (per-pixel callers, e.g. the
/// accuracy estimate, call this per sample, and the process-wide lock and count had two
/// threads take turns). The reference stays valid until this thread has asked for
/// kThreadTables other permutations; a caller holds it for one batch only.
inline constexpr int kThreadTables = 4;
const Tables& tables_for(const NoisePerm& perm);

struct FractalArgs {
    FunctionKind kind;
    const Octaves* t;
    const Tables* tables;
    const double* x;
    const double* y;
    const double* z;  // may be null
    size_t n;
    double top_freq;  // max(1, highest octave frequency)
    int dims;
    double* out;
};

}  // namespace procbake::batch
