#pragma once
/// A bounded memo of procedural function values at the sample points of refinement rows
/// (issue 17 item 4): a tuning page's slider move changes a coef (no function) or one
/// function's parameters, so a preview that hands the same memo to bake() (BakeOptions::
/// value_memo) looks up, instead of evaluating again, every function whose values at the
/// row's points an earlier bake already computed; only what changed is evaluated.
///
/// Keys, compared in full on every hit (a hash only finds the candidate):
///  - a row: the caller's scope (the tenant) and the exact texture-space points of the
///    row's samples (us, vs), given a serial id on first sight (never reused);
///  - a function at a row: that id, the function's fingerprint (every byte its values
///    depend on besides the points: kind and every octave table field, range, precision,
///    dims, domain offset, LUT tile geometry; for R also the texture size, wrap, scale and
///    seed that place its corner points) and the list of the row's samples evaluated (the
///    list 0..k−1 is keyed as no list: both mean samples 0..k−1 in order).
/// So a hit returns the very doubles an evaluation gives (evaluation is deterministic):
/// a preview with the memo is bit-identical to one without.
///
/// Bounds: at most `max_bytes` (points, sample lists, values, the function's fingerprint
/// and 256 bytes of bookkeeping per entry, so fingerprints entries share are counted once
/// each) and `max_entries` entries; least recently used first out; an entry over the byte
/// bound is not kept; max_bytes 0 turns the memo off (every look-up misses, nothing is
/// stored). Threads: any; one mutex, held for a look-up (its compare included; the values
/// are not copied) or an insertion; entries are immutable once kept.
#include <cstddef>
#include <cstdint>
#include <memory>
#include <mutex>
#include <string>
#include <unordered_map>
#include <vector>

namespace procbake {

/// Values equal by content sharing one immutable copy while any holder keeps it (the
/// memo's fingerprints and rows' u arrays); internal to ValueMemo, under its mutex.
template <typename T>
struct MemoInterned {
    std::unordered_map<uint64_t, std::vector<std::weak_ptr<const T>>> map;
    size_t prune_at = 4096;  ///< swept of expired values above this size
};

/// One function's memo key part (built once per bake by ValueMemo::function): its
/// interned fingerprint bytes and their hash.
struct MemoFunction {
    std::shared_ptr<const std::string> bytes;
    uint64_t hash = 0;
};

class ValueMemo {
public:
    ValueMemo(int64_t max_bytes, int max_entries);

    /// The key part of a function with these fingerprint bytes: equal bytes give the same
    /// shared string while any holder keeps it (interned), so a hit compares pointers.
    MemoFunction function(std::string fingerprint);

    /// The id (≥ 1) of the row of `count` points (us[i], vs[i]) in `scope`: the id an
    /// earlier call gave the same scope and points while it is still held, else a new one.
    /// 0 when the memo is off or the row alone exceeds the byte bound.
    uint64_t row_id(const std::string& scope, const double* us, const double* vs, size_t count);

    /// The k values of `f` at row `row`'s samples `who[0..k)` (who null: every sample, k
    /// values in the caller's order), or null on a miss; row 0 always misses. The values
    /// stay valid while the pointer is held (immutable, evicted or not).
    std::shared_ptr<const std::vector<double>> find(uint64_t row, const MemoFunction& f, const uint32_t* who, size_t k);
    /// Keeps values[0..k) as find's answer for (row, f, who). No-op for row 0.
    void insert(uint64_t row, const MemoFunction& f, const uint32_t* who, size_t k, const double* values);

    uint64_t hits() const;  ///< function look-ups answered
    uint64_t misses() const;  ///< function look-ups not answered (rows are not counted)
    int64_t bytes() const;  ///< payload held now
    int entries() const;  ///< rows and function values held now
    int64_t max_bytes() const { return max_bytes_; }
    int max_entries() const { return max_entries_; }

private:
    struct Entry {
        uint64_t hash = 0;
        uint64_t row = 0;  ///< a row entry: its id; a function entry: its row's id
        bool is_row = false;
        std::string scope;  ///< rows
        std::shared_ptr<const std::string> function;  ///< function entries
        std::shared_ptr<const std::vector<double>> us;  ///< rows: interned (a bake's rows share it)
        std::vector<double> vs;  ///< rows: every v, or the one v of them all where vs_const
        bool vs_const = false;
        std::vector<uint32_t> who;  ///< function entries (empty: every sample)
        std::vector<double> values;  ///< function entries
        int64_t bytes = 0;
        Entry* newer = nullptr;  ///< LRU links (under mu_)
        Entry* older = nullptr;
    };
    /// The index: open addressing with linear probing over a power-of-two table at most
    /// half full, the hash in the slot (a probe reads no entry); one entry per hash (a
    /// colliding key replaces it: a collision costs a miss, never a wrong value).
    struct Slot {
        uint64_t hash = 0;
        std::shared_ptr<Entry> e;  ///< null: empty
    };
    std::shared_ptr<const Entry> lookup(uint64_t hash);  ///< rows
    void keep(std::shared_ptr<Entry> e);
    size_t home(uint64_t hash) const;
    Slot* slot_of(uint64_t hash);
    void erase_slot(Slot* s);
    void grow();
    void link_newest(Entry* e);
    void unlink(Entry* e);

    const int64_t max_bytes_;
    const int max_entries_;
    mutable std::mutex mu_;
    std::vector<Slot> slots_;
    int slot_bits_ = 0;
    Entry* newest_ = nullptr;
    Entry* oldest_ = nullptr;
    int count_ = 0;
    MemoInterned<std::string> functions_;
    MemoInterned<std::vector<double>> us_;
    int64_t bytes_ = 0;
    uint64_t hits_ = 0, misses_ = 0, next_row_ = 1;
};

}  // namespace procbake
