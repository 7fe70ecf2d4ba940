#pragma once
/// POV-Ray scenes that reproduce a bake (SPEC §8): templates with numeric slots, the
/// emitter of a job's pov/ folder, the exact render command, and the 16-bit comparison.
///
/// Rules shared by every function below:
/// - No text from a job ever reaches a scene, an INI file or a command line. A template
///   slot can only hold a finite number (printed with 17 significant digits, locale
///   independent), an integer, or a keyword from PovKeyword's fixed list; file names are
///   fixed and relative, written in the templates themselves.
/// - Templates are pov_templates/*.in, embedded in the binary at build time.
/// - Everything is deterministic and thread-safe; nothing throws.
#include <cstdint>
#include <map>
#include <string>
#include <string_view>
#include <vector>

#include "engine/compare.h"
#include "engine/image.h"
#include "engine/job.h"
#include "engine/refine.h"
#include "engine/status.h"

namespace procbake {

/// The only words a slot may hold besides numbers.
enum class PovKeyword { red, green, blue, repeat, clamp, mirror };
const char* to_string(PovKeyword k);

/// A template slot value: a number, an integer or a keyword. There is no way to build
/// one from a string.
class PovValue {
public:
    static PovValue number(double v);
    static PovValue integer(int64_t v);
    static PovValue keyword(PovKeyword k);
    /// The SDL text: %.17g of a finite number in the C locale, the integer, or the
    /// keyword. Fails for NaN and infinities.
    Result<std::string> text() const;

private:
    enum class Kind { number, integer, keyword } m_kind = Kind::number;
    double m_number = 0;
    int64_t m_integer = 0;
    PovKeyword m_keyword = PovKeyword::red;
};

/// Values of one template scope. `{{name}}` prints a slot; `{{#name}}…{{/name}}` keeps
/// its body when flag `name` is true, or repeats it once per item of list `name` (each
/// item a nested scope); `{{^name}}…{{/name}}` keeps it when the flag is false or the
/// list empty. Names are looked up in the innermost scope first, then outwards.
struct PovScope {
    std::map<std::string, PovValue> slots;
    std::map<std::string, bool> flags;
    std::map<std::string, std::vector<PovScope>> lists;
};

/// Fills a template. Errors (internal): unknown name, unbalanced section, bad number.
Result<std::string> render_pov_template(std::string_view source, const PovScope& root);

/// The embedded text of pov_templates/NAME ("verify.pov.in", …); empty when unknown.
std::string_view pov_template_source(std::string_view name);

/// One file of a job's pov/ folder, relative to it.
struct PovFile {
    std::string name;       ///< fixed: "verify.pov", "texture.png", "lut_f_0.png", …
    std::string text;       ///< scene or INI text (when !is_image)
    Image image;            ///< 16-bit PNG content (when is_image)
    ColorSpace colorspace = ColorSpace::data;
    bool is_image = false;
};

/// What a verification scene is built from.
struct PovInputs {
    const Job* job = nullptr;            ///< the job as baked (evaluation may be direct)
    const BakeResult* rebuild = nullptr; ///< the LUT bake the scene rebuilds: the bake itself for a
                                         ///< LUT job, a bake of the same job with LUTs otherwise
    const Image* texture = nullptr;      ///< the working texture, linear RGBA, values k/65535
    const Image* reference = nullptr;    ///< the bake to compare with (refined, linear)
    const Image* heightfield = nullptr;  ///< optional, for the showcase terrain
};

/// Every file of pov/: verify.pov, verify.ini, verify_srgb.ini (the same render written
/// sRGB-encoded, to compare with refined.png), showcase.pov, showcase.ini, reference.png
/// (the bake, floor(clamp(v)·65535 + 0.5), linear RGB), texture.png, materials.png,
/// offsets.png, lut_*.png and height.png as the scene needs them. Only the effects the
/// plan uses appear in the scene. Errors: inputs the scene cannot express (named).
Result<std::vector<PovFile>> emit_pov(const PovInputs& in);

/// The render command, run inside pov/ under LC_ALL=C (SPEC §8):
/// povray -D -V +WT2 -A +FN16 File_Gamma=1.0 +Iverify.pov +Overify.png +W… +H…
std::vector<std::string> povray_verify_args(int width, int height);
/// The same as one shell line, "LC_ALL=C povray …", for report.json.
std::string povray_verify_command(int width, int height);

/// Reads two 16-bit PNGs as data and diffs their RGB (the verify render and reference.png)
/// with engine/compare.h (values over 1 LSB16 counted in ImageDiff::over).
Result<ImageDiff> compare_png16(const std::string& render_path, const std::string& reference_path);

/// A working texture quantised to the 16-bit codes the scene's texture.png holds
/// (k/65535 per channel, alpha included), so bake and render read the same numbers.
/// `exact` is false when some value lies outside [0, 1] (it is clamped in the file).
Image quantize_texture16(const Image& texture, bool* exact);

}  // namespace procbake
