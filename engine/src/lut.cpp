#include "engine/lut.h"

#include <algorithm>
#include <cmath>

#include "engine/image_io.h"
#include "engine/noise.h"
#include "engine/noise_batch.h"

namespace procbake {

LutTile lut_tile_shell(const std::string& name, int nx, int ny, std::array<double, 2> period)
{
    LutTile t;
    t.name = name;
    t.size_x = std::max(1, nx);
    t.size_y = std::max(1, ny);
    t.period_x = period[0];
    t.period_y = period[1];
    const size_t n = static_cast<size_t>(t.size_x) * static_cast<size_t>(t.size_y);
    t.values.resize(n);
    return t;
}

void fill_lut_rows(LutTile& t, const Pattern& periodic, int b0, int b1)
{
    const double step_x = t.period_x / t.size_x, step_y = t.period_y / t.size_y;
    // One row at a time through the batch API (bit-identical to pattern_value).
    const size_t nx = static_cast<size_t>(t.size_x);
    std::vector<double> x(nx), y(nx), v(nx);
    for (size_t a = 0; a < nx; ++a)
        x[a] = (static_cast<double>(a) + 0.5) * step_x;
    for (int b = std::max(0, b0); b < std::min(b1, t.size_y); ++b) {
        std::fill(y.begin(), y.end(), (b + 0.5) * step_y);
        pattern_batch(periodic, x.data(), y.data(), nullptr, nx, 2, v.data());
        const size_t row = static_cast<size_t>(b) * nx;
        for (size_t a = 0; a < nx; ++a)
            t.values[row + a] = quantize16(v[a]) / 65535.0;
    }
}

Image lut_image(const LutTile& t)
{
    Image img(t.size_x, t.size_y, 1, ColorSpace::data);
    for (size_t i = 0; i < t.values.size(); ++i)
        img.pixels[i] = static_cast<float>(t.values[i]);
    return img;
}

}  // namespace procbake
