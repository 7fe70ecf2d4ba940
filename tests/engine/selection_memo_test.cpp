// The memo of selection by colour (engine/selection_memo.h): a plan that looks its
// selection up there equals one without it, whatever changed between plans (a texel, a
// reference colour, their order, the coefs), and its bounds hold.
#include <catch2/catch.hpp>

#include <string>

#include <vector>

#include "engine/plan.h"
#include "engine/selection_memo.h"

using namespace procbake;

namespace {

// Stripes of three colours, one texel (`odd`) of the third in a stripe of the first.
Image stripes(int w, int h, int odd = -1)
{
    const float colours[3][3] = {{0.03f, 0.08f, 0.35f}, {0.5f, 0.4f, 0.16f}, {0.1f, 0.3f, 0.05f}};
    Image img(w, h, 4, ColorSpace::linear);
    for (int y = 0; y < h; ++y)
        for (int x = 0; x < w; ++x) {
            const float* c = colours[y * w + x == odd ? 2 : (x / 2) % 2];
            float* p = img.at(x, y);
            for (int ch = 0; ch < 3; ++ch)
                p[ch] = c[ch];
            p[3] = 1.0f;
        }
    return img;
}

Job colour_job(double coef = 0.4)
{
    Job j;
    j.output.scale = 2;
    const FunctionKind kinds[3] = {FunctionKind::water, FunctionKind::sand, FunctionKind::grass};
    const Rgb matches[3] = {{0.03, 0.08, 0.35}, {0.5, 0.4, 0.16}, {0.1, 0.3, 0.05}};
    for (int m = 0; m < 3; ++m) {
        MaterialSpec s;
        s.function = {kinds[m], default_params(kinds[m])};
        s.coef = coef;
        s.match = matches[m];
        j.materials.push_back(s);
    }
    return j;
}

Plan plan_of(const Job& j, const Image& tex, SelectionMemo* memo, const std::string* scope = nullptr)
{
    BakeInputs in{&tex, nullptr, nullptr, memo, scope};
    auto p = make_plan(j, in);
    REQUIRE(p.ok());
    return std::move(*p);
}

// Everything the selection decides: the choices, the coefs and counts that follow, the
// materials in use and the notes (ties included).
void check_same(const Plan& a, const Plan& b)
{
    REQUIRE(a.texels);
    REQUIRE(b.texels);
    CHECK(a.texels->material == b.texels->material);
    CHECK(a.texels->coef == b.texels->coef);
    CHECK(a.texels_per_material == b.texels_per_material);
    CHECK(a.materials_used == b.materials_used);
    CHECK(a.notes == b.notes);
}

}  // namespace

TEST_CASE("a plan with the selection memo equals one without it, move after move", "[selection_memo]")
{
    SelectionMemo memo(64 << 20, 16);
    const Image base = stripes(8, 6), odd = stripes(8, 6, 9);
    Job swapped = colour_job();
    std::swap(swapped.materials[0].match, swapped.materials[1].match);  // the same colours, another order
    Job moved = colour_job();
    moved.materials[2].match = Rgb{0.5, 0.4, 0.16};  // texels of colour 1 now tie: the first keeps them
    struct Step {
        const char* what;
        Job job;
        const Image* tex;
        bool hit;
    };
    const Step steps[] = {
        {"first plan", colour_job(), &base, false},        {"coef move", colour_job(0.7), &base, true},
        {"one texel changed", colour_job(), &odd, false},  {"reference colours swapped", swapped, &base, false},
        {"a reference colour moved", moved, &base, false}, {"back to the first", colour_job(), &base, true}};
    for (const Step& s : steps) {
        INFO(s.what);
        const uint64_t h0 = memo.hits();
        const Plan with = plan_of(s.job, *s.tex, &memo), without = plan_of(s.job, *s.tex, nullptr);
        check_same(with, without);
        CHECK((memo.hits() > h0) == s.hit);
    }
    // The same plans again: each is a hit now, and still the same.
    for (const Step& s : steps) {
        INFO(s.what << ", again");
        const uint64_t h0 = memo.hits();
        check_same(plan_of(s.job, *s.tex, &memo), plan_of(s.job, *s.tex, nullptr));
        CHECK(memo.hits() == h0 + 1);
    }
}

TEST_CASE("the selection memo keeps its bounds and is off at 0 bytes", "[selection_memo]")
{
    const Image tex = stripes(8, 6);
    const Job j = colour_job();
    // One entry is 8·6·4 floats, 9 doubles, 48 ints and 256 bytes: 1288 bytes.
    SelectionMemo two(2 * 1288, 16);
    const Image a = stripes(8, 6, 1), b = stripes(8, 6, 2), c = stripes(8, 6, 3);
    for (const Image* t : {&a, &b, &c})
        plan_of(j, *t, &two);
    CHECK(two.entries() == 2);  // a went first
    const uint64_t h0 = two.hits();
    plan_of(j, a, &two);
    CHECK(two.hits() == h0);
    SelectionMemo one_entry(64 << 20, 1);
    plan_of(j, a, &one_entry);
    plan_of(j, b, &one_entry);
    CHECK(one_entry.entries() == 1);
    SelectionMemo off(0, 16);
    plan_of(j, tex, &off);
    plan_of(j, tex, &off);
    CHECK(off.entries() == 0);
    CHECK(off.hits() == 0);
}

TEST_CASE("selection memo entries are per scope: one tenant's are never another's", "[selection_memo]")
{
    SelectionMemo memo(64 << 20, 16);
    const Image tex = stripes(8, 6);
    const Job j = colour_job();
    const std::string alice = "alice", bob = "bob";
    plan_of(j, tex, &memo, &alice);
    uint64_t h0 = memo.hits();
    check_same(plan_of(j, tex, &memo, &bob), plan_of(j, tex, nullptr));
    CHECK(memo.hits() == h0);  // bob's first plan of the same texture is a miss
    CHECK(memo.entries() == 2);
    h0 = memo.hits();
    plan_of(j, tex, &memo, &alice);
    plan_of(j, tex, &memo, &bob);
    CHECK(memo.hits() == h0 + 2);
    // No scope is a scope of its own.
    h0 = memo.hits();
    plan_of(j, tex, &memo);
    CHECK(memo.hits() == h0);
}
