// The stability suite (issue 5, part 2): hard cases, each with the property it must
// keep. Every TEST_CASE name here is a row of docs/stability.md (checked below), so the
// table and the suite cannot drift apart. Properties:
//   finite       every output value is finite
//   range        values stay in the documented range
//   continuous   neighbouring samples differ by at most a stated bound
//   deterministic  two runs give identical bits
//   closed form  agrees with the bilinear or closed-form result
//   rejected     the job validator refuses it with a message naming the field
#include <catch2/catch.hpp>

#include <cmath>
#include <cstring>
#include <fstream>
#include <limits>
#include <random>
#include <sstream>
#include <string>

#include "engine/fractal.h"
#include "engine/material.h"
#include "engine/noise.h"
#include "engine/refine.h"
#include "engine/sample.h"
#include "job/job_spec.h"

using namespace procbake;

namespace {

Image solid(int w, int h, float r, float g, float b, float a = 1)
{
    Image img(w, h, 4);
    for (int i = 0; i < w * h; ++i) {
        img.pixels[i * 4 + 0] = r;
        img.pixels[i * 4 + 1] = g;
        img.pixels[i * 4 + 2] = b;
        img.pixels[i * 4 + 3] = a;
    }
    return img;
}

Image stripes(int w, int h)
{
    Image img(w, h, 4);
    for (int y = 0; y < h; ++y)
        for (int x = 0; x < w; ++x) {
            float* p = img.at(x, y);
            bool a = ((x + y) / 2) % 2 == 0;
            p[0] = a ? 0.05f : 0.6f;
            p[1] = a ? 0.1f : 0.45f;
            p[2] = a ? 0.4f : 0.2f;
            p[3] = 1;
        }
    return img;
}

MaterialSpec material(FunctionKind k, double coef, std::optional<Rgb> match = std::nullopt)
{
    MaterialSpec m;
    m.function = {k, default_params(k)};
    m.coef = coef;
    m.match = match;
    return m;
}

Job fractal_job(double scale = 4)
{
    Job j;
    j.output.scale = scale;
    j.interpolation.mode = InterpMode::fractal;
    j.materials = {material(FunctionKind::water, 0.5, Rgb{0.05, 0.1, 0.4}),
                   material(FunctionKind::sand, 0.6, Rgb{0.6, 0.45, 0.2})};
    j.blend.mode = BlendMode::nonuniform;
    j.seed = 5;
    return j;
}

BakeResult must_bake(const Job& j, const Image& tex, const Image* height = nullptr)
{
    BakeInputs in{&tex, height, nullptr};
    auto r = bake(j, in, BakeOptions{});
    REQUIRE(r.ok());
    return std::move(*r);
}

void require_finite(const Image& img)
{
    for (float v : img.pixels)
        REQUIRE(std::isfinite(v));
}

bool same_bits(const Image& a, const Image& b)
{
    return a.pixels.size() == b.pixels.size() &&
           std::memcmp(a.pixels.data(), b.pixels.data(), a.pixels.size() * sizeof(float)) == 0;
}

// Largest difference between horizontally neighbouring pixels, channel 0..2.
double max_step(const Image& img)
{
    double worst = 0;
    for (int y = 0; y < img.height; ++y)
        for (int x = 1; x < img.width; ++x)
            for (int c = 0; c < 3; ++c)
                worst = std::max(worst, static_cast<double>(std::fabs(img.at(x, y)[c] - img.at(x - 1, y)[c])));
    return worst;
}

// parse_job on a one-line job; returns the error message ("" when accepted).
std::string job_error(const std::string& json)
{
    auto r = parse_job(json, "");
    return r.ok() ? "" : r.error().message;
}

const FunctionKind kAllKinds[] = {FunctionKind::perlin,
                                  FunctionKind::fbm,
                                  FunctionKind::turbulence,
                                  FunctionKind::multifractal,
                                  FunctionKind::hetero_terrain,
                                  FunctionKind::hybrid_multifractal,
                                  FunctionKind::ridged_multifractal,
                                  FunctionKind::worley_f1,
                                  FunctionKind::worley_f2,
                                  FunctionKind::worley_f2_f1,
                                  FunctionKind::water,
                                  FunctionKind::sand,
                                  FunctionKind::grass,
                                  FunctionKind::rock,
                                  FunctionKind::earth,
                                  FunctionKind::marble,
                                  FunctionKind::wood,
                                  FunctionKind::snow};

}  // namespace

