#pragma once
/// Colour conversions. Domain: any finite float; sRGB curves are applied to the
/// magnitude and keep the sign (so HDR and negative values survive a round trip).
#include <array>

namespace procbake {

using Rgb = std::array<double, 3>;
using Lab = std::array<double, 3>;

/// IEC 61966-2-1 sRGB transfer function, encoded [0,1] → linear [0,1]. Monotonic, continuous.
double srgb_to_linear(double v);
/// Inverse of srgb_to_linear.
double linear_to_srgb(double v);

/// Linear Rec.709/sRGB primaries, D65 white → CIE 1976 L*a*b* (L in [0,100] for inputs in [0,1]).
Lab linear_rgb_to_lab(const Rgb& rgb);

/// Squared Euclidean distance in CIELAB (ΔE76²).
double lab_distance2(const Lab& a, const Lab& b);

}  // namespace procbake
