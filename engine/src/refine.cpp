#include "engine/refine.h"

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cstdlib>
#include <cmath>
#include <list>
#include <memory>
#include <mutex>
#include <thread>

#include "engine/lut.h"
#include "engine/material.h"
#include "engine/noise.h"
#include "engine/noise_batch.h"
#include "engine/sample.h"

namespace procbake {

namespace {

using Clock = std::chrono::steady_clock;

double seconds_since(Clock::time_point t0)
{
    return std::chrono::duration<double>(Clock::now() - t0).count();
}

// Salts that decorrelate the functions of one bake.
constexpr uint64_t kSaltR = 0x52;
constexpr uint64_t kSaltF2 = 0xf2;
inline uint64_t material_salt(int m) { return 0x1000 + static_cast<uint64_t>(m); }

/// Where the pattern values of a sample come from: direct evaluation or LUT tiles.
struct Sources {
    bool lut = false;
    std::vector<Pattern> material;  // by material index (only used ones are built)
    Pattern f2, r;
    std::vector<const LutTile*> material_lut;
    const LutTile* f2_lut = nullptr;
    const LutTile* r_lut = nullptr;
    std::vector<std::array<double, 2>> material_offset;
    std::array<double, 2> f2_offset{};
};

struct Counters {
    std::vector<uint64_t> material;
    uint64_t f2 = 0, r = 0, lut = 0, samples = 0;
};

struct Context {
    const Job* job;
    const Plan* plan;
    const Image* tex;
    const Image* height;  // may be null
    std::vector<std::array<int, 2>> texel_offset;  // o(U) integers per texel (fractal)
};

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

struct SampleOut {
    double rgba[4];
    double height;
};

// One sample of eq. 5 at texture-space (u, v).
void refine_sample(const Context& cx, const Sources& src, Counters& cnt, double u, double v, bool want_height,
                   SampleOut* out)
{
    const Plan& plan = *cx.plan;
    const Job& job = *cx.job;
    const Image& tex = *cx.tex;
    ++cnt.samples;

    // Corners and their normalised weights ŵ_i.
    int nc;
    std::array<int64_t, 4> kx{}, ky{};
    std::array<double, 4> w{};
    if (plan.interp == InterpMode::nearest) {
        auto t = nearest_texel(u, v, plan.tex_w, plan.tex_h, plan.wrap);
        nc = 1;
        kx[0] = t[0];
        ky[0] = t[1];
        w[0] = 1.0;
    } else {
        Corners c = bilinear_corners(u, v, plan.tex_w, plan.tex_h, plan.wrap);
        nc = 4;
        kx = c.x;
        ky = c.y;
        w = c.w;
        if (plan.eval_r) {
            const InterpSpec& is = job.interpolation;
            std::array<double, 4> R{};
            for (int k = 0; k < 4; ++k) {
                const auto& o = cx.texel_offset[static_cast<size_t>(ky[k]) * plan.tex_w + kx[k]];
                double qx = u * is.scale + o[0] / 256.0, qy = v * is.scale + o[1] / 256.0;
                if (src.lut) {
                    R[k] = sample_lut(*src.r_lut, qx, qy);
                    ++cnt.lut;
                } else {
                    R[k] = pattern_value(src.r, qx, qy, 0.0, 2);
                }
            }
            cnt.r += 4;
            w = fractal_weights(w, R, is.r_min, is.amplitude);
        }
    }

    double z = 0;
    if (plan.dims == 3 && cx.height)
        z = sample_height(*cx.height, u, v, plan.tex_w, plan.tex_h, plan.wrap) * job.height_scale;

    // Pattern values: each material at most once per sample, f2 at most once.
    constexpr int kNone = -1;
    int cached_m[4] = {kNone, kNone, kNone, kNone};
    double cached_p[4] = {0, 0, 0, 0};
    int ncached = 0;
    double f2 = 1.0;
    bool f2_done = plan.blend == BlendMode::uniform;
    auto pattern = [&](int m) {
        for (int i = 0; i < ncached; ++i)
            if (cached_m[i] == m)
                return cached_p[i];
        const auto& o = src.material_offset[m];
        double p;
        if (src.lut) {
            p = sample_lut(*src.material_lut[m], u + o[0], v + o[1]);
            ++cnt.lut;
        } else {
            p = pattern_value(src.material[m], u + o[0], v + o[1], z, plan.dims);
        }
        ++cnt.material[m];
        cached_m[ncached] = m;
        cached_p[ncached++] = p;
        return p;
    };

    double acc[4] = {0, 0, 0, 0};
    double bump = 0;
    for (int k = 0; k < nc; ++k) {
        if (w[k] == 0.0)
            continue;
        const size_t ti = static_cast<size_t>(ky[k]) * plan.tex_w + kx[k];
        const float* t = tex.at(static_cast<int>(kx[k]), static_cast<int>(ky[k]));
        const int m = plan.texel_material[ti];
        const double c = plan.texel_coef[ti];
        double T[3] = {t[0], t[1], t[2]};
        if (m >= 0 && c > 0) {
            if (!f2_done) {
                const auto& o = src.f2_offset;
                if (src.lut) {
                    f2 = sample_lut(*src.f2_lut, u + o[0], v + o[1]);
                    ++cnt.lut;
                } else {
                    f2 = pattern_value(src.f2, u + o[0], v + o[1], z, plan.dims);
                }
                ++cnt.f2;
                f2_done = true;
            }
            double p = pattern(m);
            Rgb F = ramp_color(job.materials[m].ramp, p, t);
            for (int ch = 0; ch < 3; ++ch)
                T[ch] = plan.blend == BlendMode::uniform ? blend_uniform(t[ch], F[ch], c)
                                                         : blend_nonuniform(t[ch], F[ch], c, f2);
            if (want_height)
                bump += w[k] * c * f2 * (p - 0.5);
        }
        for (int ch = 0; ch < 3; ++ch)
            acc[ch] += w[k] * T[ch];
        acc[3] += w[k] * t[3];
    }
    for (int ch = 0; ch < 4; ++ch)
        out->rgba[ch] = acc[ch];
    if (want_height) {
        double base = cx.height ? sample_height(*cx.height, u, v, plan.tex_w, plan.tex_h, plan.wrap) : 0.5;
        out->height = base + 0.05 * bump;
    }
}

// The refinement of one output row (direct or through LUT tiles), vectorised across its samples:
// the same decisions and arithmetic as refine_sample, reordered into passes so that
// each function is evaluated for all the samples of the row that need it in one batch
// call (noise_batch.h, bit-identical to the scalar path). Each material is still
// evaluated at most once per sample, f2 only where refine_sample would, so the
// evaluation counts are unchanged.
struct RowScratch {
    struct Sample {
        int nc;
        std::array<int64_t, 4> kx, ky;
        std::array<double, 4> w;
        double u, v, z;
    };
    std::vector<Sample> s;
    std::vector<double> qx, qy, qz, val;  // batch inputs and outputs
    std::vector<double> R;                 // 4 per sample (fractal)
    std::vector<double> f2;                // per sample (1 where not needed)
    std::vector<std::vector<double>> mat;  // per material, per sample
    std::vector<std::vector<uint32_t>> who;  // per material: samples that need it
    std::vector<uint32_t> f2_who;
};

void refine_row_direct(const Context& cx, const Sources& src, Counters& cnt, const double* us, const double* vs,
                       size_t count, bool want_height, RowScratch& rs, SampleOut* out)
{
    const Plan& plan = *cx.plan;
    const Job& job = *cx.job;
    const Image& tex = *cx.tex;
    const size_t nm = job.materials.size();
    rs.s.resize(count);
    cnt.samples += count;

    // Corners, bilinear weights and the height coordinate.
    for (size_t i = 0; i < count; ++i) {
        auto& S = rs.s[i];
        S.u = us[i];
        S.v = vs[i];
        if (plan.interp == InterpMode::nearest) {
            auto t = nearest_texel(S.u, S.v, plan.tex_w, plan.tex_h, plan.wrap);
            S.nc = 1;
            S.kx[0] = t[0];
            S.ky[0] = t[1];
            S.w = {1.0, 0, 0, 0};
        } else {
            Corners c = bilinear_corners(S.u, S.v, plan.tex_w, plan.tex_h, plan.wrap);
            S.nc = 4;
            S.kx = c.x;
            S.ky = c.y;
            S.w = c.w;
        }
        S.z = 0;
        if (plan.dims == 3 && cx.height)
            S.z = sample_height(*cx.height, S.u, S.v, plan.tex_w, plan.tex_h, plan.wrap) * job.height_scale;
    }

    // R at the 4 corners of every sample (eq. 2), one batch.
    if (plan.interp != InterpMode::nearest && plan.eval_r) {
        const InterpSpec& is = job.interpolation;
        rs.qx.resize(4 * count);
        rs.qy.resize(4 * count);
        rs.R.resize(4 * count);
        for (size_t i = 0; i < count; ++i) {
            const auto& S = rs.s[i];
            for (int k = 0; k < 4; ++k) {
                const auto& o = cx.texel_offset[static_cast<size_t>(S.ky[k]) * plan.tex_w + S.kx[k]];
                rs.qx[4 * i + k] = S.u * is.scale + o[0] / 256.0;
                rs.qy[4 * i + k] = S.v * is.scale + o[1] / 256.0;
            }
        }
        if (src.lut) {
            sample_lut_batch(*src.r_lut, rs.qx.data(), rs.qy.data(), 4 * count, rs.R.data());
            cnt.lut += 4 * count;
        } else {
            pattern_batch(src.r, rs.qx.data(), rs.qy.data(), nullptr, 4 * count, 2, rs.R.data(), job.precision);
        }
        cnt.r += 4 * count;
        for (size_t i = 0; i < count; ++i) {
            auto& S = rs.s[i];
            std::array<double, 4> R{rs.R[4 * i], rs.R[4 * i + 1], rs.R[4 * i + 2], rs.R[4 * i + 3]};
            S.w = fractal_weights(S.w, R, is.r_min, is.amplitude);
        }
    }

    // Which functions each sample needs: exactly refine_sample's conditions.
    rs.who.resize(nm);
    rs.mat.resize(nm);
    for (auto& w : rs.who)
        w.clear();
    rs.f2_who.clear();
    const bool uniform = plan.blend == BlendMode::uniform;
    for (size_t i = 0; i < count; ++i) {
        const auto& S = rs.s[i];
        bool f2_needed = false;
        int seen[4];
        int nseen = 0;
        for (int k = 0; k < S.nc; ++k) {
            if (S.w[k] == 0.0)
                continue;
            const size_t ti = static_cast<size_t>(S.ky[k]) * plan.tex_w + S.kx[k];
            const int m = plan.texel_material[ti];
            if (m < 0 || !(plan.texel_coef[ti] > 0))
                continue;
            f2_needed = true;
            bool dup = false;
            for (int j = 0; j < nseen; ++j)
                dup = dup || seen[j] == m;
            if (!dup) {
                seen[nseen++] = m;
                rs.who[static_cast<size_t>(m)].push_back(static_cast<uint32_t>(i));
            }
        }
        if (f2_needed && !uniform)
            rs.f2_who.push_back(static_cast<uint32_t>(i));
    }

    // Evaluates pattern p (or samples its LUT tile) at (u, v) + off for the listed
    // samples into dst (by sample).
    auto eval = [&](const Pattern& p, const LutTile* tile, std::array<double, 2> off,
                    const std::vector<uint32_t>& who, std::vector<double>& dst) {
        const size_t k = who.size();
        if (k == 0)
            return;
        rs.qx.resize(k);
        rs.qy.resize(k);
        rs.qz.resize(k);
        rs.val.resize(k);
        for (size_t j = 0; j < k; ++j) {
            const auto& S = rs.s[who[j]];
            rs.qx[j] = S.u + off[0];
            rs.qy[j] = S.v + off[1];
            rs.qz[j] = S.z;
        }
        if (tile) {
            sample_lut_batch(*tile, rs.qx.data(), rs.qy.data(), k, rs.val.data());
            cnt.lut += k;
        } else {
            pattern_batch(p, rs.qx.data(), rs.qy.data(), rs.qz.data(), k, plan.dims, rs.val.data(), job.precision);
        }
        dst.resize(count);
        for (size_t j = 0; j < k; ++j)
            dst[who[j]] = rs.val[j];
    };
    for (size_t m = 0; m < nm; ++m) {
        eval(src.material[m], src.lut ? src.material_lut[m] : nullptr, src.material_offset[m], rs.who[m], rs.mat[m]);
        cnt.material[m] += rs.who[m].size();
    }
    rs.f2.assign(count, 1.0);
    eval(src.f2, src.lut ? src.f2_lut : nullptr, src.f2_offset, rs.f2_who, rs.f2);
    cnt.f2 += rs.f2_who.size();

    // Compose eq. 5 as refine_sample does.
    for (size_t i = 0; i < count; ++i) {
        const auto& S = rs.s[i];
        const double f2 = rs.f2[i];
        double acc[4] = {0, 0, 0, 0};
        double bump = 0;
        for (int k = 0; k < S.nc; ++k) {
            if (S.w[k] == 0.0)
                continue;
            const size_t ti = static_cast<size_t>(S.ky[k]) * plan.tex_w + S.kx[k];
            const float* t = tex.at(static_cast<int>(S.kx[k]), static_cast<int>(S.ky[k]));
            const int m = plan.texel_material[ti];
            const double c = plan.texel_coef[ti];
            double T[3] = {t[0], t[1], t[2]};
            if (m >= 0 && c > 0) {
                double p = rs.mat[static_cast<size_t>(m)][i];
                Rgb F = ramp_color(job.materials[m].ramp, p, t);
                for (int ch = 0; ch < 3; ++ch)
                    T[ch] = uniform ? blend_uniform(t[ch], F[ch], c) : blend_nonuniform(t[ch], F[ch], c, f2);
                if (want_height)
                    bump += S.w[k] * c * f2 * (p - 0.5);
            }
            for (int ch = 0; ch < 3; ++ch)
                acc[ch] += S.w[k] * T[ch];
            acc[3] += S.w[k] * t[3];
        }
        for (int ch = 0; ch < 4; ++ch)
            out[i].rgba[ch] = acc[ch];
        if (want_height) {
            double base =
                cx.height ? sample_height(*cx.height, S.u, S.v, plan.tex_w, plan.tex_h, plan.wrap) : 0.5;
            out[i].height = base + 0.05 * bump;
        }
    }
}

// Runs `rows(y0, y1, counters)` over row blocks on `threads` threads; blocks map to
// fixed rows, so the result does not depend on the thread count.
template <typename F>
bool parallel_rows(int height, int threads, const std::function<bool(double)>& progress, std::vector<Counters>& per_thread,
                   F&& rows)
{
    constexpr int kBlock = 8;
    const int blocks = (height + kBlock - 1) / kBlock;
    std::atomic<int> next{0};
    std::atomic<int> done{0};
    std::atomic<bool> cancel{false};
    std::mutex progress_mutex;
    auto work = [&](int id) {
        // Counted in a thread-local copy, merged once: the LUT path counts every sample,
        // and counters of two threads side by side in memory share cache lines (false
        // sharing cost the whole second core).
        Counters local = per_thread[id];
        struct Merge {
            Counters& from;
            Counters& into;
            ~Merge() { into = std::move(from); }
        } merge{local, per_thread[id]};
        for (;;) {
            if (cancel.load(std::memory_order_relaxed))
                return;
            int b = next.fetch_add(1);
            if (b >= blocks)
                return;
            rows(b * kBlock, std::min(height, (b + 1) * kBlock), local);
            int d = done.fetch_add(1) + 1;
            if (progress) {
                std::lock_guard<std::mutex> lock(progress_mutex);
                if (!progress(static_cast<double>(d) / blocks))
                    cancel = true;
            }
        }
    };
    threads = std::max(1, threads);
    std::vector<std::thread> pool;
    for (int i = 1; i < threads; ++i)
        pool.emplace_back(work, i);
    work(0);
    for (auto& t : pool)
        t.join();
    return !cancel.load();
}

// Fixed, quasi-random sample positions for error measurements (deterministic).
std::array<double, 2> sample_point(uint64_t seed, int i, double w, double h)
{
    uint64_t a = hash_combine(hash64(seed ^ 0xe770ull), static_cast<uint64_t>(i));
    return {hash_to_unit(a) * w, hash_to_unit(hash64(a)) * h};
}

void accumulate(ErrorStats& e, double d)
{
    d = std::fabs(d);
    e.rmse += d * d;
    e.max = std::max(e.max, d);
    ++e.samples;
}

void finish(ErrorStats& e)
{
    e.rmse = e.samples > 0 ? std::sqrt(e.rmse / e.samples) : 0.0;
}

FunctionSpec r_spec_of(const Job& job)
{
    const InterpSpec& is = job.interpolation;
    return {FunctionKind::fbm, FractalParams{is.octaves, is.H, is.lacunarity, 1.0, 2.0, 1.0, Basis::perlin}};
}

// The patterns the plan needs, periodic with `period` (> 0: what LUT tiles tabulate)
// or not (0); nothing the plan skips is built.
Sources make_sources(const Job& job, const Plan& plan, double period)
{
    const int nm = static_cast<int>(job.materials.size());
    const double footprint = plan.band_limit ? plan.footprint : 0.0;
    Sources s;
    s.material.resize(nm);
    s.material_offset.resize(nm);
    for (int m = 0; m < nm; ++m)
        s.material_offset[m] = pattern_offset(job.seed, m);
    s.f2_offset = pattern_offset(job.seed, -1);
    for (int m : plan.materials_used)
        s.material[m] = make_pattern(job.materials[m].function, job.seed, material_salt(m), footprint, period);
    if (plan.eval_f2)
        s.f2 = make_pattern(job.blend.f2, job.seed, kSaltF2, footprint, period);
    // R's domain is q = P·s_r + o, so its footprint is scaled by s_r.
    if (plan.eval_r)
        s.r = make_pattern(r_spec_of(job), job.seed, kSaltR, footprint * job.interpolation.scale, period);
    return s;
}

// Test-only (refine.h): octave 1's frequency scaled by k in the functions bake()
// evaluates directly, never in bake_functions().
void apply_test_mutation(Sources& s)
{
    const double k = test_mutate_octave_freq();
    if (k == 1.0)
        return;
    auto mutate = [k](Pattern& p) {
        if (p.main.count > 1)
            p.main.freq[1] *= k;
    };
    for (auto& p : s.material)
        mutate(p);
    mutate(s.f2);
    mutate(s.r);
}

// Process-wide cache of built tiles: a tile is a pure function of its pattern's spec,
// seed, salt, band-limit footprint, N and L, so bakes that share a function (the
// interactive preview re-bakes while one parameter changes) reuse it instead of
// re-evaluating N² points. The key holds the raw bits of every input; hits are
// bit-identical to a fresh build. Bounded to kCacheBytes, least recently used first out.
class TileCache {
public:
    static std::string key(const FunctionSpec& f, uint64_t seed, uint64_t salt, double footprint, int N, double L,
                           const std::string& name)
    {
        std::string k = name;
        auto put = [&k](const void* p, size_t n) { k.append(static_cast<const char*>(p), n); };
        const FractalParams& q = f.params;
        const double d[] = {q.octaves, q.H, q.lacunarity, q.offset, q.gain, q.scale, footprint, L};
        const int64_t i[] = {static_cast<int64_t>(f.kind), static_cast<int64_t>(q.basis), N,
                             static_cast<int64_t>(seed), static_cast<int64_t>(salt)};
        put(d, sizeof d);
        put(i, sizeof i);
        return k;
    }