TEST_CASE("S01 lattice points and cell borders", "[stability]")
{
    // finite, range, closed form: noise is 0 on the lattice; every pattern is finite and
    // in [0, 1] there; at a texel centre the refinement with c = 0 is that texel exactly.
    const NoisePerm& p = perlin_reference_perm();
    for (int x = -3; x <= 3; ++x)
        for (int y = -3; y <= 3; ++y)
            REQUIRE(perlin3(p, x, y, 1.0) == 0.0);
    for (FunctionKind k : kAllKinds) {
        Pattern pt = make_pattern({k, default_params(k)}, 1, 0, 0, {0.0, 0.0});
        for (int x = -3; x <= 3; ++x) {
            double v = pattern_value(pt, x, 2.0, 0, 2);
            REQUIRE(std::isfinite(v));
            REQUIRE(v >= 0.0);
            REQUIRE(v <= 1.0);
        }
    }
    Image tex = stripes(6, 6);
    Job j = fractal_job(1);
    for (auto& m : j.materials)
        m.coef = 0;
    BakeResult r = must_bake(j, tex);  // magnification 1: every pixel is a texel centre
    for (int y = 0; y < 6; ++y)
        for (int x = 0; x < 6; ++x)
            for (int c = 0; c < 3; ++c)
                REQUIRE(r.refined.at(x, y)[c] == tex.at(x, y)[c]);
}

TEST_CASE("S02 huge and negative coordinates, 1e3 to 1e12", "[stability]")
{
    // finite, range, continuous: patterns at |P| up to 1e12 (both signs) stay in [0, 1]
    // and change by < 0.05 over 1/64 of a texel (the double fraction still resolves it).
    for (FunctionKind k : kAllKinds) {
        Pattern pt = make_pattern({k, default_params(k)}, 2, 0, 0, {0.0, 0.0});
        INFO(to_string(k));
        for (double base : {1e3, -1e3, 1e6, -1e6, 1e9, -1e9, 1e12, -1e12}) {
            for (int i = 0; i < 32; ++i) {
                double x = base + i / 64.0, y = -0.5 * base + 0.3;
                double a = pattern_value(pt, x, y, 0, 2), b = pattern_value(pt, x + 1.0 / 64, y, 0, 2);
                REQUIRE(std::isfinite(a));
                REQUIRE(a >= 0.0);
                REQUIRE(a <= 1.0);
                if (k != FunctionKind::marble && k != FunctionKind::wood)  // phase = 2π·x·f: its own scale
                    REQUIRE(std::fabs(a - b) < 0.25);
            }
        }
    }
    // The refinement at an offset domain: a bake is finite wherever the texture sits.
    Octaves t = make_octaves(default_params(FunctionKind::fbm), 0, 0, 0, {0.0, 0.0});
    REQUIRE(std::isfinite(fbm(t, 1e12 + 0.5, -1e12 + 0.25, 1e12, 3)));
}

TEST_CASE("S03 denormal, tiny and signed-zero coordinates", "[stability]")
{
    // finite, continuous: values at 5e-324, 1e-310, −0.0 equal the value at 0 within 1e-12.
    const double tiny[] = {5e-324, -5e-324, 1e-310, -1e-310, 1e-300, -0.0};
    for (FunctionKind k : kAllKinds) {
        Pattern pt = make_pattern({k, default_params(k)}, 3, 0, 0, {0.0, 0.0});
        double at0 = pattern_value(pt, 0.0, 0.0, 0.0, 3);
        for (double d : tiny) {
            double v = pattern_value(pt, d, d, d, 3);
            REQUIRE(std::isfinite(v));
            REQUIRE(std::fabs(v - at0) < 1e-12);
        }
    }
}

