#include "engine/compare.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>

#include "engine/image_io.h"

namespace procbake {

Result<ImageDiff> compare_images(const Image& a, const Image& b, int64_t tolerance_lsb, int channels)
{
    if (a.width != b.width || a.height != b.height)
        return invalid("image", "images differ in size: " + std::to_string(a.width) + "x" + std::to_string(a.height) +
                                    " and " + std::to_string(b.width) + "x" + std::to_string(b.height));
    int nc = channels > 0 ? channels : std::min(a.channels, b.channels);
    if (nc > a.channels || nc > b.channels)
        return invalid("channels", "channels " + std::to_string(nc) + ": both images have only " +
                                       std::to_string(std::min(a.channels, b.channels)));
    ImageDiff d;
    double sum2 = 0;
    for (int y = 0; y < a.height; ++y)
        for (int x = 0; x < a.width; ++x)
            for (int c = 0; c < nc; ++c) {
                int64_t diff = std::llabs(static_cast<int64_t>(quantize16(a.at(x, y)[c])) -
                                          static_cast<int64_t>(quantize16(b.at(x, y)[c])));
                if (diff > d.max_lsb) {
                    d.max_lsb = diff;
                    d.max_x = x;
                    d.max_y = y;
                }
                d.over += diff > tolerance_lsb;
                sum2 += static_cast<double>(diff) * static_cast<double>(diff);
                ++d.values;
            }
    d.rmse_lsb = d.values > 0 ? std::sqrt(sum2 / d.values) : 0.0;
    d.psnr_db = d.rmse_lsb > 0 ? 20.0 * std::log10(65535.0 / d.rmse_lsb) : std::numeric_limits<double>::infinity();
    return d;
}

std::string to_string(const ImageDiff& d)
{
    char buf[256];
    std::snprintf(buf, sizeof buf,
                  "max %lld LSB16 at (%d, %d), RMSE %.4g LSB16, PSNR %.2f dB, %lld of %lld values over tolerance",
                  static_cast<long long>(d.max_lsb), d.max_x, d.max_y, d.rmse_lsb, d.psnr_db,
                  static_cast<long long>(d.over), static_cast<long long>(d.values));
    return buf;
}

}  // namespace procbake
