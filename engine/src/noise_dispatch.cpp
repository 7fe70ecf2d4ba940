// The public functions of noise_batch.h: which kernel runs (the exact vector kernels of
// noise_batch.cpp, the float32 kernel of noise_fast.cpp, or the scalar reference), the
// per-seed table cache, and the instruction-set controls.
#include <hwy/targets.h>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstring>
#include <memory>
#include <mutex>
#include <utility>
#include <vector>

#include "engine/lut.h"
#include "engine/noise_batch.h"
#include "fractal_impl.h"
#include "noise_dispatch.h"
#include "noise_fast.h"
#include "worley_batch.h"

namespace procbake {

namespace batch {
namespace {

std::shared_ptr<const Tables> build_tables(const NoisePerm& perm)
{
    auto t = std::make_shared<Tables>();
    const uint16_t* p = perm.p;
    for (int i = 0; i < 512; ++i) {
        t->p[i] = p[i];
        t->qq[i] = p[p[i]];
    }
    t->storage.resize((size_t(2) << 20) / sizeof(uint32_t));  // unset: every entry used is written below
    uint32_t* ab = t->storage.data();  // where ab(), h3() and h2() read them
    uint32_t* h3 = ab + Tables::kEntries;
    uint32_t* h2 = h3 + Tables::kEntries;
    for (uint32_t X = 0; X < 256; ++X)
        for (uint32_t Y = 0; Y < 256; ++Y) {
            uint32_t A = (p[X] + Y) & 255, B = (p[X + 1] + Y) & 255;
            ab[X * 256 + Y] = A | B << 8;
            h2[X * 256 + Y] = p[p[A]] | p[p[B]] << 8 | p[p[A + 1]] << 16 | static_cast<uint32_t>(p[p[B + 1]]) << 24;
        }
    for (uint32_t A = 0; A < 256; ++A)
        for (uint32_t Z = 0; Z < 256; ++Z) {
            uint32_t AA = p[A] + Z, AB = p[A + 1] + Z;
            h3[A * 256 + Z] = p[AA] | p[AA + 1] << 8 | p[AB] << 16 | static_cast<uint32_t>(p[AB + 1]) << 24;
        }
    return t;
}

using PermTables = std::vector<std::pair<NoisePerm, std::shared_ptr<const Tables>>>;

// The position of perm's tables in `list`, or list.size().
size_t find_perm(const PermTables& list, const NoisePerm& perm)
{
    size_t i = 0;
    while (i < list.size() && std::memcmp(list[i].first.p, perm.p, sizeof perm.p) != 0)
        ++i;
    return i;
}

// Built outside the lock (~0.5 ms of work and one 2 MiB page each), so a thread that
// misses holds up no other thread asking for other tables. Threads that miss the same
// permutation at once each build it and all but the first copy are dropped: a LUT bake's
// tiles share one permutation, so its first fan-out builds it twice on two threads
// (measured: 1 build on one thread, 2 on two).
std::shared_ptr<const Tables> shared_tables_for(const NoisePerm& perm)
{
    static std::mutex mutex;
    static PermTables cache;
    auto find = [&]() -> std::shared_ptr<const Tables> {
        const size_t i = find_perm(cache, perm);
        return i < cache.size() ? cache[i].second : nullptr;
    };
    {
        std::lock_guard<std::mutex> lock(mutex);
        if (auto t = find())
            return t;
    }
    auto built = build_tables(perm);
    std::lock_guard<std::mutex> lock(mutex);
    if (auto t = find())  // another thread built it meanwhile: the same tables
        return t;
    if (cache.size() >= 8)
        cache.erase(cache.begin());
    cache.emplace_back(perm, std::move(built));
    return cache.back().second;
}

}  // namespace

const Tables& tables_for(const NoisePerm& perm)
{
    // Most recent first; a hit moves to the front.
    thread_local PermTables mine;
    if (const size_t i = find_perm(mine, perm); i < mine.size()) {
        const auto at = mine.begin() + static_cast<std::ptrdiff_t>(i);
        std::rotate(mine.begin(), at, at + 1);
        return *mine.front().second;
    }
    if (mine.size() >= static_cast<size_t>(kThreadTables))
        mine.pop_back();
    mine.insert(mine.begin(), {perm, shared_tables_for(perm)});
    return *mine.front().second;
}

}  // namespace batch


namespace {

std::atomic<bool> g_simd{true};

// pattern_batch's second fBm values (sand, grass), per thread and kept.
thread_local std::vector<double> t_aux;

inline double unit(double v)
{
    return std::clamp(v, 0.0, 1.0);
}

// NoisePrecision::fast applies now: the CPU has the kernel, SIMD is on and dispatch is
// not restricted below AVX-512 (set_simd_target).
// The dispatch half is cached: hwy::SupportedTargets() runs CPUID, which costs
// microseconds under a hypervisor; set_simd_target resets the cache.
std::atomic<int> g_fast_dispatch{-1};  // -1 unknown, 0 no, 1 yes

bool fast_usable()
{
    if (!g_simd || !fastnoise::cpu_supported())
        return false;
    int state = g_fast_dispatch.load(std::memory_order_relaxed);
    if (state < 0) {
        const int64_t supported = hwy::SupportedTargets() & HWY_TARGETS;
        const int64_t best = supported & ~(supported - 1);  // lowest bit = best target
        state = best != 0 && best <= HWY_AVX3 ? 1 : 0;
        g_fast_dispatch.store(state, std::memory_order_relaxed);
    }
    return state == 1;
}

void fast_perm(const NoisePerm& perm, fastnoise::Kernel* k)
{
    for (int i = 0; i < 256; ++i)
        k->perm[i] = static_cast<uint8_t>(perm.p[i]);
}

struct FractalCtx {
    FunctionKind kind;
    const Octaves* t;
    int dims;
};

double exact_fractal(const void* c, double x, double y, double z)
{
    const auto* f = static_cast<const FractalCtx*>(c);
    return eval_fractal(f->kind, *f->t, x, y, z, f->dims);
}
double exact_perlin3(const void* c, double x, double y, double z)
{
    return perlin3(*static_cast<const NoisePerm*>(c), x, y, z);
}
double exact_perlin2(const void* c, double x, double y, double)
{
    return perlin2(*static_cast<const NoisePerm*>(c), x, y);
}

// The fast kernel for `kind` over table t: plain noise (weight fade_0, no offset), fBm and
// turbulence (weights w_i / norm). false: no fast kernel for this case.
bool fast_kernel(FunctionKind kind, const Octaves& t, int dims, fastnoise::Kernel* k)
{
    if (t.basis != Basis::perlin || (dims != 2 && dims != 3))
        return false;
    k->dims = dims;
    k->count = 0;
    k->periodic = is_periodic(t);
    switch (kind) {
        case FunctionKind::perlin:
            if (t.count > 0) {
                k->count = 1;
                for (int c = 0; c < 3; ++c) {
                    k->freq[0][c] = t.freq[0][c];
                    k->period[0][c] = t.period[0][c];
                }
                k->weight[0] = static_cast<float>(t.fade[0]);
            }
            break;
        case FunctionKind::fbm:
        case FunctionKind::turbulence:
            k->absolute = kind == FunctionKind::turbulence;
            if (t.count > 0 && t.norm > 0) {
                k->count = t.count;
                for (int i = 0; i < t.count; ++i) {
                    for (int c = 0; c < 3; ++c) {
                        k->freq[i][c] = t.freq[i][c];
                        k->offset[i][c] = t.offset[i][c];
                        k->period[i][c] = t.period[i][c];
                    }
                    k->weight[i] = static_cast<float>(t.weight[i] / t.norm);
                }
            }
            break;
        default:
            return false;
    }
    k->top_freq = 1.0;
    for (int i = 0; i < k->count; ++i)
        for (int c = 0; c < 3; ++c)
            k->top_freq = std::max(k->top_freq, std::fabs(k->freq[i][c]));
    fast_perm(t.perm, k);
    return true;
}
inline double signed_to_unit(double v)
{
    return unit(0.5 + v);
}

}  // namespace

// Plain noise (one octave, frequency 1, weight 1) on the fast kernel.
static void fast_plain(const NoisePerm& perm, int dims, const double* x, const double* y, const double* z, size_t n,
                       double* out)
{
    fastnoise::Kernel k;
    k.dims = dims;
    k.count = 1;
    k.freq[0][0] = k.freq[0][1] = k.freq[0][2] = 1.0;
    k.weight[0] = 1.0f;
    fast_perm(perm, &k);
    k.exact = dims == 3 ? exact_perlin3 : exact_perlin2;
    k.ctx = &perm;
    fastnoise::run(k, x, y, z, n, out);
}

void perlin3_batch(const NoisePerm& perm, const double* x, const double* y, const double* z, size_t n, double* out,
                   NoisePrecision precision)
{
    if (precision == NoisePrecision::fast && fast_usable())
        return fast_plain(perm, 3, x, y, z, n, out);
    if (!g_simd) {
        for (size_t i = 0; i < n; ++i)
            out[i] = perlin3(perm, x[i], y[i], z[i]);
        return;
    }
    batch::perlin3_simd(batch::tables_for(perm), x, y, z, n, out);
}

void perlin2_batch(const NoisePerm& perm, const double* x, const double* y, size_t n, double* out,
                   NoisePrecision precision)
{
    if (precision == NoisePrecision::fast && fast_usable())
        return fast_plain(perm, 2, x, y, nullptr, n, out);
    if (!g_simd) {
        for (size_t i = 0; i < n; ++i)
            out[i] = perlin2(perm, x[i], y[i]);
        return;
    }
    batch::perlin2_simd(batch::tables_for(perm), x, y, n, out);
}

void fractal_batch(FunctionKind kind, const Octaves& t, const double* x, const double* y, const double* z, size_t n,
                   int dims, double* out, NoisePrecision precision)
{
    if (precision == NoisePrecision::fast && fast_usable()) {
        fastnoise::Kernel k;
        if (fast_kernel(kind, t, dims, &k)) {
            const FractalCtx ctx{kind, &t, dims};
            k.exact = exact_fractal;
            k.ctx = &ctx;
            fastnoise::run(k, x, y, dims == 3 ? z : nullptr, n, out);
            return;
        }
    }
    if (g_simd && worley_batch_kind(kind, t))
        return worley_fractal_batch(kind, t, x, y, z, n, dims, out);
    if (!g_simd || t.basis != Basis::perlin || !is_octave_sum(kind)) {
        for (size_t i = 0; i < n; ++i)
            out[i] = eval_fractal(kind, t, x[i], y[i], z ? z[i] : 0.0, dims);
        return;
    }
    const batch::Tables& tb = batch::tables_for(t.perm);
    double top = 1.0;
    for (int i = 0; i < t.count; ++i)
        for (int c = 0; c < 3; ++c)
            top = std::max(top, t.freq[i][c]);
    batch::FractalArgs a{kind, &t, &tb, x, y, dims == 3 ? z : nullptr, n, top, dims, out};
    batch::fractal_simd(a);
}

void release_batch_scratch(size_t keep_samples)
{
    if (t_aux.capacity() > keep_samples)
        std::vector<double>().swap(t_aux);
    release_worley_scratch(keep_samples);
}

void pattern_batch(const Pattern& p, const double* x, const double* y, const double* z, size_t n, int dims, double* out,
                   NoisePrecision precision)
{
    const Octaves& t = p.main;
    // The post-processing below repeats pattern_value's expressions exactly.
    switch (p.kind) {
        case FunctionKind::fbm:
        case FunctionKind::water:
            fractal_batch(FunctionKind::fbm, t, x, y, z, n, dims, out, precision);
            for (size_t i = 0; i < n; ++i)
                out[i] = signed_to_unit(out[i]);
            return;
        case FunctionKind::snow:
            fractal_batch(FunctionKind::fbm, t, x, y, z, n, dims, out, precision);
            for (size_t i = 0; i < n; ++i)
                out[i] = 0.4 + 0.6 * signed_to_unit(out[i]);
            return;
        case FunctionKind::turbulence:
            fractal_batch(FunctionKind::turbulence, t, x, y, z, n, dims, out, precision);
            for (size_t i = 0; i < n; ++i)
                out[i] = unit(out[i]);
            return;
        case FunctionKind::multifractal:
        case FunctionKind::hetero_terrain:
        case FunctionKind::hybrid_multifractal:
        case FunctionKind::ridged_multifractal: {
            fractal_batch(p.kind, t, x, y, z, n, dims, out, precision);
            const double span = p.range[1] - p.range[0];
            for (size_t i = 0; i < n; ++i)
                out[i] = span > 0 ? unit((out[i] - p.range[0]) / span) : 0.0;
            return;
        }
        case FunctionKind::rock: {
            fractal_batch(FunctionKind::ridged_multifractal, t, x, y, z, n, dims, out, precision);
            const double hi = fractal_range(FunctionKind::ridged_multifractal, t)[1];
            for (size_t i = 0; i < n; ++i)
                out[i] = hi > 0 ? unit(out[i] / hi) : 0.0;
            return;
        }
        case FunctionKind::worley_f1:
        case FunctionKind::worley_f2_f1:
        case FunctionKind::worley_f2:
            fractal_batch(p.kind, t, x, y, z, n, dims, out, precision);
            for (size_t i = 0; i < n; ++i)
                out[i] = p.kind == FunctionKind::worley_f2 ? unit(out[i] / 1.5) : unit(out[i]);
            return;
        case FunctionKind::sand:
        case FunctionKind::grass: {
            // Per thread and kept: a fresh vector per row is an allocation per call (at
            // 8192² rows, above malloc's mmap threshold: page faults every row).
            std::vector<double>& aux = t_aux;
            aux.resize(n);
            fractal_batch(FunctionKind::fbm, t, x, y, z, n, dims, out, precision);
            fractal_batch(FunctionKind::fbm, p.aux, x, y, z, n, dims, aux.data(), precision);
            for (size_t i = 0; i < n; ++i)
                out[i] = p.kind == FunctionKind::sand
                             ? 0.75 * signed_to_unit(out[i]) + 0.25 * signed_to_unit(aux[i])
                             : 0.55 * signed_to_unit(out[i]) + 0.45 * unit(1.0 - 0.5 * (1.0 - aux[i]));
            return;
        }
        default:
            for (size_t i = 0; i < n; ++i)
                out[i] = pattern_value(p, x[i], y[i], z ? z[i] : 0.0, dims);
            return;
    }
}

std::vector<std::string> simd_targets()
{
    std::vector<std::string> names;
    for (int64_t t : hwy::SupportedAndGeneratedTargets())
        names.push_back(hwy::TargetName(t));
    return names;
}

std::string simd_target()
{
    if (!g_simd)
        return "off";
    int64_t best = hwy::SupportedTargets() & HWY_TARGETS;
    return hwy::TargetName(best & ~(best - 1));
}

bool set_simd_target(const std::string& name)
{
    g_fast_dispatch.store(-1);
    if (name == "best") {
        hwy::SetSupportedTargetsForTest(0);
        return true;
    }
    hwy::SetSupportedTargetsForTest(0);
    for (int64_t t : hwy::SupportedAndGeneratedTargets())
        if (name == hwy::TargetName(t)) {
            hwy::SetSupportedTargetsForTest(t);
            return true;
        }
    return false;
}

std::string fast_coverage(const FunctionSpec& f)
{
    if (f.params.basis != Basis::perlin)
        return "exact (no fast kernel for the Worley basis)";
    switch (f.kind) {
        case FunctionKind::fbm:
        case FunctionKind::water:
        case FunctionKind::snow:
        case FunctionKind::turbulence:
        case FunctionKind::sand:
            return "fast";
        case FunctionKind::grass:
            return "partly fast (its fBm; the Worley clumps exact)";
        default:
            return std::string("exact (no fast kernel for ") + to_string(f.kind) + ")";
    }
}

std::string fast_noise_target()
{
    return fast_usable() ? "AVX512-VBMI float32x16" : "none (exact fallback)";
}

void sample_lut_batch(const LutTile& t, const double* x, const double* y, size_t n, double* out)
{
    if (!g_simd || n == 0 || t.size_x < 1 || t.size_y < 1) {
        for (size_t i = 0; i < n; ++i)
            out[i] = sample_lut(t, x[i], y[i]);
        return;
    }
    batch::sample_lut_simd(t, x, y, n, out);
}

void set_simd_enabled(bool on)
{
    g_simd = on;
}
bool simd_enabled()
{
    return g_simd;
}

}  // namespace procbake