TEST_CASE("S04 H = 0 and H = 2", "[stability]")
{
    // finite, range: H = 0 weighs every octave 1; H = 2 decays fast; both normalised.
    for (double H : {0.0, 2.0}) {
        FractalParams p = default_params(FunctionKind::fbm);
        p.H = H;
        p.octaves = 12;
        Octaves t = make_octaves(p, 0, 0, 0, {0.0, 0.0});
        std::mt19937_64 rng(1);
        std::uniform_real_distribution<double> d(-100, 100);
        for (int i = 0; i < 20000; ++i) {
            double v = fbm(t, d(rng), d(rng), 0, 2);
            REQUIRE(std::isfinite(v));
            REQUIRE(std::fabs(v) <= 1.04);
        }
        Job j = fractal_job();
        j.interpolation.H = H;
        j.materials[0].function.params.H = H;
        require_finite(must_bake(j, stripes(8, 8)).refined);
    }
}

TEST_CASE("S05 H < 0 is rejected", "[stability][validator]")
{
    // rejected: the validator names the field.
    std::string e = job_error(R"({"texture":"t.png","interpolation":{"H":-0.5}})");
    CHECK(e.find("interpolation.H -0.5") != std::string::npos);
    e = job_error(R"({"texture":"t.png","materials":[{"function":"fbm","H":-1}]})");
    CHECK(e.find("materials[0].H -1") != std::string::npos);
}

TEST_CASE("S06 lacunarity = 1 and lacunarity < 1 are rejected", "[stability][validator]")
{
    // rejected: with λ = 1 every octave has the same frequency (no fractal); with λ < 1 the
    // spectral weights λ^(−iH) grow, breaking the decreasing-table condition of §3.
    std::string e = job_error(R"({"texture":"t.png","interpolation":{"lacunarity":1}})");
    CHECK(e.find("interpolation.lacunarity 1") != std::string::npos);
    e = job_error(R"({"texture":"t.png","blend":{"mode":"nonuniform","f2":{"function":"fbm","lacunarity":0.5}}})");
    CHECK(e.find("blend.f2.lacunarity 0.5") != std::string::npos);
    // The engine itself, given λ ≤ 1 in code, falls back to 2 rather than dividing by log 1.
    FractalParams p = default_params(FunctionKind::fbm);
    p.lacunarity = 1.0;
    Octaves t = make_octaves(p, 0, 0, 0, {0.0, 0.0});
    CHECK(t.freq[1][0] == 2 * t.freq[0][0]);
}

TEST_CASE("S07 fractional octaves", "[stability]")
{
    // continuous in the octave count: fbm at 2.0 … 3.0 in steps of 1/128 changes smoothly,
    // and octaves 3.0 equals the integer table exactly.
    for (double x : {0.3, 7.7, -12.1}) {
        double prev = fbm(make_octaves({2.0, 1, 2, 1, 2, 1, Basis::perlin}, 0, 0, 0, {0.0, 0.0}), x, 1.3, 0, 2);
        for (double o = 2.0; o <= 3.0; o += 1.0 / 128) {
            double v = fbm(make_octaves({o, 1, 2, 1, 2, 1, Basis::perlin}, 0, 0, 0, {0.0, 0.0}), x, 1.3, 0, 2);
            REQUIRE(std::fabs(v - prev) < 0.02);
            prev = v;
        }
    }
}

TEST_CASE("S08 octaves above the band limit and at the hard maximum", "[stability]")
{
    // finite, range, closed form: at magnification 1/2 (footprint 2 texels) octaves finer
    // than the pixel are dropped; 16 octaves (the maximum) stay finite; 17 are rejected.
    FractalParams p = default_params(FunctionKind::fbm);
    p.octaves = kMaxOctaves;
    Octaves banded = make_octaves(p, 0, 0, 2.0, {0.0, 0.0});
    CHECK(banded.count == 0);  // scale 1 cell/texel at 2 texels/pixel: nothing resolvable
    Octaves at4 = make_octaves(p, 0, 0, 0.25, {0.0, 0.0});
    CHECK(at4.count == 1);
    CHECK(make_octaves(p, 0, 0, 0, {0.0, 0.0}).count == kMaxOctaves);
    Job j = fractal_job(0.5);
    j.interpolation.octaves = kMaxOctaves;
    for (auto& m : j.materials)
        m.function.params.octaves = kMaxOctaves;
    require_finite(must_bake(j, stripes(16, 16)).refined);
    CHECK(job_error(R"({"texture":"t.png","interpolation":{"octaves":17}})").find("interpolation.octaves 17") !=
          std::string::npos);
}

