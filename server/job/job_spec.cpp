#include "job/job_spec.h"

#include "engine/util.h"

#include <algorithm>
#include <cctype>
#include <cmath>
#include <filesystem>
#include <map>
#include <utility>

#include "engine/color.h"
#include "job/job_rules.h"
#include "job/schema_validate.h"

namespace procbake {

extern const char* const kJobSchemaText;  // generated from job.schema.json (embed_schema.cmake)

using job_rules::integer_of;
using job_rules::member;
using job_rules::number_or;
using nlohmann::json;

namespace {

/// The compiled job schema, built once; an Error when the checked-in schema is broken.
const Result<SchemaValidator>& job_validator()
{
    static const Result<SchemaValidator> validator = SchemaValidator::compile(kJobSchemaText);
    return validator;
}

// ---------------------------------------------------------------------------
// JSON → Job (the document is schema- and rule-checked already)

std::string resolve_path(const std::string& base_dir, const std::string& p)
{
    namespace fs = std::filesystem;
    if (base_dir.empty() || fs::path(p).is_absolute())
        return p;
    return (fs::path(base_dir) / p).lexically_normal().string();
}

Rgb rgb_from_hex(const std::string& hex)
{
    Rgb out{};
    for (int c = 0; c < 3; ++c) {
        const int v = std::stoi(hex.substr(1 + 2 * c, 2), nullptr, 16);
        out[c] = srgb_to_linear(v / 255.0);
    }
    return out;
}

std::string hex_from_rgb(const Rgb& rgb)
{
    static constexpr char kHex[] = "0123456789abcdef";
    std::string out = "#";
    for (double c : rgb) {
        const double s = std::isfinite(c) ? linear_to_srgb(std::clamp(c, 0.0, 1.0)) : 0.0;
        const int v = static_cast<int>(std::lround(std::clamp(s, 0.0, 1.0) * 255.0));
        out += kHex[v >> 4];
        out += kHex[v & 15];
    }
    return out;
}

Result<FunctionKind> function_of(const json& v, const std::string& field)
{
    FunctionKind k{};
    if (!parse_function_kind(v.get<std::string>(), &k))
        return invalid(field, field + " " + describe_value(v) + ": must be one of " + function_kind_names());
    return k;
}

Basis basis_of(const std::string& s)
{
    return s == "worley" ? Basis::worley : Basis::perlin;
}

/// Applies the fractal keys a job gave over `p` (the function's defaults).
void apply_params(const json& obj, FractalParams& p)
{
    p.octaves = number_or(obj, "octaves", p.octaves);
    p.H = number_or(obj, "H", p.H);
    p.lacunarity = number_or(obj, "lacunarity", p.lacunarity);
    p.offset = number_or(obj, "offset", p.offset);
    p.gain = number_or(obj, "gain", p.gain);
    p.scale = number_or(obj, "scale", p.scale);
    if (const json* b = member(obj, "basis"))
        p.basis = basis_of(b->get<std::string>());
}

template <typename Enum, std::size_t N>
Enum enum_of(const std::string& s, const std::array<Enum, N>& all, Enum fallback)
{
    for (Enum e : all)
        if (s == to_string(e))
            return e;
    return fallback;
}

/// The "output" object over job.output (scale 4 unless width and height are given).
void read_output(const json& o, OutputSpec& out)
{
    if (o.contains("width")) {
        out.scale = 0.0;
        out.width = static_cast<int>(integer_of(o.at("width")));
        out.height = static_cast<int>(integer_of(o.at("height")));
    } else {
        out.scale = number_or(o, "scale", 4.0);
    }
    if (const json* s = member(o, "samples"))
        out.samples = static_cast<int>(integer_of(*s));
    if (const json* b = member(o, "band_limit"))
        out.band_limit = b->get<bool>();
    if (const json* b = member(o, "stretch"))
        out.stretch = b->get<bool>();
    if (const json* f = member(o, "formats"))
        for (const auto& name : *f)
            out.formats |= name.get<std::string>() == "png" ? kFormatPng : kFormatExr;
}

/// The "interpolation" object over the defaults in s.
void read_interpolation(const json& in, InterpSpec& s)
{
    if (const json* m = member(in, "mode"))
        s.mode = enum_of(m->get<std::string>(),
                         std::array{InterpMode::nearest, InterpMode::bilinear, InterpMode::fractal}, s.mode);
    if (const json* w = member(in, "wrap"))
        s.wrap =
            enum_of(w->get<std::string>(), std::array{WrapMode::repeat, WrapMode::clamp, WrapMode::mirror}, s.wrap);
    s.r_min = number_or(in, "r_min", s.r_min);
    s.amplitude = number_or(in, "amplitude", s.amplitude);
    s.octaves = number_or(in, "octaves", s.octaves);
    s.H = number_or(in, "H", s.H);
    s.lacunarity = number_or(in, "lacunarity", s.lacunarity);
    s.scale = number_or(in, "scale", s.scale);
}

/// One element of "materials"; `p` is its path for messages.
Result<MaterialSpec> read_material(const json& m, const std::string& p)
{
    auto kind = function_of(m.at("function"), p + ".function");
    if (!kind)
        return kind.error();
    MaterialSpec spec;
    spec.function.kind = *kind;
    spec.function.params = default_params(*kind);
    apply_params(m, spec.function.params);
    spec.coef = number_or(m, "coef", spec.coef);
    if (const json* c = member(m, "match"))
        spec.match = rgb_from_hex(c->get<std::string>());
    if (const json* l = member(m, "label"))
        spec.label = static_cast<int>(integer_of(*l));
    if (const json* r = member(m, "ramp")) {
        if (const json* colors = member(*r, "colors")) {
            spec.ramp.tinted = false;
            spec.ramp.c0 = rgb_from_hex((*colors)[0].get<std::string>());
            spec.ramp.c1 = rgb_from_hex((*colors)[1].get<std::string>());
        } else {
            spec.ramp.lo = number_or(*r, "lo", spec.ramp.lo);
            spec.ramp.hi = number_or(*r, "hi", spec.ramp.hi);
        }
    }
    return spec;
}

/// The "blend" object over job.blend.
Status read_blend(const json& b, BlendSpec& blend)
{
    if (const json* m = member(b, "mode"))
        blend.mode = m->get<std::string>() == "nonuniform" ? BlendMode::nonuniform : BlendMode::uniform;
    if (const json* f2 = member(b, "f2")) {
        const BlendSpec defaults;
        FunctionKind kind = defaults.f2.kind;
        if (const json* f = member(*f2, "function")) {
            auto k = function_of(*f, "blend.f2.function");
            if (!k)
                return k.error();
            kind = *k;
        }
        // The blend's own f2 defaults (a soft, low-frequency mask) hold for its default
        // function; another function starts from that function's defaults.
        blend.f2.kind = kind;
        blend.f2.params = kind == defaults.f2.kind ? defaults.f2.params : default_params(kind);
        apply_params(*f2, blend.f2.params);
    }
    return {};
}

/// The "outputs" list: only the artifacts it names.
OutputSet read_outputs(const json& outs)
{
    OutputSet set{false, false, false, false, false};
    for (const json& o : outs) {
        const std::string& s = o.get_ref<const std::string&>();
        if (s == "refined")
            set.refined = true;
        if (s == "luts")
            set.luts = true;
        if (s == "normal")
            set.normal = true;
        if (s == "height")
            set.height = true;
        if (s == "pov")
            set.pov = true;
    }
    return set;
}

Result<Job> build_job(const json& doc, const std::string& base_dir)
{
    Job job;
    job.texture = resolve_path(base_dir, doc.at("texture").get<std::string>());
    if (const json* p = member(doc, "heightfield"))
        job.heightfield = resolve_path(base_dir, p->get<std::string>());
    if (const json* p = member(doc, "labels"))
        job.labels = resolve_path(base_dir, p->get<std::string>());
    if (const json* c = member(doc, "colorspace"))
        job.colorspace = c->get<std::string>();

    // Output: scale 4 unless width and height are given.
    job.output.scale = 4.0;
    if (const json* o = member(doc, "output"))
        read_output(*o, job.output);
    if (const json* in = member(doc, "interpolation"))
        read_interpolation(*in, job.interpolation);
    if (const json* mats = member(doc, "materials"))
        for (std::size_t i = 0; i < mats->size(); ++i) {
            auto spec = read_material((*mats)[i], index_path("materials", i));
            if (!spec)
                return spec.error();
            job.materials.push_back(*spec);
        }
    if (const json* b = member(doc, "blend"))
        if (Status st = read_blend(*b, job.blend); !st)
            return st.error();
    if (const json* p = member(doc, "period")) {
        if (p->is_string()) {
            job.period.mode = PeriodMode::none;
        } else if (p->is_array()) {
            job.period = {PeriodMode::given, (*p)[0].get<double>(), (*p)[1].get<double>()};
        } else {
            job.period = {PeriodMode::given, p->get<double>(), p->get<double>()};
        }
    }

    if (const json* l = member(doc, "lut")) {
        LutSpec lut;
        if (const json* n = member(*l, "size")) {
            lut.size_x = static_cast<int>(integer_of(n->is_array() ? (*n)[0] : *n));
            lut.size_y = static_cast<int>(integer_of(n->is_array() ? (*n)[1] : *n));
        }
        if (const json* d = member(*l, "density")) {
            lut.density = d->get<double>();
            lut.density_is_default = false;
        }
        job.lut = lut;
    }

    if (const json* q = member(doc, "quality")) {
        // An error budget bakes through LUT tiles whose size the engine chooses.
        job.quality = QualitySpec{q->at("max_rmse").get<double>()};
        if (!job.lut)
            job.lut = LutSpec{};
    }

    if (const json* outs = member(doc, "outputs"))
        job.outputs = read_outputs(*outs);
    if (const json* s = member(doc, "seed"))
        job.seed = static_cast<uint64_t>(integer_of(*s));
    if (const json* v = member(doc, "verify")) {
        if (const json* n = member(*v, "windows"))
            job.verify.windows = static_cast<int>(integer_of(*n));
        if (const json* f = member(*v, "full"))
            job.verify.full = f->get<bool>();
    }
    if (const json* p = member(doc, "precision"))
        job.precision = p->get<std::string>() == "fast" ? NoisePrecision::fast : NoisePrecision::exact;
    job.height_scale = number_or(doc, "height_scale", job.height_scale);
    job.normal_strength = number_or(doc, "normal_strength", job.normal_strength);
    return job;
}

// ---------------------------------------------------------------------------
// Job → JSON

std::string file_name(const std::string& p)
{
    return std::filesystem::path(p).filename().string();
}

/// The engine's output_size() (plan.h) in int64, so that an oversized job is refused
/// here instead of overflowing an int there.
std::pair<int64_t, int64_t> output_size(const Job& job, int tex_w, int tex_h)
{
    if (job.output.width > 0 && job.output.height > 0)
        return {job.output.width, job.output.height};
    const double scale = job.output.scale > 0 ? job.output.scale : 4.0;  // as the engine reads 0
    const auto side = [&](int n) -> int64_t {
        const double v = std::round(static_cast<double>(n) * scale);
        // Keeps the conversion defined for any scale; such sizes fail the limit anyway.
        if (!(v >= 1.0))
            return 1;
        return v > 1e15 ? int64_t(1e15) : static_cast<int64_t>(v);
    };
    return {side(tex_w), side(tex_h)};
}

json params_to_json(const FractalParams& p)
{
    return json{{"octaves", p.octaves}, {"H", p.H},         {"lacunarity", p.lacunarity}, {"offset", p.offset},
                {"gain", p.gain},       {"scale", p.scale}, {"basis", to_string(p.basis)}};
}

}  // namespace

std::vector<Error> validate_job_value(const json& doc, const ParseLimits& limits, std::size_t max_errors)
{
    const auto& validator = job_validator();
    if (!validator)
        return {validator.error()};
    std::vector<Error> errors = validator->validate(doc, max_errors);
    // Rules read the document as the schema promises it (types, ranges), so they run
    // only on a schema-valid job.
    if (errors.empty()) {
        job_rules::RuleErrors out{errors, max_errors};
        job_rules::check_rules(doc, limits, out);
    }
    return errors;
}

std::vector<Error> validate_job_json(std::string_view json_text, const ParseLimits& limits, std::size_t max_errors)
{
    auto doc = parse_json_strict(json_text);
    if (!doc)
        return {doc.error()};
    return validate_job_value(*doc, limits, max_errors);
}

Result<Job> parse_job_value(const json& doc, const std::string& base_dir, const ParseLimits& limits)
{
    std::vector<Error> errors = validate_job_value(doc, limits, 1);
    if (!errors.empty())
        return errors.front();
    try {
        return build_job(doc, base_dir);
    } catch (const std::exception& e) {
        // Unreachable for a checked document; a bug here must not take the daemon down.
        return Error{ErrorKind::internal, "",
                     std::string("job: internal error while reading a checked job: ") + e.what()};
    }
}

Result<Job> parse_job(std::string_view json_text, const std::string& base_dir, const ParseLimits& limits)
{
    auto doc = parse_json_strict(json_text);
    if (!doc)
        return doc.error();
    return parse_job_value(*doc, base_dir, limits);
}

Status check_output_size(const Job& job, int tex_w, int tex_h, const ParseLimits& limits)
{
    const auto [w, h] = output_size(job, tex_w, tex_h);
    std::string what = "output " + std::to_string(w) + "x" + std::to_string(h);
    if (!(job.output.width > 0 && job.output.height > 0))
        what += " (texture " + std::to_string(tex_w) + "x" + std::to_string(tex_h) + " at scale " +
                format_number(job.output.scale) + ")";
    if (w > kMaxDimension || h > kMaxDimension)
        return Error{ErrorKind::too_large, "output",
                     what + ": each side must be at most " + std::to_string(kMaxDimension) + " pixels"};
    if (w * h > limits.max_output_pixels)
        return Error{ErrorKind::too_large, "output",
                     what + ": " + std::to_string(w * h) + " pixels exceed the limit of " +
                         std::to_string(limits.max_output_pixels)};
    // width/height keep the texture's aspect within rounding unless output.stretch allows it.
    if (job.output.width > 0 && job.output.height > 0 && !job.output.stretch && tex_w > 0 && tex_h > 0) {
        const int64_t w_for_h = (2 * int64_t(tex_w) * h + tex_h) / (2 * int64_t(tex_h));  // round(W·H'/H)
        const int64_t h_for_w = (2 * int64_t(tex_h) * w + tex_w) / (2 * int64_t(tex_w));
        if (w != w_for_h && h != h_for_w)
            return Error{ErrorKind::invalid_input, "output",
                         what + ": changes the texture's aspect ratio (" + std::to_string(tex_w) + "x" +
                             std::to_string(tex_h) + "); keep it (e.g. " + std::to_string(w) + "x" +
                             std::to_string(h_for_w) + ") or set output.stretch: true"};
    }
    return {};
}

json job_to_json(const Job& job)
{
    json j;
    j["texture"] = file_name(job.texture);
    if (!job.heightfield.empty())
        j["heightfield"] = file_name(job.heightfield);
    if (!job.labels.empty())
        j["labels"] = file_name(job.labels);
    j["colorspace"] = job.colorspace;

    json out;
    if (job.output.width > 0 && job.output.height > 0) {
        out["width"] = job.output.width;
        out["height"] = job.output.height;
    } else {
        out["scale"] = job.output.scale > 0 ? job.output.scale : 4.0;  // 0: the engine's default
    }
    out["samples"] = job.output.samples;
    out["band_limit"] = job.output.band_limit;
    if (job.output.stretch)
        out["stretch"] = true;
    if (job.output.formats != 0) {
        json f = json::array();
        if (job.output.formats & kFormatExr)
            f.push_back("exr");
        if (job.output.formats & kFormatPng)
            f.push_back("png");
        out["formats"] = f;
    }
    j["output"] = out;

    const InterpSpec& in = job.interpolation;
    j["interpolation"] = json{{"mode", to_string(in.mode)},  {"wrap", to_string(in.wrap)}, {"r_min", in.r_min},
                              {"amplitude", in.amplitude},   {"octaves", in.octaves},      {"H", in.H},
                              {"lacunarity", in.lacunarity}, {"scale", in.scale}};

    json mats = json::array();
    for (const MaterialSpec& m : job.materials) {
        json e = params_to_json(m.function.params);
        e["function"] = to_string(m.function.kind);
        e["coef"] = m.coef;
        if (m.match)
            e["match"] = hex_from_rgb(*m.match);
        if (m.label)
            e["label"] = *m.label;
        if (m.ramp.tinted)
            e["ramp"] = json{{"lo", m.ramp.lo}, {"hi", m.ramp.hi}};
        else
            e["ramp"] = json{{"colors", json::array({hex_from_rgb(m.ramp.c0), hex_from_rgb(m.ramp.c1)})}};
        mats.push_back(e);
    }
    j["materials"] = mats;

    json f2 = params_to_json(job.blend.f2.params);
    f2["function"] = to_string(job.blend.f2.kind);
    j["blend"] = json{{"mode", to_string(job.blend.mode)}, {"f2", f2}};

    if (job.quality) {
        // The size is the engine's choice (report.json "quality"), so it is not part of the job.
        j["quality"] = json{{"max_rmse", job.quality->max_rmse}};
        if (job.lut)
            j["lut"] = json::object();
    } else if (job.lut) {
        json l = json::object();
        if (job.lut->size_x > 0 && job.lut->size_y > 0)
            l["size"] = json::array({job.lut->size_x, job.lut->size_y});
        else if (!job.lut->density_is_default)
            l["density"] = job.lut->density;
        j["lut"] = l;
    }
    if (job.period.mode == PeriodMode::given)
        j["period"] = json::array({job.period.x, job.period.y});
    else if (job.period.mode == PeriodMode::none)
        j["period"] = "none";

    json outs = json::array();
    if (job.outputs.refined)
        outs.push_back("refined");
    if (job.outputs.luts)
        outs.push_back("luts");
    if (job.outputs.normal)
        outs.push_back("normal");
    if (job.outputs.height)
        outs.push_back("height");
    if (job.outputs.pov)
        outs.push_back("pov");
    j["outputs"] = outs;

    j["seed"] = job.seed;
    j["precision"] = job.precision == NoisePrecision::fast ? "fast" : "exact";
    if (job.verify.windows != VerifySpec{}.windows || job.verify.full)
        j["verify"] = {{"windows", job.verify.windows}, {"full", job.verify.full}};
    j["height_scale"] = job.height_scale;
    j["normal_strength"] = job.normal_strength;
    return j;
}

std::string job_schema_text()
{
    return kJobSchemaText;
}

}  // namespace procbake
