#pragma once
/// Job: everything a bake needs, as plain values. The engine never sees JSON;
/// server/job/job_spec.* turns a validated job file into this struct.
///
/// Rules shared by every field below: values are finite; ranges are the ones the
/// job schema (server/job/job.schema.json) enforces; defaults are the SPEC's.
#include <array>
#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "engine/color.h"

namespace procbake {

enum class WrapMode {
    repeat,
    clamp,
    mirror
};
enum class InterpMode {
    nearest,
    bilinear,
    fractal
};
enum class BlendMode {
    uniform,
    nonuniform
};
enum class Basis {
    perlin,
    worley
};

/// Every procedural function a job can name: noise and fractal functions that
/// can be used directly as a pattern, and the named materials.
enum class FunctionKind {
    perlin,
    fbm,
    turbulence,
    multifractal,
    hetero_terrain,
    hybrid_multifractal,
    ridged_multifractal,
    worley_f1,
    worley_f2,
    worley_f2_f1,
    // named materials
    water,
    sand,
    grass,
    rock,
    earth,
    marble,
    wood,
    snow,
};
constexpr int kFunctionKindCount = 18;

const char* to_string(WrapMode m);
const char* to_string(InterpMode m);
const char* to_string(BlendMode m);
const char* to_string(Basis b);
const char* to_string(FunctionKind k);
/// Comma-separated list of every valid name, for error messages.
std::string function_kind_names();
bool parse_function_kind(const std::string& name, FunctionKind* out);
bool is_material(FunctionKind k);

/// Hard limits of the engine (the schema and the service may be stricter).
constexpr int kMaxOctaves = 16;
constexpr int kMaxLutSize = 8192;  ///< texels per tile axis
constexpr int kMinLutSize = 1;
/// Texels of all of a bake's tiles together (each costs 8 bytes, a double): 2^25 texels
/// = 256 MiB.
constexpr int64_t kMaxLutTexels = int64_t(1) << 25;
constexpr double kMaxPeriod = 1048576.0;  ///< domain units per axis
constexpr int kMaxDimension = 65536;

/// Parameters of a fractal sum (SPEC §3). Ranges: octaves [0, 16] (fractional
/// octaves blend the last one); H [0, 3]; lacunarity (1, 16]; scale (0, 1e6].
struct FractalParams {
    double octaves = 4.0;
    double H = 1.0;  ///< spectral exponent: octave i weighs lacunarity^(-i·H)
    double lacunarity = 2.0;  ///< frequency ratio between octaves
    double offset = 1.0;  ///< Musgrave's offset (multifractals)
    double gain = 2.0;  ///< Musgrave's gain (hybrid, ridged)
    double scale = 1.0;  ///< base frequency in cycles per domain unit
    Basis basis = Basis::perlin;
};
std::string to_string(const FractalParams& p);

/// A procedural function with its parameters. For a named material, `params`
/// starts from that material's defaults and the job's keys override it.
struct FunctionSpec {
    FunctionKind kind = FunctionKind::fbm;
    FractalParams params;
};

/// Colour ramp of a material: pattern p in [0, 1] → colour.
/// tinted (default): colour = Tex(U_i) · (lo + (hi − lo)·p), so the pattern
/// takes the texture's own local colour; explicit: colour = c0 + (c1 − c0)·p (linear RGB).
struct Ramp {
    bool tinted = true;
    double lo = 0.4;  ///< default spread 1.2: visible detail (docs/job.md "Visible defaults")
    double hi = 1.6;
    Rgb c0{0, 0, 0};
    Rgb c1{1, 1, 1};
};

struct MaterialSpec {
    FunctionSpec function;
    double coef = 0.8;  ///< eq. 3/4 blending coefficient, [0, 1]
    std::optional<Rgb> match;  ///< reference colour (linear) for colour-table selection
    std::optional<int> label;  ///< label-map value [0, 255] for label selection
    Ramp ramp;
};

enum class Selection {
    single,
    color_table,
    label_map
};
const char* to_string(Selection s);

struct InterpSpec {
    InterpMode mode = InterpMode::bilinear;
    WrapMode wrap = WrapMode::clamp;
    // fractal weights (SPEC §2): r_i = r_min + (1 − r_min)·(1 − a + a·R(P·s_r + o(U_i)))
    double r_min = 0.1;  ///< [0, 1]; 0 needs the explicit bilinear fallback
    double amplitude = 1.0;  ///< a in [0, 1]; 0 gives exactly bilinear
    double octaves = 3.0;
    double H = 1.0;
    double lacunarity = 2.0;
    double scale = 1.0;  ///< s_r, cycles per texel
};

struct BlendSpec {
    BlendMode mode = BlendMode::uniform;
    FunctionSpec f2{FunctionKind::fbm, FractalParams{2.0, 1.0, 2.0, 1.0, 2.0, 0.25, Basis::perlin}};
};

/// The period of every function a job evaluates (SPEC §5: periods belong to the
/// functions, in the direct and the LUT path alike). Job key `period`: absent → automatic;
/// [Px, Py] or one number → given; "none" → aperiodic (no LUT possible).
enum class PeriodMode {
    automatic,
    given,
    none
};
struct PeriodSpec {
    PeriodMode mode = PeriodMode::automatic;
    double x = 0, y = 0;  ///< given: domain units per axis, [1, kMaxPeriod]
};
const char* to_string(PeriodMode m);

/// LUT tiles (SPEC §5): N_x × N_y texels covering one period P_x × P_y. The size is a
/// density (texels per domain unit, the same on both axes: N = max(1, round(P·density)))
/// or explicit texels (size_x, size_y > 0, which win). Every tile has the same N_x × N_y.
struct LutSpec {
    double density = 16.0;  ///< texels per domain unit, (0, 1024]
    int size_x = 0, size_y = 0;  ///< explicit texels per axis, [1, kMaxLutSize]; 0: from density
    /// Set by the parser when the density is the default one: a bake whose tiles would
    /// pass kMaxLutTexels lowers the density to fit (and says so in the plan) instead of
    /// refusing. An explicit density or size over the cap is refused.
    bool density_is_default = true;

