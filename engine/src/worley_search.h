#pragma once
// The Worley search (S. Worley, "A Cellular Texture Basis Function", SIGGRAPH 96), shared
// by noise.cpp (the scalar reference: worley2, worley3, worley*_f1) and worley_batch.cpp
// (the batch functions, which reuse the feature points of cells a row has already met).
// Internal: noise.h states the contract. Both go through worley_search below with a
// different source of feature points; the points are the same bits either way, so are
// the results.
#include <cmath>
#include <array>
#include <cstdint>
#include <limits>
#include <vector>

#include "engine/noise.h"
#include "noise_impl.h"

namespace procbake::worley {

using detail::positive_mod;

// hash64(seed ^ salt): the first step of every cell's hash, the same for all cells.
inline uint64_t seed_hash(uint64_t seed)
{
    return hash64(seed ^ 0x5bd1e9955bd1e995ull);
}

inline uint64_t cell_hash(uint64_t seed_h, int64_t cx, int64_t cy, int64_t cz)
{
    uint64_t h = hash_combine(seed_h, static_cast<uint64_t>(cx));
    h = hash_combine(h, static_cast<uint64_t>(cy));
    return hash_combine(h, static_cast<uint64_t>(cz));
}

// The feature point of a cell reached from the search's base cell, before wrapping:
// u[k] = hash_to_unit of the cell's k-th hash, so the point is cell + u. Computed on the
// spot (the reference).
template <int D>
struct DirectCells {
    uint64_t seed_h;
    int64_t px, py, pz;

    DirectCells(uint64_t seed, int64_t px_, int64_t py_, int64_t pz_)
        : seed_h(seed_hash(seed)), px(px_), py(py_), pz(pz_)
    {
    }

    void compute(int64_t hx, int64_t hy, int64_t hz, double* u) const
    {
        if (px > 0)
            hx = positive_mod(hx, px);
        if (py > 0)
            hy = positive_mod(hy, py);
        if (D == 3 && pz > 0)
            hz = positive_mod(hz, pz);
        uint64_t h = cell_hash(seed_h, hx, hy, D == 3 ? hz : 0);
        uint64_t h2 = hash64(h);
        u[0] = hash_to_unit(h);
        u[1] = hash_to_unit(h2);
        if (D == 3)
            u[2] = hash_to_unit(hash64(h2));
    }

    const double* units(int64_t hx, int64_t hy, int64_t hz)
    {
        compute(hx, hy, hz, m_u);
        return m_u;
    }

private:
    double m_u[3] = {0, 0, 0};
};

// DirectCells behind a direct-mapped cache keyed by the whole unwrapped cell (hx, hy, hz):
// neighbouring points of a row share most of their 5×5(×5) neighbourhood, so most look-ups
// hit. 8 slots per axis: a search spans 5 consecutive cells per axis, so the cells of one
// neighbourhood never evict each other. One cache serves one (seed, periods).
template <int D>
struct CachedCells {
    static constexpr int kSlots = D == 3 ? 512 : 64;
    struct Slot {
        int64_t key[3];
        double u[3];
        bool valid;
    };

    CachedCells(uint64_t seed, int64_t px, int64_t py, int64_t pz) : m_direct(seed, px, py, pz), m_slot(kSlots) {}

    const double* units(int64_t hx, int64_t hy, int64_t hz)
    {
        const int i = static_cast<int>((hx & 7) | (hy & 7) << 3 | (D == 3 ? (hz & 7) << 6 : 0));
        Slot& s = m_slot[static_cast<size_t>(i)];
        if (!s.valid || s.key[0] != hx || s.key[1] != hy || (D == 3 && s.key[2] != hz)) {
            m_direct.compute(hx, hy, hz, s.u);
            s.key[0] = hx;
            s.key[1] = hy;
            s.key[2] = hz;
            s.valid = true;
        }
        return s.u;
    }

private:
    DirectCells<D> m_direct;
    std::vector<Slot> m_slot;
};

inline void keep_two(double d2, double* f1, double* f2)
{
    if (d2 < *f1) {
        *f2 = *f1;
        *f1 = d2;
    } else if (d2 < *f2) {
        *f2 = d2;
    }
}

// Cells of the 5×5(×5) neighbourhood in the order a search should visit them
// (worley_cell_order): by the least distance any point of the cell can have (its gap),
// known only per point, so by its lower bound Σ max(|d| − 1, 0)² and then by the number
// of non-zero offsets (centre, faces, edges, corners, then the outer ring). Near cells
// first make the current best small early, so the gap test skips most far cells.
template <int D>
struct CellOrder {
    std::vector<std::array<int, 3>> d = worley_cell_order(D);
};

inline double gap(int d, double f)
{
    return d < 0 ? f + (-d - 1) : (d > 0 ? (d - 1) + (1 - f) : 0.0);
}

// The exact F1 (and F2 when kF2) of a point: every cell that can hold a nearer point is
// visited. A cell is skipped only when its gap² exceeds the bound by a relative 1e-12,
// far more than the rounding of either, so the result is the minimum over all 25 (125)
// cells whatever the visiting order: the same bits as a full search. `cells` gives each
// visited cell's units (DirectCells or CachedCells: the same values).
template <int D, bool kF2, typename Cells>
Worley worley_search(Cells& cells, double x, double y, double z)
{
    static const CellOrder<D> order;
    int64_t cx = lattice_floor(x), cy = lattice_floor(y), cz = D == 3 ? lattice_floor(z) : 0;
    double fx = x - fast_floor(x), fy = y - fast_floor(y), fz = D == 3 ? z - fast_floor(z) : 0.0;
    // gap(d, f)² per axis and offset, once per point (the same products a per-cell
    // gap(d, f) · gap(d, f) gives).
    double sx[5], sy[5], sz[5];
    for (int d = -2; d <= 2; ++d) {
        const double gx = gap(d, fx), gy = gap(d, fy), gz = D == 3 ? gap(d, fz) : 0.0;
        sx[d + 2] = gx * gx;
        sy[d + 2] = gy * gy;
        sz[d + 2] = gz * gz;
    }
    double f1 = std::numeric_limits<double>::infinity(), f2 = f1;
    for (const auto& c : order.d) {
        const int dx = c[0], dy = c[1], dz = c[2];
        const double bound = kF2 ? f2 : f1;
        if (sx[dx + 2] + sy[dy + 2] + sz[dz + 2] > bound * (1 + 1e-12))
            continue;
        const double* u = cells.units(cx + dx, cy + dy, cz + dz);
        double d2;
        if (D == 3) {
            double px = dx + u[0] - fx;
            double py = dy + u[1] - fy;
            double pz = dz + u[2] - fz;
            d2 = px * px + py * py + pz * pz;
        } else {
            double px = dx + u[0] - fx;  // same placement as worley_point2
            double py = dy + u[1] - fy;
            d2 = px * px + py * py;
        }
        if (kF2)
            keep_two(d2, &f1, &f2);
        else
            f1 = d2 < f1 ? d2 : f1;
    }
    return {std::sqrt(f1), kF2 ? std::sqrt(f2) : std::numeric_limits<double>::infinity()};
}

}  // namespace procbake::worley
