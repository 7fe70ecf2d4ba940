// The row form of sample.h's eq. 2 weights (fractal_weights_row), one copy per
// instruction set by Highway's foreach_target; the dispatcher is at the end of the file.
// Every lane computes the scalar fractal_weights' operations in the same order (separate
// multiplies and adds; the build has -ffp-contract=off), so the results are those bits on
// every target.
#undef HWY_TARGET_INCLUDE
#define HWY_TARGET_INCLUDE "sample_simd.cpp"
#include <hwy/foreach_target.h>  // IWYU pragma: keep
#include <hwy/highway.h>

#include <array>

#include "engine/sample.h"

HWY_BEFORE_NAMESPACE();
namespace procbake::HWY_NAMESPACE {
namespace hn = hwy::HWY_NAMESPACE;

// fractal_weights of sample.cpp on N samples at once: lane j holds sample j, and the
// four corners are four vectors (de-interleaved from the 4-per-sample layout), so the
// per-sample sum Σ w_k·r_k is lane-wise in the reference's order 0 + w0r0 + w1r1 + ….
void FractalWeightsRow(double* w, const double* R, size_t count, double r_min, double amplitude)
{
    using DF = hn::ScalableTag<double>;
    using VF = hn::Vec<DF>;
    const DF d;
    const size_t N = hn::Lanes(d);
    // r = r_min + (1 − r_min)·((1 − a) + a·R), the constants as the scalar code forms them.
    const VF v_rmin = hn::Set(d, r_min), v_span = hn::Set(d, 1.0 - r_min);
    const VF v_base = hn::Set(d, 1.0 - amplitude), v_amp = hn::Set(d, amplitude);
    const VF v_eps = hn::Set(d, 1e-12), v_zero = hn::Zero(d);
    size_t i = 0;
    for (; i + N <= count; i += N) {
        VF w0, w1, w2, w3, R0, R1, R2, R3;
        hn::LoadInterleaved4(d, w + 4 * i, w0, w1, w2, w3);
        hn::LoadInterleaved4(d, R + 4 * i, R0, R1, R2, R3);
        auto reweight = [&](VF wk, VF Rk) {
            return hn::Mul(wk, hn::Add(v_rmin, hn::Mul(v_span, hn::Add(v_base, hn::Mul(v_amp, Rk)))));
        };
        const VF r0 = reweight(w0, R0), r1 = reweight(w1, R1), r2 = reweight(w2, R2), r3 = reweight(w3, R3);
        const VF sum = hn::Add(hn::Add(hn::Add(hn::Add(v_zero, r0), r1), r2), r3);
        // 0/0 guard of eq. 2: keep the bilinear weights where !(sum ≥ 1e-12), NaN included.
        const auto ok = hn::Ge(sum, v_eps);
        hn::StoreInterleaved4(hn::IfThenElse(ok, hn::Div(r0, sum), w0), hn::IfThenElse(ok, hn::Div(r1, sum), w1),
                              hn::IfThenElse(ok, hn::Div(r2, sum), w2), hn::IfThenElse(ok, hn::Div(r3, sum), w3), d,
                              w + 4 * i);
    }
    for (; i < count; ++i) {
        std::array<double, 4> wi{w[4 * i], w[4 * i + 1], w[4 * i + 2], w[4 * i + 3]};
        std::array<double, 4> Ri{R[4 * i], R[4 * i + 1], R[4 * i + 2], R[4 * i + 3]};
        wi = fractal_weights(wi, Ri, r_min, amplitude);
        for (int k = 0; k < 4; ++k)
            w[4 * i + k] = wi[k];
    }
}

}  // namespace procbake::HWY_NAMESPACE
HWY_AFTER_NAMESPACE();

#if HWY_ONCE
namespace procbake {

HWY_EXPORT(FractalWeightsRow);

void fractal_weights_row(double* w, const double* R, size_t count, double r_min, double amplitude)
{
    // amplitude 0 gives exactly bilinear (SPEC §2), even where R is NaN: nothing to do.
    if (amplitude == 0.0)
        return;
    HWY_DYNAMIC_DISPATCH(FractalWeightsRow)(w, R, count, r_min, amplitude);
}

}  // namespace procbake
#endif  // HWY_ONCE
