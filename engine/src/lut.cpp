#include "engine/lut.h"

#include <algorithm>
#include <cmath>

#include "engine/image_io.h"
#include "engine/noise.h"
#include "engine/noise_batch.h"
#include "parallel.h"

namespace procbake {

LutTile bake_lut(const std::string& name, const Pattern& periodic, int nx, int ny, std::array<double, 2> period,
                 int threads)
{
    LutTile t;
    t.name = name;
    t.size_x = std::max(1, nx);
    t.size_y = std::max(1, ny);
    t.period_x = period[0];
    t.period_y = period[1];
    size_t n = static_cast<size_t>(t.size_x) * static_cast<size_t>(t.size_y);
    t.codes.resize(n);
    t.values.resize(n);
    const double step_x = t.period_x / t.size_x, step_y = t.period_y / t.size_y;
    // One row at a time through the batch API (bit-identical to pattern_value), rows
    // split by stride across the threads.
    const int nt = std::max(1, std::min(threads, t.size_y));
    fan_out(nt, [&](int first) {
        std::vector<double> x(static_cast<size_t>(t.size_x)), y(x.size()), v(x.size());
        for (int a = 0; a < t.size_x; ++a)
            x[static_cast<size_t>(a)] = (a + 0.5) * step_x;
        for (int b = first; b < t.size_y; b += nt) {
            std::fill(y.begin(), y.end(), (b + 0.5) * step_y);
            pattern_batch(periodic, x.data(), y.data(), nullptr, x.size(), 2, v.data());
            for (int a = 0; a < t.size_x; ++a) {
                uint16_t code = quantize16(v[static_cast<size_t>(a)]);
                size_t i = static_cast<size_t>(b) * t.size_x + a;
                t.codes[i] = code;
                t.values[i] = code / 65535.0;
            }
        }
    });
    return t;
}

Image lut_image(const LutTile& t)
{
    Image img(t.size_x, t.size_y, 1, ColorSpace::data);
    for (size_t i = 0; i < t.values.size(); ++i)
        img.pixels[i] = static_cast<float>(t.values[i]);
    return img;
}

}  // namespace procbake
