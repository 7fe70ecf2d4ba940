// Vector kernels of noise_batch.h (the exact path). Compiled once per instruction set by
// Highway's foreach_target; noise_dispatch.cpp holds the public functions, which call the
// dispatchers at the end of this file. Building blocks: noise_simd-inl.h.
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
// exact mod 256). Tables are 768 KiB per seed (in one 2 MiB huge page, noise_tables.h),
// built once and cached.
#undef HWY_TARGET_INCLUDE
#define HWY_TARGET_INCLUDE "noise_batch.cpp"
#define HWY_COMPILE_ALL_ATTAINABLE  // the scalar emulation too, so tests can compare every target
#include <hwy/foreach_target.h>  // IWYU pragma: keep
#include <hwy/highway.h>

#include <algorithm>
#include <cstring>

#include "engine/lut.h"
#include "noise_dispatch.h"
#include "noise_simd-inl.h"

#ifndef PROCBAKE_GROUP
#define PROCBAKE_GROUP 3
#endif

HWY_BEFORE_NAMESPACE();
namespace procbake::HWY_NAMESPACE {

// Octave i's point P·freq_i + offset_i on axis c.
HWY_INLINE VF octave_point(const Octaves& t, int i, int c, VF p)
{
    const DF df;
    return hn::Add(hn::Mul(p, hn::Set(df, t.freq[i][c])), hn::Set(df, t.offset[i][c]));
}

// Octave i's noise at P·freq_i + offset_i.
template <bool kPeriodic, bool kThree, bool kSmall>
HWY_INLINE VF octave(const batch::FractalArgs& a, int i, VF x, VF y, VF z)
{
    const Octaves& t = *a.t;
    const VF px = octave_point(t, i, 0, x), py = octave_point(t, i, 1, y);
    if (kPeriodic) {
        const auto& c = t.period[i];
        if (kThree)
            return perlin3v_periodic(*a.tables, px, py, octave_point(t, i, 2, z), axis_period(c[0]), axis_period(c[1]),
                                     axis_period(c[2]));
        return perlin2v_periodic(*a.tables, px, py, axis_period(c[0]), axis_period(c[1]));
    }
    if (kThree)
        return perlin3v<kSmall>(*a.tables, px, py, octave_point(t, i, 2, z));
    return perlin2v<kSmall>(*a.tables, px, py);
}

// The split of one octave's point on one axis, periodic or not; false where the
// periodic pair is not (c, c + 1 mod 256) in every lane (a seam: see no_seam). An
// aperiodic axis of a periodic table, or a period that is a multiple of 256, has no
// seam and its index (⌊p⌋ mod P) & 255 is ⌊p⌋ & 255: the plain split gives the same
// bits (|p| < 2^51 below the periodic kernels' bound, split's kSmall condition).
template <bool kPeriodic, bool kSmall>
HWY_INLINE bool split_axis(const Octaves& t, int i, int axis, VF p, VI* cell, VF* frac)
{
    const int64_t cells = kPeriodic ? t.period[i][axis] : 0;
    if (!kPeriodic || cells <= 0 || cells % 256 == 0) {
        split<kPeriodic || kSmall>(p, cell, frac);
        return true;
    }
    VI c1;
    split_periodic(p, axis_period(t.period[i][axis]), cell, &c1, frac);
    return no_seam(*cell, c1);
}

// The noise of octaves i … i + S − 1 into n[i …], evaluated together (perlin3v_cells /
// perlin2v_cells), bit-identical to S calls of octave(): the same splits, and where a
// periodic vector meets a seam in any of the S octaves, octave() for each of them.
template <bool kPeriodic, bool kThree, bool kSmall, int S>
HWY_INLINE void octave_group(const batch::FractalArgs& a, int i, VF x, VF y, VF z, VF* n)
{
    const Octaves& t = *a.t;
    Cell c[S];
    bool plain = true;
    PROCBAKE_EACH
    {
        const int o = i + s;
        plain &= split_axis<kPeriodic, kSmall>(t, o, 0, octave_point(t, o, 0, x), &c[s].X, &c[s].x);
        plain &= split_axis<kPeriodic, kSmall>(t, o, 1, octave_point(t, o, 1, y), &c[s].Y, &c[s].y);
        if (kThree)
            plain &= split_axis<kPeriodic, kSmall>(t, o, 2, octave_point(t, o, 2, z), &c[s].Z, &c[s].z);
    }
    if (kPeriodic && !plain) {
        PROCBAKE_EACH n[i + s] = octave<kPeriodic, kThree, kSmall>(a, i + s, x, y, z);
        return;
    }
    if (kThree)
        perlin3v_cells<S>(*a.tables, c, n + i);
    else
        perlin2v_cells<S>(*a.tables, c, n + i);
}

// Every octave's noise n[0 … count − 1], PROCBAKE_GROUP octaves at a time (independent,
// so their gathers and chains overlap), the rest one by one.
template <bool kPeriodic, bool kThree, bool kSmall>
HWY_INLINE void octave_values(const batch::FractalArgs& a, VF x, VF y, VF z, VF* n)
{
    const int count = a.t->count;
    int i = 0;
    for (; i + PROCBAKE_GROUP <= count; i += PROCBAKE_GROUP)
        octave_group<kPeriodic, kThree, kSmall, PROCBAKE_GROUP>(a, i, x, y, z, n);
    for (; i < count; ++i)
        n[i] = octave<kPeriodic, kThree, kSmall>(a, i, x, y, z);
}

// One vector of eval_fractal(kind, …) for the kinds is_octave_sum() accepts (fractal_impl.h), Perlin basis.
template <bool kPeriodic, bool kThree, bool kSmall>
HWY_INLINE VF fractal_vec(const batch::FractalArgs& a, VF x, VF y, VF z)
{
    const DF df;
    const Octaves& t = *a.t;
    VF n[kMaxOctaves + 1];
    octave_values<kPeriodic, kThree, kSmall>(a, x, y, z, n);
#define PROCBAKE_N(i) n[i]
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

// floor(c) mod n for a lattice coordinate c (integral, |c| < 2^51) and an integer
// 1 ≤ n < 2^31, exact: lut_wrap's value. The quotient p = c·fl(1/n) is c/n times
// (1 + ε), |ε| < 2^-52 + 2^-106, so |p − c/n| < |c/n|·2^-51.99 < 1/n. Where c/n is not
// an integer its distance to the next integer is at least 1/n, so floor(p) = floor(c/n);
// where c = k·n, p may fall just below k, and r = c − n·floor(p) = n instead of 0. So one
// correction (r == n → 0), not wrap()'s two (r < 0 cannot happen here).
HWY_INLINE VF lut_cell(VF c, VF n, VF inv_n)
{
    const VF r = hn::Sub(c, hn::Mul(n, floor_exact(hn::Mul(c, inv_n))));
    return hn::IfThenZeroElse(hn::Eq(r, n), r);
}

// sample_lut over n points, any N_x × N_y: the same operations in the same order (floor,
// fraction, the wrap as an exact remainder, the four products summed left to right, no
// FMA), so every lane equals sample_lut bit for bit. Vectors holding a coordinate with
// |s| ≥ 2^51 (where sample_lut's lattice_floor may reduce) or NaN go scalar.
// Per vector: one index j0·N_x + i0 converted once; the other three corners are integer
// offsets from it (+1 or 1 − N_x across the last column, +N_x or −(N_y − 1)·N_x across
// the last row).
void SampleLutBatch(const LutTile& t, const double* x, const double* y, size_t n, double* out)
{
    const DF df;
    const DI di;
    const size_t N = hn::Lanes(df);
    const double scale_x = t.size_x / t.period_x, scale_y = t.size_y / t.period_y;
    const double* vals = t.values.data();
    const int64_t nx = t.size_x, ny = t.size_y;
    const VF vsx = hn::Set(df, scale_x), vsy = hn::Set(df, scale_y), half = hn::Set(df, 0.5), one = hn::Set(df, 1.0),
             big = hn::Set(df, 2251799813685248.0);  // 2^51
    const VF nxv = hn::Set(df, static_cast<double>(nx)), nyv = hn::Set(df, static_cast<double>(ny));
    const VF inx = hn::Set(df, 1.0 / nx), iny = hn::Set(df, 1.0 / ny);
    const VF last_x = hn::Set(df, static_cast<double>(nx - 1)), last_y = hn::Set(df, static_cast<double>(ny - 1));
    const VI step_x = hn::Set(di, 1), wrap_x = hn::Set(di, 1 - nx);
    const VI step_y = hn::Set(di, nx), wrap_y = hn::Set(di, -(ny - 1) * nx);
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
        const VF i0 = lut_cell(fx, nxv, inx), j0 = lut_cell(fy, nyv, iny);
        // Exact: j0·N_x + i0 < N_x·N_y.
        const VI ia = hn::ConvertTo(di, hn::Add(hn::Mul(j0, nxv), i0));
        const VI dx = hn::IfThenElse(hn::RebindMask(di, hn::Eq(i0, last_x)), wrap_x, step_x);
        const VI dy = hn::IfThenElse(hn::RebindMask(di, hn::Eq(j0, last_y)), wrap_y, step_y);
        const VI ic = hn::Add(ia, dy);
        const VF a = hn::GatherIndex(df, vals, ia);
        const VF b = hn::GatherIndex(df, vals, hn::Add(ia, dx));
        const VF c = hn::GatherIndex(df, vals, ic);
        const VF d = hn::GatherIndex(df, vals, hn::Add(ic, dx));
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
namespace procbake {

HWY_EXPORT(FractalBatch);
HWY_EXPORT(Perlin3Batch);
HWY_EXPORT(Perlin2Batch);
HWY_EXPORT(SampleLutBatch);

namespace batch {

void fractal_simd(const FractalArgs& a)
{
    HWY_DYNAMIC_DISPATCH(FractalBatch)(a);
}
void perlin3_simd(const Tables& tb, const double* x, const double* y, const double* z, size_t n, double* out)
{
    HWY_DYNAMIC_DISPATCH(Perlin3Batch)(tb, x, y, z, n, out);
}
void perlin2_simd(const Tables& tb, const double* x, const double* y, size_t n, double* out)
{
    HWY_DYNAMIC_DISPATCH(Perlin2Batch)(tb, x, y, n, out);
}
void sample_lut_simd(const LutTile& t, const double* x, const double* y, size_t n, double* out)
{
    HWY_DYNAMIC_DISPATCH(SampleLutBatch)(t, x, y, n, out);
}

}  // namespace batch
}  // namespace procbake
#endif  // HWY_ONCE
