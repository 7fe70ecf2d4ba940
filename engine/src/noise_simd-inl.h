// Per-target building blocks of the exact vector kernels (noise_batch.cpp): floor, the
// lattice split, fade, lerp, Perlin's gradient selection, 3-D/2-D improved noise on the
// tables of noise_tables.h, and the periodic variants. Included once per instruction set
// by noise_batch.cpp under Highway's foreach_target (hence the toggling include guard).
// Every function reproduces the scalar reference operation for operation (noise_impl.h).
#if defined(PROCBAKE_NOISE_SIMD_INL_H_) == defined(HWY_TARGET_TOGGLE)
#ifdef PROCBAKE_NOISE_SIMD_INL_H_
#undef PROCBAKE_NOISE_SIMD_INL_H_
#else
#define PROCBAKE_NOISE_SIMD_INL_H_
#endif

#include <hwy/highway.h>

#include "noise_impl.h"
#include "noise_tables.h"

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
HWY_INLINE VU32 gather32(const uint32_t* t, VU32 i)
{
    const DU32 d;
    return hn::GatherIndex(d, t, hn::BitCast(hn::RebindToSigned<DU32>(), i));
}

// One point's lattice cell (indices in [0, 255]) and fractions, as split() gives them.
struct Cell {
    VI X, Y, Z;
    VF x, y, z;
};

template <bool kSmall>
HWY_INLINE Cell cell_of(VF x, VF y, VF z)
{
    Cell c;
    split<kSmall>(x, &c.X, &c.x);
    split<kSmall>(y, &c.Y, &c.y);
    split<kSmall>(z, &c.Z, &c.z);
    return c;
}

#define PROCBAKE_EACH _Pragma("GCC unroll 4") for (int s = 0; s < S; ++s)

// 3-D improved noise of S independent cells (c[s].X, Y, Z) at fractions (c[s].x, y, z),
// the cells' neighbours being X + 1, Y + 1, Z + 1 mod 256. Stage by stage over the S
// cells, so one cell's gathers and dependency chains overlap the others' (the lanes'
// operations are the same as for S = 1, so the results are bit-identical).
template <int S>
HWY_INLINE void perlin3v_cells(const batch::Tables& tb, const Cell* c, VF* out)
{
    const DF df;
    const DU32 du;
    PROCBAKE_GRAD_SETUP;
    const VU32 m = hn::Set(du, 255);
    VU32 z32[S], ab[S];
    VI hA[S], hB[S];
    VF u[S], v[S], w[S];  // fades, issued while the gathers are in flight
    PROCBAKE_EACH
    {
        z32[s] = narrow(c[s].Z);
        ab[s] = gather32(tb.ab(), hn::Or(hn::ShiftLeft<8>(narrow(c[s].X)), narrow(c[s].Y)));
    }
    PROCBAKE_EACH
    {
        u[s] = fade(c[s].x);
        v[s] = fade(c[s].y);
        w[s] = fade(c[s].z);
    }
    // Bytes 0…3: p[AA], p[AA+1], p[AB], p[AB+1] (hA) and the same for B (hB).
    PROCBAKE_EACH
    {
        hA[s] = widen(gather32(tb.h3(), hn::Or(hn::ShiftLeft<8>(hn::And(ab[s], m)), z32[s])));
        hB[s] = widen(gather32(tb.h3(), hn::Or(hn::And(ab[s], hn::Set(du, 0xff00)), z32[s])));
    }
    const VF one = hn::Set(df, 1.0);
    PROCBAKE_EACH
    {
        const VF x = c[s].x, y = c[s].y, z = c[s].z;
        const VF x1 = hn::Sub(x, one), y1 = hn::Sub(y, one), z1 = hn::Sub(z, one);
        const VF near = lerp(v[s], lerp(u[s], PROCBAKE_GRAD(0, hA[s], x, y, z), PROCBAKE_GRAD(0, hB[s], x1, y, z)),
                             lerp(u[s], PROCBAKE_GRAD(2, hA[s], x, y1, z), PROCBAKE_GRAD(2, hB[s], x1, y1, z)));
        const VF far = lerp(v[s], lerp(u[s], PROCBAKE_GRAD(1, hA[s], x, y, z1), PROCBAKE_GRAD(1, hB[s], x1, y, z1)),
                            lerp(u[s], PROCBAKE_GRAD(3, hA[s], x, y1, z1), PROCBAKE_GRAD(3, hB[s], x1, y1, z1)));
        out[s] = lerp(w[s], near, far);
    }
}

