/// Colour conversions: the sRGB transfer curve and CIELAB.
///
/// Sources (formulas reimplemented from the published standards):
///  - IEC 61966-2-1:1999, "Default RGB colour space - sRGB": transfer function with
///    thresholds 0.04045 (encoded) and 0.0031308 (linear), slope 12.92, exponent 2.4,
///    offset 0.055; primaries of ITU-R BT.709 (R 0.64,0.33  G 0.30,0.60  B 0.15,0.06).
///  - CIE 15:2004, "Colorimetry": CIE 1976 L*a*b* with δ = 6/29, and the D65 white
///    point tristimulus values X = 95.047, Y = 100, Z = 108.883 (normalised to Y = 1).
///  - SMPTE RP 177-1993: derivation of the RGB → XYZ matrix from the primaries'
///    chromaticities and the white point.
#include "engine/color.h"

#include <cmath>

namespace procbake {

namespace {

using Matrix3 = std::array<std::array<double, 3>, 3>;

/// D65 white as tabulated by CIE 15:2004, Y normalised to 1.
constexpr Rgb kD65White = {0.95047, 1.0, 1.08883};

double det3(const Matrix3& m)
{
    return m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1]) - m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0]) +
           m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0]);
}

/// SMPTE RP 177: columns are the primaries' XYZ (Y = 1) scaled so that RGB (1,1,1)
/// lands exactly on the white point. Deriving it here (rather than pasting the rounded
/// 4-digit IEC matrix) makes white map to a* = b* = 0 to rounding error, and gives the
/// commonly published Lab values of the sRGB primaries.
Matrix3 derive_rgb_to_xyz()
{
    const double xy[3][2] = {{0.64, 0.33}, {0.30, 0.60}, {0.15, 0.06}};
    Matrix3 p{};
    for (int j = 0; j < 3; ++j) {
        const double x = xy[j][0];
        const double y = xy[j][1];
        p[0][j] = x / y;
        p[1][j] = 1.0;
        p[2][j] = (1.0 - x - y) / y;
    }
    // Solve p · s = white by Cramer's rule (3×3, well conditioned).
    const double d = det3(p);
    Rgb s{};
    for (int k = 0; k < 3; ++k) {
        Matrix3 m = p;
        for (int i = 0; i < 3; ++i)
            m[i][k] = kD65White[static_cast<size_t>(i)];
        s[static_cast<size_t>(k)] = det3(m) / d;
    }
    Matrix3 out{};
    for (int i = 0; i < 3; ++i)
        for (int j = 0; j < 3; ++j)
            out[i][j] = p[i][j] * s[static_cast<size_t>(j)];
    return out;
}

struct LabSetup {
    Matrix3 m_to_xyz;
    /// The matrix's own image of RGB (1,1,1): kD65White up to rounding. Dividing by it
    /// (not by kD65White) makes RGB white exactly neutral.
    Rgb m_white;
};

const LabSetup& lab_setup()
{
    // Thread-safe one-time init (C++11 function-local statics).
    static const LabSetup setup = [] {
        LabSetup s{derive_rgb_to_xyz(), {}};
        for (size_t i = 0; i < 3; ++i)
            s.m_white[i] = s.m_to_xyz[i][0] + s.m_to_xyz[i][1] + s.m_to_xyz[i][2];
        return s;
    }();
    return setup;
}

/// CIE 1976 companding function f(t): cube root above δ³, linear below (δ = 6/29).
double lab_f(double t)
{
    constexpr double delta = 6.0 / 29.0;
    constexpr double delta3 = delta * delta * delta;
    if (t > delta3)
        return std::cbrt(t);
    return t / (3.0 * delta * delta) + 4.0 / 29.0;
}

}  // namespace

double srgb_to_linear(double v)
{
    // Applied to the magnitude so negative and HDR values survive a round trip.
    const double a = std::fabs(v);
    const double r = a <= 0.04045 ? a / 12.92 : std::pow((a + 0.055) / 1.055, 2.4);
    return std::copysign(r, v);
}

double linear_to_srgb(double v)
{
    const double a = std::fabs(v);
    const double r = a <= 0.0031308 ? a * 12.92 : 1.055 * std::pow(a, 1.0 / 2.4) - 0.055;
    return std::copysign(r, v);
}

Lab linear_rgb_to_lab(const Rgb& rgb)
{
    const LabSetup& setup = lab_setup();
    const Matrix3& m = setup.m_to_xyz;
    const Rgb& white = setup.m_white;
    Rgb xyz{};
    for (size_t i = 0; i < 3; ++i)
        xyz[i] = m[i][0] * rgb[0] + m[i][1] * rgb[1] + m[i][2] * rgb[2];
    const double fx = lab_f(xyz[0] / white[0]);
    const double fy = lab_f(xyz[1] / white[1]);
    const double fz = lab_f(xyz[2] / white[2]);
    return Lab{116.0 * fy - 16.0, 500.0 * (fx - fy), 200.0 * (fy - fz)};
}

double lab_distance2(const Lab& a, const Lab& b)
{
    const double dl = a[0] - b[0];
    const double da = a[1] - b[1];
    const double db = a[2] - b[2];
    return dl * dl + da * da + db * db;
}

}  // namespace procbake
