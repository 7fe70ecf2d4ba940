// Fast improved noise: float32 in 16 lanes, hand-written AVX-512 (F, BW, DQ, VL, VBMI).
// Noise of K. Perlin, "Improving Noise", SIGGRAPH 2002 (permutation hashing, 12 edge
// gradients over 16 hashes, fade 6t⁵ − 15t⁴ + 10t³); the fractal sums of fractal.h.
//
// Compiled with function attributes, not global -m flags: the binary runs on any x86-64
// and noise_dispatch.cpp calls run() only where cpu_supported() says so.
//
// What stays in double / int64 (SPEC §3, large coordinates):
//  - the octave's point P·freq_i + offset_i, with the same separate multiply and add as
//    the exact path (so the same double, at any magnitude), computed pre-scaled by 2^24
//    (exact: a power of two);
//  - q = round(p·2^24) as an int64 (vcvtpd2qq): bits 24 and up are ⌊p⌋ — byte 3 is the
//    lattice index ⌊p⌋ mod 256, the reference's (int64)floor & 255 — and bits 0–23 the
//    fraction to 2^−25, converted to float exactly (a 24-bit integer). Valid for
//    |p| < 2^38 (≈ 2.7e11); points beyond take the exact path, per point.
//  - periodic tables (per-axis periods, as perlin3_periodic): ⌊p⌋ = q >> 24 reduced mod
//    the period in double (exact below 2^51), the pair (r, r + 1 mod P) & 255 packed into
//    the bytes the hashing below adds (instead of X + {0, 1}; same look-up count).
// Everything after that is float32 with FMA: fade, gradient dot products, lerps, the sum.
// Measured |fast − exact| ≤ 1.6e-7 over 10⁶ scattered points and 10⁶ row points
// (tests/engine/noise_fast_test.cpp, noise_fast_row_test.cpp; contract 1e-6 × the octave
// amplitudes' sum).
//
// Per point, each octave is evaluated in the coefficient form (see Coef): the cell's 8
// corner gradients and the fades of y and z give four coefficients (a0, a1, b0, b1), a
// function of (cell, y, z) alone, and n = lerp(fade(x), a0·x + a1, b0·(x − 1) + b1).
// Row path: where a 16-lane vector's y and z are the same bits in every lane (a row of a
// grid or a bake), consecutive points share cells, so an octave's coefficients are
// computed once for a window of 16 consecutive cells (the same op sequence, so the same
// bits as per lane) and each lane pulls its cell's by a vpermps. The bench grid (spacing
// 1/64) fills one window per 16 cells: about one lane-path octave per vector for all six
// octaves together, plus ~30 instructions per octave for the x part.
//
// Hashing without gathers: the 256-byte permutation lives in 4 zmm registers, and one
// 256-entry byte lookup of 64 indices is two vpermt2b (entries 0–127 and 128–255) and a
// blend on each index's bit 7. The 4 bytes of every 32-bit lane carry 4 look-ups at once:
//   [X, X+1]              → [p[X], p[X+1]]
//   + [Y, Y+1, Y, Y+1]    → [A, A+1, B, B+1]          → [p[A], p[A+1], p[B], p[B+1]]
//   + Z                   → [AA, AB, BA, BB]          → the 4 hashes of the z0 face
//   + 1                   → [AA+1, AB+1, BA+1, BB+1]  → the 4 hashes of the z1 face
// Bytes wrap mod 256, which is exactly what the reference's doubled 512-entry table does.
// So a 3-D sample costs 4 look-ups per 16 points, a 2-D sample 3.
// Gradients: h & 15 picks (gx, gy, gz) from three 16-lane float tables (vpermps, which
// reads only the index's low 4 bits), dot = gx·x + gy·y + gz·z.
#include "noise_fast.h"

// GCC 12 reports its own _mm512_undefined_* helpers as maybe-uninitialized when inlined.
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"
#include <immintrin.h>

#include <algorithm>
#include <cstring>

#include "noise_impl.h"

#define PB_TARGET __attribute__((target("avx512f,avx512bw,avx512dq,avx512vl,avx512vbmi")))
#define PB_INLINE PB_TARGET inline __attribute__((always_inline))

