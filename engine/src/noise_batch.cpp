// Vector kernels of noise_batch.h. Compiled once per instruction set by Highway's
// foreach_target; the public functions below dispatch at run time.
//
// Each kernel reproduces the scalar reference operation for operation (see noise_impl.h):
//  - floor by the rounding instruction (std::floor bit for bit, −0 included);
//  - the lattice index floor(x) mod 256 computed exactly in double, f − 256·⌊f/256⌋
//    (every step exact for any finite f), which equals the reference's int cast & 255;
//  - Perlin's gradient selection with masks on the hash bits, as in his reference:
//    u = h<8 ? x : y, v = h<4 ? y : (h==12||h==14 ? x : z), signs from bits 0 and 1;
//  - fade, lerp and the fractal sums with separate multiplies and adds in source order.
// Gathers dominate a naive port (one 8-lane gather costs ~4 ns on this machine kind, and
// the reference does 14 look-ups per 3-D sample), so the permutation is re-tabulated per
// seed into 2-D tables that fold several look-ups into one 32-bit gather:
//   ab[X·256 + Y]  = (A & 255) | (B & 255) << 8        A = p[X] + Y, B = p[X+1] + Y
//   h3[A·256 + Z]  = p[p[A]+Z] | p[p[A]+Z+1] << 8 | p[p[A+1]+Z] << 16 | p[p[A+1]+Z+1] << 24
//   h2[X·256 + Y]  = the four corner hashes of the 2-D cell (z = 0)
// so a 3-D sample takes 3 gathers and a 2-D sample 1 (p[i + 256] = p[i] makes every index
// exact mod 256). Tables are 768 KiB per seed, built once and cached.
#undef HWY_TARGET_INCLUDE
#define HWY_TARGET_INCLUDE "noise_batch.cpp"
#define HWY_COMPILE_ALL_ATTAINABLE  // the scalar emulation too, so tests can compare every target
#include <hwy/foreach_target.h>  // IWYU pragma: keep
#include <hwy/highway.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <memory>
#include <mutex>
#include <utility>
#include <vector>

#include "engine/lut.h"
#include "engine/noise_batch.h"
#include "noise_fast.h"
#include "noise_impl.h"

