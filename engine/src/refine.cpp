#include "engine/refine.h"

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <initializer_list>
#include <mutex>

#include "engine/noise.h"
#include "engine/noise_batch.h"
#include "engine/util.h"
#include "parallel.h"
#include "refine_internal.h"
#include "value_memo_keys.h"

namespace procbake {

namespace {

// Wall and process CPU time of one stage of bake().
struct StageClock {
    Clock::time_point t0 = Clock::now();
    double c0 = process_cpu_seconds();
    StageTime stop(std::string name) const { return {std::move(name), seconds_since(t0), process_cpu_seconds() - c0}; }
};

// bake_row's buffers, per thread and kept across rows and bakes: fresh vectors per row
// cost a page-faulting allocation each (a 2048-pixel row's samples are ~650 KB).
struct RowBuffers {
    RowScratch rs;
    std::vector<double> us, vs, rgba, hs;
};
RowBuffers& row_buffers()
{
    thread_local RowBuffers b;
    return b;
}

// On a pooled thread (parallel.h), rows of more samples than this leave no buffers
// behind when the thread is done with a stage (its row buffers, and the noise batches'
// scratch): those threads live as long as the process, and a 16384-pixel row at 16
// samples would keep ~70 MB in each of them. Such rows pay their buffers' page faults
// once per strip on the pooled threads, as every row did before the pool; the caller's
// thread keeps its buffers, as it always did.
constexpr size_t kKeptRowSamples = size_t(1) << 16;
void trim_row_buffers()
{
    if (!on_pool_thread())
        return;
    RowBuffers& b = row_buffers();
    if (b.us.capacity() > kKeptRowSamples)
        b = RowBuffers{};
    release_batch_scratch(kKeptRowSamples);
}

// Runs `rows(y0, y1, counters)` over row blocks on `threads` threads. Every row is baked
// on its own (its pixels do not depend on the block or the thread it falls in, and
// counters are sums), so the result does not depend on the thread count or the split.
// Blocks are taken from the front, up to kBlock rows, shrinking towards the end (a
// quarter of what is left per thread, at least one row) so the threads finish together:
// with fixed 8-row blocks one thread idled for half a block on average at the end of
// every strip and stage, a few % of a 2-thread bake.
// `prefault`: buffers (from buffer_allocate) the rows will write; each thread first faults
// in its share of their pages (buffer_prefault), so the threads fault pages side by side
// instead of meeting in the same 2 MiB page.
struct Span {
    const void* data;
    size_t bytes;
};
template <typename F>
bool parallel_rows(int height, int threads, const std::function<bool(double)>& progress,
                   std::vector<Counters>& per_thread, F&& rows, std::initializer_list<Span> prefault = {})
{
    constexpr int kBlock = 8;
    std::atomic<int> next{0};
    std::atomic<int> done{0};
    std::atomic<bool> cancel{false};
    std::mutex progress_mutex;
    // No more threads than rows: a one-pixel bake (run_job's measured bake) would wake a
    // thread that finds nothing to do.
    threads = std::max(1, std::min(threads, height));
    const int share = 4 * threads;
    fan_out(threads, [&](int id) {
        // Counted in a thread-local copy, merged once: the LUT path counts every sample,
        // and counters of two threads side by side in memory share cache lines (false
        // sharing cost the whole second core).
        Counters local = per_thread[id];
        struct Merge {
            Counters& from;
            Counters& into;
            ~Merge() { into = std::move(from); }
        } merge{local, per_thread[id]};
        for (const Span& b : prefault)
            buffer_prefault(b.data, b.bytes, id, threads);
        struct Trim {
            ~Trim() { trim_row_buffers(); }
        } trim;
        for (;;) {
            if (cancel.load(std::memory_order_relaxed))
                return;
            int y0 = next.load(std::memory_order_relaxed), n = 0;
            do {
                n = std::clamp((height - y0) / share, 1, kBlock);
            } while (y0 < height && !next.compare_exchange_weak(y0, y0 + n, std::memory_order_relaxed));
            if (y0 >= height)
                return;
            const int y1 = std::min(height, y0 + n);
            rows(y0, y1, local);
            const int d = done.fetch_add(y1 - y0) + (y1 - y0);
            if (progress) {
                std::lock_guard<std::mutex> lock(progress_mutex);
                if (!progress(static_cast<double>(d) / height))
                    cancel = true;
            }
        }
    });
    return !cancel.load();
}

// ---- The stages of bake() ------------------------------------------------------------

// Whether `p` can be the plan of `job` on `in` as far as cheap checks tell
// (BakeOptions::prebuilt_plan: the caller vouches for the rest): texture and output sizes,
// a texel table of the texture's size, one count per material, the job's sample grid and
// evaluation (direct or LUT).
bool plan_fits(const Plan& p, const Job& job, const BakeInputs& in)
{
    if (!in.texture || in.texture->width != p.tex_w || in.texture->height != p.tex_h)
        return false;
    int w = 0, h = 0;
    output_size(job, p.tex_w, p.tex_h, &w, &h);
    const size_t texels = static_cast<size_t>(p.tex_w) * static_cast<size_t>(p.tex_h);
    return w == p.out_w && h == p.out_h && p.texels && p.texels->material.size() == texels &&
           p.texels->coef.size() == texels && p.texels_per_material.size() == job.materials.size() &&
           p.sample_grid == sample_grid_of(job.output.samples) && p.use_lut == job.lut.has_value();
}

// Stage "plan": the plan, and the region to bake (the whole output unless opt.region).
Status plan_stage(const Job& job, const BakeInputs& in, const BakeOptions& opt, BakeResult& res)
{
    if (const Plan* pre = opt.prebuilt_plan; pre && plan_fits(*pre, job, in)) {
        res.plan = *pre;
    } else {
        auto plan_r = make_plan(job, in);
        if (!plan_r)
            return plan_r.error();
        res.plan = std::move(*plan_r);
    }
    const Plan& plan = res.plan;
    res.region = {0, 0, plan.out_w, plan.out_h};
    if (opt.region) {
        const Region& r = *opt.region;
        if (r.x0 < 0 || r.y0 < 0 || r.x1 > plan.out_w || r.y1 > plan.out_h || r.x0 >= r.x1 || r.y0 >= r.y1)
            return invalid("region", "region [" + std::to_string(r.x0) + ", " + std::to_string(r.x1) + ") x [" +
                                         std::to_string(r.y0) + ", " + std::to_string(r.y1) +
                                         "): must be a non-empty rectangle inside the " + std::to_string(plan.out_w) +
                                         "x" + std::to_string(plan.out_h) + " output");
        res.region = r;
    }
    return {};
}

// The views of a bake's functions: `direct` (the job's functions, periodic with its
// period: the direct bake, and what the tiles tabulate — SPEC §5) and `lut` (the tiles
// themselves, when the bake samples them).
struct BakeFunctions {
    Sources direct, lut;
    bool tiles = false;

