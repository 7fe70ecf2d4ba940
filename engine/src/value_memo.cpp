// The value memo of previews (engine/value_memo.h) and the function fingerprints that key it.
#include "engine/value_memo.h"

#include <algorithm>
#include <cstring>
#include <iterator>

#include "engine/noise.h"
#include "value_memo_keys.h"

namespace procbake {

namespace {

// Hashes only find candidates: every hit is compared in full, so a collision costs a
// miss, never a wrong value. One multiply-rotate step per 64-bit word.
inline uint64_t mix(uint64_t h, uint64_t w)
{
    h ^= w * 0x9e3779b97f4a7c15ull;
    return (h << 31 | h >> 33) * 0xbf58476d1ce4e5b9ull;
}

uint64_t hash_bytes(uint64_t h, const void* p, size_t n)
{
    const auto* b = static_cast<const unsigned char*>(p);
    for (; n >= 8; n -= 8, b += 8) {
        uint64_t w;
        std::memcpy(&w, b, 8);
        h = mix(h, w);
    }
    uint64_t w = 0;
    std::memcpy(&w, b, n);
    return mix(h, w ^ (uint64_t{n} << 56));
}

// Up to 17 evenly spaced elements of a[0..n) and n: rows and sample lists are told apart by
// these (rows by their v, lists by their ends), and hashing them all would cost more
// than the look-up saves.
template <typename T>
uint64_t hash_spaced(uint64_t h, const T* a, size_t n)
{
    h = mix(h, n);
    if (n == 0)
        return h;
    const size_t step = n / 16 + 1;
    for (size_t i = 0; i < n; i += step)
        h = hash_bytes(h, a + i, sizeof(T));
    return hash_bytes(h, a + n - 1, sizeof(T));
}

// The value of `in` under hash h that `same` accepts, else make()'s, kept for the next
// caller. Values no entry or caller holds any more leave their hash's list when a new one
// joins it (a tuning session has few hashes, each coming back after its entries left), and
// every list once the map has doubled since the last sweep, so a sweep (under the memo's
// lock) is not paid per new value.
template <typename T, typename Same, typename Make>
std::shared_ptr<const T> intern(MemoInterned<T>& in, uint64_t h, Same same, Make make)
{
    auto& same_hash = in.map[h];
    for (const auto& w : same_hash)
        if (auto s = w.lock(); s && same(*s))
            return s;
    std::shared_ptr<const T> made = make();
    std::erase_if(same_hash, [](const auto& w) { return w.expired(); });
    same_hash.push_back(made);
    if (in.map.size() > in.prune_at) {
        for (auto it = in.map.begin(); it != in.map.end();) {
            std::erase_if(it->second, [](const auto& w) { return w.expired(); });
            it = it->second.empty() ? in.map.erase(it) : std::next(it);
        }
        in.prune_at = std::max<size_t>(4096, 2 * in.map.size());
    }
    return made;
}

// Every v of a row bit for bit equal to the first (a bake's row: one v, sample grid 1).
bool all_same(const double* v, size_t n)
{
    for (size_t i = 1; i < n; ++i)
        if (std::memcmp(v + i, v, sizeof(double)) != 0)
            return false;
    return true;
}

// What an entry counts against the byte bound: its arrays (and, for a function's values,
// its fingerprint: see insert) and a fixed 256 bytes for the entry, its list and index
// nodes and allocator headers (so many small entries are bounded too).
constexpr size_t kEntryOverhead = 256;

int64_t payload_bytes(size_t doubles, size_t words, size_t chars)
{
    return static_cast<int64_t>(doubles * sizeof(double) + words * sizeof(uint32_t) + chars + kEntryOverhead);
}

// The sample list 0, 1, …, k − 1 (every sample of the row, as a preview's f2 and most
// materials have it) is keyed as no list: both mean the values at samples 0..k−1 in order
// (a function uses one form throughout: R none, the others lists), so such an entry
// holds and compares no list (a third of an f2 entry's bytes).
const uint32_t* listed(const uint32_t* who, size_t k)
{
    if (!who)
        return nullptr;
    for (size_t j = 0; j < k; ++j)
        if (who[j] != j)
            return who;
    return nullptr;
}

uint64_t function_hash(uint64_t row, const MemoFunction& f, const uint32_t* who, size_t k)
{
    uint64_t h = mix(mix(0xf0, row), f.hash);
    return who ? hash_spaced(h, who, k) : mix(h, k);
}

// Serialises values field by field (never raw structs: padding bytes are unspecified).
struct Fingerprint {
    std::string s;
    template <typename T>
    void put(const T& v)
    {
        s.append(reinterpret_cast<const char*>(&v), sizeof v);
    }
    template <typename T, size_t N>
    void put(const std::array<T, N>& a)
    {
        for (const auto& v : a)
            put(v);
    }
    void put(const Octaves& t)
    {
        // A field added to Octaves must be added here (and to this size): a value it
        // changes would otherwise be answered from another function's memo.
        static_assert(sizeof(Octaves) == 4 + 4 + 17 * 8 * 2 + 17 * 3 * 8 * 3 + 16 + 8 * 3 + 8 + 8 + 1024,
                      "Octaves changed: fingerprint every field");
        put(t.count);
        put(t.weight);
        put(t.fade);
        put(t.freq);
        put(t.period);
        put(t.offset);
        put(t.tile);
        put(t.norm);
        put(t.offset_param);
        put(t.gain);
        put(static_cast<int>(t.basis));
        put(t.worley_seed);
        s.append(reinterpret_cast<const char*>(t.perm.p), sizeof t.perm.p);
    }
    void put(const Pattern& p)
    {
        static_assert(sizeof(Pattern) == 8 + 2 * sizeof(Octaves) + 16, "Pattern changed: fingerprint every field");
        put(static_cast<int>(p.kind));
        put(p.main);
        put(p.aux);
        put(p.range);
    }
};

std::string fingerprint(char role, const Pattern& p, const LutTile* tile, std::array<double, 2> offset, int dims,
                        NoisePrecision precision)
{
    Fingerprint f;
    f.put(role);
    f.put(p);
    f.put(offset);
    f.put(dims);
    f.put(static_cast<int>(precision));
    f.put(tile != nullptr);
    if (tile) {
        // The tile is p at N_x × N_y texel centres over `period` (lut.h, fill_lut_rows), so these and p
        // determine its values.
        f.put(tile->size_x);
        f.put(tile->size_y);
        f.put(tile->period_x);
        f.put(tile->period_y);
    }
    return std::move(f.s);
}

}  // namespace

MemoKeys make_memo_keys(const Job& job, const Plan& plan, const Sources& src, NoisePrecision precision, ValueMemo& memo)
{
    MemoKeys k;
    k.material.resize(src.material.size());
    for (int m : plan.materials_used)
        k.material[m] = memo.function(fingerprint('m', src.material[m], src.lut ? src.material_lut[m] : nullptr,
                                                  src.material_offset[m], plan.dims, precision));
    if (plan.eval_f2)
        k.f2 = memo.function(
            fingerprint('2', src.f2, src.lut ? src.f2_lut : nullptr, src.f2_offset, plan.dims, precision));
    if (plan.eval_r) {
        // R's points are P·s_r + o(U) at the corners bilinear_corners places: the corner
        // texels follow from the texture size and wrap, o(U) from the seed.
        Fingerprint f;
        f.s = fingerprint('r', src.r, src.lut ? src.r_lut : nullptr, {0, 0}, 2, precision);
        f.put(plan.tex_w);
        f.put(plan.tex_h);
        f.put(static_cast<int>(plan.wrap));
        f.put(static_cast<int>(plan.interp));
        f.put(job.interpolation.scale);
        f.put(job.seed);
        k.r = memo.function(std::move(f.s));
    }
    return k;
}

uint64_t memo_row(const MemoUse* use, const Plan& plan, bool has_height, const double* us, const double* vs,
                  size_t count)
{
    if (!use || !use->memo || (plan.dims == 3 && has_height))
        return 0;
    return use->memo->row_id(use->scope, us, vs, count);
}

ValueMemo::ValueMemo(int64_t max_bytes, int max_entries)
    : max_bytes_(max_bytes < 0 ? 0 : max_bytes), max_entries_(max_entries < 1 ? 1 : max_entries)
{
}

// Fibonacci hashing: the top bits of hash · 2^64/φ (the low bits of a product are weak).
size_t ValueMemo::home(uint64_t hash) const
{
    return static_cast<size_t>((hash * 0x9e3779b97f4a7c15ull) >> (64 - slot_bits_));
}

ValueMemo::Slot* ValueMemo::slot_of(uint64_t hash)
{
    if (slots_.empty())
        return nullptr;
    const size_t mask = slots_.size() - 1;
    for (size_t i = home(hash);; i = (i + 1) & mask) {
        Slot& s = slots_[i];
        if (!s.e)
            return nullptr;
        if (s.hash == hash)
            return &s;
    }
}

// Backward-shift deletion (linear probing keeps no tombstones): each later slot of the
// cluster whose home is not cyclically in (hole, slot] moves into the hole.
void ValueMemo::erase_slot(Slot* s)
{
    const size_t mask = slots_.size() - 1;
    size_t hole = static_cast<size_t>(s - slots_.data());
    slots_[hole] = Slot{};
    for (size_t j = (hole + 1) & mask; slots_[j].e; j = (j + 1) & mask) {
        const size_t k = home(slots_[j].hash);
        const bool stays = hole <= j ? (hole < k && k <= j) : (hole < k || k <= j);
        if (stays)
            continue;
        slots_[hole] = std::move(slots_[j]);
        slots_[j] = Slot{};
        hole = j;
    }
}

void ValueMemo::grow()
{
    std::vector<Slot> old = std::move(slots_);
    slot_bits_ = old.empty() ? 10 : slot_bits_ + 1;
    slots_.assign(size_t(1) << slot_bits_, Slot{});
    const size_t mask = slots_.size() - 1;
    for (Slot& s : old) {
        if (!s.e)
            continue;
        size_t i = home(s.hash);
        while (slots_[i].e)
            i = (i + 1) & mask;
        slots_[i] = std::move(s);
    }
}

void ValueMemo::link_newest(Entry* e)
{
    e->older = newest_;
    e->newer = nullptr;
    if (newest_)
        newest_->newer = e;
    newest_ = e;
    if (!oldest_)
        oldest_ = e;
}

void ValueMemo::unlink(Entry* e)
{
    (e->newer ? e->newer->older : newest_) = e->older;
    (e->older ? e->older->newer : oldest_) = e->newer;
    e->newer = e->older = nullptr;
}

std::shared_ptr<const ValueMemo::Entry> ValueMemo::lookup(uint64_t hash)
{
    std::lock_guard<std::mutex> lock(mu_);
    Slot* s = slot_of(hash);
    if (!s)
        return nullptr;
    if (s->e.get() != newest_) {
        unlink(s->e.get());
        link_newest(s->e.get());
    }
    return s->e;
}

void ValueMemo::keep(std::shared_ptr<Entry> e)
{
    if (e->bytes > max_bytes_)
        return;
    std::lock_guard<std::mutex> lock(mu_);
    if (Slot* s = slot_of(e->hash)) {
        bytes_ -= s->e->bytes;
        --count_;
        unlink(s->e.get());
        erase_slot(s);
    }
    while (oldest_ && (bytes_ + e->bytes > max_bytes_ || count_ >= max_entries_)) {
        Entry* old = oldest_;
        bytes_ -= old->bytes;
        --count_;
        unlink(old);
        erase_slot(slot_of(old->hash));  // the one entry of that hash
    }
    if (2 * (static_cast<size_t>(count_) + 1) > slots_.size())
        grow();
    bytes_ += e->bytes;
    ++count_;
    link_newest(e.get());
    const size_t mask = slots_.size() - 1;
    size_t i = home(e->hash);
    while (slots_[i].e)
        i = (i + 1) & mask;
    slots_[i].hash = e->hash;
    slots_[i].e = std::move(e);
}

MemoFunction ValueMemo::function(std::string fingerprint)
{
    MemoFunction f;
    f.hash = hash_bytes(0x6d656d6f, fingerprint.data(), fingerprint.size());
    std::lock_guard<std::mutex> lock(mu_);
    f.bytes = intern(
        functions_, f.hash, [&](const std::string& s) { return s == fingerprint; },
        [&] { return std::make_shared<const std::string>(std::move(fingerprint)); });
    return f;
}

// A row's points are compared in full on a hit, from memory a bake touches anyway: its us
// array is interned (compared once with the interned copy, which a bake's rows share, so
// an entry's us is that very copy) and its vs are one value where they are all equal.
uint64_t ValueMemo::row_id(const std::string& scope, const double* us, const double* vs, size_t count)
{
    const int64_t b = payload_bytes(2 * count, 0, scope.size());
    if (max_bytes_ == 0 || b > max_bytes_)
        return 0;
    const uint64_t hu = hash_spaced(0x7573, us, count);
    uint64_t h = hash_bytes(0x726f77, scope.data(), scope.size());
    h = mix(h, hu);
    h = hash_spaced(h, vs, count);
    const bool vs_const = all_same(vs, count);
    std::shared_ptr<const std::vector<double>> u;
    {
        std::lock_guard<std::mutex> lock(mu_);
        u = intern(
            us_, hu,
            [&](const std::vector<double>& x) {
                return x.size() == count && (count == 0 || std::memcmp(x.data(), us, count * sizeof(double)) == 0);
            },
            [&] { return std::make_shared<const std::vector<double>>(us, us + count); });
    }
    if (auto e = lookup(h); e && e->is_row && e->scope == scope && e->us == u && e->vs_const == vs_const &&
                            e->vs.size() == (vs_const ? std::min<size_t>(count, 1) : count) &&
                            (e->vs.empty() || std::memcmp(e->vs.data(), vs, e->vs.size() * sizeof(double)) == 0))
        return e->row;
    auto e = std::make_shared<Entry>();
    e->hash = h;
    e->is_row = true;
    e->scope = scope;
    e->us = std::move(u);
    e->vs_const = vs_const;
    e->vs.assign(vs, vs + (vs_const ? std::min<size_t>(count, 1) : count));
    e->bytes = b;  // the us array counted in each row that holds it (never under-counted)
    {
        std::lock_guard<std::mutex> lock(mu_);
        e->row = next_row_++;
    }
    const uint64_t id = e->row;
    keep(std::move(e));
    return id;
}

std::shared_ptr<const std::vector<double>> ValueMemo::find(uint64_t row, const MemoFunction& f, const uint32_t* who,
                                                           size_t k)
{
    if (row == 0 || !f.bytes)
        return nullptr;
    who = listed(who, k);
    const uint64_t h = function_hash(row, f, who, k);
    std::lock_guard<std::mutex> lock(mu_);  // for the compare too: entries leave only under it
    Slot* s = slot_of(h);
    Entry* e = s ? s->e.get() : nullptr;
    const bool hit =
        e && !e->is_row && e->row == row && e->values.size() == k && e->function == f.bytes &&
        (who ? e->who.size() == k && std::memcmp(e->who.data(), who, k * sizeof(uint32_t)) == 0 : e->who.empty());
    if (!hit) {
        ++misses_;
        return nullptr;
    }
    if (e != newest_) {
        unlink(e);
        link_newest(e);
    }
    ++hits_;
    // The values, not copied: the caller reads them where they are (a row's R values are
    // 16 KB), the entry kept alive by the pointer even if it is evicted meanwhile.
    return std::shared_ptr<const std::vector<double>>(s->e, &e->values);
}

void ValueMemo::insert(uint64_t row, const MemoFunction& f, const uint32_t* who, size_t k, const double* values)
{
    if (row == 0 || !f.bytes)
        return;
    auto e = std::make_shared<Entry>();
    who = listed(who, k);
    e->hash = function_hash(row, f, who, k);
    e->row = row;
    e->function = f.bytes;
    if (who)
        e->who.assign(who, who + k);
    e->values.assign(values, values + k);
    // The fingerprint (~5 KB with its permutation) is charged to every entry that holds
    // it: entries can share one, so this over-counts, never under-counts, what the memo
    // keeps alive (a caller changing a parameter on every 1×1 preview stays bounded).
    e->bytes = payload_bytes(k, who ? k : 0, f.bytes->size());
    keep(std::move(e));
}

uint64_t ValueMemo::hits() const
{
    std::lock_guard<std::mutex> lock(mu_);
    return hits_;
}
uint64_t ValueMemo::misses() const
{
    std::lock_guard<std::mutex> lock(mu_);
    return misses_;
}
int64_t ValueMemo::bytes() const
{
    std::lock_guard<std::mutex> lock(mu_);
    return bytes_;
}
int ValueMemo::entries() const
{
    std::lock_guard<std::mutex> lock(mu_);
    return count_;
}

}  // namespace procbake