    static LutSpec with_density(double d)
    {
        LutSpec l;
        l.density = d;
        l.density_is_default = false;
        return l;
    }
    static LutSpec with_size(int nx, int ny)
    {
        LutSpec l;
        l.size_x = nx;
        l.size_y = ny;
        l.density_is_default = false;
        return l;
    }
};

/// File formats of the image outputs (refined, height, normal): `output.formats`.
enum : unsigned {
    kFormatExr = 1u,
    kFormatPng = 2u
};
/// With formats absent ("auto"): EXR and PNG up to this many output pixels (4096²),
/// EXR alone above, where a 16-bit PNG costs more than the bake itself
/// (docs/performance.md); a job that wants the PNG anyway says ["exr", "png"].
inline constexpr int64_t kPngAutoMaxPixels = int64_t(4096) * 4096;

struct OutputSpec {
    double scale = 0.0;  ///< magnification; used when width/height are 0
    int width = 0;
    int height = 0;
    int samples = 1;  ///< samples per pixel: 1, 4 or 16 (n×n stratified grid)
    bool band_limit = true;  ///< fade octaves finer than the output pixel (SPEC §3)
    unsigned formats = 0;  ///< kFormat* bits; 0 = auto (see kPngAutoMaxPixels)
    bool stretch = false;  ///< width/height may change the texture's aspect ratio
};

/// The formats an output of out_w × out_h pixels is written in: `formats` if given,
/// else EXR, plus PNG up to kPngAutoMaxPixels.
inline unsigned resolved_formats(const OutputSpec& o, int out_w, int out_h)
{
    if (o.formats != 0)
        return o.formats;
    return int64_t(out_w) * out_h <= kPngAutoMaxPixels ? (kFormatExr | kFormatPng) : kFormatExr;
}

struct OutputSet {
    bool refined = true;
    bool luts = false;
    bool normal = false;
    bool height = false;
    bool pov = false;
};

/// Error budget (issue 5): instead of lut.size and the octave counts, the engine picks
/// the cheapest LUT size and octaves whose RMSE (linear RGB) against the converged
/// reference is at most max_rmse, then measures what it got (engine/quality.h).
struct QualitySpec {
    double max_rmse = 0.01;  ///< (0, 1]
};

/// How noise is evaluated (job "precision"): `exact` is the double reference, Perlin's
/// bit for bit; `fast` evaluates Perlin noise, fBm and turbulence in float32 lanes
/// (engine/noise_batch.h) within 1e-6 × the sum of octave amplitudes of exact, where
/// the CPU has AVX-512 VBMI; everything else, and every other CPU, stays exact.
enum class NoisePrecision {
    exact,
    fast
};

/// What the POV-Ray verification of a `pov` job renders (job "verify", server/job/pov.h):
/// `windows` windows of at most 32×32 output pixels, or the whole output when `full`.
/// The engine itself never reads it.
struct VerifySpec {
    int windows = 4;  ///< [1, 64]
    bool full = false;
};

struct Job {
    std::string texture;  ///< paths, already resolved against the job file's folder
    std::string heightfield;  ///< empty: none
    std::string labels;  ///< empty: none
    std::string colorspace = "auto";  ///< texture's: auto, srgb, linear, data
    OutputSpec output;
    InterpSpec interpolation;
    std::vector<MaterialSpec> materials;
    BlendSpec blend;
    PeriodSpec period;
    std::optional<LutSpec> lut;
    std::optional<QualitySpec> quality;  ///< set: lut.size and octaves are chosen
    OutputSet outputs;
    uint64_t seed = 0;
    double height_scale = 8.0;  ///< domain z per unit of heightfield value (texel units)
    double normal_strength = 1.0;
    NoisePrecision precision = NoisePrecision::exact;
    VerifySpec verify;
};

/// Which selection the materials imply: none of match/label → single (at most one
/// material), match → colour table, label → label map.
Selection selection_of(const Job& job);

/// The period (P_x, P_y) in domain units (texels) for a tex_w × tex_h texture: given →
/// as given; automatic → (tex_w, tex_h) with wrap repeat (the output then tiles like the
/// texture), else (max(tex_w, 64), max(tex_h, 64)), so nothing repeats inside the
/// texture's extent; none → {0, 0} (aperiodic).
std::array<double, 2> resolved_period(const Job& job, int tex_w, int tex_h);

/// Defaults of a named material or function (used by the job parser).
FractalParams default_params(FunctionKind k);

}  // namespace procbake
