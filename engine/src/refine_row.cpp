// Eq. 5 over a row of samples, in passes: place every sample (corners, bilinear weights,
// height coordinate), reweight the corners with R (eq. 2), list which functions each
// sample needs, evaluate each function once for all the samples that need it, compose.
#include <array>
#include <numeric>

#include "engine/lut.h"
#include "engine/material.h"
#include "engine/noise_batch.h"
#include "engine/sample.h"
#include "refine_internal.h"
#include "refine_row_simd.h"
#include "value_memo_keys.h"

namespace procbake {

namespace {

// Bilinear sample of channel 0 of an image at texture-space (u, v) of a W×H texture.
double sample_height(const Image& h, double u, double v, int tw, int th, WrapMode wrap)
{
    double hu = u * h.width / tw, hv = v * h.height / th;
    Corners c = bilinear_corners(hu, hv, h.width, h.height, wrap);
    double s = 0;
    for (int k = 0; k < 4; ++k)
        s += c.w[k] * h.at(static_cast<int>(c.x[k]), static_cast<int>(c.y[k]))[0];
    return s;
}

// The bump map's base: the heightfield at the sample, or 0.5 without one.
double base_height(const Context& cx, const RowScratch::Sample& S)
{
    return cx.height ? S.h : 0.5;
}

size_t texel_index(const Plan& plan, int64_t x, int64_t y)
{
    return static_cast<size_t>(y) * plan.tex_w + x;
}

// Sample i joins the current run, or starts one where its corners differ (a clamped
// edge puts several cells on the same texels: they stay one run).
void add_to_run(RowScratch& rs, size_t i, int nc, const std::array<int64_t, 4>& kx, const std::array<int64_t, 4>& ky)
{
    if (!rs.runs.empty()) {
        const auto& r = rs.runs.back();
        if (r.nc == nc && r.kx == kx && r.ky == ky)
            return;
    }
    rs.runs.push_back({i, nc, kx, ky});
}

// The end of run r: the next run's first sample, or `count`.
size_t run_end(const RowScratch& rs, size_t r, size_t count)
{
    return r + 1 < rs.runs.size() ? rs.runs[r + 1].begin : count;
}

// Bilinear corners and weights of every sample, as bilinear_corners gives them: the
// weights and cells across lanes (bilinear_row), the wrapped corners only where the cell
// changes (samples of a row arrive cell by cell, so most share the previous sample's).
void place_bilinear(const Plan& plan, const double* us, const double* vs, size_t count, RowScratch& rs)
{
    rs.fx.resize(count);
    rs.fy.resize(count);
    bilinear_row(us, vs, count, rs.w.data(), rs.fx.data(), rs.fy.data());
    for (size_t i = 0; i < count; ++i) {
        // A cell compared by its floors (NaN never equal: such a sample is placed alone).
        if (i == 0 || rs.fx[i] != rs.fx[i - 1] || rs.fy[i] != rs.fy[i - 1]) {
            const Corners c = bilinear_corners(us[i], vs[i], plan.tex_w, plan.tex_h, plan.wrap);
            add_to_run(rs, i, 4, c.x, c.y);
        }
    }
}

// Corners and their bilinear (or nearest) weights ŵ_i, the runs of samples sharing
// their corners, and the height coordinate z.
void place_samples(const Context& cx, const double* us, const double* vs, size_t count, RowScratch& rs)
{
    const Plan& plan = *cx.plan;
    rs.s.resize(count);
    rs.w.resize(4 * count);
    rs.runs.clear();
    // The heightfield is sampled once per sample, for z (3-D) and the bump's base.
    for (size_t i = 0; i < count; ++i) {
        auto& S = rs.s[i];
        S.u = us[i];
        S.v = vs[i];
        S.h = cx.height ? sample_height(*cx.height, S.u, S.v, plan.tex_w, plan.tex_h, plan.wrap) : 0.0;
        S.z = plan.dims == 3 && cx.height ? S.h * cx.job->height_scale : 0.0;
    }
    if (plan.interp != InterpMode::nearest) {
        place_bilinear(plan, us, vs, count, rs);
        return;
    }
    double fx = 0, fy = 0;
    for (size_t i = 0; i < count; ++i) {
        // nearest_texel is a function of the floors (lattice_floor of fast_floor): the
        // texel is wrapped again only where a floor changes (NaN never equal: alone).
        const double gx = fast_floor(us[i]), gy = fast_floor(vs[i]);
        if (i == 0 || gx != fx || gy != fy) {
            const auto t = nearest_texel(us[i], vs[i], plan.tex_w, plan.tex_h, plan.wrap);
            add_to_run(rs, i, 1, {t[0], 0, 0, 0}, {t[1], 0, 0, 0});
            fx = gx;
            fy = gy;
        }
        double* w = &rs.w[4 * i];
        w[0] = 1.0;
        w[1] = w[2] = w[3] = 0.0;
    }
}

// R at the 4 corners of every sample in one batch, and the fractal weights (eq. 2).
// A run's corner offsets o(U) are looked up once.
void fractal_reweight(const Context& cx, const Sources& src, Counters& cnt, const double* us, const double* vs,
                      size_t count, NoisePrecision precision, RowScratch& rs, uint64_t row)
{
    const Plan& plan = *cx.plan;
    const InterpSpec& is = cx.job->interpolation;
    cnt.r += 4 * count;  // needed (as cnt.material), memoised or not
    const MemoFunction* key = row ? &cx.memo->keys.r : nullptr;  // engine/value_memo.h
    if (auto hit = key ? cx.memo->memo->find(row, *key, nullptr, 4 * count) : nullptr)
        return fractal_weights_row(rs.w.data(), hit->data(), count, is.r_min, is.amplitude);
    rs.R.resize(4 * count);
    rs.qx.resize(4 * count);
    rs.qy.resize(4 * count);
    for (size_t r = 0; r < rs.runs.size(); ++r) {
        const auto& run = rs.runs[r];
        double ox[4], oy[4];
        for (int k = 0; k < 4; ++k) {
            const auto& o = cx.texel_offset[texel_index(plan, run.kx[k], run.ky[k])];
            ox[k] = o[0] / 256.0;
            oy[k] = o[1] / 256.0;
        }
        double* qx = rs.qx.data();
        double* qy = rs.qy.data();
        for (size_t i = run.begin, end = run_end(rs, r, count); i < end; ++i) {
            const double pu = us[i] * is.scale, pv = vs[i] * is.scale;
            qx[4 * i] = pu + ox[0];
            qx[4 * i + 1] = pu + ox[1];
            qx[4 * i + 2] = pu + ox[2];
            qx[4 * i + 3] = pu + ox[3];
            qy[4 * i] = pv + oy[0];
            qy[4 * i + 1] = pv + oy[1];
            qy[4 * i + 2] = pv + oy[2];
            qy[4 * i + 3] = pv + oy[3];
        }
    }
    if (src.lut) {
        sample_lut_batch(*src.r_lut, rs.qx.data(), rs.qy.data(), 4 * count, rs.R.data());
        cnt.lut_samples += 4 * count;
    } else {
        pattern_batch(src.r, rs.qx.data(), rs.qy.data(), nullptr, 4 * count, 2, rs.R.data(), precision);
    }
    if (key)
        cx.memo->memo->insert(row, *key, nullptr, 4 * count, rs.R.data());
    fractal_weights_row(rs.w.data(), rs.R.data(), count, is.r_min, is.amplitude);
}

// Bit k set where corner k < nc has weight 0 (the four compares unrolled for nc = 4).
unsigned zero_pattern(const double* w, int nc)
{
    if (nc == 4)
        return static_cast<unsigned>(w[0] == 0.0) | static_cast<unsigned>(w[1] == 0.0) << 1 |
               static_cast<unsigned>(w[2] == 0.0) << 2 | static_cast<unsigned>(w[3] == 0.0) << 3;
    unsigned zero = 0;
    for (int k = 0; k < nc; ++k)
        zero |= static_cast<unsigned>(w[k] == 0.0) << k;
    return zero;
}

// Appends the sample indices [i, j) to a needs list (pushed one by one into the kept
// capacity: no zero-fill before the indices are written, as resize + iota had).
void append_range(std::vector<uint32_t>& list, size_t i, size_t j)
{
    for (size_t s = i; s < j; ++s)
        list.push_back(static_cast<uint32_t>(s));
}

// Which functions each sample needs: a material where one of its weighted corners
// blends it (m ≥ 0, c > 0), once per sample; f2 where any corner blends (non-uniform).
// Within a run the needs follow from the zero pattern of the weights alone, so they are
// looked up again only where that pattern changes (the same lists either way).
void list_needs(const Plan& plan, size_t materials, size_t count, RowScratch& rs)
{
    const Plan::Texels& texels = *plan.texels;
    rs.who.resize(materials);
    rs.mat.resize(materials);
    for (auto& w : rs.who)
        w.clear();
    rs.f2_who.clear();
    const bool uniform = plan.blend == BlendMode::uniform;
    for (size_t r = 0; r < rs.runs.size(); ++r) {
        const auto& run = rs.runs[r];
        int blend[4];  // the material corner k blends, or -1
        for (int k = 0; k < run.nc; ++k) {
            const size_t ti = texel_index(plan, run.kx[k], run.ky[k]);
            const int m = texels.material[ti];
            blend[k] = m >= 0 && texels.coef[ti] > 0 ? m : -1;
        }
        int seen[4];
        int nseen = 0;
        bool f2_needed = false;
        unsigned prev_zero = ~0u;
        // Stretches [i, j) of one zero pattern: their samples are appended to the lists at once.
        for (size_t i = run.begin, j = i, end = run_end(rs, r, count); i < end; i = j) {
            const unsigned zero = zero_pattern(&rs.w[4 * i], run.nc);
            for (j = i + 1; j < end && zero_pattern(&rs.w[4 * j], run.nc) == zero;)
                ++j;
            if (zero != prev_zero) {
                f2_needed = false;
                nseen = 0;
                for (int k = 0; k < run.nc; ++k) {
                    const int m = blend[k];
                    if (zero >> k & 1 || m < 0)
                        continue;
                    f2_needed = true;
                    bool dup = false;
                    for (int j = 0; j < nseen; ++j)
                        dup = dup || seen[j] == m;
                    if (!dup)
                        seen[nseen++] = m;
                }
                prev_zero = zero;
            }
            for (int q = 0; q < nseen; ++q)
                append_range(rs.who[static_cast<size_t>(seen[q])], i, j);
            if (f2_needed && !uniform)
                append_range(rs.f2_who, i, j);
        }
    }
}

// Pattern p (or its LUT tile, when `tile`) at (u, v) + off of the samples listed in
// `who`, into dst (indexed by sample; dst is sized to `count`); looked up in the value
// memo first where `key` (row: the memo's id of this row of points).
void evaluate_for(const Context& cx, Counters& cnt, const Pattern& p, const LutTile* tile, std::array<double, 2> off,
                  const std::vector<uint32_t>& who, size_t count, NoisePrecision precision, RowScratch& rs,
                  std::vector<double>& dst, uint64_t row, const MemoFunction* key)
{
    const size_t k = who.size();
    if (k == 0)
        return;
    dst.resize(count);
    if (auto hit = key ? cx.memo->memo->find(row, *key, who.data(), k) : nullptr) {
        // The list 0..k−1 (every sample: a preview's f2 and most materials) is a plain copy.
        size_t j = 0;
        while (j < k && who[j] == j)
            ++j;
        if (j == k)
            std::copy(hit->begin(), hit->end(), dst.begin());
        else
            for (j = 0; j < k; ++j)
                dst[who[j]] = (*hit)[j];
        return;
    }
    rs.val.resize(k);
    rs.qx.resize(k);
    rs.qy.resize(k);
    rs.qz.resize(k);
    for (size_t j = 0; j < k; ++j) {
        const auto& S = rs.s[who[j]];
        rs.qx[j] = S.u + off[0];
        rs.qy[j] = S.v + off[1];
        rs.qz[j] = S.z;
    }
    if (tile) {
        sample_lut_batch(*tile, rs.qx.data(), rs.qy.data(), k, rs.val.data());
        cnt.lut_samples += k;
    } else {
        pattern_batch(p, rs.qx.data(), rs.qy.data(), rs.qz.data(), k, cx.plan->dims, rs.val.data(), precision);
    }
    if (key)
        cx.memo->memo->insert(row, *key, who.data(), k, rs.val.data());
    for (size_t j = 0; j < k; ++j)
        dst[who[j]] = rs.val[j];
}

// Eq. 5 at sample i of `run` from the evaluated functions: each corner's texel blended
// with its material's ramp colour (uniform or non-uniform, eq. 3/4), weighted by ŵ_i;
// the bump height (when asked) from the same pattern values. The reference compose_run
// reproduces.
void compose_sample(const Context& cx, const RowScratch::Run& run, size_t i, bool want_height, const RowScratch& rs,
                    RowOut out)
{
    const Plan& plan = *cx.plan;
    const Plan::Texels& texels = *plan.texels;
    const Job& job = *cx.job;
    const Image& tex = *cx.tex;
    const bool uniform = plan.blend == BlendMode::uniform;
    const double f2 = rs.f2[i];
    const double* w = &rs.w[4 * i];
    double acc[4] = {0, 0, 0, 0};
    double bump = 0;
    for (int k = 0; k < run.nc; ++k) {
        if (w[k] == 0.0)
            continue;
        const size_t ti = texel_index(plan, run.kx[k], run.ky[k]);
        const float* t = tex.at(static_cast<int>(run.kx[k]), static_cast<int>(run.ky[k]));
        const int m = texels.material[ti];
        const double c = texels.coef[ti];
        double T[3] = {t[0], t[1], t[2]};
        if (m >= 0 && c > 0) {
            double p = rs.mat[static_cast<size_t>(m)][i];
            Rgb F = ramp_color(job.materials[m].ramp, p, t);
            for (int ch = 0; ch < 3; ++ch)
                T[ch] = uniform ? blend_uniform(t[ch], F[ch], c) : blend_nonuniform(t[ch], F[ch], c, f2);
            if (want_height)
                bump += w[k] * c * f2 * (p - 0.5);
        }
        for (int ch = 0; ch < 3; ++ch)
            acc[ch] += w[k] * T[ch];
        acc[3] += w[k] * t[3];
    }
    for (int ch = 0; ch < 4; ++ch)
        out.rgba[4 * i + ch] = acc[ch];
    if (want_height)
        out.height[i] = base_height(cx, rs.s[i]) + 0.05 * bump;
}

// Samples [i, end) of `run`, with 4 corners (or nearest's one) and no zero weight on
// them, as compose_run takes them: corner constants in `corner`; false where the run has
// to go sample by sample.
bool corner_run(const Context& cx, const RowScratch& rs, const RowScratch::Run& run, size_t i, size_t end,
                RunCorner corner[4])
{
    const Plan& plan = *cx.plan;
    if (run.nc != 4 && run.nc != 1)
        return false;
    const Plan::Texels& texels = *plan.texels;
    for (size_t j = i; j < end; ++j)
        for (int k = 0; k < run.nc; ++k)
            if (rs.w[4 * j + k] == 0.0)
                return false;
    for (int k = 0; k < 4; ++k) {
        if (k >= run.nc) {
            // A nearest run (one corner): corners 1–3 are zero texels that never blend, with
            // weight 0, so each lane sums 0 + ŵ0·T0 + 0·0 + 0·0 + 0·0, the bits of
            // compose_sample's 0 + ŵ0·T0 (adding +0 changes no value but −0, and 0 + x is
            // never −0; NaN and Inf stay as they are).
            corner[k] = RunCorner{{0.0, 0.0, 0.0, 0.0}, false, 0.0, nullptr, nullptr};
            continue;
        }
        const size_t ti = texel_index(plan, run.kx[k], run.ky[k]);
        const float* t = cx.tex->at(static_cast<int>(run.kx[k]), static_cast<int>(run.ky[k]));
        const int m = texels.material[ti];
        RunCorner& q = corner[k];
        for (int ch = 0; ch < 4; ++ch)
            q.t[ch] = t[ch];
        q.c = texels.coef[ti];
        q.blends = m >= 0 && q.c > 0;
        q.ramp = q.blends ? &cx.job->materials[static_cast<size_t>(m)].ramp : nullptr;
        q.p = q.blends ? rs.mat[static_cast<size_t>(m)].data() + i : nullptr;
        // Every sample of the run needs m (a non-zero weight on an m corner), so its
        // values were evaluated; the size check only guards that reasoning.
        if (q.blends && rs.mat[static_cast<size_t>(m)].size() < end)
            return false;
    }
    return true;
}

// Eq. 5 over the row: the runs of samples that share their cell or, nearest, their
// texel (a magnified bake has several per texel) across SIMD lanes (compose_run), the
// rest sample by sample; the same bits either way.
void compose(const Context& cx, size_t count, bool want_height, RowScratch& rs, RowOut out)
{
    const bool uniform = cx.plan->blend == BlendMode::uniform;
    rs.bump.resize(count);
    for (size_t r = 0; r < rs.runs.size(); ++r) {
        const auto& run = rs.runs[r];
        const size_t i = run.begin, end = run_end(rs, r, count);
        RunCorner corner[4];
        if (end - i < 2 || !corner_run(cx, rs, run, i, end, corner)) {
            for (size_t j = i; j < end; ++j)
                compose_sample(cx, run, j, want_height, rs, out);
            continue;
        }
        compose_run(corner, &rs.w[4 * i], &rs.f2[i], end - i, uniform, out.rgba + 4 * i,
                    want_height ? rs.bump.data() : nullptr);
        if (want_height)
            for (size_t j = 0; j < end - i; ++j)
                out.height[i + j] = base_height(cx, rs.s[i + j]) + 0.05 * rs.bump[j];
    }
}

}  // namespace

void refine_row(const Context& cx, const Sources& src, Counters& cnt, const double* us, const double* vs, size_t count,
                bool want_height, NoisePrecision precision, RowScratch& rs, RowOut out)
{
    const Plan& plan = *cx.plan;
    const size_t nm = cx.job->materials.size();
    cnt.samples += count;
    place_samples(cx, us, vs, count, rs);
    const uint64_t row = memo_row(cx.memo, plan, cx.height != nullptr, us, vs, count);  // 0: no memo
    if (plan.interp != InterpMode::nearest && plan.eval_r)
        fractal_reweight(cx, src, cnt, us, vs, count, precision, rs, row);
    list_needs(plan, nm, count, rs);
    for (size_t m = 0; m < nm; ++m) {
        evaluate_for(cx, cnt, src.material[m], src.lut ? src.material_lut[m] : nullptr, src.material_offset[m],
                     rs.who[m], count, precision, rs, rs.mat[m], row, row ? &cx.memo->keys.material[m] : nullptr);
        cnt.material[m] += rs.who[m].size();
    }
    rs.f2.assign(count, 1.0);
    evaluate_for(cx, cnt, src.f2, src.lut ? src.f2_lut : nullptr, src.f2_offset, rs.f2_who, count, precision, rs, rs.f2,
                 row, row ? &cx.memo->keys.f2 : nullptr);
    cnt.f2 += rs.f2_who.size();
    compose(cx, count, want_height, rs, out);
}

}  // namespace procbake