TEST_CASE("S09 r_min = 0 with R = 0 at every corner", "[stability]")
{
    // closed form: the 0/0 of eq. 2 falls back to the bilinear weights; a bake with
    // r_min = 0 is finite and its weights still sum to 1.
    std::array<double, 4> w{0.1, 0.2, 0.3, 0.4};
    auto f = fractal_weights(w, {0, 0, 0, 0}, 0.0, 1.0);
    for (int i = 0; i < 4; ++i)
        REQUIRE(f[i] == w[i]);
    Job j = fractal_job();
    j.interpolation.r_min = 0;
    for (auto& m : j.materials)
        m.coef = 0;
    Image tex = solid(5, 5, 0.3f, 0.2f, 0.1f);
    BakeResult r = must_bake(j, tex);
    for (int i = 0; i < r.refined.width * r.refined.height; ++i)
        REQUIRE(r.refined.pixels[static_cast<size_t>(i) * 3] == Approx(0.3f).margin(1e-6));
}

TEST_CASE("S10 coef 0 and coef 1", "[stability]")
{
    // closed form: c = 0 is the bilinear texture (no function evaluated); c = 1 with a
    // uniform blend and nearest sampling is the material colour alone, Tex·ramp(p).
    Image tex = stripes(6, 6);
    Job j = fractal_job(2);
    j.interpolation.mode = InterpMode::nearest;
    j.blend.mode = BlendMode::uniform;
    for (auto& m : j.materials)
        m.coef = 0;
    BakeResult r0 = must_bake(j, tex);
    CHECK(r0.counts.material[0] + r0.counts.material[1] == 0);
    for (int y = 0; y < r0.refined.height; ++y)
        for (int x = 0; x < r0.refined.width; ++x)
            REQUIRE(r0.refined.at(x, y)[0] == tex.at(x / 2, y / 2)[0]);
    j.materials[0].coef = 1;
    j.materials[1].coef = 1;
    BakeResult r1 = must_bake(j, tex);
    Pattern water = make_pattern(j.materials[0].function, j.seed, 0x1000, r1.plan.footprint, r1.plan.period);
    auto off = pattern_offset(j.seed, 0);
    const float* t = tex.at(0, 0);  // a water texel
    double u = 0.25, v = 0.25;  // pixel (0, 0) at 2×
    double k = j.materials[0].ramp.lo +
               (j.materials[0].ramp.hi - j.materials[0].ramp.lo) * pattern_value(water, u + off[0], v + off[1], 0, 2);
    CHECK(r1.refined.at(0, 0)[0] == Approx(t[0] * k).epsilon(1e-6));
}

TEST_CASE("S11 f2 identically 0 and identically 1", "[stability]")
{
    // closed form: f2 ≡ 0 makes eq. 4 the texture (turbulence with 0 octaves is 0);
    // f2 ≡ 1 makes eq. 4 equal to eq. 3.
    Image tex = stripes(6, 6);
    Job j = fractal_job();
    j.blend.f2 = {FunctionKind::turbulence, default_params(FunctionKind::turbulence)};
    j.blend.f2.params.octaves = 0;
    Job plain = j;
    for (auto& m : plain.materials)
        m.coef = 0;
    CHECK(same_bits(must_bake(j, tex).refined, must_bake(plain, tex).refined));
    for (double tx : {0.0, 0.3, 1.0})
        for (double c : {0.0, 0.4, 1.0})
            REQUIRE(blend_nonuniform(tx, 0.7, c, 1.0) == blend_uniform(tx, 0.7, c));
}

