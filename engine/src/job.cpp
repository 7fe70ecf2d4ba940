#include "engine/job.h"

#include <algorithm>
#include <cstdio>

namespace procbake {

namespace {

struct KindName {
    FunctionKind kind;
    const char* name;
    bool material;
};

constexpr KindName kKinds[kFunctionKindCount] = {
    {FunctionKind::perlin, "perlin", false},
    {FunctionKind::fbm, "fbm", false},
    {FunctionKind::turbulence, "turbulence", false},
    {FunctionKind::multifractal, "multifractal", false},
    {FunctionKind::hetero_terrain, "hetero_terrain", false},
    {FunctionKind::hybrid_multifractal, "hybrid_multifractal", false},
    {FunctionKind::ridged_multifractal, "ridged_multifractal", false},
    {FunctionKind::worley_f1, "worley_f1", false},
    {FunctionKind::worley_f2, "worley_f2", false},
    {FunctionKind::worley_f2_f1, "worley_f2_f1", false},
    {FunctionKind::water, "water", true},
    {FunctionKind::sand, "sand", true},
    {FunctionKind::grass, "grass", true},
    {FunctionKind::rock, "rock", true},
    {FunctionKind::earth, "earth", true},
    {FunctionKind::marble, "marble", true},
    {FunctionKind::wood, "wood", true},
    {FunctionKind::snow, "snow", true},
};

}  // namespace

const char* to_string(WrapMode m)
{
    switch (m) {
        case WrapMode::repeat:
            return "repeat";
        case WrapMode::clamp:
            return "clamp";
        case WrapMode::mirror:
            return "mirror";
    }
    return "?";
}

const char* to_string(InterpMode m)
{
    switch (m) {
        case InterpMode::nearest:
            return "nearest";
        case InterpMode::bilinear:
            return "bilinear";
        case InterpMode::fractal:
            return "fractal";
    }
    return "?";
}

const char* to_string(BlendMode m)
{
    return m == BlendMode::uniform ? "uniform" : "nonuniform";
}

const char* to_string(Basis b)
{
    return b == Basis::perlin ? "perlin" : "worley";
}

const char* to_string(Selection s)
{
    switch (s) {
        case Selection::single:
            return "single";
        case Selection::color_table:
            return "color_table";
        case Selection::label_map:
            return "label_map";
    }
    return "?";
}

const char* to_string(FunctionKind k)
{
    for (const auto& e : kKinds)
        if (e.kind == k)
            return e.name;
    return "?";
}

std::string function_kind_names()
{
    std::string s;
    for (const auto& e : kKinds) {
        if (!s.empty())
            s += ", ";
        s += e.name;
    }
    return s;
}

bool parse_function_kind(const std::string& name, FunctionKind* out)
{
    for (const auto& e : kKinds)
        if (name == e.name) {
            *out = e.kind;
            return true;
        }
    return false;
}

bool is_material(FunctionKind k)
{
    for (const auto& e : kKinds)
        if (e.kind == k)
            return e.material;
    return false;
}

std::string to_string(const FractalParams& p)
{
    char buf[256];
    std::snprintf(buf, sizeof buf, "{octaves %g, H %g, lacunarity %g, offset %g, gain %g, scale %g, basis %s}",
                  p.octaves, p.H, p.lacunarity, p.offset, p.gain, p.scale, to_string(p.basis));
    return buf;
}

const char* to_string(PeriodMode m)
{
    switch (m) {
        case PeriodMode::automatic:
            return "automatic";
        case PeriodMode::given:
            return "given";
        case PeriodMode::none:
            return "none";
    }
    return "?";
}

std::array<double, 2> resolved_period(const Job& job, int tex_w, int tex_h)
{
    switch (job.period.mode) {
        case PeriodMode::given:
            return {job.period.x, job.period.y};
        case PeriodMode::none:
            return {0.0, 0.0};
        case PeriodMode::automatic:
            break;
    }
    if (job.interpolation.wrap == WrapMode::repeat)
        return {static_cast<double>(tex_w), static_cast<double>(tex_h)};
    return {static_cast<double>(std::max(tex_w, 64)), static_cast<double>(std::max(tex_h, 64))};
}

Selection selection_of(const Job& job)
{
    for (const auto& m : job.materials) {
        if (m.label)
            return Selection::label_map;
        if (m.match)
            return Selection::color_table;
    }
    return Selection::single;
}

FractalParams default_params(FunctionKind k)
{
    // Domain units are texels (SPEC §1), so `scale` is cycles per texel.
    // {octaves, H, lacunarity, offset, gain, scale, basis}
    switch (k) {
        case FunctionKind::perlin:
            return {1, 1, 2, 1, 2, 1, Basis::perlin};
        case FunctionKind::fbm:
            return {4, 1, 2, 1, 2, 1, Basis::perlin};
        case FunctionKind::turbulence:
            return {4, 1, 2, 1, 2, 1, Basis::perlin};
        case FunctionKind::multifractal:
            return {4, 0.8, 2, 1, 2, 1, Basis::perlin};
        case FunctionKind::hetero_terrain:
            return {4, 0.8, 2, 0.7, 2, 1, Basis::perlin};
        case FunctionKind::hybrid_multifractal:
            return {4, 0.25, 2, 0.7, 2, 1, Basis::perlin};
        case FunctionKind::ridged_multifractal:
            return {4, 1, 2, 1, 2, 1, Basis::perlin};
        case FunctionKind::worley_f1:
        case FunctionKind::worley_f2:
        case FunctionKind::worley_f2_f1:
            return {1, 1, 2, 1, 2, 1, Basis::worley};
        // Materials (paper §3-4): water is fBm with 2-3 octaves; terrain materials are
        // multifractal. Their scale is chosen so one pattern cycle spans a few texels.
        case FunctionKind::water:
            return {2.5, 1.0, 2, 1, 2, 0.5, Basis::perlin};
        // Sand and grass start at or below half the Nyquist rate of a 4x bake (2 cycles
        // per texel), so the band limit keeps their first octaves (docs/job.md).
        case FunctionKind::sand:
            return {3, 1.0, 2, 1, 2, 1, Basis::perlin};
        case FunctionKind::grass:
            return {3, 0.7, 2, 1, 2, 0.5, Basis::perlin};
        case FunctionKind::rock:
            return {5, 1.0, 2, 1, 2, 0.5, Basis::perlin};
        case FunctionKind::earth:
            return {5, 0.8, 2, 0.7, 2, 0.5, Basis::perlin};
        case FunctionKind::marble:
            return {4, 1.0, 2, 1, 2, 0.25, Basis::perlin};
        case FunctionKind::wood:
            return {3, 1.0, 2, 1, 2, 0.25, Basis::perlin};
        case FunctionKind::snow:
            return {4, 0.6, 2, 1, 2, 1, Basis::perlin};
    }
    return {};
}

}  // namespace procbake
