// The functions a plan needs: its patterns (direct or periodic), their LUT tiles (built
// once and shared through a process-wide cache) and the per-texel corner offsets of eq. 2.
#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <list>
#include <memory>
#include <mutex>
#include <string>

#include "engine/lut.h"
#include "engine/material.h"
#include "engine/sample.h"
#include "parallel.h"
#include "refine_internal.h"

namespace procbake {

namespace {

// Salts that decorrelate the functions of one bake.
constexpr uint64_t kSaltR = 0x52;
constexpr uint64_t kSaltF2 = 0xf2;
inline uint64_t material_salt(int m)
{
    return 0x1000 + static_cast<uint64_t>(m);
}

FunctionSpec r_spec_of(const Job& job)
{
    const InterpSpec& is = job.interpolation;
    return {FunctionKind::fbm, FractalParams{is.octaves, is.H, is.lacunarity, 1.0, 2.0, 1.0, Basis::perlin}};
}

// Process-wide cache of built tiles: a tile is a pure function of its pattern's spec,
// seed, salt, band-limit footprint, N and L, so bakes that share a function (the
// interactive preview re-bakes while one parameter changes) reuse it instead of
// re-evaluating N² points. The key holds the raw bits of every input; hits are
// bit-identical to a fresh build. Bounded to kCacheBytes, least recently used first out.
class TileCache {
public:
    static std::string key(const FunctionSpec& f, uint64_t seed, uint64_t salt, double footprint, int nx, int ny,
                           std::array<double, 2> L, const std::string& name)
    {
        std::string k = name;
        auto put = [&k](const void* p, size_t n) { k.append(static_cast<const char*>(p), n); };
        const FractalParams& q = f.params;
        const double d[] = {q.octaves, q.H, q.lacunarity, q.offset, q.gain, q.scale, footprint, L[0], L[1]};
        const int64_t i[] = {static_cast<int64_t>(f.kind), static_cast<int64_t>(q.basis), nx, ny,
                             static_cast<int64_t>(seed),   static_cast<int64_t>(salt)};
        put(d, sizeof d);
        put(i, sizeof i);
        return k;
    }

    /// The tile kept under k (now the most recently used), or null.
    std::shared_ptr<const LutTile> find(const std::string& k)
    {
        std::lock_guard<std::mutex> lock(mutex_);
        for (auto it = entries_.begin(); it != entries_.end(); ++it)
            if (it->first == k) {
                entries_.splice(entries_.begin(), entries_, it);
                return entries_.front().second;
            }
        return nullptr;
    }

