#pragma once
/// Image comparison in 16-bit steps (SPEC §8): each value is quantised with
/// quantize16 (floor(clamp(v)·65535 + 0.5)) and differences are counted in LSB16.
#include <cstdint>
#include <string>

#include "engine/image.h"
#include "engine/status.h"

namespace procbake {

struct ImageDiff {
    int64_t values = 0;  ///< compared channel values
    int64_t max_lsb = 0;  ///< largest |a − b| in LSB16
    double rmse_lsb = 0;  ///< root mean square difference in LSB16
    double psnr_db = 0;  ///< 20·log10(65535 / RMSE); +inf when identical
    int64_t over = 0;  ///< values whose difference exceeds `tolerance_lsb`
    int max_x = 0, max_y = 0;  ///< where max_lsb was first seen
};

/// Compares the first `channels` channels (0: the smaller of the two counts) of two
/// images of the same size. Errors name the mismatch (size, channels).
Result<ImageDiff> compare_images(const Image& a, const Image& b, int64_t tolerance_lsb, int channels = 0);

std::string to_string(const ImageDiff& d);

}  // namespace procbake
