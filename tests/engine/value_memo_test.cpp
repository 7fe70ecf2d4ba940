// The value memo of previews (engine/value_memo.h): a bake that looks function values up
// in it is bit-identical to one without, across the moves of a tuning session; the memo
// evaluates only what a move changes, keeps its bounds and its scopes apart, and a hit
// needs the very points (not only their hash).
#include <catch2/catch.hpp>

#include <cstring>
#include <functional>
#include <vector>

#include "engine/refine.h"
#include "engine/value_memo.h"

using namespace procbake;

namespace {

Image bands(int w, int h, int odd_texel = -1)
{
    const float colours[3][3] = {{0.03f, 0.08f, 0.35f}, {0.5f, 0.4f, 0.16f}, {0.1f, 0.3f, 0.05f}};
    Image img(w, h, 4, ColorSpace::linear);
    for (int y = 0; y < h; ++y)
        for (int x = 0; x < w; ++x) {
            const int i = y * w + x;
            const float* c = colours[i == odd_texel ? 2 : (x / 3 + y / 2) % 2];
            float* p = img.at(x, y);
            for (int ch = 0; ch < 3; ++ch)
                p[ch] = c[ch];
            p[3] = 1.0f;
        }
    return img;
}

Job session_job()
{
    Job j;
    j.output.scale = 4;
    j.interpolation.mode = InterpMode::fractal;
    const FunctionKind kinds[3] = {FunctionKind::water, FunctionKind::sand, FunctionKind::grass};
    const Rgb matches[3] = {{0.03, 0.08, 0.35}, {0.5, 0.4, 0.16}, {0.1, 0.3, 0.05}};
    for (int m = 0; m < 3; ++m) {
        MaterialSpec s;
        s.function = {kinds[m], default_params(kinds[m])};
        s.coef = 0.3 + 0.1 * m;
        s.match = matches[m];
        j.materials.push_back(s);
    }
    j.blend.mode = BlendMode::nonuniform;
    j.outputs.height = true;  // the bump height reads the same values
    j.seed = 7;
    return j;
}

struct Baked {
    BakeResult r;
    uint64_t hits = 0, misses = 0;  // this bake's look-ups
};

Baked run(const Job& j, const Image& tex, ValueMemo* memo, std::optional<Region> region = {}, int threads = 1,
          const std::string& scope = "alice", const Image* heightfield = nullptr)
{
    BakeInputs in{&tex, heightfield, nullptr};
    BakeOptions o;
    o.threads = threads;
    o.measure_lut_error = false;
    o.region = region;
    o.value_memo = memo;
    o.value_memo_scope = scope;
    const uint64_t h0 = memo ? memo->hits() : 0, m0 = memo ? memo->misses() : 0;
    auto r = bake(j, in, o);
    REQUIRE(r.ok());
    return {std::move(*r), memo ? memo->hits() - h0 : 0, memo ? memo->misses() - m0 : 0};
}

bool same_pixels(const Image& a, const Image& b)
{
    return a.width == b.width && a.height == b.height && a.channels == b.channels &&
           std::memcmp(a.pixels.data(), b.pixels.data(), a.pixels.size() * sizeof(float)) == 0;
}

enum class Expect {
    cold,  // nothing to reuse
    all_hits,  // nothing evaluated again
    some_misses  // one function evaluated again, the others looked up
};

struct Move {
    Move(const char* n, std::function<void(Job&)> c, Expect e, bool odd = false, std::optional<Region> r = {})
        : name(n), change(std::move(c)), expect(e), odd_texel(odd), region(r)
    {
    }
    const char* name;
    std::function<void(Job&)> change;
    Expect expect;
    bool odd_texel;
    std::optional<Region> region;
};

}  // namespace

