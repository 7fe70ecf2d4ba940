#pragma once
/// A bounded memo of selection by colour (SPEC §4: each texel takes the material whose
/// reference colour is nearest in CIELAB), for a caller that plans the same texture again
/// with other parameters: a preview's slider move (issue 17 item 4) changes no texel and
/// no reference colour, and the texels' CIELAB conversions (three cube roots each) were
/// most of what its plans cost. BakeInputs::selection_memo hands it to make_plan.
///
/// Key, compared in full on every hit: the scope (the daemon's tenant: one tenant's
/// entries are never found by another, so a preview's speed tells nothing of what others
/// sent), the texture's width, height and the bits of every pixel value (all four
/// channels), and the bits of every material's reference colour in order. So a hit gives
/// the very choices and tie count the selection computes (it reads nothing else and is
/// deterministic): a plan with the memo equals one without.
///
/// Bounds: at most `max_bytes` (the key's copy, the choices and 256 bytes per entry) and
/// `max_entries` entries; least recently used first out; an entry over the byte bound is
/// not kept; max_bytes 0 turns it off. Threads: any; one mutex, held for a look-up (its
/// compare and copy included) or an insertion.
#include <cstddef>
#include <cstdint>
#include <list>
#include <mutex>
#include <string>
#include <vector>

#include "engine/image.h"

namespace procbake {

class SelectionMemo {
public:
    SelectionMemo(int64_t max_bytes, int max_entries);

    /// The choice per texel (row-major, tex.width × tex.height) and the tie count an
    /// earlier insert kept for this texture and these reference colours (3 per material,
    /// linear RGB), copied out; false on a miss (choice and ties untouched).
    bool find(const std::string& scope, const Image& tex, const std::vector<double>& refs, std::vector<int>& choice,
              int64_t& ties);
    /// Keeps `choice` and `ties` as find's answer for (scope, tex, refs).
    void insert(const std::string& scope, const Image& tex, const std::vector<double>& refs,
                const std::vector<int>& choice, int64_t ties);

    int64_t max_bytes() const { return max_bytes_; }
    uint64_t hits() const;
    uint64_t misses() const;
    int entries() const;

private:
    struct Entry {
        std::string scope;
        int width = 0, height = 0;
        std::vector<float> pixels;
        std::vector<double> refs;
        std::vector<int> choice;
        int64_t ties = 0;
        int64_t bytes = 0;
    };
    const int64_t max_bytes_;
    const int max_entries_;
    mutable std::mutex mu_;
    std::list<Entry> lru_;  ///< front: most recently used; few entries, searched in order
    int64_t bytes_ = 0;
    uint64_t hits_ = 0, misses_ = 0;
};

}  // namespace procbake