    template <typename Build>
    std::shared_ptr<const LutTile> get(const std::string& k, Build&& build)
    {
        {
            std::lock_guard<std::mutex> lock(mutex_);
            for (auto it = entries_.begin(); it != entries_.end(); ++it)
                if (it->first == k) {
                    entries_.splice(entries_.begin(), entries_, it);
                    return entries_.front().second;
                }
        }
        auto t = std::make_shared<const LutTile>(build());
        const size_t bytes = t->values.size() * (sizeof(double) + sizeof(uint16_t));
        std::lock_guard<std::mutex> lock(mutex_);
        if (bytes <= kCacheBytes / 4) {
            entries_.emplace_front(k, t);
            bytes_ += bytes;
            while (bytes_ > kCacheBytes && !entries_.empty()) {
                const auto& last = entries_.back().second;
                bytes_ -= last->values.size() * (sizeof(double) + sizeof(uint16_t));
                entries_.pop_back();
            }
        }
        return t;
    }

private:
    static constexpr size_t kCacheBytes = size_t{256} << 20;
    std::mutex mutex_;
    std::list<std::pair<std::string, std::shared_ptr<const LutTile>>> entries_;
    size_t bytes_ = 0;
};

TileCache& tile_cache()
{
    static TileCache cache;
    return cache;
}

// Tabulates the periodic patterns into `luts` and points `lut` at them (`lut` may be
// `periodic` itself). `luts` must not be resized afterwards.
void build_tiles(const Job& job, const Plan& plan, const Sources& periodic, int threads,
                 std::vector<std::shared_ptr<const LutTile>>& luts, Sources& lut,
                 const std::vector<std::shared_ptr<const LutTile>>* prebuilt = nullptr)
{
    const int nm = static_cast<int>(job.materials.size());
    const int N = job.lut->size;
    const double L = job.lut->period;
    luts.clear();
    luts.reserve(plan.materials_used.size() + 2);
    // The footprints and salts below are make_sources' own.
    const double footprint = plan.band_limit ? plan.footprint : 0.0;
    // Tiles handed in by the caller, taken in order when they are the ones this plan needs.
    size_t next = 0;
    const size_t want = plan.materials_used.size() + (plan.eval_f2 ? 1 : 0) + (plan.eval_r ? 1 : 0);
    const bool reuse = prebuilt && prebuilt->size() == want &&
                       std::all_of(prebuilt->begin(), prebuilt->end(), [&](const auto& t) {
                           return t && t->size == N && t->period == L;
                       });
    auto cached = [&](const std::string& name, const FunctionSpec& f, uint64_t salt, double fp,
                      const Pattern& p) -> std::shared_ptr<const LutTile> {
        if (reuse && (*prebuilt)[next]->name == name)
            return (*prebuilt)[next++];
        return tile_cache().get(TileCache::key(f, job.seed, salt, fp, N, L, name),
                                [&] { return bake_lut(name, p, N, L, threads); });
    };
    for (int m : plan.materials_used)
        luts.push_back(cached("lut_f_" + std::to_string(m) + "_" + to_string(job.materials[m].function.kind),
                              job.materials[m].function, material_salt(m), footprint, periodic.material[m]));
    if (plan.eval_f2)
        luts.push_back(cached("lut_f2", job.blend.f2, kSaltF2, footprint, periodic.f2));
    if (plan.eval_r)
        luts.push_back(cached("lut_r", r_spec_of(job), kSaltR, footprint * job.interpolation.scale, periodic.r));
    lut.lut = true;
    lut.material_lut.assign(nm, nullptr);
    size_t i = 0;
    for (int m : plan.materials_used)
        lut.material_lut[m] = luts[i++].get();
    if (plan.eval_f2)
        lut.f2_lut = luts[i++].get();
    if (plan.eval_r)
        lut.r_lut = luts[i++].get();
}

// The per-texel corner offsets o(U) of eq. 2 (fractal only); `offsets` (may be null)
// receives them as an image for the offset-map artifact.
Context make_context(const Job& job, const Plan& plan, const BakeInputs& in, Image* offsets)
{
    Context cx{&job, &plan, in.texture, in.heightfield, {}};
    if (plan.interp != InterpMode::fractal)
        return cx;
    if (offsets)
        *offsets = Image(plan.tex_w, plan.tex_h, 2, ColorSpace::data);
    cx.texel_offset.resize(static_cast<size_t>(plan.tex_w) * plan.tex_h);
    for (int y = 0; y < plan.tex_h; ++y)
        for (int x = 0; x < plan.tex_w; ++x) {
            int kx, ky;
            corner_offset(job.seed, x, y, &kx, &ky);
            cx.texel_offset[static_cast<size_t>(y) * plan.tex_w + x] = {kx, ky};
            if (offsets) {
                offsets->at(x, y)[0] = static_cast<float>(kx);
                offsets->at(x, y)[1] = static_cast<float>(ky);
            }
        }
    return cx;
}

// One output pixel exactly as bake() computes it (same sub-sample order and float
// rounding), so a sparse estimate reads the numbers a full bake would write.
void pixel_rgb(const Context& cx, const Sources& src, Counters& cnt, int x, int y, float out[3])
{
    const Plan& plan = *cx.plan;
    const int n = plan.sample_grid;
    const double sx = static_cast<double>(plan.tex_w) / plan.out_w, sy = static_cast<double>(plan.tex_h) / plan.out_h;
    const double inv = 1.0 / (n * n);
    double acc[3] = {0, 0, 0};
    SampleOut s;
    for (int b = 0; b < n; ++b)
        for (int a = 0; a < n; ++a) {
            double u = (x + (a + 0.5) / n) * sx, v = (y + (b + 0.5) / n) * sy;
            refine_sample(cx, src, cnt, u, v, false, &s);
            for (int c = 0; c < 3; ++c)
                acc[c] += s.rgba[c];
        }
    for (int c = 0; c < 3; ++c)
        out[c] = static_cast<float>(n == 1 ? acc[c] : acc[c] * inv);
}

// The error of the job behind (cx, src) against `reference` (evaluated directly) on
// sparse pixels. Positions depend on the reference's seed only, so every setting of a
// job is measured on the same pixels.
Result<ErrorStats> estimate_against(const Context& cx, const Sources& src, const Job& reference,
                                    const BakeInputs& in, int pixels)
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
    Sources rsrc = make_sources(reference, *rplan, rplan->use_lut ? reference.lut->period : 0.0);
    Context rcx = make_context(reference, *rplan, in, nullptr);
    Counters scratch, rscratch;
    scratch.material.assign(cx.job->materials.size(), 0);
    rscratch.material.assign(reference.materials.size(), 0);
    ErrorStats e;
    e.name = "accuracy";
    for (int i = 0; i < pixels; ++i) {
        auto q = sample_point(reference.seed ^ 0xacc0ull, i, plan.out_w, plan.out_h);
        int x = std::min(plan.out_w - 1, static_cast<int>(q[0])), y = std::min(plan.out_h - 1, static_cast<int>(q[1]));
        float a[3], b[3];
        pixel_rgb(cx, src, scratch, x, y, a);
        pixel_rgb(rcx, rsrc, rscratch, x, y, b);
        for (int c = 0; c < 3; ++c)
            accumulate(e, static_cast<double>(a[c]) - b[c]);
    }
    finish(e);
    return e;
}

}  // namespace