TEST_CASE("a bake with the value memo equals the bake without it, move after move of a tuning session",
          "[refine][memo]")
{
    const std::vector<Move> moves = {
        {"the first bake", [](Job&) {}, Expect::cold},
        {"a coef", [](Job& j) { j.materials[1].coef = 0.71; }, Expect::all_hits},
        {"f2's H", [](Job& j) { j.blend.f2.params.H = 0.6; }, Expect::some_misses},
        {"a material's H", [](Job& j) { j.materials[0].function.params.H = 0.3; }, Expect::some_misses},
        {"a material's scale", [](Job& j) { j.materials[1].function.params.scale = 1.7; }, Expect::some_misses},
        {"R's H", [](Job& j) { j.interpolation.H = 0.5; }, Expect::some_misses},
        {"R's scale", [](Job& j) { j.interpolation.scale = 1.5; }, Expect::some_misses},
        {"r_min", [](Job& j) { j.interpolation.r_min = 0.3; }, Expect::all_hits},
        {"the seed", [](Job& j) { j.seed = 8; }, Expect::cold},
        {"a texel of another material", [](Job&) {}, Expect::some_misses, true},
        {"a region", [](Job&) {}, Expect::cold, false, Region{3, 2, 17, 9}},
        {"back to the first", [](Job&) {}, Expect::all_hits},
    };
    for (bool lut : {false, true})
        for (NoisePrecision precision : {NoisePrecision::exact, NoisePrecision::fast})
            for (int threads : {1, 3}) {
                ValueMemo memo(64 << 20, 1 << 16);
                for (const Move& mv : moves) {
                    Job j = session_job();
                    j.precision = precision;
                    if (lut)
                        j.lut = LutSpec::with_density(8);
                    mv.change(j);
                    const Image tex = bands(12, 9, mv.odd_texel ? 4 * 12 + 5 : -1);
                    INFO(mv.name << (lut ? ", LUT tiles" : ", direct") << ", precision "
                                 << (precision == NoisePrecision::fast ? "fast" : "exact") << ", threads " << threads);
                    const Baked off = run(j, tex, nullptr, mv.region, threads);
                    const Baked on = run(j, tex, &memo, mv.region, threads);
                    CHECK(same_pixels(on.r.refined, off.r.refined));
                    CHECK(same_pixels(on.r.height, off.r.height));
                    // What the samples need is counted either way (the tile look-ups made are not).
                    CHECK(on.r.counts.material == off.r.counts.material);
                    CHECK((on.r.counts.f2 == off.r.counts.f2 && on.r.counts.r == off.r.counts.r &&
                           on.r.counts.samples == off.r.counts.samples));
                    INFO("hits " << on.hits << ", misses " << on.misses);
                    if (mv.expect == Expect::cold)
                        CHECK((on.hits == 0 && on.misses > 0));
                    else if (mv.expect == Expect::all_hits)
                        CHECK((on.hits > 0 && on.misses == 0));
                    else
                        CHECK((on.hits > 0 && on.misses > 0));
                }
            }
}

TEST_CASE(
    "a heightfield makes the points 3-D: the memo stays out, so another heightfield under the same (u, v) is "
    "evaluated again",
    "[refine][memo]")
{
    // z = height·height_scale is a coordinate of every function but not of the row key
    // (us, vs): memo_row leaves 3-D plans with a heightfield alone.
    auto field = [](float level) {
        Image h(12, 9, 1, ColorSpace::data);
        for (int y = 0; y < 9; ++y)
            for (int x = 0; x < 12; ++x)
                h.at(x, y)[0] = level + 0.05f * static_cast<float>((x + y) % 3);
        return h;
    };
    const Image tex = bands(12, 9), h1 = field(0.2f), h2 = field(0.6f);
    Job j = session_job();
    j.heightfield = "height.png";
    ValueMemo memo(64 << 20, 1 << 16);
    const Baked first = run(j, tex, &memo, {}, 1, "alice", &h1);
    const Baked off = run(j, tex, nullptr, {}, 1, "alice", &h2);
    const Baked on = run(j, tex, &memo, {}, 1, "alice", &h2);
    CHECK(!same_pixels(first.r.refined, off.r.refined));  // the heightfield matters here
    CHECK(same_pixels(on.r.refined, off.r.refined));
    CHECK(same_pixels(on.r.height, off.r.height));
    CHECK((on.hits == 0 && memo.entries() == 0));
}

TEST_CASE("another texture size under the same points is another R: its corners wrap elsewhere", "[refine][memo]")
{
    // A region by the right edge at output.scale 4 has the same (u, v) points for a 12- and
    // a 13-texel-wide texture; with the period given (the functions' tables equal) only the
    // texture size in R's fingerprint tells the two apart: wrap repeat puts the corners of
    // u ≥ 11.5 on texel 0 of the narrow texture and on texel 12 of the wide one.
    Job j = session_job();
    j.interpolation.wrap = WrapMode::repeat;
    j.period = {PeriodMode::given, 64, 64};
    const Region edge{40, 0, 48, 8};
    ValueMemo memo(64 << 20, 1 << 16);
    const Image narrow = bands(12, 9), wide = bands(13, 9);
    const Baked first = run(j, narrow, &memo, edge);
    const Baked off = run(j, wide, nullptr, edge);
    const Baked on = run(j, wide, &memo, edge);
    CHECK(same_pixels(on.r.refined, off.r.refined));
    CHECK(same_pixels(on.r.height, off.r.height));
    CHECK((first.misses > 0 && on.misses > 0));  // R evaluated again
}