    /// Keeps t under k unless another bake kept one there meanwhile (the same bits).
    void put(const std::string& k, std::shared_ptr<const LutTile> t)
    {
        const size_t bytes = bytes_of(*t);
        std::lock_guard<std::mutex> lock(mutex_);
        if (bytes > kCacheBytes / 4 ||
            std::any_of(entries_.begin(), entries_.end(), [&](const auto& e) { return e.first == k; }))
            return;
        entries_.emplace_front(k, std::move(t));
        bytes_ += bytes;
        while (bytes_ > kCacheBytes && !entries_.empty()) {
            const auto& last = entries_.back().second;
            bytes_ -= bytes_of(*last);
            entries_.pop_back();
        }
    }

private:
    // What a kept tile costs: its values.
    static size_t bytes_of(const LutTile& t) { return t.values.size() * sizeof(double); }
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

}  // namespace

std::array<double, 2> r_period_of(const Job& job, const Plan& plan)
{
    return {plan.period[0] * job.interpolation.scale, plan.period[1] * job.interpolation.scale};
}

Sources make_sources(const Job& job, const Plan& plan)
{
    const std::array<double, 2> period = plan.period;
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
        s.r =
            make_pattern(r_spec_of(job), job.seed, kSaltR, footprint * job.interpolation.scale, r_period_of(job, plan));
    return s;
}

PlanFunctions plan_functions(const Job& job, const Plan& plan)
{
    Sources s = make_sources(job, plan);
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

// Test-only (refine.h): octave 1's frequency scaled by k in the functions bake()
// evaluates directly, never in plan_functions().
void apply_test_mutation(Sources& s)
{
    const double k = test_mutate_octave_freq();
    if (k == 1.0)
        return;
    auto mutate = [k](Pattern& p) {
        if (p.main.count > 1)
            for (double& f : p.main.freq[1])
                f *= k;
    };
    for (auto& p : s.material)
        mutate(p);
    mutate(s.f2);
    mutate(s.r);
}

namespace {

// Fills every row of the shells in `build` from their patterns, the rows of all tiles
// handed out a few at a time to `threads` threads: one pool for all tiles, so no thread
// waits at the end of each tile, and a thread the machine slows takes fewer rows.
// Each thread first faults in its share of every tile's pages (buffer_prefault), the
// share rotating from tile to tile: a 512² tile is one 2 MiB page, so tile i's goes to
// one thread and tile i + 1's to the next. Otherwise both threads start on tile 0's rows
// and meet in its page, one waiting (~2-3 ms a page on this kind of VM) while the other
// faults it, tile after tile.
void fill_tiles(const std::vector<std::pair<std::unique_ptr<LutTile>, const Pattern*>>& build, int threads)
{
    constexpr int kRows = 4;
    std::vector<int> first(build.size() + 1, 0);  // item index of each tile's first block
    for (size_t i = 0; i < build.size(); ++i)
        first[i + 1] = first[i] + (build[i].first->size_y + kRows - 1) / kRows;
    auto prefault = [&](int id, int n) {
        for (size_t i = 0; i < build.size(); ++i) {
            const auto& v = build[i].first->values;
            buffer_prefault(v.data(), v.size() * sizeof(double), static_cast<int>((static_cast<size_t>(id) + i) % n),
                            n);
        }
    };
    fan_out_items(first.back(), threads, prefault, [&](int item) {
        const size_t i = static_cast<size_t>(std::upper_bound(first.begin(), first.end(), item) - first.begin()) - 1;
        const int b = (item - first[i]) * kRows;
        fill_lut_rows(*build[i].first, *build[i].second, b, b + kRows);
    });
}

}  // namespace

void build_tiles(const Job& job, const Plan& plan, const Sources& periodic, int threads,
                 std::vector<std::shared_ptr<const LutTile>>& luts, Sources& lut,
                 const std::vector<std::shared_ptr<const LutTile>>* prebuilt, bool use_cache)
{
    const int nm = static_cast<int>(job.materials.size());
    const int NX = plan.lut_nx, NY = plan.lut_ny;
    const std::array<double, 2> L = plan.period, LR = r_period_of(job, plan);
    luts.clear();
    luts.reserve(plan.materials_used.size() + 2);
    // The footprints and salts below are make_sources' own.
    const double footprint = plan.band_limit ? plan.footprint : 0.0;
    // Tiles handed in by the caller, taken in order when they are the ones this plan needs.
    size_t next = 0;
    const size_t want = plan.materials_used.size() + (plan.eval_f2 ? 1 : 0) + (plan.eval_r ? 1 : 0);
    const bool reuse =
        prebuilt && prebuilt->size() == want && std::all_of(prebuilt->begin(), prebuilt->end(), [&](const auto& t) {
            return t && t->size_x == NX && t->size_y == NY &&
                   ((t->period_x == L[0] && t->period_y == L[1]) ||
                    (t->name == "lut_r" && t->period_x == LR[0] && t->period_y == LR[1]));
        });
    // Each tile is taken from the caller, else from the cache, else built below.
    std::vector<std::pair<std::unique_ptr<LutTile>, const Pattern*>> build;  // (shell, its pattern), in luts' order
    std::vector<std::pair<size_t, std::string>> keep;  // (index in luts, cache key) of built tiles
    auto take = [&](const std::string& name, const FunctionSpec& f, uint64_t salt, double fp, const Pattern& p,
                    std::array<double, 2> period) {
        std::shared_ptr<const LutTile> t;
        std::string k;
        if (reuse && (*prebuilt)[next]->name == name)
            t = (*prebuilt)[next++];
        else if (use_cache) {
            k = TileCache::key(f, job.seed, salt, fp, NX, NY, period, name);
            t = tile_cache().find(k);
        }
        if (!t) {
            build.emplace_back(std::make_unique<LutTile>(lut_tile_shell(name, NX, NY, period)), &p);
            if (use_cache)
                keep.emplace_back(luts.size(), std::move(k));
        }
        luts.push_back(std::move(t));  // null until built
    };
    for (int m : plan.materials_used)
        take("lut_f_" + std::to_string(m) + "_" + to_string(job.materials[m].function.kind), job.materials[m].function,
             material_salt(m), footprint, periodic.material[m], L);
    if (plan.eval_f2)
        take("lut_f2", job.blend.f2, kSaltF2, footprint, periodic.f2, L);
    if (plan.eval_r)
        take("lut_r", r_spec_of(job), kSaltR, footprint * job.interpolation.scale, periodic.r, LR);
    fill_tiles(build, threads);
    size_t s = 0;
    for (auto& t : luts)
        if (!t)
            t = std::shared_ptr<const LutTile>(std::move(build[s++].first));
    for (const auto& [i, k] : keep)
        tile_cache().put(k, luts[i]);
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

}  // namespace procbake
