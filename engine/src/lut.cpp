#include "engine/lut.h"

#include <algorithm>
#include <cmath>

#include "engine/image_io.h"
#include "engine/noise.h"
#include "engine/noise_batch.h"
#include "parallel.h"

namespace procbake {

LutTile bake_lut(const std::string& name, const Pattern& periodic, int size, double period, int threads)
{
    LutTile t;
    t.name = name;
    t.size = size;
    t.period = period;
    size_t n = static_cast<size_t>(size) * static_cast<size_t>(size);
    t.codes.resize(n);
    t.values.resize(n);
    double step = period / size;
    // One row at a time through the batch API (bit-identical to pattern_value), rows
    // split by stride across the threads.
    const int nt = std::max(1, std::min(threads, size));
    fan_out(nt, [&](int first) {
        std::vector<double> x(static_cast<size_t>(size)), y(x.size()), v(x.size());
        for (int a = 0; a < size; ++a)
            x[static_cast<size_t>(a)] = (a + 0.5) * step;
        for (int b = first; b < size; b += nt) {
            std::fill(y.begin(), y.end(), (b + 0.5) * step);
            pattern_batch(periodic, x.data(), y.data(), nullptr, x.size(), 2, v.data());
            for (int a = 0; a < size; ++a) {
                uint16_t code = quantize16(v[static_cast<size_t>(a)]);
                size_t i = static_cast<size_t>(b) * size + a;
                t.codes[i] = code;
                t.values[i] = code / 65535.0;
            }
        }
    });
    return t;
}

Image lut_image(const LutTile& t)
{
    Image img(t.size, t.size, 1, ColorSpace::data);
    for (size_t i = 0; i < t.values.size(); ++i)
        img.pixels[i] = static_cast<float>(t.values[i]);
    return img;
}

}  // namespace procbake
