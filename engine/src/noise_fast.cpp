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
// Measured |fast − exact| ≤ 1.8e-7 over 10⁶ points (tests/engine/noise_fast_test.cpp;
// contract 1e-6 × the octave amplitudes' sum).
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

template <bool kPer>
PB_INLINE __m512 split(const Regs& R, __m512d a0, __m512d a1, const OctaveArgs& o, int axis, __m512i* cell)
{
    const __m512d F = _mm512_set1_pd(o.F[axis]), O = _mm512_set1_pd(o.O[axis]);
    const __m512i q0 = _mm512_cvtpd_epi64(_mm512_add_pd(_mm512_mul_pd(a0, F), O));
    const __m512i q1 = _mm512_cvtpd_epi64(_mm512_add_pd(_mm512_mul_pd(a1, F), O));
    if (kPer && o.plain[axis]) {
        *cell = _mm512_add_epi8(_mm512_permutex2var_epi8(q0, R.cell_bytes, q1), R.inc01);  // [c, c+1, c, c+1]
    } else if constexpr (kPer) {
        const __m512d P = _mm512_set1_pd(o.P[axis]), inv_P = _mm512_set1_pd(o.inv_P[axis]);
        *cell = _mm512_permutex2var_epi8(periodic_pair(q0, P, inv_P), R.pair_bytes, periodic_pair(q1, P, inv_P));
    } else {
        *cell = _mm512_permutex2var_epi8(q0, R.cell_bytes, q1);
    }
    const __m512i f = _mm512_maskz_permutex2var_epi8(0x7777777777777777ull, q0, R.frac_bytes, q1);
    return _mm512_mul_ps(_mm512_cvtepi32_ps(f), _mm512_set1_ps(1.0f / 16777216.0f));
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

// Gradient of hash byte (low 4 bits of each dword of h) dotted with (x, y, z).
PB_INLINE __m512 grad3(const Regs& R, __m512i h, __m512 x, __m512 y, __m512 z)
{
    return _mm512_fmadd_ps(
        _mm512_permutexvar_ps(h, R.gx), x,
        _mm512_fmadd_ps(_mm512_permutexvar_ps(h, R.gy), y, _mm512_mul_ps(_mm512_permutexvar_ps(h, R.gz), z)));
}

PB_INLINE __m512 grad2(const Regs& R, __m512i h, __m512 x, __m512 y)
{
    return _mm512_fmadd_ps(_mm512_permutexvar_ps(h, R.gx), x, _mm512_mul_ps(_mm512_permutexvar_ps(h, R.gy), y));
}

#define PB_EACH _Pragma("GCC unroll 4") for (int s = 0; s < S; ++s)

// Improved noise of 16 points for S octaves at once (their instructions interleaved, so
// the long dependency chains of one octave overlap the other's). c: x0, x1, y0, y1, z0,
// z1 (8-lane halves); octave s at c·freq[s] + offset[s] per axis. Range per octave: 3-D
// [−1.04, 1.04], 2-D [−1, 1] (as perlin3/perlin2), within float rounding. kPer: the
// periodic lattice (split's cell pairs take the place of X + {0, 1}, Y + {0, 1}, Z + 1).
template <int D, int S, bool kPer>
PB_INLINE void octaves(const Regs& R, const __m512d* c, const OctaveArgs* oa, __m512* out)
{
    const __m512 one = _mm512_set1_ps(1.0f);
    __m512i X[S], Y[S], Z[S], h[S];
    __m512 x[S], y[S], z[S];
    PB_EACH
    {
        x[s] = split<kPer>(R, c[0], c[1], oa[s], 0, &X[s]);
        y[s] = split<kPer>(R, c[2], c[3], oa[s], 1, &Y[s]);
        if constexpr (D == 3)
            z[s] = split<kPer>(R, c[4], c[5], oa[s], 2, &Z[s]);
    }
    if constexpr (!kPer) {
        PB_EACH X[s] = _mm512_add_epi8(X[s], R.inc01);  // [X, X+1, X, X+1]
        PB_EACH Y[s] = _mm512_add_epi8(Y[s], R.inc01);
    }
    // [A, A+1, B, B+1] with A = p[X] + Y, B = p[X+1] + Y (mod 256), then their p[·].
    PB_EACH h[s] = lookup(R, X[s]);
    PB_EACH h[s] = _mm512_add_epi8(_mm512_shuffle_epi8(h[s], R.dup0011), Y[s]);
    PB_EACH h[s] = lookup(R, h[s]);  // [p[A], p[A+1], p[B], p[B+1]]
    if constexpr (D == 2) {
        // z = 0: AA = p[A], AB = p[A+1], BA = p[B], BB = p[B+1]; corner hashes p[·].
        PB_EACH h[s] = lookup(R, h[s]);
        PB_EACH
        {
            const __m512 u = fade(x[s]), v = fade(y[s]);
            const __m512 x1 = _mm512_sub_ps(x[s], one), y1 = _mm512_sub_ps(y[s], one);
            const __m512i g = h[s];
            out[s] =
                lerp(v, lerp(u, grad2(R, g, x[s], y[s]), grad2(R, _mm512_srli_epi32(g, 16), x1, y[s])),
                     lerp(u, grad2(R, _mm512_srli_epi32(g, 8), x[s], y1), grad2(R, _mm512_srli_epi32(g, 24), x1, y1)));
        }
    } else {
        __m512i g0[S], g1[S];
        if constexpr (kPer) {
            PB_EACH g0[s] = lookup(R, _mm512_add_epi8(h[s], _mm512_shuffle_epi8(Z[s], R.bcast0)));
            PB_EACH g1[s] = lookup(R, _mm512_add_epi8(h[s], _mm512_shuffle_epi8(Z[s], R.bcast1)));
        } else {
            PB_EACH h[s] = _mm512_add_epi8(h[s], Z[s]);  // [AA, AB, BA, BB]
            PB_EACH g0[s] = lookup(R, h[s]);  // hashes of the z0 face
            PB_EACH g1[s] = lookup(R, _mm512_add_epi8(h[s], R.ones));  // [AA+1, AB+1, BA+1, BB+1]
        }
        __m512 u[S], v[S], near[S];
        PB_EACH
        {
            u[s] = fade(x[s]);
            v[s] = fade(y[s]);
            const __m512 x1 = _mm512_sub_ps(x[s], one), y1 = _mm512_sub_ps(y[s], one);
            const __m512i g = g0[s];
            near[s] = lerp(
                v[s], lerp(u[s], grad3(R, g, x[s], y[s], z[s]), grad3(R, _mm512_srli_epi32(g, 16), x1, y[s], z[s])),
                lerp(u[s], grad3(R, _mm512_srli_epi32(g, 8), x[s], y1, z[s]),
                     grad3(R, _mm512_srli_epi32(g, 24), x1, y1, z[s])));
        }
        PB_EACH
        {
            const __m512 x1 = _mm512_sub_ps(x[s], one), y1 = _mm512_sub_ps(y[s], one);
            const __m512 z1 = _mm512_sub_ps(z[s], one);
            const __m512i g = g1[s];
            const __m512 far =
                lerp(v[s], lerp(u[s], grad3(R, g, x[s], y[s], z1), grad3(R, _mm512_srli_epi32(g, 16), x1, y[s], z1)),
                     lerp(u[s], grad3(R, _mm512_srli_epi32(g, 8), x[s], y1, z1),
                          grad3(R, _mm512_srli_epi32(g, 24), x1, y1, z1)));
            out[s] = lerp(fade(z[s]), near[s], far);
        }
    }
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

template <int D, bool kPer>
PB_TARGET void run_dims(const Kernel& k, const double* x, const double* y, const double* z, size_t n, double* out)
{
    const Regs R = load_regs(k);
    OctaveArgs oa[kMaxOctaves + 1];
    octave_args(k, oa);
    const __m512d top = _mm512_set1_pd(k.top_freq), pad = _mm512_set1_pd(512.0);
    const __m512d limit = _mm512_set1_pd(274877906944.0);  // 2^38: q = p·2^24 stays below 2^62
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
        __m512d m0 = _mm512_max_pd(_mm512_abs_pd(c[0]), _mm512_abs_pd(c[2]));
        __m512d m1 = _mm512_max_pd(_mm512_abs_pd(c[1]), _mm512_abs_pd(c[3]));
        if (D == 3) {
            m0 = _mm512_max_pd(m0, _mm512_abs_pd(c[4]));
            m1 = _mm512_max_pd(m1, _mm512_abs_pd(c[5]));
        }
        const __mmask8 ok0 = _mm512_cmp_pd_mask(_mm512_add_pd(_mm512_mul_pd(m0, top), pad), limit, _CMP_LT_OQ);
        const __mmask8 ok1 = _mm512_cmp_pd_mask(_mm512_add_pd(_mm512_mul_pd(m1, top), pad), limit, _CMP_LT_OQ);
        // Out-of-range lanes compute garbage harmlessly (every index is a byte); zero them
        // so nothing overflows.
        const __mmask8 z0 = ok0 & l0, z1 = ok1 & l1;
        for (int a = 0; a < 6; a += 2) {
            c[a] = _mm512_maskz_mov_pd(z0, c[a]);
            c[a + 1] = _mm512_maskz_mov_pd(z1, c[a + 1]);
        }
        const __m512 sum = octave_sum<D, kPer>(R, k, oa, c);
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
