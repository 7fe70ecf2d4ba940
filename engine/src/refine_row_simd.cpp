// compose_run and bilinear_row (refine_row_simd.h), one copy per instruction set by
// Highway's foreach_target; the dispatchers are at the end of the file. In compose_run
// lane j is sample j of the run; a corner's constants are broadcast, so the only loads
// are the weights, f2 and p.
#undef HWY_TARGET_INCLUDE
#define HWY_TARGET_INCLUDE "refine_row_simd.cpp"
#include <hwy/foreach_target.h>  // IWYU pragma: keep
#include <hwy/highway.h>

#include <algorithm>

#include "engine/sample.h"
#include "refine_row_simd.h"

HWY_BEFORE_NAMESPACE();
namespace procbake::HWY_NAMESPACE {
namespace hn = hwy::HWY_NAMESPACE;
using DF = hn::ScalableTag<double>;
using VF = hn::Vec<DF>;

// One vector of samples; each line mirrors ramp_color, blend_uniform / blend_nonuniform
// and the accumulation of compose_sample operation for operation.
HWY_INLINE void compose_vec(const RunCorner* corner, VF wk[4], VF f2, bool uniform, const double* const p[4], VF* acc,
                            VF* bump)
{
    const DF d;
    const VF one = hn::Set(d, 1.0), half = hn::Set(d, 0.5);
    for (int k = 0; k < 4; ++k) {
        const RunCorner& q = corner[k];
        VF T[3] = {hn::Set(d, q.t[0]), hn::Set(d, q.t[1]), hn::Set(d, q.t[2])};
        if (q.blends) {
            const VF pv = hn::LoadU(d, p[k]);
            const Ramp& r = *q.ramp;
            const VF c = hn::Set(d, q.c);
            VF F[3];
            if (r.tinted) {
                const VF kk = hn::Add(hn::Set(d, r.lo), hn::Mul(hn::Set(d, r.hi - r.lo), pv));
                for (int ch = 0; ch < 3; ++ch)
                    F[ch] = hn::Mul(hn::Set(d, q.t[ch]), kk);
            } else {
                for (int ch = 0; ch < 3; ++ch)
                    F[ch] = hn::Add(hn::Set(d, r.c0[ch]), hn::Mul(hn::Set(d, r.c1[ch] - r.c0[ch]), pv));
            }
            if (uniform) {
                const VF keep = hn::Set(d, 1 - q.c);
                for (int ch = 0; ch < 3; ++ch)
                    T[ch] = hn::Add(hn::Mul(T[ch], keep), hn::Mul(F[ch], c));
            } else {
                const VF keep = hn::Sub(one, hn::Mul(c, f2));
                for (int ch = 0; ch < 3; ++ch)
                    T[ch] = hn::Add(hn::Mul(T[ch], keep), hn::Mul(hn::Mul(F[ch], c), f2));
            }
            *bump = hn::Add(*bump, hn::Mul(hn::Mul(hn::Mul(wk[k], c), f2), hn::Sub(pv, half)));
        }
        for (int ch = 0; ch < 3; ++ch)
            acc[ch] = hn::Add(acc[ch], hn::Mul(wk[k], T[ch]));
        acc[3] = hn::Add(acc[3], hn::Mul(wk[k], hn::Set(d, q.t[3])));
    }
}

void ComposeRun(const RunCorner* corner, const double* w, const double* f2, size_t n, bool uniform, double* rgba,
                double* bump)
{
    const DF d;
    const size_t N = hn::Lanes(d);
    constexpr size_t kMaxLanes = HWY_MAX_BYTES / sizeof(double);
    // The last partial vector goes through padded copies (lane 0 repeated), so every
    // sample takes the same vector arithmetic.
    HWY_ALIGN double wpad[4 * kMaxLanes], f2pad[kMaxLanes], ppad[4][kMaxLanes];
    HWY_ALIGN double opad[4 * kMaxLanes], bpad[kMaxLanes];
    for (size_t i = 0; i < n; i += N) {
        const size_t m = std::min(N, n - i);
        const double* wp = w + 4 * i;
        const double* fp = f2 + i;
        const double* p[4];
        for (int k = 0; k < 4; ++k)
            p[k] = corner[k].blends ? corner[k].p + i : nullptr;
        if (m < N) {
            for (size_t j = 0; j < N; ++j) {
                const size_t s = j < m ? j : 0;
                for (int k = 0; k < 4; ++k) {
                    wpad[4 * j + k] = wp[4 * s + k];
                    if (p[k])
                        ppad[k][j] = p[k][s];
                }
                f2pad[j] = fp[s];
            }
            wp = wpad;
            fp = f2pad;
            for (int k = 0; k < 4; ++k)
                p[k] = p[k] ? ppad[k] : nullptr;
        }
        VF wk[4];
        hn::LoadInterleaved4(d, wp, wk[0], wk[1], wk[2], wk[3]);
        VF acc[4] = {hn::Zero(d), hn::Zero(d), hn::Zero(d), hn::Zero(d)};
        VF b = hn::Zero(d);
        compose_vec(corner, wk, hn::LoadU(d, fp), uniform, p, acc, &b);
        double* o = m < N ? opad : rgba + 4 * i;
        hn::StoreInterleaved4(acc[0], acc[1], acc[2], acc[3], d, o);
        if (bump)
            hn::StoreU(b, d, m < N ? bpad : bump + i);
        if (m < N) {
            std::copy(opad, opad + 4 * m, rgba + 4 * i);
            if (bump)
                std::copy(bpad, bpad + m, bump + i);
        }
    }
}

// bilinear_row: lane j is sample i + j; hn::Floor is floor (roundpd toward −∞, the
// bits of std::floor and so of fast_floor); the tail goes through the scalar functions.
void BilinearRow(const double* u, const double* v, size_t n, double* w, double* fx, double* fy)
{
    const DF d;
    const size_t N = hn::Lanes(d);
    const VF half = hn::Set(d, 0.5), one = hn::Set(d, 1.0);
    size_t i = 0;
    for (; i + N <= n; i += N) {
        const VF sx = hn::Sub(hn::LoadU(d, u + i), half), sy = hn::Sub(hn::LoadU(d, v + i), half);
        const VF flx = hn::Floor(sx), fly = hn::Floor(sy);
        const VF tx = hn::Sub(sx, flx), ty = hn::Sub(sy, fly);
        const VF ux = hn::Sub(one, tx), uy = hn::Sub(one, ty);
        hn::StoreInterleaved4(hn::Mul(ux, uy), hn::Mul(tx, uy), hn::Mul(ux, ty), hn::Mul(tx, ty), d, w + 4 * i);
        hn::StoreU(flx, d, fx + i);
        hn::StoreU(fly, d, fy + i);
    }
    for (; i < n; ++i) {
        const double sx = u[i] - 0.5, sy = v[i] - 0.5;
        fx[i] = fast_floor(sx);
        fy[i] = fast_floor(sy);
        const auto wi = bilinear_weights(sx - fx[i], sy - fy[i]);
        for (int k = 0; k < 4; ++k)
            w[4 * i + k] = wi[k];
    }
}

}  // namespace procbake::HWY_NAMESPACE
HWY_AFTER_NAMESPACE();

#if HWY_ONCE
namespace procbake {

HWY_EXPORT(ComposeRun);
HWY_EXPORT(BilinearRow);

void compose_run(const RunCorner corner[4], const double* w, const double* f2, size_t n, bool uniform, double* rgba,
                 double* bump)
{
    HWY_DYNAMIC_DISPATCH(ComposeRun)(corner, w, f2, n, uniform, rgba, bump);
}

void bilinear_row(const double* u, const double* v, size_t n, double* w, double* fx, double* fy)
{
    HWY_DYNAMIC_DISPATCH(BilinearRow)(u, v, n, w, fx, fy);
}

}  // namespace procbake
#endif  // HWY_ONCE