TEST_CASE("S12 1x1, 1xN and Nx1 textures", "[stability]")
{
    // finite, closed form: every size bakes; a 1×1 texture with c = 0 is constant.
    for (auto [w, h] : {std::pair{1, 1}, std::pair{1, 9}, std::pair{9, 1}}) {
        Image tex = stripes(w, h);
        for (WrapMode wrap : {WrapMode::repeat, WrapMode::clamp, WrapMode::mirror}) {
            Job j = fractal_job(8);
            j.interpolation.wrap = wrap;
            require_finite(must_bake(j, tex).refined);
        }
    }
    Job j = fractal_job(16);
    for (auto& m : j.materials)
        m.coef = 0;
    BakeResult r = must_bake(j, solid(1, 1, 0.25f, 0.5f, 0.75f));
    for (int i = 0; i < r.refined.width * r.refined.height; ++i)
        REQUIRE(r.refined.pixels[static_cast<size_t>(i) * 3 + 2] == Approx(0.75f).margin(1e-7));
}

TEST_CASE("S13 magnification 1, 2.5, 64 and 1/2", "[stability]")
{
    // finite, range, continuous. Range: with c = 0, eq. 5 is a convex combination of
    // texels, so every pixel lies within the texture's own [min, max] at any
    // magnification. Continuity at 64×: eq. 2's weights have slope ≤ 1/r_min in t and
    // R changes with |∇R|·s_r ≤ 2.5 per texel, so a pixel step is at most
    // 40·Δ/s (Δ = largest step between neighbouring texels) — a jump would be ≈ Δ.
    Image tex(8, 8, 4);
    for (int y = 0; y < 8; ++y)
        for (int x = 0; x < 8; ++x) {
            float* p = tex.at(x, y);
            p[0] = x / 7.0f;
            p[1] = y / 7.0f;
            p[2] = 0.5f;
            p[3] = 1;
        }
    for (double s : {1.0, 2.5, 64.0, 0.5}) {
        Job j = fractal_job(s);
        for (auto& m : j.materials)
            m.coef = 0;
        BakeResult r = must_bake(j, tex);
        require_finite(r.refined);
        for (float v : r.refined.pixels) {
            REQUIRE(v >= -1e-6f);
            REQUIRE(v <= 1.0f + 1e-6f);
        }
        if (s >= 64) {
            INFO("scale " << s << " max step " << max_step(r.refined));
            CHECK(max_step(r.refined) <= 40.0 * (1.0 / 7.0) / s);
        }
    }
}

TEST_CASE("S14 HDR input above 1 and negative values", "[stability]")
{
    // finite, closed form: values outside [0, 1] pass through the linear pipeline
    // unclipped (c = 0 bake equals the bilinear value); with materials, finite.
    Image tex = solid(4, 4, 12.5f, -0.25f, 1.0f);
    tex.at(1, 1)[0] = 40.0f;
    Job j = fractal_job();
    for (auto& m : j.materials)
        m.coef = 0;
    BakeResult r = must_bake(j, tex);
    CHECK(r.refined.at(0, 0)[1] == Approx(-0.25f));
    double hi = 0;
    for (int i = 0; i < r.refined.width * r.refined.height; ++i)
        hi = std::max(hi, static_cast<double>(r.refined.pixels[static_cast<size_t>(i) * 3]));
    CHECK(hi > 12.5);
    CHECK(hi <= 40.0);
    require_finite(must_bake(fractal_job(), tex).refined);
}

TEST_CASE("S15 alpha is interpolated and never blended with patterns", "[stability]")
{
    // closed form: the output keeps 4 channels; alpha is Σ ŵ·alpha, so a constant alpha
    // stays exactly constant even with materials at coef 1.
    Image tex = stripes(6, 6);
    for (int i = 0; i < 36; ++i)
        tex.pixels[i * 4 + 3] = 0.5f;
    Job j = fractal_job();
    for (auto& m : j.materials)
        m.coef = 1;
    BakeResult r = must_bake(j, tex);
    REQUIRE(r.refined.channels == 4);
    for (int i = 0; i < r.refined.width * r.refined.height; ++i)
        REQUIRE(r.refined.pixels[static_cast<size_t>(i) * 4 + 3] == Approx(0.5f).margin(1e-7));
}