#ifndef PROCBAKE_NOISE_BATCH_ONCE
#define PROCBAKE_NOISE_BATCH_ONCE
namespace procbake::batch {

// Permutation tables shared by every target (see the top of the file).
struct Tables {
    alignas(64) int64_t p[512];  // p[i] (periodic kernels)
    alignas(64) int64_t qq[512];  // p[p[i]] (periodic 2-D kernel)
    std::vector<uint32_t> ab, h3, h2;  // 65536 entries each
};

inline std::shared_ptr<const Tables> build_tables(const NoisePerm& perm)
{
    auto t = std::make_shared<Tables>();
    const uint16_t* p = perm.p;
    for (int i = 0; i < 512; ++i) {
        t->p[i] = p[i];
        t->qq[i] = p[p[i]];
    }
    t->ab.resize(65536);
    t->h3.resize(65536);
    t->h2.resize(65536);
    for (uint32_t X = 0; X < 256; ++X)
        for (uint32_t Y = 0; Y < 256; ++Y) {
            uint32_t A = (p[X] + Y) & 255, B = (p[X + 1] + Y) & 255;
            t->ab[X * 256 + Y] = A | B << 8;
            t->h2[X * 256 + Y] = p[p[A]] | p[p[B]] << 8 | p[p[A + 1]] << 16 | static_cast<uint32_t>(p[p[B + 1]]) << 24;
        }
    for (uint32_t A = 0; A < 256; ++A)
        for (uint32_t Z = 0; Z < 256; ++Z) {
            uint32_t AA = p[A] + Z, AB = p[A + 1] + Z;
            t->h3[A * 256 + Z] = p[AA] | p[AA + 1] << 8 | p[AB] << 16 | static_cast<uint32_t>(p[AB + 1]) << 24;
        }
    return t;
}

// One table set per permutation, cached (a bake uses one or two seeds).
inline std::shared_ptr<const Tables> tables_for(const NoisePerm& perm)
{
    static std::mutex mutex;
    static std::vector<std::pair<NoisePerm, std::shared_ptr<const Tables>>> cache;
    std::lock_guard<std::mutex> lock(mutex);
    for (const auto& e : cache)
        if (std::memcmp(e.first.p, perm.p, sizeof perm.p) == 0)
            return e.second;
    if (cache.size() >= 8)
        cache.erase(cache.begin());
    cache.emplace_back(perm, build_tables(perm));
    return cache.back().second;
}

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
#endif

HWY_BEFORE_NAMESPACE();
namespace procbake::HWY_NAMESPACE {
namespace hn = hwy::HWY_NAMESPACE;

using DF = hn::ScalableTag<double>;
using DI = hn::RebindToSigned<DF>;
using DU = hn::RebindToUnsigned<DF>;
using VF = hn::Vec<DF>;
using VI = hn::Vec<DI>;

// std::floor bit for bit. Targets with a rounding instruction (SSE4 and later) use it;
// Highway's emulation elsewhere differs for some inputs, so those targets round with
// the 2^52 trick instead (exact below 2^52; beyond, every double is integral).
HWY_INLINE VF floor_exact(VF x)
{
#if HWY_TARGET == HWY_SSSE3 || HWY_TARGET == HWY_SCALAR || HWY_TARGET == HWY_EMU128
    const DF df;
    const VF big = hn::Set(df, 4503599627370496.0);
    const VF ax = hn::Abs(x);
    const VF c = hn::CopySign(big, x);
    VF r = hn::Sub(hn::Add(x, c), c);  // x rounded to nearest
    r = hn::IfThenElse(hn::Gt(r, x), hn::Sub(r, hn::Set(df, 1.0)), r);
    r = hn::CopySign(r, hn::IfThenElse(hn::Eq(r, hn::Zero(df)), x, r));  // floor(−0) = −0, floor(0.3) = +0
    return hn::IfThenElse(hn::Lt(ax, big), r, x);
#else
    return hn::Floor(x);
#endif
}

// floor(x) mod 256 as an index in [0, 255], and the fraction x − floor(x). kSmall: the
// caller guarantees |x| < 2^51, where f + 1.5·2^52 is exact and its low mantissa bits are
// f + 2^51, i.e. f mod 256 in the low byte (2^51 is a multiple of 256).
template <bool kSmall>
HWY_INLINE void split(VF x, VI* cell, VF* frac)
{
    const DF df;
    const DI di;
    const VF f = floor_exact(x);
    *frac = hn::Sub(x, f);
    if (kSmall) {
        *cell = hn::And(hn::BitCast(di, hn::Add(f, hn::Set(df, 6755399441055744.0))), hn::Set(di, 255));
        return;
    }
    const VF m = hn::Sub(f, hn::Mul(hn::Set(df, 256.0), floor_exact(hn::Mul(f, hn::Set(df, 1.0 / 256.0)))));
    // m is an integer in [0, 256): adding 2^52 puts it in the low mantissa bits. The mask
    // keeps every gather in bounds even for non-finite input.
    *cell = hn::And(hn::BitCast(di, hn::Add(m, hn::Set(df, 4503599627370496.0))), hn::Set(di, 255));
}

HWY_INLINE VF fade(VF t)
{
    const DF df;
    const VF a = hn::Mul(hn::Mul(t, t), t);
    const VF b = hn::Add(hn::Mul(t, hn::Sub(hn::Mul(t, hn::Set(df, 6.0)), hn::Set(df, 15.0))), hn::Set(df, 10.0));
    return hn::Mul(a, b);
}

HWY_INLINE VF lerp(VF t, VF a, VF b)
{
    return hn::Add(a, hn::Mul(t, hn::Sub(b, a)));
}


// Perlin's gradient selection on bits 8K…8K+3 of h (the K-th packed hash byte).
template <int K>
HWY_INLINE VF grad(VI h, VF x, VF y, VF z)
{
    const DF df;
    const DI di;
    constexpr int s = 8 * K;
    const VF u = hn::IfThenElse(hn::RebindMask(df, hn::TestBit(h, hn::Set(di, int64_t{8} << s))), y, x);
    const auto lt4 = hn::RebindMask(df, hn::Eq(hn::And(h, hn::Set(di, int64_t{12} << s)), hn::Zero(di)));
    const auto is12or14 =
        hn::RebindMask(df, hn::Eq(hn::And(h, hn::Set(di, int64_t{13} << s)), hn::Set(di, int64_t{12} << s)));
    const VF v = hn::IfThenElse(lt4, y, hn::IfThenElse(is12or14, x, z));
    const VI sign = hn::Set(di, INT64_MIN);
    const VF su = hn::BitCast(df, K == 0 ? hn::ShiftLeft<63>(h) : hn::And(hn::ShiftLeft<63 - s>(h), sign));
    const VF sv = hn::BitCast(df, hn::And(hn::ShiftLeft<62 - s>(h), sign));
    return hn::Add(hn::Xor(u, su), hn::Xor(v, sv));
}

#if HWY_ARCH_X86 && HWY_TARGET <= HWY_AVX3
// AVX-512: the scalar path's table form g·(x, y, z) (noise_impl.h, bit-identical to the
// selection above), each component looked up from 16 lanes by one vpermt2pd on the
// byte's low 4 bits. Fewer instructions than the masks.
struct GradRegs {
    __m512d g[3][2];
};

struct alignas(64) GradLanes {
    double g[3][16];
};

constexpr GradLanes make_grad_lanes()
{
    GradLanes l{};
    for (int c = 0; c < 3; ++c)
        for (int h = 0; h < 16; ++h)
            l.g[c][h] = detail::kGrad.g[h][c];
    return l;
}

alignas(64) inline constexpr GradLanes kGradLanes = make_grad_lanes();

HWY_INLINE GradRegs grad_regs()
{
    GradRegs r;
    for (int c = 0; c < 3; ++c)
        for (int half = 0; half < 2; ++half)
            r.g[c][half] = _mm512_load_pd(kGradLanes.g[c] + 8 * half);
    return r;
}

template <int K>
HWY_INLINE VF grad_t(const GradRegs& G, VI h, VF x, VF y, VF z)
{
    const __m512i i = K == 0 ? h.raw : _mm512_srli_epi64(h.raw, 8 * K);
    const __m512d g0 = _mm512_permutex2var_pd(G.g[0][0], i, G.g[0][1]);
    const __m512d g1 = _mm512_permutex2var_pd(G.g[1][0], i, G.g[1][1]);
    const __m512d g2 = _mm512_permutex2var_pd(G.g[2][0], i, G.g[2][1]);
    return VF{
        _mm512_add_pd(_mm512_add_pd(_mm512_mul_pd(g0, x.raw), _mm512_mul_pd(g1, y.raw)), _mm512_mul_pd(g2, z.raw))};
}
#undef PROCBAKE_GRAD
#undef PROCBAKE_GRAD_SETUP
#define PROCBAKE_GRAD(K, h, x, y, z) grad_t<K>(G, h, x, y, z)
#define PROCBAKE_GRAD_SETUP const GradRegs G = grad_regs()
#else
#undef PROCBAKE_GRAD
#undef PROCBAKE_GRAD_SETUP
#define PROCBAKE_GRAD(K, h, x, y, z) grad<K>(h, x, y, z)
#define PROCBAKE_GRAD_SETUP
#endif

using DU32 = hn::Rebind<uint32_t, DF>;
using VU32 = hn::Vec<DU32>;

HWY_INLINE VU32 narrow(VI v)
{
    return hn::TruncateTo(DU32(), hn::BitCast(DU(), v));
}
HWY_INLINE VI widen(VU32 v)
{
    return hn::BitCast(DI(), hn::PromoteTo(DU(), v));
}
HWY_INLINE VU32 gather32(const std::vector<uint32_t>& t, VU32 i)
{
    const DU32 d;
    return hn::GatherIndex(d, t.data(), hn::BitCast(hn::RebindToSigned<DU32>(), i));
}

template <bool kSmall>
HWY_INLINE VF perlin3v(const batch::Tables& tb, VF x, VF y, VF z)
{
    const DF df;
    const DU32 du;
    PROCBAKE_GRAD_SETUP;
    VI X, Y, Z;
    split<kSmall>(x, &X, &x);
    split<kSmall>(y, &Y, &y);
    split<kSmall>(z, &Z, &z);
    const VF u = fade(x), v = fade(y), w = fade(z);
    const VU32 z32 = narrow(Z), m = hn::Set(du, 255);
    const VU32 ab = gather32(tb.ab, hn::Or(hn::ShiftLeft<8>(narrow(X)), narrow(Y)));
    // Bytes 0…3: p[AA], p[AA+1], p[AB], p[AB+1] (hA) and the same for B (hB).
    const VI hA = widen(gather32(tb.h3, hn::Or(hn::ShiftLeft<8>(hn::And(ab, m)), z32)));
    const VI hB = widen(gather32(tb.h3, hn::Or(hn::And(ab, hn::Set(du, 0xff00)), z32)));
    const VF one = hn::Set(df, 1.0);
    const VF x1 = hn::Sub(x, one), y1 = hn::Sub(y, one), z1 = hn::Sub(z, one);
    const VF near = lerp(v, lerp(u, PROCBAKE_GRAD(0, hA, x, y, z), PROCBAKE_GRAD(0, hB, x1, y, z)),
                         lerp(u, PROCBAKE_GRAD(2, hA, x, y1, z), PROCBAKE_GRAD(2, hB, x1, y1, z)));
    const VF far = lerp(v, lerp(u, PROCBAKE_GRAD(1, hA, x, y, z1), PROCBAKE_GRAD(1, hB, x1, y, z1)),
                        lerp(u, PROCBAKE_GRAD(3, hA, x, y1, z1), PROCBAKE_GRAD(3, hB, x1, y1, z1)));
    return lerp(w, near, far);
}

template <bool kSmall>
HWY_INLINE VF perlin2v(const batch::Tables& tb, VF x, VF y)
{
    const DF df;
    PROCBAKE_GRAD_SETUP;
    VI X, Y;
    split<kSmall>(x, &X, &x);
    split<kSmall>(y, &Y, &y);
    const VF u = fade(x), v = fade(y);
    // Bytes 0…3: p[AA], p[BA], p[AB], p[BB] of the z = 0 face.
    const VI h = widen(gather32(tb.h2, hn::Or(hn::ShiftLeft<8>(narrow(X)), narrow(Y))));
    const VF one = hn::Set(df, 1.0), zero = hn::Zero(df);
    const VF x1 = hn::Sub(x, one), y1 = hn::Sub(y, one);
    return lerp(v, lerp(u, PROCBAKE_GRAD(0, h, x, y, zero), PROCBAKE_GRAD(1, h, x1, y, zero)),
                lerp(u, PROCBAKE_GRAD(2, h, x, y1, zero), PROCBAKE_GRAD(3, h, x1, y1, zero)));
}

// positive_mod(c, period) for integral c with |c| < 2^51, exact: the quotient c·(1/P)
// is within 0.5 of c/P (two roundings of 2^−53 relative on a value below 2^51), so its
// floor is at most one off, and the two corrections put the remainder in [0, P).
// A multiply by the reciprocal instead of a divide (several times faster, same result).
HWY_INLINE VF wrap(VF c, VF period, VF inv_period)
{
    VF r = hn::Sub(c, hn::Mul(period, floor_exact(hn::Mul(c, inv_period))));
    r = hn::IfThenElse(hn::Lt(r, hn::Zero(DF())), hn::Add(r, period), r);
    return hn::IfThenElse(hn::Ge(r, period), hn::Sub(r, period), r);
}

// Lattice index pair (c mod P) & 255 and ((c mod P + 1) mod P) & 255, as perlin*_periodic.
// An aperiodic axis comes as P = 2^52: a multiple of 256 beyond every |c| < 2^51, so the
// pair is c & 255, (c + 1) & 255, as perlin*_periodic computes for period 0.
struct AxisPeriod {
    VF p, inv;
};
HWY_INLINE AxisPeriod axis_period(int64_t cells)
{
    const DF df;
    const double p = cells > 0 ? static_cast<double>(cells) : 4503599627370496.0;
    return {hn::Set(df, p), hn::Set(df, 1.0 / p)};
}

HWY_INLINE void split_periodic(VF x, const AxisPeriod& ap, VI* c0, VI* c1, VF* frac)
{
    const DF df;
    const DI di;
    const VF period = ap.p;
    const VF f = floor_exact(x);
    *frac = hn::Sub(x, f);
    const VF r0 = wrap(f, period, ap.inv);
    VF r1 = hn::Add(r0, hn::Set(df, 1.0));
    r1 = hn::IfThenElse(hn::Eq(r1, period), hn::Zero(df), r1);
    const VF big = hn::Set(df, 4503599627370496.0);
    const VI mask = hn::Set(di, 255);
    *c0 = hn::And(hn::BitCast(di, hn::Add(r0, big)), mask);
    *c1 = hn::And(hn::BitCast(di, hn::Add(r1, big)), mask);
}

// Kernels use no lambdas: GCC does not give a lambda its enclosing function's target
// attributes, so it would not be inlined.
HWY_INLINE VI gp(const batch::Tables& tb, VI i)
{
    return hn::GatherIndex(DI(), tb.p, i);
}
HWY_INLINE VI gqq(const batch::Tables& tb, VI a, VI b)
{
    return hn::GatherIndex(DI(), tb.qq, hn::Add(a, b));
}

HWY_INLINE VF perlin3v_periodic(const batch::Tables& tb, VF x, VF y, VF z, const AxisPeriod& px, const AxisPeriod& py,
                                const AxisPeriod& pz)
{
    const DF df;
    VI X0, X1, Y0, Y1, Z0, Z1;
    split_periodic(x, px, &X0, &X1, &x);
    split_periodic(y, py, &Y0, &Y1, &y);
    split_periodic(z, pz, &Z0, &Z1, &z);
    const VF u = fade(x), v = fade(y), w = fade(z);
    const VI a0 = gp(tb, X0), a1 = gp(tb, X1);
    const VI b00 = gp(tb, hn::Add(a0, Y0)), b10 = gp(tb, hn::Add(a1, Y0));
    const VI b01 = gp(tb, hn::Add(a0, Y1)), b11 = gp(tb, hn::Add(a1, Y1));
    const VF one = hn::Set(df, 1.0);
    const VF x1 = hn::Sub(x, one), y1 = hn::Sub(y, one), z1 = hn::Sub(z, one);
    const VF near =
        lerp(v, lerp(u, grad<0>(gp(tb, hn::Add(b00, Z0)), x, y, z), grad<0>(gp(tb, hn::Add(b10, Z0)), x1, y, z)),
             lerp(u, grad<0>(gp(tb, hn::Add(b01, Z0)), x, y1, z), grad<0>(gp(tb, hn::Add(b11, Z0)), x1, y1, z)));
    const VF far =
        lerp(v, lerp(u, grad<0>(gp(tb, hn::Add(b00, Z1)), x, y, z1), grad<0>(gp(tb, hn::Add(b10, Z1)), x1, y, z1)),
             lerp(u, grad<0>(gp(tb, hn::Add(b01, Z1)), x, y1, z1), grad<0>(gp(tb, hn::Add(b11, Z1)), x1, y1, z1)));
    return lerp(w, near, far);
}

HWY_INLINE VF perlin2v_periodic(const batch::Tables& tb, VF x, VF y, const AxisPeriod& px, const AxisPeriod& py)
{
    const DF df;
    VI X0, X1, Y0, Y1;
    split_periodic(x, px, &X0, &X1, &x);
    split_periodic(y, py, &Y0, &Y1, &y);
    const VF u = fade(x), v = fade(y);
    const VI a0 = gp(tb, X0), a1 = gp(tb, X1);
    // p[p[p[X] + Y]] = qq's low half at p[X] + Y.
    const VF one = hn::Set(df, 1.0), zero = hn::Zero(df);
    const VF x1 = hn::Sub(x, one), y1 = hn::Sub(y, one);
    return lerp(v, lerp(u, grad<0>(gqq(tb, a0, Y0), x, y, zero), grad<0>(gqq(tb, a1, Y0), x1, y, zero)),
                lerp(u, grad<0>(gqq(tb, a0, Y1), x, y1, zero), grad<0>(gqq(tb, a1, Y1), x1, y1, zero)));
}

HWY_INLINE VF select_lt(VF a, VF b, VF if_lt, VF otherwise)
{
    return hn::IfThenElse(hn::Lt(a, b), if_lt, otherwise);
}

// Octave i's noise at P·freq_i + offset_i.
template <bool kPeriodic, bool kThree, bool kSmall>
HWY_INLINE VF octave(const batch::FractalArgs& a, int i, VF x, VF y, VF z)
{
    const DF df;
    const Octaves& t = *a.t;
    const auto& o = t.offset[i];
    const auto& f = t.freq[i];
    const VF px = hn::Add(hn::Mul(x, hn::Set(df, f[0])), hn::Set(df, o[0]));
    const VF py = hn::Add(hn::Mul(y, hn::Set(df, f[1])), hn::Set(df, o[1]));
    if (kPeriodic) {
        const auto& c = t.period[i];
        if (kThree)
            return perlin3v_periodic(*a.tables, px, py, hn::Add(hn::Mul(z, hn::Set(df, f[2])), hn::Set(df, o[2])),
                                     axis_period(c[0]), axis_period(c[1]), axis_period(c[2]));
        return perlin2v_periodic(*a.tables, px, py, axis_period(c[0]), axis_period(c[1]));
    }
    if (kThree)
        return perlin3v<kSmall>(*a.tables, px, py, hn::Add(hn::Mul(z, hn::Set(df, f[2])), hn::Set(df, o[2])));
    return perlin2v<kSmall>(*a.tables, px, py);
}

// One vector of eval_fractal(kind, …) for the kinds vector_kind() accepts, Perlin basis.
template <bool kPeriodic, bool kThree, bool kSmall>
HWY_INLINE VF fractal_vec(const batch::FractalArgs& a, VF x, VF y, VF z)
{
    const DF df;
    const Octaves& t = *a.t;
#define PROCBAKE_N(i) octave<kPeriodic, kThree, kSmall>(a, (i), x, y, z)
    const VF zero = hn::Zero(df), one = hn::Set(df, 1.0);
    const VF off = hn::Set(df, t.offset_param);
    switch (a.kind) {
        case FunctionKind::fbm:
        case FunctionKind::turbulence: {
            if (t.count == 0 || !(t.norm > 0))
                return zero;
            VF sum = zero;
            for (int i = 0; i < t.count; ++i) {
                VF v = PROCBAKE_N(i);
                if (a.kind == FunctionKind::turbulence)
                    v = hn::Abs(v);
                sum = hn::Add(sum, hn::Mul(hn::Set(df, t.weight[i]), v));
            }
            return hn::Div(sum, hn::Set(df, t.norm));
        }
        case FunctionKind::multifractal: {
            VF v = one;
            for (int i = 0; i < t.count; ++i)
                v = hn::Mul(v, hn::Add(off, hn::Mul(hn::Set(df, t.weight[i]), PROCBAKE_N(i))));
            return v;
        }
        case FunctionKind::hetero_terrain: {
            if (t.count == 0)
                return zero;
            VF v = hn::Mul(hn::Add(off, PROCBAKE_N(0)), hn::Set(df, t.fade[0]));
            for (int i = 1; i < t.count; ++i)
                v = hn::Add(v, hn::Mul(hn::Mul(hn::Add(PROCBAKE_N(i), off), hn::Set(df, t.weight[i])), v));
            return v;
        }
        case FunctionKind::hybrid_multifractal: {
            if (t.count == 0)
                return zero;
            VF r = hn::Mul(hn::Add(PROCBAKE_N(0), off), hn::Set(df, t.weight[0]));
            VF weight = r;
            for (int i = 1; i < t.count; ++i) {
                weight = select_lt(one, weight, one, weight);  // std::min(weight, 1.0)
                const VF s = hn::Mul(hn::Add(PROCBAKE_N(i), off), hn::Set(df, t.weight[i]));
                r = hn::Add(r, hn::Mul(weight, s));
                weight = hn::Mul(weight, s);
            }
            return r;
        }
        case FunctionKind::ridged_multifractal: {
            if (t.count == 0)
                return zero;
            VF s = hn::Sub(off, hn::Abs(PROCBAKE_N(0)));
            s = hn::Mul(s, s);
            VF r = hn::Mul(s, hn::Set(df, t.weight[0]));
            const VF gain = hn::Set(df, t.gain);
            for (int i = 1; i < t.count; ++i) {
                VF weight = hn::Mul(s, gain);  // std::clamp(weight, 0.0, 1.0)
                weight = select_lt(weight, zero, zero, select_lt(one, weight, one, weight));
                s = hn::Sub(off, hn::Abs(PROCBAKE_N(i)));
                s = hn::Mul(hn::Mul(s, s), weight);
                r = hn::Add(r, hn::Mul(s, hn::Set(df, t.weight[i])));
            }
            return r;
        }
        default:
            return zero;  // not reached: the caller checks the kind
    }
#undef PROCBAKE_N
}

// Whether every octave's scaled point stays below 2^51 (split's fast lattice index).
HWY_INLINE bool small(const batch::FractalArgs& a, VF x, VF y, VF z)
{
    const DF df;
    const VF m = hn::Max(hn::Abs(x), hn::Max(hn::Abs(y), hn::Abs(z)));
    return hn::AllTrue(
        df, hn::Lt(hn::Add(hn::Mul(m, hn::Set(df, a.top_freq)), hn::Set(df, 512.0)), hn::Set(df, 2251799813685248.0)));
}

template <bool kPeriodic, bool kThree>
HWY_INLINE void fractal_loop(const batch::FractalArgs& a)
{
    const DF df;
    const size_t N = hn::Lanes(df);
    const bool periodic = kPeriodic;
    const VF limit = hn::Set(df, 2251799813685248.0);  // 2^51, periodic kernels' exact range
    HWY_ALIGN double bx[hn::MaxLanes(df)], by[hn::MaxLanes(df)], bz[hn::MaxLanes(df)], bo[hn::MaxLanes(df)];
    for (size_t i = 0; i < a.n; i += N) {
        const size_t k = std::min(N, a.n - i);
        VF x, y, z;
        if (k == N) {
            x = hn::LoadU(df, a.x + i);
            y = hn::LoadU(df, a.y + i);
            z = a.z ? hn::LoadU(df, a.z + i) : hn::Zero(df);
        } else {
            // The tail: padded with copies of the first point (any finite point would do).
            for (size_t j = 0; j < N; ++j) {
                size_t s = i + (j < k ? j : 0);
                bx[j] = a.x[s];
                by[j] = a.y[s];
                bz[j] = a.z ? a.z[s] : 0.0;
            }
            x = hn::Load(df, bx);
            y = hn::Load(df, by);
            z = hn::Load(df, bz);
        }
        bool vector_ok = true;
        if (periodic) {
            // The periodic kernel's modulo is exact below 2^51 after scaling by the top
            // frequency; beyond, these points take the scalar reference.
            const VF s = hn::Set(df, a.top_freq);
            const VF m = hn::Max(hn::Abs(x), hn::Max(hn::Abs(y), hn::Abs(z)));
            vector_ok = hn::AllTrue(df, hn::Lt(hn::Add(hn::Mul(m, s), hn::Set(df, 512.0)), limit));
        }
        if (vector_ok) {
            VF r;
            if (kPeriodic || !small(a, x, y, z))
                r = fractal_vec<kPeriodic, kThree, false>(a, x, y, z);
            else
                r = fractal_vec<kPeriodic, kThree, true>(a, x, y, z);
            if (k == N) {
                hn::StoreU(r, df, a.out + i);
            } else {
                hn::Store(r, df, bo);
                std::memcpy(a.out + i, bo, k * sizeof(double));
            }
        } else {
            for (size_t j = 0; j < k; ++j)
                a.out[i + j] = eval_fractal(a.kind, *a.t, a.x[i + j], a.y[i + j], a.z ? a.z[i + j] : 0.0, a.dims);
        }
    }
}

void FractalBatch(const batch::FractalArgs& a)
{
    const bool periodic = is_periodic(*a.t), three = a.dims == 3;
    if (periodic)
        three ? fractal_loop<true, true>(a) : fractal_loop<true, false>(a);
    else
        three ? fractal_loop<false, true>(a) : fractal_loop<false, false>(a);
}

void Perlin3Batch(const batch::Tables& tb, const double* x, const double* y, const double* z, size_t n, double* out)
{
    const DF df;
    const size_t N = hn::Lanes(df);
    size_t i = 0;
    for (; i + N <= n; i += N)
        hn::StoreU(perlin3v<false>(tb, hn::LoadU(df, x + i), hn::LoadU(df, y + i), hn::LoadU(df, z + i)), df, out + i);
    HWY_ALIGN double b[3][hn::MaxLanes(df)], o[hn::MaxLanes(df)];
    if (i < n) {
        for (size_t j = 0; j < N; ++j) {
            size_t s = i + j < n ? i + j : i;
            b[0][j] = x[s];
            b[1][j] = y[s];
            b[2][j] = z[s];
        }
        hn::Store(perlin3v<false>(tb, hn::Load(df, b[0]), hn::Load(df, b[1]), hn::Load(df, b[2])), df, o);
        std::memcpy(out + i, o, (n - i) * sizeof(double));
    }
}

void Perlin2Batch(const batch::Tables& tb, const double* x, const double* y, size_t n, double* out)
{
    const DF df;
    const size_t N = hn::Lanes(df);
    size_t i = 0;
    for (; i + N <= n; i += N)
        hn::StoreU(perlin2v<false>(tb, hn::LoadU(df, x + i), hn::LoadU(df, y + i)), df, out + i);
    HWY_ALIGN double b[2][hn::MaxLanes(df)], o[hn::MaxLanes(df)];
    if (i < n) {
        for (size_t j = 0; j < N; ++j) {
            size_t s = i + j < n ? i + j : i;
            b[0][j] = x[s];
            b[1][j] = y[s];
        }
        hn::Store(perlin2v<false>(tb, hn::Load(df, b[0]), hn::Load(df, b[1])), df, o);
        std::memcpy(out + i, o, (n - i) * sizeof(double));
    }
}

// sample_lut over n points, any N_x × N_y: the same operations in the same order (floor,
// fraction, the wrap as an exact remainder, the four products summed left to right, no
// FMA), so every lane equals sample_lut bit for bit. Vectors holding a coordinate with
// |s| ≥ 2^51 (where sample_lut's lattice_floor may reduce) go scalar.
void SampleLutBatch(const LutTile& t, const double* x, const double* y, size_t n, double* out)
{
    const DF df;
    const DI di;
    const size_t N = hn::Lanes(df);
    const double scale_x = t.size_x / t.period_x, scale_y = t.size_y / t.period_y;
    const double* vals = t.values.data();
    const VF vsx = hn::Set(df, scale_x), vsy = hn::Set(df, scale_y), half = hn::Set(df, 0.5), one = hn::Set(df, 1.0),
             zero = hn::Zero(df), big = hn::Set(df, 2251799813685248.0);  // 2^51
    const VF nxv = hn::Set(df, static_cast<double>(t.size_x)), nyv = hn::Set(df, static_cast<double>(t.size_y));
    const VF inx = hn::Set(df, 1.0 / t.size_x), iny = hn::Set(df, 1.0 / t.size_y);
    size_t i = 0;
    for (; i + N <= n; i += N) {
        const VF sx = hn::Sub(hn::Mul(hn::LoadU(df, x + i), vsx), half);
        const VF sy = hn::Sub(hn::Mul(hn::LoadU(df, y + i), vsy), half);
        if (!hn::AllTrue(df, hn::And(hn::Lt(hn::Abs(sx), big), hn::Lt(hn::Abs(sy), big)))) {
            for (size_t j = 0; j < N; ++j)
                out[i + j] = sample_lut(t, x[i + j], y[i + j]);
            continue;
        }
        const VF fx = hn::Floor(sx), fy = hn::Floor(sy);
        const VF tx = hn::Sub(sx, fx), ty = hn::Sub(sy, fy);
        // Indices as exact integers in double lanes (< 2^51, products < 2^53).
        const VF i0 = wrap(fx, nxv, inx), j0 = wrap(fy, nyv, iny);
        VF i1 = hn::Add(i0, one), j1 = hn::Add(j0, one);
        i1 = hn::IfThenElse(hn::Eq(i1, nxv), zero, i1);
        j1 = hn::IfThenElse(hn::Eq(j1, nyv), zero, j1);
        const VF r0 = hn::Mul(j0, nxv), r1 = hn::Mul(j1, nxv);
        const VF a = hn::GatherIndex(df, vals, hn::ConvertTo(di, hn::Add(r0, i0)));
        const VF b = hn::GatherIndex(df, vals, hn::ConvertTo(di, hn::Add(r0, i1)));
        const VF c = hn::GatherIndex(df, vals, hn::ConvertTo(di, hn::Add(r1, i0)));
        const VF d = hn::GatherIndex(df, vals, hn::ConvertTo(di, hn::Add(r1, i1)));
        const VF ux = hn::Sub(one, tx), uy = hn::Sub(one, ty);
        VF r = hn::Mul(hn::Mul(ux, uy), a);
        r = hn::Add(r, hn::Mul(hn::Mul(tx, uy), b));
        r = hn::Add(r, hn::Mul(hn::Mul(ux, ty), c));
        r = hn::Add(r, hn::Mul(hn::Mul(tx, ty), d));
        hn::StoreU(r, df, out + i);
    }
    for (; i < n; ++i)
        out[i] = sample_lut(t, x[i], y[i]);
}

}  // namespace procbake::HWY_NAMESPACE
HWY_AFTER_NAMESPACE();

#if HWY_ONCE
#include <atomic>

namespace procbake {

HWY_EXPORT(FractalBatch);
HWY_EXPORT(Perlin3Batch);
HWY_EXPORT(Perlin2Batch);
HWY_EXPORT(SampleLutBatch);

namespace {

std::atomic<bool> g_simd{true};

bool vector_kind(FunctionKind k)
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
    // The float32 kernel has no periodic lattice (an aperiodic table has one frequency
    // on every axis).
    if (t.basis != Basis::perlin || is_periodic(t) || (dims != 2 && dims != 3))
        return false;
    k->dims = dims;
    k->count = 0;
    switch (kind) {
        case FunctionKind::perlin:
            if (t.count > 0) {
                k->count = 1;
                k->freq[0] = t.freq[0][0];
                k->weight[0] = static_cast<float>(t.fade[0]);
            }
            break;
        case FunctionKind::fbm:
        case FunctionKind::turbulence:
            k->absolute = kind == FunctionKind::turbulence;
            if (t.count > 0 && t.norm > 0) {
                k->count = t.count;
                for (int i = 0; i < t.count; ++i) {
                    k->freq[i] = t.freq[i][0];
                    for (int c = 0; c < 3; ++c)
                        k->offset[i][c] = t.offset[i][c];
                    k->weight[i] = static_cast<float>(t.weight[i] / t.norm);
                }
            }
            break;
        default:
            return false;
    }
    k->top_freq = 1.0;
    for (int i = 0; i < k->count; ++i)
        k->top_freq = std::max(k->top_freq, std::fabs(k->freq[i]));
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
    k.freq[0] = 1.0;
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
    HWY_DYNAMIC_DISPATCH(Perlin3Batch)(*batch::tables_for(perm), x, y, z, n, out);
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
    HWY_DYNAMIC_DISPATCH(Perlin2Batch)(*batch::tables_for(perm), x, y, n, out);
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
    if (!g_simd || t.basis != Basis::perlin || !vector_kind(kind)) {
        for (size_t i = 0; i < n; ++i)
            out[i] = eval_fractal(kind, t, x[i], y[i], z ? z[i] : 0.0, dims);
        return;
    }
    const auto tb = batch::tables_for(t.perm);
    double top = 1.0;
    for (int i = 0; i < t.count; ++i)
        for (int c = 0; c < 3; ++c)
            top = std::max(top, t.freq[i][c]);
    batch::FractalArgs a{kind, &t, tb.get(), x, y, dims == 3 ? z : nullptr, n, top, dims, out};
    HWY_DYNAMIC_DISPATCH(FractalBatch)(a);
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
        case FunctionKind::sand:
        case FunctionKind::grass: {
            std::vector<double> aux(n);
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
    HWY_DYNAMIC_DISPATCH(SampleLutBatch)(t, x, y, n, out);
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
#endif  // HWY_ONCE
