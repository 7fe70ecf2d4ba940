#include "engine/plan.h"

#include <algorithm>
#include <cmath>
#include <cstdio>

#include "engine/color.h"
#include "engine/noise_batch.h"
#include "engine/selection_memo.h"

namespace procbake {

void output_size(const Job& job, int w, int h, int* out_w, int* out_h)
{
    if (job.output.width > 0 && job.output.height > 0) {
        *out_w = job.output.width;
        *out_h = job.output.height;
        return;
    }
    double s = job.output.scale > 0 ? job.output.scale : 4.0;
    *out_w = static_cast<int>(std::max(1.0, std::round(w * s)));
    *out_h = static_cast<int>(std::max(1.0, std::round(h * s)));
}

namespace {

std::string fmt(const char* f, double a, double b = 0)
{
    char buf[160];
    std::snprintf(buf, sizeof buf, f, a, b);
    return buf;
}

/// Every texel of every input image is finite (field names the image).
Status check_finite(const BakeInputs& in)
{
    // read_image refuses NaN/Inf already; images built in code are checked here too,
    // since one NaN texel would spread through every weight that touches it.
    for (const Image* img : {in.texture, in.heightfield, in.labels}) {
        if (!img)
            continue;
        const char* field = img == in.texture ? "texture" : img == in.heightfield ? "heightfield" : "labels";
        for (size_t i = 0; i < img->pixels.size(); ++i)
            if (!std::isfinite(img->pixels[i])) {
                size_t texel = i / static_cast<size_t>(img->channels);
                return invalid(field, std::string(field) + ": texel (" + std::to_string(texel % img->width) + ", " +
                                          std::to_string(texel / img->width) + ") channel " +
                                          std::to_string(i % img->channels) + " is " +
                                          (std::isnan(img->pixels[i]) ? "NaN" : "infinite") +
                                          ": image values must be finite");
            }
    }
    return {};
}

/// Selection by colour: each texel takes the material whose reference colour is nearest
/// in CIELAB (ties: the lower index), into `material`. Returns the texels with a tie.
int64_t nearest_by_colour(const Job& job, const Image& tex, std::vector<int>& material)
{
    const int nm = static_cast<int>(job.materials.size());
    const size_t n = static_cast<size_t>(tex.width) * tex.height;
    std::vector<Lab> refs(nm);
    for (int m = 0; m < nm; ++m)
        refs[m] = linear_rgb_to_lab(*job.materials[m].match);
    int64_t ties = 0;
    for (size_t i = 0; i < n; ++i) {
        const float* t = &tex.pixels[i * 4];
        Lab lab = linear_rgb_to_lab({t[0], t[1], t[2]});
        int best = 0;
        double best_d = lab_distance2(lab, refs[0]);
        bool tie = false;
        for (int m = 1; m < nm; ++m) {
            double d = lab_distance2(lab, refs[m]);
            if (d < best_d) {
                best_d = d;
                best = m;
                tie = false;
            } else if (d == best_d) {
                tie = true;  // the lower index keeps it: deterministic
            }
        }
        ties += tie;
        material[i] = best;
    }
    return ties;
}

/// nearest_by_colour, looked up in `memo` first where given (engine/selection_memo.h).
void select_by_colour(const Job& job, const Image& tex, SelectionMemo* memo, const std::string* scope,
                      std::vector<int>& material, Plan& p)
{
    static const std::string kNoScope;
    const std::string& sc = scope ? *scope : kNoScope;
    std::vector<double> match;
    for (const MaterialSpec& m : job.materials)
        match.insert(match.end(), m.match->begin(), m.match->end());
    int64_t ties = 0;
    if (!memo || !memo->find(sc, tex, match, material, ties)) {
        ties = nearest_by_colour(job, tex, material);
        if (memo)
            memo->insert(sc, tex, match, material, ties);
    }
    if (ties > 0)
        p.notes.push_back(
            fmt("selection: %.0f texel(s) equidistant from two reference colours; the first listed material "
                "was chosen",
                static_cast<double>(ties)));
}

/// Selection by label map: each texel takes the material naming its 8-bit label (-1: none).
Status select_by_label(const Job& job, const BakeInputs& in, const Image& tex, std::vector<int>& material, Plan& p)
{
    const int nm = static_cast<int>(job.materials.size());
    const size_t n = static_cast<size_t>(tex.width) * tex.height;
    if (!in.labels || in.labels->empty())
        return invalid("labels", "labels: label selection needs a label map image");
    if (in.labels->width != tex.width || in.labels->height != tex.height)
        return invalid("labels", "labels: " + std::to_string(in.labels->width) + "x" +
                                     std::to_string(in.labels->height) + " must match the texture's size " +
                                     std::to_string(tex.width) + "x" + std::to_string(tex.height));
    int by_label[256];
    std::fill(by_label, by_label + 256, -1);
    for (int m = 0; m < nm; ++m)
        by_label[*job.materials[m].label] = m;
    int64_t unmatched = 0;
    for (size_t i = 0; i < n; ++i) {
        double v = in.labels->pixels[i * in.labels->channels];
        int label = static_cast<int>(std::clamp(std::floor(v * 255.0 + 0.5), 0.0, 255.0));
        material[i] = by_label[label];
        unmatched += by_label[label] < 0;
    }
    if (unmatched > 0)
        p.notes.push_back(fmt("selection: %.0f texel(s) carry a label no material names; they keep the texture",
                              static_cast<double>(unmatched)));
    return {};
}

/// Which material each texel uses (p.selection), its coefficient, the texels per material
/// and the materials in use, with a note for each material that is never evaluated.
Status select_materials(const Job& job, const BakeInputs& in, const Image& tex, Plan& p)
{
    const size_t n = static_cast<size_t>(tex.width) * tex.height;
    const int nm = static_cast<int>(job.materials.size());
    auto texels = std::make_shared<Plan::Texels>();
    std::vector<int>& material = texels->material;
    std::vector<double>& coef = texels->coef;
    material.assign(n, -1);
    coef.assign(n, 0.0);
    p.texels_per_material.assign(nm, 0);
    switch (p.selection) {
        case Selection::single:
            if (nm > 0)
                std::fill(material.begin(), material.end(), 0);
            break;
        case Selection::color_table:
            select_by_colour(job, tex, in.selection_memo, in.selection_scope, material, p);
            break;
        case Selection::label_map:
            if (Status st = select_by_label(job, in, tex, material, p); !st)
                return st;
            break;
    }
    for (size_t i = 0; i < n; ++i) {
        int m = material[i];
        if (m >= 0) {
            coef[i] = job.materials[m].coef;
            ++p.texels_per_material[m];
        }
    }
    for (int m = 0; m < nm; ++m) {
        if (p.texels_per_material[m] > 0 && job.materials[m].coef > 0)
            p.materials_used.push_back(m);
        else if (p.texels_per_material[m] == 0)
            p.notes.push_back("material " + std::to_string(m) + " (" + to_string(job.materials[m].function.kind) +
                              "): no texel selects it; never evaluated");
        else
            p.notes.push_back("material " + std::to_string(m) + " (" + to_string(job.materials[m].function.kind) +
                              "): coef 0; never evaluated");
    }
    p.texels = std::move(texels);
    return {};
}

/// The period (SPEC §5) and how often it repeats inside the texture's extent.
void plan_period(const Job& job, const Image& tex, Plan& p)
{
    p.period = resolved_period(job, tex.width, tex.height);
    const int ext[2] = {tex.width, tex.height}, out_ext[2] = {p.out_w, p.out_h};
    for (int a = 0; a < 2; ++a) {
        if (!(p.period[a] > 0))
            continue;
        p.period_pixels[a] = p.period[a] * out_ext[a] / ext[a];
        p.repeats[a] = ext[a] / p.period[a];
        p.repeats_inside = p.repeats_inside || p.repeats[a] > 1.0 + 1e-9;
    }
    if (p.repeats_inside)
        p.notes.push_back(
            fmt("period: the pattern repeats %.4g x %.4g times inside the texture", p.repeats[0], p.repeats[1]));
}

/// The LUT tiles: how many, their texels per axis (lut.size, or lut.density over the
/// period, a default density lowered to fit the memory cap), refused over the caps.
Status plan_lut(const Job& job, Plan& p)
{
    p.lut_tiles = static_cast<int>(p.materials_used.size()) + (p.eval_f2 ? 1 : 0) + (p.eval_r ? 1 : 0);
    const LutSpec& l = *job.lut;
    auto texels = [&](double d, int a) { return static_cast<int64_t>(std::max(1.0, std::round(p.period[a] * d))); };
    int64_t nx, ny;
    if (l.size_x > 0 && l.size_y > 0) {
        nx = l.size_x;
        ny = l.size_y;
    } else {
        double d = l.density;
        nx = texels(d, 0);
        ny = texels(d, 1);
        const int64_t tiles = std::max(1, p.lut_tiles);
        if (l.density_is_default && (nx > kMaxLutSize || ny > kMaxLutSize || nx * ny * tiles > kMaxLutTexels)) {
            // Lower the default density until every axis and the total fit.
            double k =
                std::min({static_cast<double>(kMaxLutSize) / nx, static_cast<double>(kMaxLutSize) / ny,
                          std::sqrt(static_cast<double>(kMaxLutTexels) / (static_cast<double>(nx) * ny * tiles))});
            while (k > 0 && (texels(d * k, 0) > kMaxLutSize || texels(d * k, 1) > kMaxLutSize ||
                             texels(d * k, 0) * texels(d * k, 1) * tiles > kMaxLutTexels))
                k *= 0.99;
            p.notes.push_back(
                fmt("lut: default density %.6g lowered to %.6g texels/unit to fit the tile memory cap", d, d * k));
            d *= k;
            nx = texels(d, 0);
            ny = texels(d, 1);
        }
        p.lut_density = d;
    }
    if (nx > kMaxLutSize || ny > kMaxLutSize)
        return invalid("lut", "lut tiles " + std::to_string(nx) + "x" + std::to_string(ny) + " over period " +
                                  fmt("%.17g x %.17g", p.period[0], p.period[1]) + ": at most " +
                                  std::to_string(kMaxLutSize) + " texels per axis; lower lut.density or lut.size");
    if (nx * ny * std::max(1, p.lut_tiles) > kMaxLutTexels)
        return invalid("lut", "lut: " + std::to_string(p.lut_tiles) + " tile(s) of " + std::to_string(nx) + "x" +
                                  std::to_string(ny) + " texels exceed the memory cap of " +
                                  std::to_string(kMaxLutTexels) +
                                  " texels (8 bytes each); lower lut.density or lut.size");
    p.lut_nx = static_cast<int>(nx);
    p.lut_ny = static_cast<int>(ny);
    return {};
}

// Which precision each function of a precision "fast" job runs in (report.json notes).
std::string precision_note(const Job& job, const Plan& p)
{
    if (p.use_lut)
        return "precision fast: a LUT bake samples tiles tabulated in exact precision, so it is exact";
    const std::string target = fast_noise_target();
    if (target.rfind("none", 0) == 0)
        return "precision fast: no fast kernel on this machine (" + target + "); the bake is exact";
    std::string s = "precision fast on " + target +
                    " (within 1e-6 x the octave amplitudes of exact; the sparse "
                    "pixels report.json accuracy measures are exact): ";
    for (int m : p.materials_used)
        s += "material " + std::to_string(m) + " (" + to_string(job.materials[m].function.kind) + ") " +
             fast_coverage(job.materials[m].function) + "; ";
    if (p.eval_f2)
        s += "f2 (" + std::string(to_string(job.blend.f2.kind)) + ") " + fast_coverage(job.blend.f2) + "; ";
    if (p.eval_r)
        s += "R (fbm) fast; ";
    s.resize(s.size() - 2);
    return s;
}

}  // namespace

Result<Plan> make_plan(const Job& job, const BakeInputs& in)
{
    if (!in.texture || in.texture->empty() || in.texture->channels != 4)
        return invalid("texture", "texture: an RGBA image is required");
    const Image& tex = *in.texture;
    Plan p;
    p.tex_w = tex.width;
    p.tex_h = tex.height;
    output_size(job, tex.width, tex.height, &p.out_w, &p.out_h);
    p.footprint = std::max(static_cast<double>(tex.width) / p.out_w, static_cast<double>(tex.height) / p.out_h);
    p.interp = job.interpolation.mode;
    p.wrap = job.interpolation.wrap;
    p.selection = selection_of(job);
    p.blend = job.blend.mode;
    p.use_lut = job.lut.has_value();
    p.samples = job.output.samples;
    p.sample_grid = sample_grid_of(p.samples);
    p.samples = p.sample_grid * p.sample_grid;
    p.band_limit = job.output.band_limit;
    if (in.heightfield && p.use_lut)
        return invalid(
            "lut",
            "lut: not possible with heightfield: the heightfield makes the domain 3-D, P = (x, y, height), and "
            "LUT tiles are 2-D; drop lut (direct evaluation) or heightfield");
    if (p.use_lut && job.period.mode == PeriodMode::none)
        return invalid("lut",
                       "lut with period \"none\": a tile tabulates one period of the functions; give a period "
                       "or leave it out (the default)");
    p.dims = in.heightfield ? 3 : 2;
    if (in.heightfield)
        p.notes.push_back("domain: P = (x, y, height·height_scale) on the heightfield (z aperiodic)");
    // A heightfield is per texel like a label map: the same rule for both, the texture's size.
    if (in.heightfield && (in.heightfield->width != tex.width || in.heightfield->height != tex.height))
        return invalid("heightfield", "heightfield: " + std::to_string(in.heightfield->width) + "x" +
                                          std::to_string(in.heightfield->height) + " must match the texture's size " +
                                          std::to_string(tex.width) + "x" + std::to_string(tex.height));
    const size_t n = static_cast<size_t>(tex.width) * tex.height;
    if (Status st = check_finite(in); !st)
        return st.error();
    for (size_t i = 0; i < n; ++i)
        if (tex.pixels[i * 4 + 3] != 1.0f) {
            p.has_alpha = true;
            break;
        }

    if (Status st = select_materials(job, in, tex, p); !st)
        return st.error();
    p.eval_f2 = p.blend == BlendMode::nonuniform && !p.materials_used.empty();
    if (p.blend == BlendMode::nonuniform && !p.eval_f2)
        p.notes.push_back("f2: no material in use; never evaluated");
    p.eval_r = p.interp == InterpMode::fractal && job.interpolation.amplitude > 0 && job.interpolation.r_min < 1;
    if (p.interp == InterpMode::fractal && !p.eval_r)
        p.notes.push_back("R: amplitude 0 or r_min 1 makes fractal weights bilinear; R never evaluated");
    p.eval_height = job.outputs.height || job.outputs.normal;
    if (job.precision == NoisePrecision::fast)
        p.notes.push_back(precision_note(job, p));

    plan_period(job, tex, p);
    if (p.use_lut)
        if (Status st = plan_lut(job, p); !st)
            return st.error();
    p.eval_normal = job.outputs.normal;
    return p;
}

std::string to_string(const Plan& p, const Job& job)
{
    std::string s;
    char buf[256];
    std::snprintf(buf, sizeof buf,
                  "texture      %dx%d → output %dx%d (footprint %.6g texel/pixel, %d sample(s)/pixel)\n", p.tex_w,
                  p.tex_h, p.out_w, p.out_h, p.footprint, p.samples);
    s += buf;
    std::snprintf(buf, sizeof buf, "interpolation %s, wrap %s%s\n", to_string(p.interp), to_string(p.wrap),
                  p.eval_r ? ", fractal weights from R" : "");
    s += buf;
    std::snprintf(buf, sizeof buf, "evaluation   %s, domain %dD, band limit %s\n", p.use_lut ? "LUT tiles" : "direct",
                  p.dims, p.band_limit ? "on" : "off");
    s += buf;
    if (p.period[0] > 0 || p.period[1] > 0)
        std::snprintf(
            buf, sizeof buf,
            "period       %.6g x %.6g texels (%.6g x %.6g output pixels, %.4g x %.4g repeat(s) in the texture)\n",
            p.period[0], p.period[1], p.period_pixels[0], p.period_pixels[1], p.repeats[0], p.repeats[1]);
    else
        std::snprintf(buf, sizeof buf, "period       none (aperiodic)\n");
    s += buf;
    if (p.use_lut) {
        std::snprintf(buf, sizeof buf, "lut          %d tile(s) of %dx%d texels\n", p.lut_tiles, p.lut_nx, p.lut_ny);
        s += buf;
    }
    std::snprintf(buf, sizeof buf, "selection    %s; blend %s%s\n", to_string(p.selection), to_string(p.blend),
                  p.eval_f2 ? " (f2 evaluated)" : "");
    s += buf;
    for (int m : p.materials_used) {
        const MaterialSpec& ms = job.materials[m];
        std::snprintf(buf, sizeof buf, "material %-3d %-20s coef %.6g on %lld texel(s) %s\n", m,
                      to_string(ms.function.kind), ms.coef, static_cast<long long>(p.texels_per_material[m]),
                      to_string(ms.function.params).c_str());
        s += buf;
    }
    for (const auto& n : p.notes)
        s += "note         " + n + "\n";
    return s;
}

}  // namespace procbake