TEST_CASE("the value memo keeps its bounds: 0 MiB is off, 1 entry holds one, and the answers stay right",
          "[refine][memo]")
{
    Job j = session_job();
    Job moved = j;
    moved.materials[0].coef = 0.9;
    const Image tex = bands(12, 9);
    const Baked ref = run(j, tex, nullptr), ref_moved = run(moved, tex, nullptr);

    ValueMemo off(0, 100);
    CHECK(same_pixels(run(j, tex, &off).r.refined, ref.r.refined));
    CHECK(same_pixels(run(moved, tex, &off).r.refined, ref_moved.r.refined));
    CHECK((off.hits() == 0 && off.misses() == 0 && off.entries() == 0 && off.bytes() == 0));

    ValueMemo one(64 << 20, 1);
    for (int k = 0; k < 2; ++k) {
        CHECK(same_pixels(run(j, tex, &one).r.refined, ref.r.refined));
        CHECK(same_pixels(run(moved, tex, &one).r.refined, ref_moved.r.refined));
        CHECK(one.entries() <= 1);
    }

    // Room for a few rows: least recently used out, bytes never over the bound.
    ValueMemo small(20000, 1 << 16);
    CHECK(same_pixels(run(j, tex, &small).r.refined, ref.r.refined));
    CHECK(same_pixels(run(moved, tex, &small).r.refined, ref_moved.r.refined));
    CHECK((small.bytes() > 0 && small.bytes() <= 20000));
}

TEST_CASE("value memo entries are per scope", "[refine][memo]")
{
    const Job j = session_job();
    const Image tex = bands(12, 9);
    ValueMemo memo(64 << 20, 1 << 16);
    run(j, tex, &memo, {}, 1, "alice");
    CHECK(run(j, tex, &memo, {}, 1, "bob").hits == 0);
    CHECK(run(j, tex, &memo, {}, 1, "alice").misses == 0);
}

TEST_CASE("a row's id needs the very points: a change the hash does not see is another row", "[refine][memo]")
{
    ValueMemo memo(1 << 20, 64);
    std::vector<double> us(100), vs(100, 0.25);
    for (size_t i = 0; i < us.size(); ++i)
        us[i] = 0.5 + static_cast<double>(i);
    const uint64_t a = memo.row_id("s", us.data(), vs.data(), us.size());
    CHECK(a != 0);
    CHECK(memo.row_id("s", us.data(), vs.data(), us.size()) == a);
    // Element 5 is not among the evenly spaced ones the hash reads (every 7th of 100).
    us[5] = std::nextafter(us[5], 10.0);
    const uint64_t b = memo.row_id("s", us.data(), vs.data(), us.size());
    CHECK((b != 0 && b != a));
    CHECK(memo.row_id("t", us.data(), vs.data(), us.size()) != b);
    // The vs too (a row's are all equal, and kept as one value only where all are): one v
    // off, where the hash does not look, is another row, whichever of the two came first.
    std::vector<double> vs_off = vs;
    vs_off[5] = std::nextafter(vs_off[5], 1.0);
    const uint64_t c = memo.row_id("s", us.data(), vs_off.data(), us.size());
    CHECK((c != 0 && c != b));
    CHECK(memo.row_id("s", us.data(), vs_off.data(), us.size()) == c);
    vs_off[5] = vs[5];
    vs_off[6] = -vs[6];
    CHECK(memo.row_id("s", us.data(), vs_off.data(), us.size()) != c);
    // Values of a function at a row: the sample list is compared in full too.
    const MemoFunction f = memo.function("fingerprint");
    std::vector<uint32_t> who(40);
    for (size_t i = 0; i < who.size(); ++i)
        who[i] = static_cast<uint32_t>(2 * i);
    std::vector<double> values(40, 0.125);
    memo.insert(b, f, who.data(), who.size(), values.data());
    auto hit = memo.find(b, f, who.data(), who.size());
    REQUIRE(hit);
    CHECK(*hit == values);
    who[3] += 1;  // not among the spaced elements either
    CHECK_FALSE(memo.find(b, f, who.data(), who.size()));
    who[3] -= 1;
    CHECK_FALSE(memo.find(b, memo.function("another"), who.data(), who.size()));
    CHECK_FALSE(memo.find(a, f, who.data(), who.size()));
    // A held answer outlives its entry's eviction.
    ValueMemo one(1 << 20, 1);
    const uint64_t r = one.row_id("s", us.data(), vs.data(), us.size());
    one.insert(r, f, who.data(), who.size(), values.data());
    auto held = one.find(r, f, who.data(), who.size());
    REQUIRE(held);
    one.row_id("s", vs.data(), us.data(), us.size());  // another row: the single entry is replaced
    CHECK(one.entries() == 1);
    CHECK(*held == values);
}

