// Generates the bundled sample: a 64×64 terrain colour map (water, sand, grass,
// rock), its heightfield and label map, from an fBm height with a fixed seed.
//   procbake_make_sample OUT_DIR
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <string>

#include "engine/fractal.h"
#include "engine/image_io.h"

using namespace procbake;

int main(int argc, char** argv)
{
    if (argc != 2) {
        std::fprintf(stderr, "usage: procbake_make_sample OUT_DIR\n");
        return 2;
    }
    const std::string out = argv[1];
    const int n = 64;
    FractalParams p{5, 0.9, 2.0, 1.0, 2.0, 1.0 / 24.0, Basis::perlin};
    Octaves t = make_octaves(p, 11, 0, 0.0, 0.0);
    // sRGB colours of the four classes (the sample job's colour table).
    const int colors[4][3] = {{0x30, 0x50, 0xa0}, {0xc0, 0xa8, 0x70}, {0x4a, 0x7a, 0x30}, {0x7a, 0x70, 0x68}};
    Image tex(n, n, 3, ColorSpace::linear), height(n, n, 1, ColorSpace::data), labels(n, n, 1, ColorSpace::data);
    for (int y = 0; y < n; ++y)
        for (int x = 0; x < n; ++x) {
            double h = 0.5 + 0.5 * fbm(t, x + 0.5, y + 0.5, 0.0, 2);
            // An island: lower towards the border.
            double dx = (x + 0.5) / n - 0.5, dy = (y + 0.5) / n - 0.5;
            h = std::clamp(h + 0.35 - 1.6 * (dx * dx + dy * dy), 0.0, 1.0);
            int cls = h < 0.42 ? 0 : h < 0.47 ? 1 : h < 0.68 ? 2 : 3;
            height.at(x, y)[0] = static_cast<float>(h);
            labels.at(x, y)[0] = static_cast<float>(cls / 255.0);
            for (int c = 0; c < 3; ++c)
                tex.at(x, y)[c] = static_cast<float>(colors[cls][c] / 255.0);
        }
    // Colours are written as given (already sRGB codes): write them as data so that
    // the 8-bit codes are exactly the table's.
    bool ok = write_image(out + "/texture.png", tex, FileFormat::png8, ColorSpace::data).ok() &&
              write_image(out + "/height.png", height, FileFormat::png16, ColorSpace::data).ok() &&
              write_image(out + "/labels.png", labels, FileFormat::png8, ColorSpace::data).ok();
    if (!ok) {
        std::fprintf(stderr, "make_sample: cannot write into %s\n", out.c_str());
        return 1;
    }
    std::printf("wrote %s/texture.png, height.png, labels.png\n", out.c_str());
    return 0;
}
