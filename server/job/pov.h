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

/// Verification tolerance: a render passes when no channel value differs from the bake
/// by more than this many 16-bit steps. A constant, never derived from the images
/// compared. Why 1: the scene computes every value in POV's double-precision function
/// VM in the engine's operation order, but each channel leaves through a colour map and
/// an `average` pigment in single precision before POV writes floor(v·65535 + 0.5): a
/// value within float rounding of a rounding tie (k + ½)/65535 may land one step away.
/// Everything else (a wrong octave, weight, offset, hash or blend) moves values by far
/// more than 1 LSB16 somewhere in a window.
inline constexpr int64_t kVerifyToleranceLsb16 = 1;

/// The only words a slot may hold besides numbers.
enum class PovKeyword {
    red,
    green,
    blue,
    repeat,
    clamp,
    mirror
};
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
    enum class Kind {
        number,
        integer,
        keyword
    } m_kind = Kind::number;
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
    std::string name;  ///< fixed: "verify.pov", "texture.png", "lut_f_0.png", …
    std::string text;  ///< scene or INI text (when !is_image)
    Image image;  ///< 16-bit PNG content (when is_image)
    ColorSpace colorspace = ColorSpace::data;
    bool is_image = false;
};

/// A rectangle of output pixels [x0, x1) × [y0, y1) that verification renders with
/// POV-Ray's partial-render options (+SC +EC +SR +ER, 1-based inclusive), and why.
struct PovWindow {
    int x0 = 0, y0 = 0, x1 = 0, y1 = 0;
    std::string role;  ///< "corner", "seam", "random", "full" (fixed words, never job text)
};

/// What a verification scene is built from.
struct PovInputs {
    const Job* job = nullptr;  ///< the job as baked
    const BakeResult* bake = nullptr;  ///< its bake: a LUT bake's scene reads its tiles, a direct
        ///< bake's scene recomputes its functions (`functions`)
    const PlanFunctions* functions = nullptr;  ///< direct bakes: plan_functions(job, plan)
    const Image* texture = nullptr;  ///< the working texture, linear RGBA, values k/65535
    const Image* reference = nullptr;  ///< the bake to compare with (refined, linear)
    const Image* heightfield = nullptr;  ///< optional: the showcase terrain, and the 3-D domain
    /// The windows verification renders (verify_windows); Worley feature points are written
    /// for the cells these reach (null: the whole output).
    const std::vector<PovWindow>* windows = nullptr;
};

/// Verification's time budget (issue 14: verify costs at most about the bake's own time),
/// as a deterministic rule on the output size: the default four windows hold together
/// about out_w·out_h / kVerifyPixelRatio pixels, i.e. side = floor(sqrt(out_w·out_h /
/// (4·kVerifyPixelRatio))) clamped to [kVerifyMinSide, kVerifyMaxSide]. The ratio is the
/// measured cost of one pixel in POV-Ray's function VM over the bake's own cost per output
/// pixel (read, refine, write), docs/pov.md; the floor keeps every window a few texels wide
/// at magnifications up to 4 (a corner, a seam with both sides, random spots).
inline constexpr double kVerifyPixelRatio = 1000;
inline constexpr int kVerifyMinSide = 8;
inline constexpr int kVerifyMaxSide = 32;
/// The window side for an out_w × out_h bake (the rule above), at most the output's size.
int verify_window_side(int out_w, int out_h);

/// The windows of a verification: `count` windows of verify_window_side² pixels in this
/// order — the top-left corner, a seam between texels of different materials (or of most
/// different colour when the job has no materials), then spots hashed from the job seed;
/// `count` ≤ 0 or full = true: the whole output as one window. Deterministic; windows
/// never overlap the output's edge.
std::vector<PovWindow> verify_windows(const Job& job, const Plan& plan, const Image& texture, int count, bool full);

/// All windows in one image (verify_windows.pov, one POV-Ray run): block k holds window k,
/// side by side from the left, columns [x0[k], x0[k] + its width), rows from the top.
struct PovMosaic {
    int width = 0, height = 0;
    std::vector<int> x0;
};
PovMosaic pov_mosaic(const std::vector<PovWindow>& windows);

/// Every file of pov/: verify.pov, verify.ini, verify_windows.pov and .ini (the windows of
/// PovInputs::windows as one mosaic), verify_srgb.ini (the same render written
/// sRGB-encoded, to compare with refined.png), showcase.pov, showcase.ini, reference.png
/// (the bake, floor(clamp(v)·65535 + 0.5), linear RGB), texture.png, materials.png,
/// offsets.png, lut_*.png (LUT bakes), perm.png and functions.inc (direct bakes: the
/// permutation and every function in SDL), height.png as the scene needs them. Only the
/// effects the plan uses appear in the scene. Errors: inputs the scene cannot express;
/// `unsupported` (when not null) instead receives the name of a function the SDL library
/// does not implement (the scene is then still written, without it being exact).
Result<std::vector<PovFile>> emit_pov(const PovInputs& in, std::string* unsupported = nullptr);

/// The render command, run inside pov/ under LC_ALL=C (SPEC §8):
/// povray -D -V +WT2 -A +FN16 File_Gamma=1.0 +Iverify.pov +Overify.png +W… +H…, and for a
/// window +SC… +EC… +SR… +ER… (1-based, inclusive) with its own output file.
std::vector<std::string> povray_verify_args(int width, int height);
std::vector<std::string> povray_verify_args(int width, int height, const PovWindow& w, const std::string& output);
/// The mosaic's render: … +Iverify_windows.pov +Overify_windows.png +W… +H… (verify_windows.ini).
std::vector<std::string> povray_windows_args(const PovMosaic& m);
/// The same as one shell line, "LC_ALL=C povray …", for report.json.
std::string povray_windows_command(const PovMosaic& m);
std::string povray_verify_command(int width, int height);
std::string povray_verify_command(int width, int height, const PovWindow& w, const std::string& output);

/// Reads two 16-bit PNGs as data and diffs their RGB (the verify render and reference.png)
/// with engine/compare.h (values over kVerifyToleranceLsb16 counted in ImageDiff::over);
/// with a window, only its pixels.
Result<ImageDiff> compare_png16(const std::string& render_path, const std::string& reference_path);
Result<ImageDiff> compare_png16(const std::string& render_path, const std::string& reference_path, const PovWindow& w);

/// The mosaic render against the reference: one diff per window (max_x/max_y in output
/// pixels). Errors: unreadable files, sizes that do not fit the mosaic or the windows.
Result<std::vector<ImageDiff>> compare_mosaic_png16(const std::string& render_path, const std::string& reference_path,
                                                    const std::vector<PovWindow>& windows, const PovMosaic& m);

/// A working texture quantised to the 16-bit codes the scene's texture.png holds
/// (k/65535 per channel, alpha included), so bake and render read the same numbers.
/// `exact` is false when some value lies outside [0, 1] (it is clamped in the file).
Image quantize_texture16(const Image& texture, bool* exact);

}  // namespace procbake
