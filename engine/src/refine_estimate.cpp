// The sparse estimates of a bake's error (BakeOptions::accuracy_reference, estimate_error):
// output pixels computed exactly as bake() computes them, on both sides.
#include <algorithm>
#include <array>
#include <atomic>
#include <vector>

#include "engine/refine.h"
#include "engine/util.h"
#include "parallel.h"
#include "refine_internal.h"

namespace procbake {

std::array<double, 2> sample_point(uint64_t seed, int i, double w, double h)
{
    uint64_t a = hash_combine(hash64(seed ^ 0xe770ull), static_cast<uint64_t>(i));
    return {hash_to_unit(a) * w, hash_to_unit(hash64(a)) * h};
}

namespace {

// The RGB of output pixels (xs[k], ys[k]), k < n, into out[3k..3k+2], exactly as bake()
// computes them (same sub-sample order and float rounding; direct evaluation exact), so a
// sparse estimate reads the numbers a full bake would write. All their samples go through
// one refine_row (each sample's value does not depend on the others in the batch).
void pixels_rgb(const Context& cx, const Sources& src, Counters& cnt, RowScratch& rs, const int* xs, const int* ys,
                int n, std::vector<double>& us, std::vector<double>& vs, std::vector<double>& rgba, float* out)
{
    const int g = cx.plan->sample_grid;
    const size_t per = static_cast<size_t>(g) * static_cast<size_t>(g);
    us.resize(per * static_cast<size_t>(n));
    vs.resize(us.size());
    rgba.resize(4 * us.size());
    for (int k = 0; k < n; ++k)
        pixel_samples(*cx.plan, xs[k], xs[k] + 1, ys[k], us.data() + per * k, vs.data() + per * k);
    refine_row(cx, src, cnt, us.data(), vs.data(), us.size(), false, NoisePrecision::exact, rs, {rgba.data(), nullptr});
    for (int k = 0; k < n; ++k) {
        double acc[3] = {0, 0, 0};
        for (size_t i = per * k; i < per * (k + 1); ++i)
            for (int c = 0; c < 3; ++c)
                acc[c] += rgba[4 * i + c];
        for (int c = 0; c < 3; ++c)
            out[3 * k + c] = pixel_mean(acc[c], g);
    }
}

}  // namespace

// The error of the job behind (cx, src) against `reference` (evaluated directly) on
// sparse pixels. Positions depend on the reference's seed only, so every setting of a
// job is measured on the same pixels. Pixels are evaluated in blocks of kBlock, one
// refine_row per side (one a pixel had cost ~20 % more: 6.0-6.7 against 5.0-5.2 ms for
// 1024 pixels on one thread), handed out from a counter (split by stride, one thread had
// finished 2.5 ms after the other); their differences are accumulated in pixel order, so
// the figure does not depend on the threads.
Result<ErrorStats> estimate_against(const Context& cx, const Sources& src, const Job& reference, const BakeInputs& in,
                                    int pixels, int threads)
{
    if (pixels < 1 || pixels > 1000000)
        return invalid("accuracy_pixels", "accuracy_pixels " + std::to_string(pixels) + ": must be in [1, 1000000]");
    auto rplan = make_plan(reference, in);
    if (!rplan)
        return rplan.error();
    const Plan& plan = *cx.plan;
    if (rplan->out_w != plan.out_w || rplan->out_h != plan.out_h)
        return invalid("reference", "reference output " + std::to_string(rplan->out_w) + "x" +
                                        std::to_string(rplan->out_h) + ": must equal the job's " +
                                        std::to_string(plan.out_w) + "x" + std::to_string(plan.out_h));
    Sources rsrc = make_sources(reference, *rplan);
    Context rcx = make_context(reference, *rplan, in, nullptr);
    std::vector<std::array<double, 3>> diff(static_cast<size_t>(pixels));
    constexpr int kBlock = 32;
    const int blocks = (pixels + kBlock - 1) / kBlock;
    // At least two blocks a thread: below, waking a pooled thread costs more than it saves.
    const int nt = std::min(std::max(1, threads), std::max(1, blocks / 2));
    std::atomic<int> next{0};
    fan_out(nt, [&](int) {
        // Evaluation counts of an estimate are not reported: scratch.
        Counters scratch = zero_counters(cx.job->materials.size());
        Counters rscratch = zero_counters(reference.materials.size());
        RowScratch rs;
        std::vector<double> us, vs, rgba;
        int xs[kBlock], ys[kBlock];
        float a[3 * kBlock], b[3 * kBlock];
        for (int blk; (blk = next.fetch_add(1, std::memory_order_relaxed)) < blocks;) {
            const int i0 = blk * kBlock, n = std::min(kBlock, pixels - i0);
            for (int k = 0; k < n; ++k) {
                const auto p = accuracy_pixel(reference.seed, i0 + k, plan.out_w, plan.out_h);
                xs[k] = p[0];
                ys[k] = p[1];
            }
            pixels_rgb(cx, src, scratch, rs, xs, ys, n, us, vs, rgba, a);
            pixels_rgb(rcx, rsrc, rscratch, rs, xs, ys, n, us, vs, rgba, b);
            for (int k = 0; k < n; ++k)
                for (int c = 0; c < 3; ++c)
                    diff[static_cast<size_t>(i0 + k)][static_cast<size_t>(c)] =
                        static_cast<double>(a[3 * k + c]) - b[3 * k + c];
        }
    });
    ErrorStats e;
    e.name = "accuracy";
    for (const auto& d : diff)
        for (double v : d)
            add_error(e, v);
    finish_error(e);
    return e;
}

Result<ErrorStats> estimate_error(const Job& job, const BakeInputs& in, const Job& reference, int pixels,
                                  LutEvaluation job_evaluation, int threads)
{
    auto plan = make_plan(job, in);
    if (!plan)
        return plan.error();
    const bool tiles = plan->use_lut && job_evaluation == LutEvaluation::tiles;
    Sources src = make_sources(job, *plan);
    std::vector<std::shared_ptr<const LutTile>> luts;
    if (tiles)
        build_tiles(job, *plan, src, std::max(1, threads), luts, src);
    Context cx = make_context(job, *plan, in, nullptr);
    return estimate_against(cx, src, reference, in, pixels, std::max(1, threads));
}

}  // namespace procbake