TEST_CASE("the value memo keeps exactly its most recently used entries through evictions and growth", "[refine][memo]")
{
    // 300 rows of one point each, a function's value at every one; the memo holds 64
    // entries: after each insertion the newest 64 (rows and values, least recently used
    // out) answer and the rest do not, while its index grows, evicts and closes its gaps.
    ValueMemo memo(64 << 20, 64);
    const MemoFunction f = memo.function("f");
    std::vector<uint64_t> rows;
    for (int i = 0; i < 300; ++i) {
        const double u = 0.5 + i, v = 0.25;
        rows.push_back(memo.row_id("s", &u, &v, 1));
        const double value = i;
        memo.insert(rows.back(), f, nullptr, 1, &value);
        CHECK(memo.entries() == std::min(2 * (i + 1), 64));
    }
    // Held now: the rows and values of i = 268..299 (32 of each); a look-up marks its
    // entry most recently used, so the oldest are looked up first.
    for (int i = 0; i < 300; ++i) {
        INFO("row " << i);
        auto hit = memo.find(rows[static_cast<size_t>(i)], f, nullptr, 1);
        CHECK(static_cast<bool>(hit) == (i >= 268));
        if (hit)
            CHECK((*hit)[0] == i);
    }
    // Oldest first now: the row entries of 268..299 (the look-ups above touched values
    // only), then the values. A new row evicts row 268's entry: its points get a new id,
    // while row 299's points keep theirs and the value at row 268 still answers.
    const double u = 1000.5, v = 0.25;
    memo.row_id("s", &u, &v, 1);
    const double u268 = 268.5, u299 = 299.5;
    CHECK(memo.row_id("s", &u268, &v, 1) != rows[268]);
    CHECK(memo.row_id("s", &u299, &v, 1) == rows[299]);
    CHECK(memo.find(rows[268], f, nullptr, 1));
    CHECK(memo.entries() == 64);
}

TEST_CASE("the value memo's index grows past its first size while it evicts, and finds every entry it holds",
          "[refine][memo]")
{
    // 700 entries: more than half of the first 1024 slots, so the index doubles (a rehash
    // of a full table) and then evicts through it; 1200 rows of one value each.
    ValueMemo memo(256 << 20, 700);
    const MemoFunction f = memo.function("g");
    std::vector<uint64_t> rows;
    for (int i = 0; i < 1200; ++i) {
        const double u = 0.5 + i, v = 0.75;
        rows.push_back(memo.row_id("s", &u, &v, 1));
        const double value = 2.0 * i;
        memo.insert(rows.back(), f, nullptr, 1, &value);
    }
    CHECK(memo.entries() == 700);
    // The newest 350 rows and their values are what it holds; every one is found.
    int found = 0, wrong = 0;
    for (int i = 0; i < 1200; ++i) {
        auto hit = memo.find(rows[static_cast<size_t>(i)], f, nullptr, 1);
        if (hit) {
            ++found;
            wrong += (*hit)[0] != 2.0 * i || i < 850;
        }
    }
    CHECK(found == 350);
    CHECK(wrong == 0);
}

TEST_CASE("a sample list of every sample is keyed as no list, and any other list is not", "[refine][memo]")
{
    ValueMemo memo(1 << 20, 64);
    std::vector<double> us(40), vs(40, 0.5);
    for (size_t i = 0; i < us.size(); ++i)
        us[i] = 0.5 + static_cast<double>(i);
    const uint64_t row = memo.row_id("s", us.data(), vs.data(), us.size());
    const MemoFunction f = memo.function("f");
    std::vector<uint32_t> every(40);
    for (size_t i = 0; i < every.size(); ++i)
        every[i] = static_cast<uint32_t>(i);
    const std::vector<double> values(40, 0.75);
    memo.insert(row, f, every.data(), every.size(), values.data());
    CHECK(memo.find(row, f, every.data(), every.size()));
    CHECK(memo.find(row, f, nullptr, every.size()));
    // The same length, one element off the identity (late in the list): another key.
    std::vector<uint32_t> other = every;
    other[37] = 38;
    CHECK_FALSE(memo.find(row, f, other.data(), other.size()));
    memo.insert(row, f, other.data(), other.size(), std::vector<double>(40, 0.25).data());
    auto a = memo.find(row, f, other.data(), other.size()), b = memo.find(row, f, every.data(), every.size());
    REQUIRE((a && b));
    CHECK(((*a)[0] == 0.25 && (*b)[0] == 0.75));
}