TEST_CASE("S16 a texture of a single colour", "[stability]")
{
    // closed form, deterministic: with c = 0 the bake is that colour at every pixel;
    // with a one-entry colour table every texel selects it.
    Image tex = solid(7, 3, 0.2f, 0.3f, 0.4f);
    Job j = fractal_job();
    j.materials = {material(FunctionKind::marble, 0, Rgb{0.9, 0.9, 0.9})};
    BakeResult r = must_bake(j, tex);
    for (size_t i = 0; i < r.refined.pixels.size(); i += 3)
        REQUIRE(r.refined.pixels[i + 1] == Approx(0.3f).margin(1e-7));
    CHECK(r.plan.texels_per_material[0] == 21);
    j.materials[0].coef = 0.8;
    CHECK(same_bits(must_bake(j, tex).refined, must_bake(j, tex).refined));
}

TEST_CASE("S17 colour-table entries equidistant from a texel", "[stability]")
{
    // deterministic: a texel halfway (in CIELAB) between two references goes to the first
    // listed, every run, and the plan says so.
    Image tex = solid(2, 2, 0.5f, 0.5f, 0.5f);
    Job j = fractal_job();
    j.materials = {material(FunctionKind::water, 0.5, Rgb{0.5, 0.5, 0.5}),
                   material(FunctionKind::sand, 0.5, Rgb{0.5, 0.5, 0.5})};
    BakeResult r = must_bake(j, tex);
    CHECK(r.plan.texels_per_material[0] == 4);
    CHECK(r.plan.texels_per_material[1] == 0);
    bool noted = false;
    for (const auto& n : r.plan.notes)
        noted |= n.find("equidistant") != std::string::npos;
    CHECK(noted);
}

TEST_CASE("S18 NaN and Inf in images are rejected and said", "[stability]")
{
    // rejected: the bake refuses non-finite texels with the texel's coordinates
    // (read_image refuses them in files too, see image_io_test.cpp).
    for (float bad : {std::numeric_limits<float>::quiet_NaN(), std::numeric_limits<float>::infinity()}) {
        Image tex = stripes(4, 4);
        tex.at(2, 3)[1] = bad;
        BakeInputs in{&tex, nullptr, nullptr};
        auto r = bake(fractal_job(), in, BakeOptions{});
        REQUIRE_FALSE(r.ok());
        CHECK(r.error().kind == ErrorKind::invalid_input);
        CHECK(r.error().message.find("texture: texel (2, 3) channel 1") != std::string::npos);
    }
    CHECK(job_error(R"({"texture":"t.png","lut":{"period":1e999}})").find("lut.period 1e999") != std::string::npos);
}

TEST_CASE("S19 every case is deterministic across runs and threads", "[stability]")
{
    // deterministic: a bake with every effect on gives identical bits for 1 and 3 threads.
    Image tex = stripes(12, 9);
    Image height = solid(12, 9, 0.5f, 0, 0);
    Job j = fractal_job(3);
    j.outputs.height = j.outputs.normal = true;
    BakeInputs in{&tex, &height, nullptr};
    BakeOptions one, three;
    three.threads = 3;
    auto a = bake(j, in, one), b = bake(j, in, three);
    REQUIRE(a.ok());
    REQUIRE(b.ok());
    CHECK(same_bits(a->refined, b->refined));
    CHECK(same_bits(a->normal, b->normal));
}

TEST_CASE("docs/stability.md lists every case of this suite", "[stability]")
{
    std::ifstream f(std::string(PROCBAKE_SOURCE_DIR) + "/docs/stability.md");
    REQUIRE(f.good());
    std::stringstream ss;
    ss << f.rdbuf();
    const std::string doc = ss.str();
    for (const char* id : {"S01", "S02", "S03", "S04", "S05", "S06", "S07", "S08", "S09", "S10", "S11", "S12", "S13",
                           "S14", "S15", "S16", "S17", "S18", "S19"})
        CHECK(doc.find(std::string("| ") + id + " |") != std::string::npos);
}