namespace procbake::fastnoise {

namespace {

struct alignas(64) Consts {
    float g[3][16];  // gradient components of hash h & 15 (detail::kGrad)
    uint8_t cell_bytes[64];  // vpermt2b: byte 3 of qword k of (lo, hi) → all 4 bytes of dword k
    uint8_t frac_bytes[64];  // vpermt2b: bytes 0–2 of qword k → bytes 0–2 of dword k (byte 3 zeroed)
    uint8_t inc01[64];  // + {0, 1, 0, 1} in every dword
    uint8_t dup0011[64];  // vpshufb: dword bytes [b0, b1, …] → [b0, b0, b1, b1]
    uint8_t pair_bytes[64];  // vpermt2b: bytes 0, 1 of qword k → bytes [0, 1, 0, 1] of dword k
    uint8_t bcast0[64], bcast1[64];  // vpshufb: dword byte 0 (1) → all 4 bytes
};

constexpr Consts make_consts()
{
    Consts c{};
    for (int h = 0; h < 16; ++h)
        for (int a = 0; a < 3; ++a)
            c.g[a][h] = static_cast<float>(detail::kGrad.g[h][a]);
    for (int b = 0; b < 64; ++b) {
        // Qwords 0–7 of lo are bytes 0–63 and qwords 8–15 (hi) bytes 64–127: qword k at 8k.
        c.cell_bytes[b] = static_cast<uint8_t>(8 * (b / 4) + 3);
        c.frac_bytes[b] = static_cast<uint8_t>(8 * (b / 4) + (b % 4 == 3 ? 0 : b % 4));
        c.inc01[b] = static_cast<uint8_t>(b & 1);
        c.dup0011[b] = static_cast<uint8_t>(4 * ((b % 16) / 4) + ((b % 4) >> 1));
        c.pair_bytes[b] = static_cast<uint8_t>(8 * (b / 4) + (b % 2));
        c.bcast0[b] = static_cast<uint8_t>(4 * ((b % 16) / 4));
        c.bcast1[b] = static_cast<uint8_t>(4 * ((b % 16) / 4) + 1);
    }
    return c;
}

alignas(64) constexpr Consts kConsts = make_consts();

struct Regs {
    __m512i p0, p1, p2, p3;  // permutation bytes 0–63, 64–127, 128–191, 192–255
    __m512 gx, gy, gz;
    __m512i cell_bytes, frac_bytes, inc01, dup0011, ones, pair_bytes, bcast0, bcast1;
    __m512i iota0, iota8;  // int64 lanes 0…7 and 8…15 (a row window's cells)
    __m512i low_dwords;  // vpermt2d: the low dwords of the 16 qwords of (a, b)
};

// One octave's constants per axis: F = freq·2^24, O = offset·2^24 (exact: powers of two),
// and the period in cells as a double with its reciprocal (2^52 on an aperiodic axis:
// a multiple of 256 beyond every |⌊p⌋| < 2^38, so the pair is ⌊p⌋ & 255, (⌊p⌋ + 1) & 255).
// plain: the axis is aperiodic or its period a multiple of 256 cells, where the pair is
// (⌊p⌋ & 255, (⌊p⌋ + 1) & 255) in every lane, so periodic kernels take the aperiodic cell.
struct OctaveArgs {
    double F[3], O[3], P[3], inv_P[3];
    bool plain[3];
};

// p[idx] for 64 byte indices, any byte value (the full 0…255 range).
PB_INLINE __m512i lookup(const Regs& R, __m512i idx)
{
    const __m512i lo = _mm512_permutex2var_epi8(R.p0, idx, R.p1);
    const __m512i hi = _mm512_permutex2var_epi8(R.p2, idx, R.p3);
    return _mm512_mask_blend_epi8(_mm512_movepi8_mask(idx), lo, hi);
}

// The fixed-point split. For one coordinate of 16 points (two 8-lane double halves) the
// caller passes F = freq·2^24 and O = offset·2^24, so p24 = a·F + O is exactly 2^24 times
// the exact path's p = a·freq + offset (same separate multiply and add; scaling by a
// power of two commutes with rounding). q = round(p24) as int64 (exact for |p| < 2^38,
// which the caller guarantees per lane) holds ⌊p⌋ in bits 24 and up — so byte 3 is the
// lattice index ⌊p⌋ mod 256 — and the fraction in bits 0–23, rounded to 2^−25. Where the
// fraction rounds up to 1 the cell is the next one with fraction 0: the same point, and
// the noise is continuous there. Returns the fraction (float, in [0, 1)); *cell gets
// the index in all 4 bytes of each dword.
// Periodic (kPer): *cell gets [c0, c1, c0, c1] in each dword instead, c0 = ⌊p⌋ mod P and
// c1 = (c0 + 1) mod P (each & 255), with ⌊p⌋ = q >> 24 — the same cell the fraction is
// taken in, so a fraction rounded up to 1 moves both to the next cell together.
PB_INLINE __m512i periodic_pair(__m512i q, __m512d P, __m512d inv_P)
{
    // f = ⌊p⌋ (|f| < 2^38, exact in double); r0 = f − P·⌊f/P⌋ with the quotient taken by
    // the reciprocal (at most one off below 2^51) and corrected into [0, P): exact, as the
    // exact vector path's wrap() (noise_simd-inl.h).
    const __m512d f = _mm512_cvtepi64_pd(_mm512_srai_epi64(q, 24));
    const __m512d k = _mm512_roundscale_pd(_mm512_mul_pd(f, inv_P), _MM_FROUND_TO_NEG_INF | _MM_FROUND_NO_EXC);
    __m512d r0 = _mm512_sub_pd(f, _mm512_mul_pd(P, k));
    r0 = _mm512_mask_add_pd(r0, _mm512_cmp_pd_mask(r0, _mm512_setzero_pd(), _CMP_LT_OQ), r0, P);
    r0 = _mm512_mask_sub_pd(r0, _mm512_cmp_pd_mask(r0, P, _CMP_GE_OQ), r0, P);
    __m512d r1 = _mm512_add_pd(r0, _mm512_set1_pd(1.0));
    r1 = _mm512_mask_mov_pd(r1, _mm512_cmp_pd_mask(r1, P, _CMP_EQ_OQ), _mm512_setzero_pd());
    const __m512i m = _mm512_set1_epi64(255);
    const __m512i c0 = _mm512_and_si512(_mm512_cvttpd_epi64(r0), m);
    const __m512i c1 = _mm512_and_si512(_mm512_cvttpd_epi64(r1), m);
    return _mm512_or_si512(c0, _mm512_slli_epi64(c1, 8));
}

// The fixed-point quantisation of one coordinate of 16 points (see split below):
// q[h] = round(a_h·F + O) as int64 for the two 8-lane halves.
PB_INLINE void quantize(__m512d a0, __m512d a1, const OctaveArgs& o, int axis, __m512i* q)
{
    const __m512d F = _mm512_set1_pd(o.F[axis]), O = _mm512_set1_pd(o.O[axis]);
    q[0] = _mm512_cvtpd_epi64(_mm512_add_pd(_mm512_mul_pd(a0, F), O));
    q[1] = _mm512_cvtpd_epi64(_mm512_add_pd(_mm512_mul_pd(a1, F), O));
}

// The lattice bytes of q's cells ⌊p⌋ = q >> 24 (only those bits are read): [c, c, c, c]
// per dword, periodic [c0, c1, c0, c1] (split below).
template <bool kPer>
PB_INLINE __m512i cells(const Regs& R, const __m512i* q, const OctaveArgs& o, int axis)
{
    if (kPer && o.plain[axis])
        return _mm512_add_epi8(_mm512_permutex2var_epi8(q[0], R.cell_bytes, q[1]), R.inc01);  // [c, c+1, c, c+1]
    if constexpr (kPer) {
        const __m512d P = _mm512_set1_pd(o.P[axis]), inv_P = _mm512_set1_pd(o.inv_P[axis]);
        return _mm512_permutex2var_epi8(periodic_pair(q[0], P, inv_P), R.pair_bytes, periodic_pair(q[1], P, inv_P));
    }
    return _mm512_permutex2var_epi8(q[0], R.cell_bytes, q[1]);
}

// q's fraction bits 0–23 as a float in [0, 1) (exact: a 24-bit integer times 2^−24).
PB_INLINE __m512 fraction(const Regs& R, const __m512i* q)
{
    const __m512i f = _mm512_maskz_permutex2var_epi8(0x7777777777777777ull, q[0], R.frac_bytes, q[1]);
    return _mm512_mul_ps(_mm512_cvtepi32_ps(f), _mm512_set1_ps(1.0f / 16777216.0f));
}

template <bool kPer>
PB_INLINE __m512 split(const Regs& R, __m512d a0, __m512d a1, const OctaveArgs& o, int axis, __m512i* cell)
{
    __m512i q[2];
    quantize(a0, a1, o, axis, q);
    *cell = cells<kPer>(R, q, o, axis);
    return fraction(R, q);
}

// 6t⁵ − 15t⁴ + 10t³ for t ∈ [0, 1] → [0, 1], in the form centred on t = 1/2:
// 1/2 + d·(15/8 + d²·(6d² − 5)), d = t − 1/2 (exact: t is a multiple of 2^−24). The
// textbook Horner form t³·(t·(6t − 15) + 10) cancels near t = 1 (6 − 15 + 10) and loses
// ~1e-6 in float; this one keeps the absolute error near 1e-7 over all of [0, 1].
PB_INLINE __m512 fade(__m512 t)
{
    const __m512 d = _mm512_sub_ps(t, _mm512_set1_ps(0.5f));
    const __m512 d2 = _mm512_mul_ps(d, d);
    const __m512 b =
        _mm512_fmadd_ps(d2, _mm512_fmadd_ps(d2, _mm512_set1_ps(6.0f), _mm512_set1_ps(-5.0f)), _mm512_set1_ps(1.875f));
    return _mm512_fmadd_ps(d, b, _mm512_set1_ps(0.5f));
}

// (1 − t)·a + t·b for t ∈ [0, 1], as a − t·a then + t·b: two roundings of terms no larger
// than the result's inputs, where a + t·(b − a) would round b − a (up to 4 here) first.
PB_INLINE __m512 lerp(__m512 t, __m512 a, __m512 b)
{
    return _mm512_fmadd_ps(t, b, _mm512_fnmadd_ps(t, a, a));
}

// One gradient component (table t: R.gx, R.gy or R.gz) of hash byte k (0–3) of each
// dword of h (vpermps reads only the index's low 4 bits: h & 15).
PB_INLINE __m512 grad(__m512 t, __m512i h, int k)
{
    return _mm512_permutexvar_ps(_mm512_srli_epi32(h, 8 * k), t);
}

// g.y·yy + g.z·zz of hash byte k: the part of a corner's dot product that is fixed along x.
PB_INLINE __m512 grad_yz(const Regs& R, __m512i h, int k, __m512 yy, __m512 zz)
{
    return _mm512_fmadd_ps(grad(R.gy, h, k), yy, _mm512_mul_ps(grad(R.gz, h, k), zz));
}

// The (v, w) bilinear blend of corner terms n_jk (j: y offset, k: z offset).
PB_INLINE __m512 blend(__m512 v, __m512 w, __m512 n00, __m512 n10, __m512 n01, __m512 n11)
{
    return lerp(w, lerp(v, n00, n10), lerp(v, n01, n11));
}

// The noise of one cell along x, with y and z fixed (the coefficient form). With the
// cell's 8 corner gradients g_ijk (i along x) and v = fade(y), w = fade(z), trilinear
// interpolation is linear in each corner's dot product, so
//   n(x) = lerp(fade(x), A, B),  A = a0·x + a1,  B = b0·(x − 1) + b1,
// a0 = the (v, w) bilinear blend of g_0jk.x, a1 that of g_0jk.y·(y − j) + g_0jk.z·(z − k),
// b0, b1 the same of the g_1jk (2-D: the v blend of 4 corners). The coefficients are a
// function of (cell, y, z) alone, computed by one fixed op sequence wherever they are
// needed — per lane, or once per cell of a row's window (row_octave) — so a point's value
// has the same bits whichever way it was evaluated (NoisePrecision::fast's determinism).
struct Coef {
    __m512 a0, a1, b0, b1;
};

// The part of a corner's dot product fixed along x, g.y·(y − j) + g.z·(z − k) (2-D:
// g.y·(y − j)), of hash byte b (j = b & 1) on face k. kTab: from tab[j + 2k], a table of
// this term for the 16 hashes (lane h), for a row whose y and z are the same in every
// lane: lane h holds the same operation on the same gy[h], gz[h], y, z, so the same bits.
template <int D, bool kTab>
PB_INLINE __m512 yz_term(const Regs& R, const __m512* tab, __m512i g, int b, int k, __m512 yy, __m512 zz)
{
    if constexpr (kTab)
        return grad(tab[(b & 1) + 2 * k], g, b);
    else if constexpr (D == 3)
        return grad_yz(R, g, b, yy, zz);
    else
        return _mm512_mul_ps(grad(R.gy, g, b), yy);
}

// The four tables yz_term<kTab> reads (tab[j + 2k]); y and z the same in every lane.
template <int D>
PB_INLINE void yz_tables(const Regs& R, __m512 y, __m512 z, __m512* tab)
{
    const __m512 one = _mm512_set1_ps(1.0f);
    const __m512 yj[2] = {y, _mm512_sub_ps(y, one)}, zk[2] = {z, _mm512_sub_ps(z, one)};
    for (int k = 0; k < 2; ++k)
        for (int j = 0; j < 2; ++j)
            tab[j + 2 * k] =
                D == 3 ? _mm512_fmadd_ps(R.gy, yj[j], _mm512_mul_ps(R.gz, zk[k])) : _mm512_mul_ps(R.gy, yj[j]);
}

#define PB_EACH _Pragma("GCC unroll 4") for (int s = 0; s < S; ++s)

// The corner hashes of S groups of 16 cells, stage by stage across the groups (each
// group's look-ups are a dependent chain; interleaving S chains in program order keeps
// the permute units busy). X, Y, Z: the lattice bytes as cells() gives them (Z unused in
// 2-D). g0: the z0 face's 4 corner hashes per dword (2-D: the only face), g1 the z1 face's.
template <int D, int S, bool kPer>
PB_INLINE void corner_hashes(const Regs& R, const __m512i* X, const __m512i* Y, const __m512i* Z, __m512i* g0,
                             __m512i* g1)
{
    __m512i h[S], y[S];
    // [A, A+1, B, B+1] with A = p[X] + Y, B = p[X+1] + Y (mod 256), then their p[·].
    if constexpr (!kPer) {
        PB_EACH h[s] = lookup(R, _mm512_add_epi8(X[s], R.inc01));  // [X, X+1, X, X+1]
        PB_EACH y[s] = _mm512_add_epi8(Y[s], R.inc01);
    } else {
        PB_EACH h[s] = lookup(R, X[s]);
        PB_EACH y[s] = Y[s];
    }
    PB_EACH h[s] = lookup(R, _mm512_add_epi8(_mm512_shuffle_epi8(h[s], R.dup0011), y[s]));  // [p[A], …, p[B+1]]
    if constexpr (D == 2) {
        PB_EACH g0[s] = lookup(R, h[s]);  // z = 0: AA = p[A], AB = p[A+1], BA = p[B], BB = p[B+1]; p[·]
    } else if constexpr (kPer) {
        PB_EACH g0[s] = lookup(R, _mm512_add_epi8(h[s], _mm512_shuffle_epi8(Z[s], R.bcast0)));
        PB_EACH g1[s] = lookup(R, _mm512_add_epi8(h[s], _mm512_shuffle_epi8(Z[s], R.bcast1)));
    } else {
        PB_EACH h[s] = _mm512_add_epi8(h[s], Z[s]);  // [AA, AB, BA, BB]
        PB_EACH g0[s] = lookup(R, h[s]);  // hashes of the z0 face
        PB_EACH g1[s] = lookup(R, _mm512_add_epi8(h[s], R.ones));  // [AA+1, AB+1, BA+1, BB+1]: the z1 face
    }
}

// Coefficients of 16 cells from their corner hashes (corner_hashes), y, z the fractions
// in [0, 1] (tab: see yz_term). Hash bytes of a face: [0] corner (0, 0), [1] (0, 1),
// [2] (1, 0), [3] (1, 1) as (x, y) offsets.
template <int D, bool kTab = false>
PB_INLINE Coef coefficients_of(const Regs& R, __m512i g0, __m512i g1, __m512 y, __m512 z, const __m512* tab = nullptr)
{
    const __m512 one = _mm512_set1_ps(1.0f);
    const __m512 v = fade(y), y1 = _mm512_sub_ps(y, one);
    if constexpr (D == 2) {
        auto t = [&](int b) PB_TARGET { return yz_term<2, kTab>(R, tab, g0, b, 0, (b & 1) ? y1 : y, z); };
        return {lerp(v, grad(R.gx, g0, 0), grad(R.gx, g0, 1)), lerp(v, t(0), t(1)),
                lerp(v, grad(R.gx, g0, 2), grad(R.gx, g0, 3)), lerp(v, t(2), t(3))};
    } else {
        const __m512 w = fade(z), z1 = _mm512_sub_ps(z, one);
        auto t0 = [&](int b) PB_TARGET { return yz_term<3, kTab>(R, tab, g0, b, 0, (b & 1) ? y1 : y, z); };
        auto t1 = [&](int b) PB_TARGET { return yz_term<3, kTab>(R, tab, g1, b, 1, (b & 1) ? y1 : y, z1); };
        return {blend(v, w, grad(R.gx, g0, 0), grad(R.gx, g0, 1), grad(R.gx, g1, 0), grad(R.gx, g1, 1)),
                blend(v, w, t0(0), t0(1), t1(0), t1(1)),
                blend(v, w, grad(R.gx, g0, 2), grad(R.gx, g0, 3), grad(R.gx, g1, 2), grad(R.gx, g1, 3)),
                blend(v, w, t0(2), t0(3), t1(2), t1(3))};
    }
}

// Coefficients of 16 cells: X, Y, Z the lattice bytes as cells() gives them, y, z the
// fractions (the same operations, stage for stage, as the lane path's).
template <int D, bool kPer, bool kTab = false>
PB_INLINE Coef coefficients(const Regs& R, __m512i X, __m512i Y, __m512i Z, __m512 y, __m512 z,
                            const __m512* tab = nullptr)
{
    __m512i g0, g1 = _mm512_setzero_si512();
    corner_hashes<D, 1, kPer>(R, &X, &Y, &Z, &g0, &g1);
    return coefficients_of<D, kTab>(R, g0, g1, y, z, tab);
}

// n(x) = lerp(fade(x), a0·x + a1, b0·(x − 1) + b1) for x ∈ [0, 1].
PB_INLINE __m512 along_x(const Coef& c, __m512 x)
{
    const __m512 a = _mm512_fmadd_ps(c.a0, x, c.a1);
    const __m512 b = _mm512_fmadd_ps(c.b0, _mm512_sub_ps(x, _mm512_set1_ps(1.0f)), c.b1);
    return lerp(fade(x), a, b);
}

// Coefficients of each lane's own cell: x's lattice bytes from q (quantize), y and z split
// here. c: x0, x1, y0, y1, z0, z1 (8-lane halves).
template <int D, bool kPer>
PB_INLINE Coef lane_coefficients(const Regs& R, const __m512d* c, const OctaveArgs& o, const __m512i* q)
{
    __m512i Y, Z = _mm512_setzero_si512();
    const __m512 y = split<kPer>(R, c[2], c[3], o, 1, &Y);
    const __m512 z = D == 3 ? split<kPer>(R, c[4], c[5], o, 2, &Z) : _mm512_setzero_ps();
    return coefficients<D, kPer>(R, cells<kPer>(R, q, o, 0), Y, Z, y, z);
}

// Improved noise of 16 points for S octaves at once (their instructions interleaved, so
// the long dependency chains of one octave overlap the other's), each lane with its own
// cell's coefficients. c: x0, x1, y0, y1, z0, z1 (8-lane halves); octave s at
// c·freq[s] + offset[s] per axis. Range per octave: 3-D [−1.04, 1.04], 2-D [−1, 1] (as
// perlin3/perlin2), within float rounding. kPer: the periodic lattice (cells' pairs take
// the place of X + {0, 1}, Y + {0, 1}, Z + 1).
template <int D, int S, bool kPer>
PB_INLINE void octaves(const Regs& R, const __m512d* c, const OctaveArgs* oa, __m512* out)
{
    __m512i q[S][2], X[S], Y[S], Z[S], g0[S], g1[S];
    __m512 y[S], z[S];
    PB_EACH
    {
        quantize(c[0], c[1], oa[s], 0, q[s]);
        X[s] = cells<kPer>(R, q[s], oa[s], 0);
        Z[s] = g1[s] = _mm512_setzero_si512();
        y[s] = split<kPer>(R, c[2], c[3], oa[s], 1, &Y[s]);
        z[s] = D == 3 ? split<kPer>(R, c[4], c[5], oa[s], 2, &Z[s]) : _mm512_setzero_ps();
    }
    corner_hashes<D, S, kPer>(R, X, Y, Z, g0, g1);
    PB_EACH out[s] = along_x(coefficients_of<D>(R, g0[s], g1[s], y[s], z[s]), fraction(R, q[s]));
}

// Row path: one octave's coefficients for the 16 consecutive cells w … w + 15 of a row
// (y and z the same bits in every lane), kept while later vectors of the row fall inside,
// and the row's y and z split for the octave (the same in every lane, so split once).
struct alignas(64) Window {
    float c[4][16];  // a0, a1, b0, b1 of cell w + j in lane j
    __m512i Y, Z;  // y's and z's lattice bytes (split)
    __m512 y, z;  // y's and z's fractions
    __m512 tab[4];  // yz_tables of y, z
    int64_t w = 0;
    bool valid = false;  // c holds cells w … w + 15 of this row
    bool split = false;  // Y, Z, y, z hold this row's
};

// The window's cells are consecutive unwrapped cells ⌊p⌋ = w + j; cells() wraps them for
// hashing exactly as it wraps a lane's own ⌊p⌋ (q = (w + j)·2^24 has the same bits 24 and
// up), so every coefficient has the bits lane_coefficients gives that cell.
template <int D, bool kPer>
PB_INLINE void fill_window(const Regs& R, const __m512d* c, const OctaveArgs& o, int64_t w, Window* win)
{
    if (!win->split) {
        win->Z = _mm512_setzero_si512();
        win->y = split<kPer>(R, c[2], c[3], o, 1, &win->Y);
        win->z = D == 3 ? split<kPer>(R, c[4], c[5], o, 2, &win->Z) : _mm512_setzero_ps();
        yz_tables<D>(R, win->y, win->z, win->tab);
        win->split = true;
    }
    const __m512i base = _mm512_set1_epi64(w);
    const __m512i q[2] = {_mm512_slli_epi64(_mm512_add_epi64(base, R.iota0), 24),
                          _mm512_slli_epi64(_mm512_add_epi64(base, R.iota8), 24)};
    const Coef cf = coefficients<D, kPer, true>(R, cells<kPer>(R, q, o, 0), win->Y, win->Z, win->y, win->z, win->tab);
    _mm512_store_ps(win->c[0], cf.a0);
    _mm512_store_ps(win->c[1], cf.a1);
    _mm512_store_ps(win->c[2], cf.b0);
    _mm512_store_ps(win->c[3], cf.b1);
    win->w = w;
    win->valid = true;
}

// One octave of 16 points of a row (the caller checked y and z are the same in every lane
// and the window holds this y and z): each lane's coefficients are pulled from the window
// by its cell − w (vpermps); a vector whose cells leave the window starts a new one at its
// lowest cell, and one whose cells span 16 or more takes the lane path.
template <int D, bool kPer>
PB_INLINE __m512 row_octave(const Regs& R, const __m512d* c, const OctaveArgs& o, Window* win)
{
    __m512i q[2];
    quantize(c[0], c[1], o, 0, q);
    const __m512 x = fraction(R, q);
    const __m512i k0 = _mm512_srai_epi64(q[0], 24), k1 = _mm512_srai_epi64(q[1], 24);
    const __m512i sixteen = _mm512_set1_epi64(16);
    __m512i d0 = _mm512_sub_epi64(k0, _mm512_set1_epi64(win->w));
    __m512i d1 = _mm512_sub_epi64(k1, _mm512_set1_epi64(win->w));
    const unsigned inside = _mm512_cmplt_epu64_mask(d0, sixteen) & _mm512_cmplt_epu64_mask(d1, sixteen);
    if (!win->valid || inside != 0xffu) {
        const int64_t lo = _mm512_reduce_min_epi64(_mm512_min_epi64(k0, k1));
        const int64_t hi = _mm512_reduce_max_epi64(_mm512_max_epi64(k0, k1));
        if (hi - lo >= 16)
            return along_x(lane_coefficients<D, kPer>(R, c, o, q), x);
        fill_window<D, kPer>(R, c, o, lo, win);
        d0 = _mm512_sub_epi64(k0, _mm512_set1_epi64(lo));
        d1 = _mm512_sub_epi64(k1, _mm512_set1_epi64(lo));
    }
    const __m512i idx = _mm512_permutex2var_epi32(d0, R.low_dwords, d1);  // cell − w of lanes 0–15
    const Coef cf{
        _mm512_permutexvar_ps(idx, _mm512_load_ps(win->c[0])), _mm512_permutexvar_ps(idx, _mm512_load_ps(win->c[1])),
        _mm512_permutexvar_ps(idx, _mm512_load_ps(win->c[2])), _mm512_permutexvar_ps(idx, _mm512_load_ps(win->c[3]))};
    return along_x(cf, x);
}

PB_INLINE Regs load_regs(const Kernel& k)
{
    Regs R;
    R.p0 = _mm512_loadu_si512(k.perm);
    R.p1 = _mm512_loadu_si512(k.perm + 64);
    R.p2 = _mm512_loadu_si512(k.perm + 128);
    R.p3 = _mm512_loadu_si512(k.perm + 192);
    R.gx = _mm512_load_ps(kConsts.g[0]);
    R.gy = _mm512_load_ps(kConsts.g[1]);
    R.gz = _mm512_load_ps(kConsts.g[2]);
    R.cell_bytes = _mm512_load_si512(kConsts.cell_bytes);
    R.frac_bytes = _mm512_load_si512(kConsts.frac_bytes);
    R.inc01 = _mm512_load_si512(kConsts.inc01);
    R.dup0011 = _mm512_load_si512(kConsts.dup0011);
    R.ones = _mm512_set1_epi8(1);
    R.pair_bytes = _mm512_load_si512(kConsts.pair_bytes);
    R.bcast0 = _mm512_load_si512(kConsts.bcast0);
    R.bcast1 = _mm512_load_si512(kConsts.bcast1);
    R.iota0 = _mm512_set_epi64(7, 6, 5, 4, 3, 2, 1, 0);
    R.iota8 = _mm512_set_epi64(15, 14, 13, 12, 11, 10, 9, 8);
    R.low_dwords = _mm512_set_epi32(30, 28, 26, 24, 22, 20, 18, 16, 14, 12, 10, 8, 6, 4, 2, 0);
    return R;
}

// The octave constants of k in 2^24 fixed point (see OctaveArgs).
void octave_args(const Kernel& k, OctaveArgs* oa)
{
    for (int o = 0; o < k.count; ++o)
        for (int a = 0; a < 3; ++a) {
            oa[o].F[a] = k.freq[o][a] * 16777216.0;
            oa[o].O[a] = k.offset[o][a] * 16777216.0;
            const int64_t cells = k.periodic ? k.period[o][a] : 0;
            oa[o].P[a] = cells > 0 ? static_cast<double>(cells) : 4503599627370496.0;
            oa[o].inv_P[a] = 1.0 / oa[o].P[a];
            oa[o].plain[a] = cells <= 0 || cells % 256 == 0;
        }
}

// sum + Σ weight_o · n_o (|n_o| with k.absolute) for the S octaves from o, in octave order.
template <int D, int S, bool kPer>
PB_INLINE __m512 add_octaves(const Regs& R, const Kernel& k, const OctaveArgs* oa, const __m512d* c, int o, __m512 sum)
{
    __m512 v[S];
    octaves<D, S, kPer>(R, c, oa + o, v);
    PB_EACH
    {
        if (k.absolute)
            v[s] = _mm512_abs_ps(v[s]);
        sum = _mm512_fmadd_ps(_mm512_set1_ps(k.weight[o + s]), v[s], sum);
    }
    return sum;
}

// Σ weight_o · n_o over every octave, three at a time (measured 10 % faster than two at a
// time for 6 octaves; four at a time spills), the rest two or one at a time.
template <int D, bool kPer>
PB_INLINE __m512 octave_sum(const Regs& R, const Kernel& k, const OctaveArgs* oa, const __m512d* c)
{
    __m512 sum = _mm512_setzero_ps();
    int o = 0;
    for (; o + 3 <= k.count; o += 3)
        sum = add_octaves<D, 3, kPer>(R, k, oa, c, o, sum);
    if (k.count - o == 2)
        sum = add_octaves<D, 2, kPer>(R, k, oa, c, o, sum);
    else if (k.count - o == 1)
        sum = add_octaves<D, 1, kPer>(R, k, oa, c, o, sum);
    return sum;
}

// Whether y (and z in 3-D) have the same bits in all 16 lanes: a vector of a row.
template <int D>
PB_INLINE bool same_yz(const __m512d* c)
{
    const int last = D == 3 ? 6 : 4;
    unsigned eq = 0xffu;
    for (int a = 2; a < last; a += 2) {
        const __m512i first = _mm512_broadcastq_epi64(_mm512_castsi512_si128(_mm512_castpd_si512(c[a])));
        eq &= _mm512_cmpeq_epi64_mask(_mm512_castpd_si512(c[a]), first) &
              _mm512_cmpeq_epi64_mask(_mm512_castpd_si512(c[a + 1]), first);
    }
    return eq == 0xffu;
}

// The row's state: one window per octave, valid for the y and z bits in `key`.
struct Row {
    Window win[kMaxOctaves + 1];
    uint64_t key[2] = {};
    bool keyed = false;
};

// octave_sum for a vector of a row (same_yz): the same sum, in octave order, of the same
// per-point values, with the coefficients taken from the row's windows.
template <int D, bool kPer>
PB_INLINE __m512 row_octave_sum(const Regs& R, const Kernel& k, const OctaveArgs* oa, const __m512d* c, Row* row)
{
    uint64_t key[2];
    std::memcpy(&key[0], &c[2], sizeof key[0]);  // lane 0 of y and of z
    std::memcpy(&key[1], &c[4], sizeof key[1]);
    if (!row->keyed || key[0] != row->key[0] || key[1] != row->key[1]) {
        for (int o = 0; o < k.count; ++o)
            row->win[o].valid = row->win[o].split = false;
        row->key[0] = key[0];
        row->key[1] = key[1];
        row->keyed = true;
    }
    __m512 sum = _mm512_setzero_ps();
    for (int o = 0; o < k.count; ++o) {
        __m512 v = row_octave<D, kPer>(R, c, oa[o], &row->win[o]);
        if (k.absolute)
            v = _mm512_abs_ps(v);
        sum = _mm512_fmadd_ps(_mm512_set1_ps(k.weight[o]), v, sum);
    }
    return sum;
}

// Lanes where |c|·top + pad < limit: false for NaN and ±Inf (ordered compare).
PB_INLINE __mmask8 in_fast_range(__m512d c, __m512d top, __m512d pad, __m512d limit)
{
    return _mm512_cmp_pd_mask(_mm512_add_pd(_mm512_mul_pd(_mm512_abs_pd(c), top), pad), limit, _CMP_LT_OQ);
}

template <int D, bool kPer>
PB_TARGET void run_dims(const Kernel& k, const double* x, const double* y, const double* z, size_t n, double* out)
{
    const Regs R = load_regs(k);
    OctaveArgs oa[kMaxOctaves + 1];
    octave_args(k, oa);
    const __m512d top = _mm512_set1_pd(k.top_freq), pad = _mm512_set1_pd(512.0);
    const __m512d limit = _mm512_set1_pd(274877906944.0);  // 2^38: q = p·2^24 stays below 2^62
    Row row;
    for (size_t i = 0; i < n; i += 16) {
        const size_t m = std::min<size_t>(16, n - i);
        const __mmask16 lanes = static_cast<__mmask16>(m == 16 ? 0xffffu : (1u << m) - 1);
        const __mmask8 l0 = static_cast<__mmask8>(lanes), l1 = static_cast<__mmask8>(lanes >> 8);
        __m512d c[6];
        c[0] = _mm512_maskz_loadu_pd(l0, x + i);
        c[1] = _mm512_maskz_loadu_pd(l1, x + i + 8);
        c[2] = _mm512_maskz_loadu_pd(l0, y + i);
        c[3] = _mm512_maskz_loadu_pd(l1, y + i + 8);
        if (D == 3 && z) {
            c[4] = _mm512_maskz_loadu_pd(l0, z + i);
            c[5] = _mm512_maskz_loadu_pd(l1, z + i + 8);
        } else {
            c[4] = c[5] = _mm512_setzero_pd();
        }
        // Lanes whose scaled point could reach 2^38 (or are not finite): exact path below.
        // One ordered compare per axis (a max of the axes would drop a NaN: max_pd
        // returns its second operand when the first is NaN).
        __mmask8 ok0 = in_fast_range(c[0], top, pad, limit) & in_fast_range(c[2], top, pad, limit);
        __mmask8 ok1 = in_fast_range(c[1], top, pad, limit) & in_fast_range(c[3], top, pad, limit);
        if (D == 3) {
            ok0 &= in_fast_range(c[4], top, pad, limit);
            ok1 &= in_fast_range(c[5], top, pad, limit);
        }
        // Out-of-range lanes compute garbage harmlessly (every index is a byte); zero them
        // so nothing overflows.
        const __mmask8 z0 = ok0 & l0, z1 = ok1 & l1;
        for (int a = 0; a < 6; a += 2) {
            c[a] = _mm512_maskz_mov_pd(z0, c[a]);
            c[a + 1] = _mm512_maskz_mov_pd(z1, c[a + 1]);
        }
        const __m512 sum =
            same_yz<D>(c) ? row_octave_sum<D, kPer>(R, k, oa, c, &row) : octave_sum<D, kPer>(R, k, oa, c);
        _mm512_mask_storeu_pd(out + i, l0, _mm512_cvtps_pd(_mm512_castps512_ps256(sum)));
        _mm512_mask_storeu_pd(out + i + 8, l1, _mm512_cvtps_pd(_mm512_extractf32x8_ps(sum, 1)));
        unsigned bad = lanes & ~(static_cast<unsigned>(ok0) | static_cast<unsigned>(ok1) << 8);
        while (bad) {
            const unsigned j = static_cast<unsigned>(__builtin_ctz(bad));
            bad &= bad - 1;
            out[i + j] = k.exact(k.ctx, x[i + j], y[i + j], z ? z[i + j] : 0.0);
        }
    }
}

}  // namespace

bool cpu_supported()
{
    static const bool ok = [] {
        __builtin_cpu_init();
        return __builtin_cpu_supports("avx512f") && __builtin_cpu_supports("avx512bw") &&
               __builtin_cpu_supports("avx512dq") && __builtin_cpu_supports("avx512vl") &&
               __builtin_cpu_supports("avx512vbmi");
    }();
    return ok;
}

void run(const Kernel& k, const double* x, const double* y, const double* z, size_t n, double* out)
{
    if (k.count <= 0) {
        std::fill(out, out + n, 0.0);
        return;
    }
    if (k.dims == 3)
        k.periodic ? run_dims<3, true>(k, x, y, z, n, out) : run_dims<3, false>(k, x, y, z, n, out);
    else
        k.periodic ? run_dims<2, true>(k, x, y, z, n, out) : run_dims<2, false>(k, x, y, z, n, out);
}

}  // namespace procbake::fastnoise
