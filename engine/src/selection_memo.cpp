// The memo of selection by colour (engine/selection_memo.h).
#include "engine/selection_memo.h"

#include <cstring>

namespace procbake {

namespace {

bool same_bits(const void* a, const void* b, size_t bytes)
{
    return bytes == 0 || std::memcmp(a, b, bytes) == 0;
}

template <typename E>
bool same_key(const E& e, const std::string& scope, const Image& tex, const std::vector<double>& refs)
{
    return e.scope == scope && e.width == tex.width && e.height == tex.height && e.pixels.size() == tex.pixels.size() &&
           e.refs.size() == refs.size() && same_bits(e.refs.data(), refs.data(), refs.size() * sizeof(double)) &&
           same_bits(e.pixels.data(), tex.pixels.data(), tex.pixels.size() * sizeof(float));
}

}  // namespace

SelectionMemo::SelectionMemo(int64_t max_bytes, int max_entries)
    : max_bytes_(max_bytes < 0 ? 0 : max_bytes), max_entries_(max_entries < 1 ? 1 : max_entries)
{
}

bool SelectionMemo::find(const std::string& scope, const Image& tex, const std::vector<double>& refs,
                         std::vector<int>& choice, int64_t& ties)
{
    std::lock_guard<std::mutex> lock(mu_);
    for (auto it = lru_.begin(); it != lru_.end(); ++it) {
        if (!same_key(*it, scope, tex, refs))
            continue;
        choice = it->choice;
        ties = it->ties;
        lru_.splice(lru_.begin(), lru_, it);
        ++hits_;
        return true;
    }
    ++misses_;
    return false;
}

void SelectionMemo::insert(const std::string& scope, const Image& tex, const std::vector<double>& refs,
                           const std::vector<int>& choice, int64_t ties)
{
    const int64_t b = static_cast<int64_t>(tex.pixels.size() * sizeof(float) + refs.size() * sizeof(double) +
                                           choice.size() * sizeof(int) + scope.size() + 256);
    if (b > max_bytes_)
        return;
    Entry e{scope, tex.width, tex.height, std::vector<float>(tex.pixels.begin(), tex.pixels.end()),
            refs,  choice,    ties,       b};
    std::lock_guard<std::mutex> lock(mu_);
    for (const Entry& k : lru_)
        if (same_key(k, scope, tex, refs))
            return;  // a preview beside this one kept it first
    while (!lru_.empty() && (bytes_ + b > max_bytes_ || static_cast<int>(lru_.size()) >= max_entries_)) {
        bytes_ -= lru_.back().bytes;
        lru_.pop_back();
    }
    bytes_ += b;
    lru_.push_front(std::move(e));
}

uint64_t SelectionMemo::hits() const
{
    std::lock_guard<std::mutex> lock(mu_);
    return hits_;
}
uint64_t SelectionMemo::misses() const
{
    std::lock_guard<std::mutex> lock(mu_);
    return misses_;
}
int SelectionMemo::entries() const
{
    std::lock_guard<std::mutex> lock(mu_);
    return static_cast<int>(lru_.size());
}

}  // namespace procbake