BakeFunctions bake_functions(const Job& job, const Plan& plan, double period)
{
    Sources s = make_sources(job, plan, period);
    return {std::move(s.material), std::move(s.f2), std::move(s.r), std::move(s.material_offset), s.f2_offset};
}

double test_mutate_octave_freq()
{
    const char* e = std::getenv("PROCBAKE_TEST_MUTATE_OCTAVE_FREQ");
    if (!e || !*e)
        return 1.0;
    double k = std::strtod(e, nullptr);
    return std::isfinite(k) && k > 0 ? k : 1.0;
}

std::array<double, 2> pattern_offset(uint64_t seed, int material)
{
    uint64_t h = hash_combine(hash64(seed ^ 0x0ff5e7a11ull), static_cast<uint64_t>(material + 1));
    double ox = static_cast<double>(h & 65535) / 256.0 + 1.0 / 512.0;
    double oy = static_cast<double>((h >> 16) & 65535) / 256.0 + 1.0 / 512.0;
    return {ox, oy};
}

Result<BakeResult> bake(const Job& job, const BakeInputs& in, const BakeOptions& opt)
{
    BakeResult res;
    auto t0 = Clock::now();
    auto plan_r = make_plan(job, in);
    if (!plan_r)
        return plan_r.error();
    res.plan = std::move(*plan_r);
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
    res.stages.push_back({"plan", seconds_since(t0)});

    const int nm = static_cast<int>(job.materials.size());
    const int threads = std::max(1, opt.threads);
    const bool tiles = plan.use_lut && opt.lut_evaluation == LutEvaluation::tiles;

    // Build the functions the plan needs, and nothing else.
    t0 = Clock::now();
    Sources direct = make_sources(job, plan, 0.0);
    apply_test_mutation(direct);
    Sources lut = direct;
    lut.lut = tiles;
    // `periodic` holds the tiled functions themselves: what the tiles tabulate,
    // evaluated directly (the reference for the tiles' error).
    Sources periodic = plan.use_lut ? make_sources(job, plan, job.lut->period) : direct;
    if (tiles)
        build_tiles(job, plan, periodic, threads, res.luts, lut, opt.prebuilt_luts);
    res.stages.push_back({tiles ? "luts" : "functions", seconds_since(t0)});

    Context cx = make_context(job, plan, in, &res.offsets);

    // The refinement itself, over the region plus (for normals) a one-pixel apron of
    // heights, clipped to the image: normals need their neighbours' heights.
    t0 = Clock::now();
    const Sources& src = tiles ? lut : plan.use_lut ? periodic : direct;
    const int out_ch = plan.has_alpha ? 4 : 3;
    const Region reg = res.region;
    const int apron = plan.eval_normal ? 1 : 0;
    const Region hreg{std::max(0, reg.x0 - apron), std::max(0, reg.y0 - apron), std::min(plan.out_w, reg.x1 + apron),
                      std::min(plan.out_h, reg.y1 + apron)};
    res.refined = Image(reg.width(), reg.height(), out_ch, ColorSpace::linear);
    const bool want_height = plan.eval_height;
    Image heights;  // over hreg
    if (want_height)
        heights = Image(hreg.width(), hreg.height(), 1, ColorSpace::data);
    std::vector<Counters> per_thread(threads);
    for (auto& c : per_thread)
        c.material.assign(nm, 0);
    const int n = plan.sample_grid;
    const double sx = static_cast<double>(plan.tex_w) / plan.out_w, sy = static_cast<double>(plan.tex_h) / plan.out_h;
    const double inv = 1.0 / (n * n);
    // Every bake goes row by row through the batch path (noise_batch.h and
    // sample_lut_batch, bit-identical to refine_sample's per-sample path, which the
    // sparse error estimates use).
    bool finished = parallel_rows(hreg.height(), threads, opt.progress, per_thread, [&](int r0, int r1, Counters& cnt) {
        // Per thread, kept across row blocks: fresh vectors per 8-row block cost a
        // page-faulting allocation each (a 2048-pixel row's samples are ~650 KB).
        thread_local RowScratch rs;
        thread_local std::vector<double> us, vs;
        thread_local std::vector<SampleOut> outs;
        for (int y = hreg.y0 + r0; y < hreg.y0 + r1; ++y) {
            // Samples in (x, b, a) order: each pixel's sub-samples stay consecutive and
            // are accumulated in pixel_rgb's order.
            us.clear();
            vs.clear();
            for (int x = hreg.x0; x < hreg.x1; ++x)
                for (int b = 0; b < n; ++b)
                    for (int a = 0; a < n; ++a) {
                        us.push_back((x + (a + 0.5) / n) * sx);
                        vs.push_back((y + (b + 0.5) / n) * sy);
                    }
            outs.resize(us.size());
            refine_row_direct(cx, src, cnt, us.data(), vs.data(), us.size(), want_height, rs, outs.data());
            size_t i = 0;
            for (int x = hreg.x0; x < hreg.x1; ++x) {
                const bool inside = x >= reg.x0 && x < reg.x1 && y >= reg.y0 && y < reg.y1;
                double acc[5] = {0, 0, 0, 0, 0};
                for (int k = 0; k < n * n; ++k, ++i) {
                    for (int c = 0; c < 4; ++c)
                        acc[c] += outs[i].rgba[c];
                    acc[4] += want_height ? outs[i].height : 0.0;
                }
                if (inside) {
                    float* o = res.refined.at(x - reg.x0, y - reg.y0);
                    for (int c = 0; c < out_ch; ++c)
                        o[c] = static_cast<float>(n == 1 ? acc[c] : acc[c] * inv);
                }
                if (want_height)
                    heights.at(x - hreg.x0, y - hreg.y0)[0] = static_cast<float>(n == 1 ? acc[4] : acc[4] * inv);
            }
        }
    });
    if (!finished)
        return Error{ErrorKind::canceled, "", "bake canceled"};
    res.counts.material.assign(nm, 0);
    for (const auto& c : per_thread) {
        for (int m = 0; m < nm; ++m)
            res.counts.material[m] += c.material[m];
        res.counts.f2 += c.f2;
        res.counts.r += c.r;
        res.counts.lut_samples += c.lut;
        res.counts.samples += c.samples;
    }
    res.stages.push_back({"refine", seconds_since(t0)});

    if (plan.eval_normal) {
        // Tangent-space normals by central differences of the height map, OpenGL
        // convention (+Y up: image rows grow downwards, so the y slope flips sign).
        t0 = Clock::now();
        res.normal = Image(reg.width(), reg.height(), 3, ColorSpace::data);
        const double kx = job.height_scale * job.normal_strength / sx;  // height units → texels per pixel
        const double ky = job.height_scale * job.normal_strength / sy;
        auto h = [&](int x, int y) { return static_cast<double>(heights.at(x - hreg.x0, y - hreg.y0)[0]); };
        // Rows split across the bake's threads (each pixel depends on the heights only,
        // so the result is the same for any split).
        auto normal_rows = [&](int first, int stride) {
            for (int y = reg.y0 + first; y < reg.y1; y += stride)
            for (int x = reg.x0; x < reg.x1; ++x) {
                int xl = std::max(0, x - 1), xr = std::min(plan.out_w - 1, x + 1);
                int yu = std::max(0, y - 1), yd = std::min(plan.out_h - 1, y + 1);
                double dx = xr > xl ? (h(xr, y) - h(xl, y)) / (xr - xl) : 0.0;
                double dy = yd > yu ? (h(x, yd) - h(x, yu)) / (yd - yu) : 0.0;
                double nx = -dx * kx, ny = dy * ky, nz = 1.0;
                double len = std::sqrt(nx * nx + ny * ny + nz * nz);
                float* o = res.normal.at(x - reg.x0, y - reg.y0);
                o[0] = static_cast<float>(0.5 + 0.5 * nx / len);
                o[1] = static_cast<float>(0.5 + 0.5 * ny / len);
                o[2] = static_cast<float>(0.5 + 0.5 * nz / len);
            }
        };
        const int nt = std::max(1, std::min(threads, reg.height() / 16));
        std::vector<std::thread> pool;
        for (int k = 1; k < nt; ++k)
            pool.emplace_back(normal_rows, k, nt);
        normal_rows(0, nt);
        for (auto& t : pool)
            t.join();
        res.stages.push_back({"normal", seconds_since(t0)});
    }
    if (want_height) {
        // The height map covers the region; the apron was only for the normals.
        res.height = Image(reg.width(), reg.height(), 1, ColorSpace::data);
        for (int y = 0; y < reg.height(); ++y)
            for (int x = 0; x < reg.width(); ++x)
                res.height.at(x, y)[0] = heights.at(x + reg.x0 - hreg.x0, y + reg.y0 - hreg.y0)[0];
    }

    if (tiles && opt.measure_lut_error) {
        // What the LUTs cost in accuracy: each tile against direct evaluation of the
        // function it tabulates (the periodic one: a tile cannot hold any other), and
        // whole pixels against a direct bake of those functions.
        t0 = Clock::now();
        constexpr int kSamples = 4096;
        size_t li = 0;
        auto tile_error = [&](const LutTile& t, const Pattern& p, std::array<double, 2> off, bool r) {
            ErrorStats e;
            e.name = t.name;
            for (int i = 0; i < kSamples; ++i) {
                auto q = sample_point(job.seed + li, i, plan.tex_w, plan.tex_h);
                double qx = q[0] + off[0], qy = q[1] + off[1];
                if (r) {
                    qx = q[0] * job.interpolation.scale + off[0];
                    qy = q[1] * job.interpolation.scale + off[1];
                }
                accumulate(e, sample_lut(t, qx, qy) - pattern_value(p, qx, qy, 0.0, 2));
            }
            finish(e);
            ++li;
            return e;
        };
        for (int m : plan.materials_used)
            res.lut_errors.push_back(tile_error(*lut.material_lut[m], periodic.material[m], direct.material_offset[m], false));
        if (plan.eval_f2)
            res.lut_errors.push_back(tile_error(*lut.f2_lut, periodic.f2, direct.f2_offset, false));
        if (plan.eval_r)
            res.lut_errors.push_back(tile_error(*lut.r_lut, periodic.r, {0.5, 0.5}, true));
        ErrorStats e;
        e.name = "bake";
        Counters scratch;
        scratch.material.assign(nm, 0);
        Context dcx = cx;
        for (int i = 0; i < kSamples; ++i) {
            auto q = sample_point(job.seed, i, plan.out_w, plan.out_h);
            int x = std::min(plan.out_w - 1, static_cast<int>(q[0])), y = std::min(plan.out_h - 1, static_cast<int>(q[1]));
            double u = (x + 0.5) * sx, v = (y + 0.5) * sy;
            SampleOut a, b;
            refine_sample(cx, lut, scratch, u, v, false, &a);
            refine_sample(dcx, periodic, scratch, u, v, false, &b);
            for (int c = 0; c < 3; ++c)
                accumulate(e, a.rgba[c] - b.rgba[c]);
        }
        finish(e);
        res.lut_errors.push_back(e);
        res.stages.push_back({"lut_error", seconds_since(t0)});
    }

    if (opt.accuracy_reference) {
        t0 = Clock::now();
        auto acc = estimate_against(cx, src, *opt.accuracy_reference, in, opt.accuracy_pixels);
        if (!acc)
            return acc.error();
        res.accuracy = std::move(*acc);
        res.stages.push_back({"accuracy", seconds_since(t0)});
    }
    return res;
}

Result<ErrorStats> estimate_error(const Job& job, const BakeInputs& in, const Job& reference, int pixels,
                                  LutEvaluation job_evaluation, int threads)
{
    auto plan = make_plan(job, in);
    if (!plan)
        return plan.error();
    const bool tiles = plan->use_lut && job_evaluation == LutEvaluation::tiles;
    Sources src = make_sources(job, *plan, plan->use_lut ? job.lut->period : 0.0);
    std::vector<std::shared_ptr<const LutTile>> luts;
    if (tiles)
        build_tiles(job, *plan, src, std::max(1, threads), luts, src);
    Context cx = make_context(job, *plan, in, nullptr);
    return estimate_against(cx, src, reference, in, pixels);
}

}  // namespace procbake