    // What the refinement samples.
    const Sources& used(const Plan&) const { return tiles ? lut : direct; }
};

// Stage "functions" (or "luts"): builds what the plan needs, and nothing else.
BakeFunctions functions_stage(const Job& job, const Plan& plan, const BakeOptions& opt,
                              std::vector<std::shared_ptr<const LutTile>>& luts)
{
    BakeFunctions f;
    f.tiles = plan.use_lut && opt.lut_evaluation == LutEvaluation::tiles;
    f.direct = make_sources(job, plan);
    apply_test_mutation(f.direct);
    f.lut = f.direct;
    f.lut.lut = f.tiles;
    if (f.tiles)
        build_tiles(job, plan, f.direct, std::max(1, opt.threads), luts, f.lut, opt.prebuilt_luts, opt.tile_cache);
    return f;
}

// Output row y of the heights' region `hreg`: its pixels inside `reg` into `refined`,
// every pixel's height (when `heights` is not empty) into `heights`.
void bake_row(const Context& cx, const Sources& src, Counters& cnt, int y, const Region& reg, const Region& hreg,
              Image& refined, Image& heights)
{
    const Plan& plan = *cx.plan;
    const int n = plan.sample_grid;
    const int out_ch = refined.channels;
    const bool want_height = plan.eval_height && !heights.empty();
    RowBuffers& b = row_buffers();
    RowScratch& rs = b.rs;
    std::vector<double>&us = b.us, &vs = b.vs, &rgba = b.rgba, &hs = b.hs;
    const size_t count = static_cast<size_t>(hreg.width()) * static_cast<size_t>(n * n);
    us.resize(count);
    vs.resize(count);
    pixel_samples(plan, hreg.x0, hreg.x1, y, us.data(), vs.data());
    rgba.resize(4 * count);
    hs.resize(want_height ? count : 0);
    refine_row(cx, src, cnt, us.data(), vs.data(), count, want_height, cx.job->precision, rs, {rgba.data(), hs.data()});
    const bool row_inside = y >= reg.y0 && y < reg.y1;
    if (n == 1 && row_inside && hreg.x0 == reg.x0 && hreg.x1 == reg.x1) {
        // One sample a pixel, no apron: a sample's values are its pixel's sums (0 + s, as
        // below: −0 → +0), written straight into the output rows.
        float* o = refined.at(0, y - reg.y0);
        float* h = want_height ? heights.at(0, y - hreg.y0) : nullptr;
        for (size_t i = 0; i < count; ++i, o += out_ch) {
            for (int c = 0; c < out_ch; ++c)
                o[c] = pixel_mean(0.0 + rgba[4 * i + c], 1);
            if (h)
                h[i] = pixel_mean(0.0 + hs[i], 1);
        }
        return;
    }
    size_t i = 0;
    for (int x = hreg.x0; x < hreg.x1; ++x) {
        const bool inside = x >= reg.x0 && x < reg.x1 && row_inside;
        double acc[5] = {0, 0, 0, 0, 0};
        for (int k = 0; k < n * n; ++k, ++i) {
            for (int c = 0; c < 4; ++c)
                acc[c] += rgba[4 * i + c];
            acc[4] += want_height ? hs[i] : 0.0;
        }
        if (inside) {
            float* o = refined.at(x - reg.x0, y - reg.y0);
            for (int c = 0; c < out_ch; ++c)
                o[c] = pixel_mean(acc[c], n);
        }
        if (want_height)
            heights.at(x - hreg.x0, y - hreg.y0)[0] = pixel_mean(acc[4], n);
    }
}

// Stage "refine": eq. 5 over the region plus (for normals) a one-pixel apron of heights,
// clipped to the image, since normals need their neighbours' heights. Fills
// res.refined and res.counts, and `heights` over `hreg` when the plan wants heights.
// Every row goes through refine_row; false when canceled.
bool refine_stage(const Context& cx, const Sources& src, const BakeOptions& opt, const Region& hreg, Image& heights,
                  BakeResult& res)
{
    const Plan& plan = res.plan;
    const Region reg = res.region;
    const size_t nm = cx.job->materials.size();
    // Unset, not zero-filled: bake_row writes every pixel of both (refine_test's poison
    // test checks), and the rows' threads first-touch the pages.
    res.refined = Image(reg.width(), reg.height(), plan.has_alpha ? 4 : 3, ColorSpace::linear, Image::uninitialized);
    if (plan.eval_height)
        heights = Image(hreg.width(), hreg.height(), 1, ColorSpace::data, Image::uninitialized);
    const int threads = std::max(1, opt.threads);
    std::vector<Counters> per_thread(threads, zero_counters(nm));
    auto bytes = [](const Image& im) { return im.pixels.size() * sizeof(float); };
    bool finished =
        parallel_rows(hreg.height(), threads, opt.progress, per_thread,
                      [&](int r0, int r1, Counters& cnt) {
                          for (int y = hreg.y0 + r0; y < hreg.y0 + r1; ++y)
                              bake_row(cx, src, cnt, y, reg, hreg, res.refined, heights);
                      },
                      {{res.refined.pixels.data(), bytes(res.refined)}, {heights.pixels.data(), bytes(heights)}});
    res.counts = zero_counters(nm);
    for (const auto& c : per_thread)
        add_counts(res.counts, c);
    return finished;
}

// The normal map (§6) of `reg`: tangent-space normals by central differences of the
// height map (`heights` over `hreg` ⊇ reg, clipped to the out_w × out_h image), OpenGL
// convention (+Y up: image rows grow downwards, so the y slope flips sign). kx, ky turn
// a height difference per pixel into a slope. Rows split across threads (each pixel
// depends on the heights only, so the result is the same for any split).
Image normal_map(const Image& heights, const Region& hreg, const Region& reg, int out_w, int out_h, double kx,
                 double ky, int threads)
{
    Image normal(reg.width(), reg.height(), 3, ColorSpace::data, Image::uninitialized);
    auto h = [&](int x, int y) { return static_cast<double>(heights.at(x - hreg.x0, y - hreg.y0)[0]); };
    fan_out_rows(reg.height(), std::min(threads, reg.height() / 16), [&](int row) {
        const int y = reg.y0 + row;
        for (int x = reg.x0; x < reg.x1; ++x) {
            int xl = std::max(0, x - 1), xr = std::min(out_w - 1, x + 1);
            int yu = std::max(0, y - 1), yd = std::min(out_h - 1, y + 1);
            double dx = xr > xl ? (h(xr, y) - h(xl, y)) / (xr - xl) : 0.0;
            double dy = yd > yu ? (h(x, yd) - h(x, yu)) / (yd - yu) : 0.0;
            double nx = -dx * kx, ny = dy * ky, nz = 1.0;
            double len = std::sqrt(nx * nx + ny * ny + nz * nz);
            float* o = normal.at(x - reg.x0, y - reg.y0);
            o[0] = static_cast<float>(0.5 + 0.5 * nx / len);
            o[1] = static_cast<float>(0.5 + 0.5 * ny / len);
            o[2] = static_cast<float>(0.5 + 0.5 * nz / len);
        }
    });
    return normal;
}

// The part `reg` of `img`, which covers `from` ⊇ reg: row by row, rows split across
// threads (a copy: the same for any split).
Image crop(const Image& img, const Region& from, const Region& reg, int threads)
{
    Image out(reg.width(), reg.height(), img.channels, img.colorspace, Image::uninitialized);
    const size_t row_values = static_cast<size_t>(reg.width()) * static_cast<size_t>(img.channels);
    fan_out_rows(reg.height(), std::min(threads, reg.height() / 64), [&](int y) {
        const float* src = img.at(reg.x0 - from.x0, y + reg.y0 - from.y0);
        std::copy(src, src + row_values, out.at(0, y));
    });
    return out;
}

// Each tile against direct evaluation of the function it tabulates (the periodic one: a
// tile cannot hold any other) at kErrorSamples points. The differences are computed in
// chunks of points handed out to the threads (one tile's check is ~1 ms and grass's
// Worley several times that, so one tile per thread left a thread idle) and summed per
// tile in sample order afterwards, so the figures do not depend on the thread count.
constexpr int kErrorSamples = 4096;
std::vector<ErrorStats> tile_errors(const BakeFunctions& f, const Job& job, const Plan& plan, int threads)
{
    struct TileCheck {
        const LutTile* tile;
        const Pattern* pattern;
        std::array<double, 2> off;
        bool r;
    };
    std::vector<TileCheck> checks;
    for (int m : plan.materials_used)
        checks.push_back({f.lut.material_lut[m], &f.direct.material[m], f.direct.material_offset[m], false});
    if (plan.eval_f2)
        checks.push_back({f.lut.f2_lut, &f.direct.f2, f.direct.f2_offset, false});
    if (plan.eval_r)
        checks.push_back({f.lut.r_lut, &f.direct.r, {0.5, 0.5}, true});
    constexpr int kChunk = 256;
    constexpr int kChunks = kErrorSamples / kChunk;
    static_assert(kErrorSamples % kChunk == 0);
    std::vector<double> diff(checks.size() * kErrorSamples);
    fan_out_items(static_cast<int>(checks.size()) * kChunks, threads, [&](int item) {
        const int k = item / kChunks;
        const TileCheck& t = checks[static_cast<size_t>(k)];
        const double sc = t.r ? job.interpolation.scale : 1.0;
        for (int i = (item % kChunks) * kChunk, end = i + kChunk; i < end; ++i) {
            auto q = sample_point(job.seed + static_cast<uint64_t>(k), i, plan.tex_w, plan.tex_h);
            const double qx = q[0] * sc + t.off[0], qy = q[1] * sc + t.off[1];
            diff[static_cast<size_t>(k) * kErrorSamples + i] =
                sample_lut(*t.tile, qx, qy) - pattern_value(*t.pattern, qx, qy, 0.0, 2);
        }
    });
    std::vector<ErrorStats> out(checks.size());
    for (size_t k = 0; k < checks.size(); ++k) {
        out[k].name = checks[k].tile->name;
        for (int i = 0; i < kErrorSamples; ++i)
            add_error(out[k], diff[k * kErrorSamples + i]);
        finish_error(out[k]);
    }
    return out;
}

// The whole-pixel error's per-row sums (unfinished) of rows [ya, yb), the LUT bake
// against the direct one. Both sides are bake_row's pixels bit for bit: the LUT side of a
// row that res.refined holds whole (the region spans the output's width) is read from it,
// not baked again (the refine stage computed it with the same samples in the same batch,
// x in [0, out_w); want_height only adds the height); other rows are baked both ways.
// One partial sum per row: the same figure for every thread count and every split into
// row ranges. False when canceled.
bool whole_pixel_rows(const Context& cx, const BakeFunctions& f, const BakeOptions& opt, const BakeResult& res, int ya,
                      int yb, std::vector<ErrorStats>& part)
{
    const Plan& plan = *cx.plan;
    const int threads = std::max(1, opt.threads);
    const Region& reg = res.region;
    const bool whole_rows = reg.x0 == 0 && reg.x1 == plan.out_w;
    part.assign(static_cast<size_t>(yb - ya), ErrorStats{});
    const int ch = plan.has_alpha ? 4 : 3;
    // The stage bakes every pixel again (directly): it answers a cancel as the refine
    // stage does (the progress callback sees 1, the refinement being done).
    std::function<bool(double)> still_wanted;
    if (opt.progress)
        still_wanted = [&](double) { return opt.progress(1.0); };
    std::vector<Counters> per_thread(threads, zero_counters(cx.job->materials.size()));
    return parallel_rows(yb - ya, threads, still_wanted, per_thread, [&](int r0, int r1, Counters& cnt) {
        // One row of each bake, reused across the block's rows (bake_row sets every pixel).
        Image a(plan.out_w, 1, ch, ColorSpace::linear, Image::uninitialized), none;
        Image b(plan.out_w, 1, ch, ColorSpace::linear, Image::uninitialized);
        for (int y = ya + r0; y < ya + r1; ++y) {
            const Region row{0, y, plan.out_w, y + 1};
            const bool refined = whole_rows && y >= reg.y0 && y < reg.y1;
            if (!refined)
                bake_row(cx, f.lut, cnt, y, row, row, a, none);
            bake_row(cx, f.direct, cnt, y, row, row, b, none);
            const Image& lut = refined ? res.refined : a;
            const int ly = refined ? y - reg.y0 : 0;
            ErrorStats& pe = part[static_cast<size_t>(y - ya)];
            for (int x = 0; x < plan.out_w; ++x)
                for (int c = 0; c < 3; ++c)
                    add_error(pe, static_cast<double>(lut.at(x, ly)[c]) - b.at(x, 0)[c]);
        }
    });
}

// Above kExhaustiveErrorPixels: kErrorSamples sparse pixel centres (one sample each),
// the LUT bake against the direct one.
ErrorStats sparse_pixel_error(const Context& cx, const BakeFunctions& f)
{
    const Job& job = *cx.job;
    const Plan& plan = *cx.plan;
    const double sx = static_cast<double>(plan.tex_w) / plan.out_w, sy = static_cast<double>(plan.tex_h) / plan.out_h;
    std::vector<double> us(kErrorSamples), vs(kErrorSamples);
    for (int i = 0; i < kErrorSamples; ++i) {
        auto q = sample_point(job.seed, i, plan.out_w, plan.out_h);
        int x = std::min(plan.out_w - 1, static_cast<int>(q[0])), y = std::min(plan.out_h - 1, static_cast<int>(q[1]));
        us[i] = (x + 0.5) * sx;
        vs[i] = (y + 0.5) * sy;
    }
    Counters scratch = zero_counters(job.materials.size());
    RowScratch rs;
    std::vector<double> a(4 * kErrorSamples), b(4 * kErrorSamples);
    refine_row(cx, f.lut, scratch, us.data(), vs.data(), kErrorSamples, false, NoisePrecision::exact, rs,
               {a.data(), nullptr});
    refine_row(cx, f.direct, scratch, us.data(), vs.data(), kErrorSamples, false, NoisePrecision::exact, rs,
               {b.data(), nullptr});
    ErrorStats e;
    e.name = "bake";
    for (int i = 0; i < kErrorSamples; ++i)
        for (int c = 0; c < 3; ++c)
            add_error(e, a[4 * i + c] - b[4 * i + c]);
    finish_error(e);
    return e;
}

// Stage "lut_error": what the LUTs cost in accuracy, into res.lut_errors (and
// res.lut_error_rows). Each tile against its function (tile_errors), and whole pixels
// ("bake") against a direct bake of those functions: every pixel up to
// kExhaustiveErrorPixels (whole_pixel_rows, as opt.whole_pixel_error says), so
// `procbake compare` of the two bakes stays within the stated max; above, sparse
// (sparse_pixel_error). False when canceled (opt.progress answered false while the
// whole-pixel comparison ran).
bool lut_error_stage(const Context& cx, const BakeFunctions& f, const BakeOptions& opt, BakeResult& res)
{
    using Mode = BakeOptions::WholePixelError;
    const Plan& plan = *cx.plan;
    const bool exhaustive = static_cast<int64_t>(plan.out_w) * plan.out_h <= kExhaustiveErrorPixels;
    res.lut_errors.clear();
    if (opt.whole_pixel_error == Mode::region_rows)
        return !exhaustive || res.region.x0 != 0 || res.region.x1 != plan.out_w ||
               whole_pixel_rows(cx, f, opt, res, res.region.y0, res.region.y1, res.lut_error_rows);
    res.lut_errors = tile_errors(f, *cx.job, plan, std::max(1, opt.threads));
    if (!exhaustive) {
        res.lut_errors.push_back(sparse_pixel_error(cx, f));
        return true;
    }
    if (opt.whole_pixel_error == Mode::deferred)
        return true;
    std::vector<ErrorStats> rows;
    if (!whole_pixel_rows(cx, f, opt, res, 0, plan.out_h, rows))
        return false;
    res.lut_errors.push_back(whole_pixel_error_of(rows));
    return true;
}

}  // namespace

ErrorStats whole_pixel_error_of(const std::vector<ErrorStats>& rows)
{
    ErrorStats e;
    e.name = "bake";
    for (const auto& pe : rows) {
        e.rmse += pe.rmse;  // sums of squares until finish_error()
        e.max = std::max(e.max, pe.max);
        e.samples += pe.samples;
    }
    finish_error(e);
    return e;
}

void add_counts(EvalCounts& into, const EvalCounts& c)
{
    if (into.material.size() < c.material.size())
        into.material.resize(c.material.size(), 0);
    for (size_t m = 0; m < c.material.size(); ++m)
        into.material[m] += c.material[m];
    into.f2 += c.f2;
    into.r += c.r;
    into.lut_samples += c.lut_samples;
    into.samples += c.samples;
}

std::array<double, 2> pattern_offset(uint64_t seed, int material)
{
    uint64_t h = hash_combine(hash64(seed ^ 0x0ff5e7a11ull), static_cast<uint64_t>(material + 1));
    double ox = static_cast<double>(h & 65535) / 256.0 + 1.0 / 512.0;
    double oy = static_cast<double>((h >> 16) & 65535) / 256.0 + 1.0 / 512.0;
    return {ox, oy};
}

void prepare_bake_threads(int threads) noexcept
{
    reserve_fan_out(threads);
}

Result<BakeResult> bake(const Job& job, const BakeInputs& in, const BakeOptions& opt)
{
    BakeResult res;
    StageClock t0;
    reserve_fan_out(opt.threads);  // the threads start while the plan is made
    if (Status st = plan_stage(job, in, opt, res); !st)
        return st.error();
    const Plan& plan = res.plan;
    const Region reg = res.region;
    res.stages.push_back(t0.stop("plan"));

    t0 = StageClock{};
    const BakeFunctions f = functions_stage(job, plan, opt, res.luts);
    res.stages.push_back(t0.stop(f.tiles ? "luts" : "functions"));

    const Context cx = make_context(job, plan, in, &res.offsets);
    const Sources& src = f.used(plan);
    // The value memo serves the refine stage's functions only (the error stages evaluate
    // other sources); tiles handed in are not fingerprinted, so they go without it.
    MemoUse memo;
    Context memo_cx{};
    if (opt.value_memo && !opt.prebuilt_luts) {
        memo = {opt.value_memo, opt.value_memo_scope, make_memo_keys(job, plan, src, job.precision, *opt.value_memo)};
        memo_cx = cx;
        memo_cx.memo = &memo;
    }

    t0 = StageClock{};
    const int apron = plan.eval_normal ? 1 : 0;
    const Region hreg{std::max(0, reg.x0 - apron), std::max(0, reg.y0 - apron), std::min(plan.out_w, reg.x1 + apron),
                      std::min(plan.out_h, reg.y1 + apron)};
    Image heights;  // over hreg
    if (!refine_stage(memo.memo ? memo_cx : cx, src, opt, hreg, heights, res))
        return Error{ErrorKind::canceled, "", "bake canceled"};
    res.stages.push_back(t0.stop("refine"));

    if (plan.eval_normal) {
        t0 = StageClock{};
        const double sx = static_cast<double>(plan.tex_w) / plan.out_w;
        const double sy = static_cast<double>(plan.tex_h) / plan.out_h;
        // Height units → texels per pixel.
        const double kx = job.height_scale * job.normal_strength / sx;
        const double ky = job.height_scale * job.normal_strength / sy;
        res.normal = normal_map(heights, hreg, reg, plan.out_w, plan.out_h, kx, ky, std::max(1, opt.threads));
        res.stages.push_back(t0.stop("normal"));
    }
    // The height map covers the region; the apron was only for the normals.
    if (plan.eval_height)
        res.height = hreg == reg ? std::move(heights) : crop(heights, hreg, reg, std::max(1, opt.threads));

    if (f.tiles && opt.measure_lut_error) {
        t0 = StageClock{};
        if (!lut_error_stage(cx, f, opt, res))
            return Error{ErrorKind::canceled, "", "bake canceled"};
        res.stages.push_back(t0.stop("lut_error"));
    }

    if (opt.accuracy_reference) {
        t0 = StageClock{};
        auto acc =
            estimate_against(cx, src, *opt.accuracy_reference, in, opt.accuracy_pixels, std::max(1, opt.threads));
        if (!acc)
            return acc.error();
        res.accuracy = std::move(*acc);
        res.stages.push_back(t0.stop("accuracy"));
    }
    return res;
}

}  // namespace procbake
