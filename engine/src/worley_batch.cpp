// Batch Worley noise (noise_batch.h): the reference search of worley_search.h per point,
// with the feature points of the cells already met kept in a CachedCells. The points,
// the visiting order, the gap test and every distance are the reference's operations on
// the same values, so each result is the scalar function's bits; what a batch saves is
// the four hash64 per visited cell (consecutive points of a row mostly share their cell
// and its whole neighbourhood).
#include <algorithm>
#include <vector>

#include "engine/noise_batch.h"
#include "fractal_impl.h"
#include "worley_batch.h"
#include "worley_search.h"

namespace procbake {

namespace {

template <int D, bool kF2, typename Out>
void search_row(uint64_t seed, const double* x, const double* y, const double* z, size_t n, int64_t px, int64_t py,
                int64_t pz, Out&& out)
{
    worley::CachedCells<D> cells(seed, px, py, pz);
    for (size_t i = 0; i < n; ++i)
        out(i, worley::worley_search<D, kF2>(cells, x[i], y[i], D == 3 ? z[i] : 0.0));
}

// Per thread, kept across calls (no allocation per row once grown): an octave's points
// and every octave's values. release_worley_scratch frees it.
struct Scratch {
    std::vector<double> x, y, z, values;
};
thread_local Scratch t_scratch;

}  // namespace

void release_worley_scratch(size_t keep_samples)
{
    // By points: `values` holds one per point and octave, so it stays within kMaxOctaves ×
    // keep_samples when x does.
    if (t_scratch.x.capacity() > keep_samples)
        t_scratch = Scratch{};
}

void worley2_batch(uint64_t seed, const double* x, const double* y, size_t n, int64_t px, int64_t py, Worley* out)
{
    search_row<2, true>(seed, x, y, nullptr, n, px, py, 0, [&](size_t i, Worley w) { out[i] = w; });
}

void worley3_batch(uint64_t seed, const double* x, const double* y, const double* z, size_t n, int64_t px, int64_t py,
                   int64_t pz, Worley* out)
{
    search_row<3, true>(seed, x, y, z, n, px, py, pz, [&](size_t i, Worley w) { out[i] = w; });
}

void worley2_f1_batch(uint64_t seed, const double* x, const double* y, size_t n, int64_t px, int64_t py, double* out)
{
    search_row<2, false>(seed, x, y, nullptr, n, px, py, 0, [&](size_t i, Worley w) { out[i] = w.f1; });
}

void worley3_f1_batch(uint64_t seed, const double* x, const double* y, const double* z, size_t n, int64_t px,
                      int64_t py, int64_t pz, double* out)
{
    search_row<3, false>(seed, x, y, z, n, px, py, pz, [&](size_t i, Worley w) { out[i] = w.f1; });
}

bool worley_batch_kind(FunctionKind kind, const Octaves& t)
{
    return is_worley_kind(kind) || (is_octave_sum(kind) && t.basis == Basis::worley);
}

void worley_fractal_batch(FunctionKind kind, const Octaves& t, const double* x, const double* y, const double* z,
                          size_t n, int dims, double* out)
{
    Scratch& s = t_scratch;
    s.x.resize(n);
    s.y.resize(n);
    s.z.resize(n);
    const bool d3 = dims == 3;
    auto zi = [&](size_t i) { return z ? z[i] : 0.0; };
    if (is_worley_kind(kind)) {
        // eval_fractal's worley_* case: F at P·freq_0 (no offset), times fade_0.
        if (t.count == 0) {
            std::fill(out, out + n, 0.0);
            return;
        }
        const auto& f = t.freq[0];
        const auto& c = t.period[0];
        for (size_t i = 0; i < n; ++i) {
            s.x[i] = x[i] * f[0];
            s.y[i] = y[i] * f[1];
            s.z[i] = zi(i) * f[2];
        }
        auto put = [&](size_t i, Worley w) {
            double v = kind == FunctionKind::worley_f1 ? w.f1 : kind == FunctionKind::worley_f2 ? w.f2 : w.f2 - w.f1;
            out[i] = t.fade[0] * v;
        };
        if (d3)
            search_row<3, true>(t.worley_seed, s.x.data(), s.y.data(), s.z.data(), n, c[0], c[1], c[2], put);
        else
            search_row<2, true>(t.worley_seed, s.x.data(), s.y.data(), nullptr, n, c[0], c[1], 0, put);
        return;
    }
    // The fractal sums with the Worley basis: basis_value's n_i = 1 − 2·min(F1, 1) at
    // P·freq_i + offset_i, octave by octave over the whole batch, then the sum per point.
    const size_t count = static_cast<size_t>(std::max(t.count, 0));
    s.values.resize(count * n);
    for (size_t k = 0; k < count; ++k) {
        const auto& o = t.offset[k];
        const auto& f = t.freq[k];
        const auto& c = t.period[k];
        for (size_t i = 0; i < n; ++i) {
            s.x[i] = x[i] * f[0] + o[0];
            s.y[i] = y[i] * f[1] + o[1];
            s.z[i] = zi(i) * f[2] + o[2];
        }
        double* v = s.values.data() + k * n;
        auto put = [&](size_t i, Worley w) { v[i] = 1.0 - 2.0 * std::min(w.f1, 1.0); };
        const uint64_t seed = t.worley_seed + k;
        if (d3)
            search_row<3, false>(seed, s.x.data(), s.y.data(), s.z.data(), n, c[0], c[1], c[2], put);
        else
            search_row<2, false>(seed, s.x.data(), s.y.data(), nullptr, n, c[0], c[1], 0, put);
    }
    for (size_t i = 0; i < n; ++i)
        out[i] = fractal_of_values(kind, t, s.values.data() + i, n);
}

}  // namespace procbake