HWY_INLINE VF perlin3v_cell(const batch::Tables& tb, VI X, VI Y, VI Z, VF x, VF y, VF z)
{
    const Cell c{X, Y, Z, x, y, z};
    VF r;
    perlin3v_cells<1>(tb, &c, &r);
    return r;
}

template <bool kSmall>
HWY_INLINE VF perlin3v(const batch::Tables& tb, VF x, VF y, VF z)
{
    const Cell c = cell_of<kSmall>(x, y, z);
    VF r;
    perlin3v_cells<1>(tb, &c, &r);
    return r;
}

// 2-D improved noise (the z = 0 face) of S independent cells (c[s].X, Y) at fractions
// (c[s].x, y); Z and z are not read. Stage by stage as perlin3v_cells.
template <int S>
HWY_INLINE void perlin2v_cells(const batch::Tables& tb, const Cell* c, VF* out)
{
    const DF df;
    PROCBAKE_GRAD_SETUP;
    VI h[S];
    // Bytes 0…3: p[AA], p[BA], p[AB], p[BB] of the z = 0 face.
    PROCBAKE_EACH h[s] = widen(gather32(tb.h2(), hn::Or(hn::ShiftLeft<8>(narrow(c[s].X)), narrow(c[s].Y))));
    const VF one = hn::Set(df, 1.0), zero = hn::Zero(df);
    PROCBAKE_EACH
    {
        const VF x = c[s].x, y = c[s].y;
        const VF u = fade(x), v = fade(y);
        const VF x1 = hn::Sub(x, one), y1 = hn::Sub(y, one);
        out[s] = lerp(v, lerp(u, PROCBAKE_GRAD(0, h[s], x, y, zero), PROCBAKE_GRAD(1, h[s], x1, y, zero)),
                      lerp(u, PROCBAKE_GRAD(2, h[s], x, y1, zero), PROCBAKE_GRAD(3, h[s], x1, y1, zero)));
    }
}

HWY_INLINE VF perlin2v_cell(const batch::Tables& tb, VI X, VI Y, VF x, VF y)
{
    const Cell c{X, Y, X, x, y, x};
    VF r;
    perlin2v_cells<1>(tb, &c, &r);
    return r;
}

template <bool kSmall>
HWY_INLINE VF perlin2v(const batch::Tables& tb, VF x, VF y)
{
    Cell c;
    split<kSmall>(x, &c.X, &c.x);
    split<kSmall>(y, &c.Y, &c.y);
    c.Z = c.X;
    c.z = c.x;
    VF r;
    perlin2v_cells<1>(tb, &c, &r);
    return r;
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

// Whether every lane's pair is (c, c + 1 mod 256): true except where a lane sits in the
// last cell of a period that is not a multiple of 256 (c1 = 0). Then the periodic hashes
// p[p[p[X0] + Y0] + Z0] … are the aperiodic ones of cell (X0, Y0, Z0) (p[i + 256] = p[i]),
// so the packed tables' 1 (2-D) or 3 (3-D) gathers replace 6 or 14.
HWY_INLINE bool no_seam(VI c0, VI c1)
{
    const DI di;
    return hn::AllTrue(di, hn::Eq(c1, hn::And(hn::Add(c0, hn::Set(di, 1)), hn::Set(di, 255))));
}

HWY_INLINE VF perlin3v_periodic(const batch::Tables& tb, VF x, VF y, VF z, const AxisPeriod& px, const AxisPeriod& py,
                                const AxisPeriod& pz)
{
    const DF df;
    VI X0, X1, Y0, Y1, Z0, Z1;
    split_periodic(x, px, &X0, &X1, &x);
    split_periodic(y, py, &Y0, &Y1, &y);
    split_periodic(z, pz, &Z0, &Z1, &z);
    if (no_seam(X0, X1) && no_seam(Y0, Y1) && no_seam(Z0, Z1))
        return perlin3v_cell(tb, X0, Y0, Z0, x, y, z);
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
    if (no_seam(X0, X1) && no_seam(Y0, Y1))
        return perlin2v_cell(tb, X0, Y0, x, y);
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

}  // namespace procbake::HWY_NAMESPACE
HWY_AFTER_NAMESPACE();

#endif  // PROCBAKE_NOISE_SIMD_INL_H_
