#include "job/job_rules.h"

#include <algorithm>
#include <cmath>
#include <filesystem>

#include "engine/util.h"

namespace procbake::job_rules {

using nlohmann::json;

const json* member(const json& obj, const char* key)
{
    auto it = obj.find(key);
    return it == obj.end() ? nullptr : &*it;
}

double number_or(const json& obj, const char* key, double fallback)
{
    const json* v = member(obj, key);
    return v ? v->get<double>() : fallback;
}

int64_t integer_of(const json& v)
{
    if (v.is_number_unsigned())
        return static_cast<int64_t>(v.get<uint64_t>());
    if (v.is_number_integer())
        return v.get<int64_t>();
    return static_cast<int64_t>(v.get<double>());
}


namespace {


void check_octaves(const json* obj, const std::string& path, const ParseLimits& limits, RuleErrors& out)
{
    if (!obj)
        return;
    const json* oct = member(*obj, "octaves");
    if (oct && oct->get<double>() > limits.max_octaves)
        out.invalid_value(join_path(path, "octaves"), *oct,
                          "must be in [0, " + format_number(limits.max_octaves) + "] (this service's limit)");
}

void check_paths(const json& doc, RuleErrors& out)
{
    // A control character in a path (NUL above all) would cut or disguise the file name.
    for (const char* key : {"texture", "heightfield", "labels"}) {
        const json* p = member(doc, key);
        if (!p)
            continue;
        const std::string& s = p->get_ref<const std::string&>();
        const bool bad = std::any_of(s.begin(), s.end(), [](char c) {
            const auto u = static_cast<unsigned char>(c);
            return u < 0x20 || u == 0x7F;
        });
        if (bad)
            out.invalid_value(key, *p, "must not contain control characters");
    }
}

void check_output(const json& doc, const ParseLimits& limits, RuleErrors& out)
{
    const json* o = member(doc, "output");
    if (!o)
        return;
    const json* w = member(*o, "width");
    const json* h = member(*o, "height");
    if (member(*o, "scale") && (w || h)) {
        out.invalid_field("output", "give either scale or width and height, not both");
        return;
    }
    if (w && !h)
        out.invalid_field("output.height", "required key is missing (output.width needs it)");
    if (h && !w)
        out.invalid_field("output.width", "required key is missing (output.height needs it)");
    if (w && h) {
        const int64_t pixels = integer_of(*w) * integer_of(*h);
        if (pixels > limits.max_output_pixels)
            out.add(ErrorKind::too_large, "output",
                    "output " + std::to_string(integer_of(*w)) + "x" + std::to_string(integer_of(*h)) + ": " +
                        std::to_string(pixels) + " pixels exceed the limit of " +
                        std::to_string(limits.max_output_pixels));
    }
}

void check_materials(const json& doc, const ParseLimits& limits, RuleErrors& out)
{
    const json* mats = member(doc, "materials");
    const bool has_labels_file = member(doc, "labels") != nullptr;
    if (!mats || mats->empty()) {
        if (has_labels_file)
            out.invalid_field("labels", "given, but no material selects by \"label\"");
        return;
    }
    if (static_cast<int64_t>(mats->size()) > limits.max_materials)
        out.add(ErrorKind::too_large, "materials",
                "materials: " + std::to_string(mats->size()) + " materials exceed this service's limit of " +
                    std::to_string(limits.max_materials));

    // The selection is decided by the first material that selects at all (SPEC §4:
    // one material, a colour table or a label map, never a mixture).
    std::ptrdiff_t first = -1;
    bool by_match = false;
    for (std::size_t i = 0; i < mats->size(); ++i) {
        const json& m = (*mats)[i];
        const bool hm = m.contains("match"), hl = m.contains("label");
        if (hm && hl) {
            out.invalid_field(index_path("materials", i), "give \"match\" or \"label\", not both");
            return;
        }
        if ((hm || hl) && first < 0) {
            first = static_cast<std::ptrdiff_t>(i);
            by_match = hm;
        }
    }
    if (first < 0 && mats->size() > 1)
        out.invalid_field("materials[1]",
                          "a second material needs \"match\" or \"label\"; without them one material covers the "
                          "whole texture");
    const std::string first_path = first >= 0 ? index_path("materials", static_cast<std::size_t>(first)) : "";
    const char* want = by_match ? "match" : "label";
    std::map<std::string, std::size_t> colours;
    std::map<int64_t, std::size_t> labels;
    for (std::size_t i = 0; i < mats->size(); ++i) {
        const json& m = (*mats)[i];
        const std::string p = index_path("materials", i);
        if (first >= 0 && !m.contains(want))
            out.invalid_field(p, std::string("needs \"") + want + "\" like " + first_path +
                                     " (all materials must select the same way: " +
                                     (by_match ? "by colour table" : "by label map") + ")");
        if (const json* c = member(m, "match")) {
            auto [it, fresh] = colours.emplace(ascii_lower(c->get<std::string>()), i);
            if (!fresh)
                out.invalid_value(p + ".match", *c, "same colour as " + index_path("materials", it->second));
        }
        if (const json* l = member(m, "label")) {
            auto [it, fresh] = labels.emplace(integer_of(*l), i);
            if (!fresh)
                out.invalid_value(p + ".label", *l, "same label as " + index_path("materials", it->second));
        }
        check_octaves(&m, p, limits, out);
        if (const json* r = member(m, "ramp"))
            if (r->contains("colors") && (r->contains("lo") || r->contains("hi")))
                out.invalid_field(p + ".ramp", "give lo/hi (tinted ramp) or colors (explicit ramp), not both");
    }
    const bool by_label = first >= 0 && !by_match;
    if (by_label && !has_labels_file)
        out.invalid_field("labels", "required key is missing (materials select by label, from " + first_path + ")");
    if (!by_label && has_labels_file)
        out.invalid_field("labels", "given, but no material selects by \"label\"");
}

void check_lut_and_outputs(const json& doc, const ParseLimits& limits, RuleErrors& out)
{
    const json* lut = member(doc, "lut");
    const json* period = member(doc, "period");
    if (period && period->is_string() && lut)
        out.invalid_value("lut", *lut,
                          "needs a period: with \"period\": \"none\" the functions are aperiodic and no tile can "
                          "hold them; drop lut or give a period");
    if (lut && member(doc, "heightfield"))
        out.invalid_field("lut",
                          "not possible with heightfield: the heightfield makes the domain 3-D, P = (x, y, height), "
                          "and LUT tiles are 2-D; drop lut (direct evaluation) or heightfield");
    if (lut) {
        if (const json* old = member(*lut, "period"))
            out.invalid_value("lut.period", *old,
                              "removed: the period belongs to the functions now (SPEC §5); give the top-level "
                              "\"period\" ([Px, Py] in domain units, one number, or \"none\"), or leave it out for "
                              "the default (the texture's size with wrap repeat, else max(W, 64) x max(H, 64))");
        if (const json* size = member(*lut, "size")) {
            for (std::size_t i = 0; i < (size->is_array() ? size->size() : 1); ++i) {
                const int64_t n = integer_of(size->is_array() ? (*size)[i] : *size);
                if (n > limits.max_lut_size)
                    out.add(ErrorKind::too_large, "lut.size",
                            "lut.size " + std::to_string(n) + ": exceeds this service's limit of " +
                                std::to_string(limits.max_lut_size) + " texels per axis");
            }
        }
    }
    if (const json* outs = member(doc, "outputs")) {
        for (std::size_t i = 0; i < outs->size(); ++i)
            if ((*outs)[i] == "luts" && !lut && !member(doc, "quality"))
                out.invalid_value(index_path("outputs", i), (*outs)[i],
                                  "needs the \"lut\" key (LUT tiles exist only for a job evaluated through LUTs)");
    }
}

// quality.max_rmse chooses lut.size (issue 5); giving both would leave one unused.
void check_quality(const json& doc, RuleErrors& out)
{
    const json* q = member(doc, "quality");
    const json* lut = member(doc, "lut");
    if (!q || !lut)
        return;
    for (const char* k : {"size", "density"})
        if (const json* v = member(*lut, k))
            out.invalid_value(std::string("lut.") + k, *v,
                              "chosen by quality.max_rmse; give \"lut\": {} only, or drop quality");
}

}  // namespace

void check_rules(const json& doc, const ParseLimits& limits, RuleErrors& out)
{
    check_quality(doc, out);
    check_paths(doc, out);
    check_output(doc, limits, out);
    check_octaves(member(doc, "interpolation"), "interpolation", limits, out);
    check_materials(doc, limits, out);
    if (const json* blend = member(doc, "blend"))
        check_octaves(member(*blend, "f2"), "blend.f2", limits, out);
    check_lut_and_outputs(doc, limits, out);
}

}  // namespace procbake::job_rules
