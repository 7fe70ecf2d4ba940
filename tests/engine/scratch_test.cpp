// What a bake leaves behind on fan_out's pooled threads (engine/src/parallel.h), which
// live as long as the process: per-thread scratch grown for wide rows (the row buffers,
// pattern_batch's second fBm, the Worley points) is freed when their stage ends.
#include <catch2/catch.hpp>

#include <malloc.h>

#include <cstdio>

#include "../../engine/src/parallel.h"
#include "engine/noise_batch.h"
#include "engine/refine.h"

using namespace procbake;

namespace {

// Bytes malloc has handed out and not had back, every arena and mapping included.
size_t malloc_in_use()
{
    const struct mallinfo2 m = mallinfo2();
    return m.uordblks + m.hblkhd;
}

Image two_colours(int w, int h)
{
    Image img(w, h, 4, ColorSpace::linear);
    for (int y = 0; y < h; ++y)
        for (int x = 0; x < w; ++x) {
            float* p = img.at(x, y);
            const bool a = (x + y) % 2 == 0;
            p[0] = a ? 0.2f : 0.5f;
            p[1] = a ? 0.2f : 0.4f;
            p[2] = a ? 0.25f : 0.16f;
            p[3] = 1.0f;
        }
    return img;
}

// Sand (pattern_batch's second fBm) and Worley F1 (the Worley batch's scratch), 16
// samples a pixel.
Job wide_job(int width)
{
    Job j;
    j.output.width = width;
    j.output.height = 4;
    j.output.stretch = true;
    j.output.samples = 16;
    j.interpolation.mode = InterpMode::bilinear;
    MaterialSpec cells;
    cells.function = {FunctionKind::worley_f1, default_params(FunctionKind::worley_f1)};
    cells.coef = 0.5;
    cells.match = Rgb{0.2, 0.2, 0.25};
    MaterialSpec sand;
    sand.function = {FunctionKind::sand, default_params(FunctionKind::sand)};
    sand.coef = 0.5;
    sand.match = Rgb{0.5, 0.4, 0.16};
    j.materials = {cells, sand};
    j.seed = 11;
    return j;
}

// A bake of `job` on 2 threads, called from a pooled thread (so both of its threads are
// pooled ones); its result is dropped there.
void bake_on_pool(const Job& job, const Image& tex)
{
    bool ok = false;
    fan_out(2, [&](int id) {
        if (id != 1)
            return;
        BakeInputs in{&tex, nullptr, nullptr};
        BakeOptions o;
        o.threads = 2;
        ok = bake(job, in, o).ok();
    });
    REQUIRE(ok);
}

}  // namespace

TEST_CASE("a bake of wide rows keeps no row scratch on the pooled threads", "[refine][parallel]")
{
    // Without SIMD the Worley kinds take the scalar path, which keeps no scratch.
    REQUIRE(simd_target() != "off");
    const Image tex = two_colours(16, 12);
    // The same job on narrow rows first: pooled threads, noise tables, arenas exist.
    bake_on_pool(wide_job(64), tex);
    bake_on_pool(wide_job(64), tex);
    const size_t before = malloc_in_use();
    // 16384 pixels × 16 samples a row: 262144 points, 2 MiB per double vector. Kept, the
    // row buffers, sand's second fBm and the Worley points would hold >20 MiB per thread.
    bake_on_pool(wide_job(16384), tex);
    const size_t after = malloc_in_use();
    const double grown_mib = (static_cast<double>(after) - static_cast<double>(before)) / (1 << 20);
    std::printf("malloc in use after a 16384-pixel-row bake on pooled threads: %+.2f MiB\n", grown_mib);
    // Glibc's per-thread caches may hold a little; a kept scratch is > 10 MiB.
    CHECK(grown_mib < 4.0);
}
