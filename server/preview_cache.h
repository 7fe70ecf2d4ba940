#pragma once
/// The caches of POST /v1/preview (issue 17 item 4). A tuning page sends the same inputs
/// with every slider move, and often the very same request again (a page reload, a slider
/// let go where it was, two tabs):
///  - PreviewCache: the decoded images (texture, label map, heightfield), so a preview
///    skips the PNG/EXR decode when the bytes come again. Key: tenant, part name, decode
///    mode and the SHA-256 of the part's bytes (a changed texel, another colour space or
///    another part is another entry; decoding is deterministic, so a hit gives the very
///    pixels a decode gives). Flags preview-cache-mb, preview-cache-entries.
///  - PreviewResponseCache: whole answers, the PNG bytes. Key: tenant, the job as parsed
///    (nlohmann's dump of the checked document: keys sorted, no whitespace, so two texts of
///    one job share it), the images' SHA-256s, the region and the depth — everything the
///    bake and the encoder read, so a hit gives the bytes a cold preview gives (both are
///    deterministic). Flags preview-response-cache-mb, preview-response-cache-entries.
/// Both are scoped by tenant: one tenant cannot learn from a fast preview that another sent
/// the same bytes.
///  - Bounds: at most `max_bytes` of payload and `max_entries` entries; least recently
///    used entries go first; a value over the byte bound is not kept. max_bytes 0 turns a
///    cache off.
///  - Threads: any; one mutex, held for the look-up or the insertion only. Entries are
///    immutable and shared: an evicted value stays alive while a preview still uses it.
#include <cstdint>
#include <list>
#include <memory>
#include <mutex>
#include <string>
#include <unordered_map>

#include "engine/image.h"

namespace procbake {

/// The payload a cached value counts against its cache's byte bound.
inline int64_t bytes_of(const Image& img)
{
    return static_cast<int64_t>(img.pixels.size() * sizeof(float));
}
inline int64_t bytes_of(const std::string& s)
{
    return static_cast<int64_t>(s.size());
}

/// A bounded LRU map from string keys to shared immutable values; `bytes_of(const T&)`
/// (above) gives the payload size a value counts against max_bytes.
template <typename T>
class BoundedCache {
public:
    BoundedCache(int64_t max_bytes, int max_entries)
        : max_bytes_(max_bytes < 0 ? 0 : max_bytes), max_entries_(max_entries < 1 ? 1 : max_entries)
    {
    }

    /// The cached value of `key`, marked most recently used; nullptr on a miss.
    std::shared_ptr<const T> find(const std::string& key)
    {
        std::lock_guard<std::mutex> lock(mu_);
        auto it = index_.find(key);
        if (it == index_.end()) {
            ++misses_;
            return nullptr;
        }
        ++hits_;
        lru_.splice(lru_.begin(), lru_, it->second);
        return it->second->value;
    }

    /// Keeps `value` under `key` (replacing an entry of that key), evicting the least
    /// recently used entries until both bounds hold. No-op when it alone exceeds them.
    void insert(const std::string& key, std::shared_ptr<const T> value)
    {
        if (!value)
            return;
        const int64_t b = bytes_of(*value);
        if (b > max_bytes_)
            return;
        std::lock_guard<std::mutex> lock(mu_);
        if (auto it = index_.find(key); it != index_.end()) {
            bytes_ -= it->second->bytes;
            lru_.erase(it->second);
            index_.erase(it);
        }
        while (!lru_.empty() && (bytes_ + b > max_bytes_ || static_cast<int>(lru_.size()) >= max_entries_)) {
            bytes_ -= lru_.back().bytes;
            index_.erase(lru_.back().key);
            lru_.pop_back();
        }
        lru_.push_front(Entry{key, std::move(value), b});
        index_[key] = lru_.begin();
        bytes_ += b;
    }

    uint64_t hits() const { return locked(hits_); }
    uint64_t misses() const { return locked(misses_); }
    int64_t bytes() const { return locked(bytes_); }  ///< payload bytes held now
    int entries() const { return static_cast<int>(locked(lru_.size())); }
    int64_t max_bytes() const { return max_bytes_; }

private:
    struct Entry {
        std::string key;
        std::shared_ptr<const T> value;
        int64_t bytes = 0;
    };
    template <typename V>
    V locked(const V& v) const
    {
        std::lock_guard<std::mutex> lock(mu_);
        return v;
    }
    const int64_t max_bytes_;
    const int max_entries_;
    mutable std::mutex mu_;
    std::list<Entry> lru_;  ///< front: most recently used
    std::unordered_map<std::string, typename std::list<Entry>::iterator> index_;
    int64_t bytes_ = 0;
    uint64_t hits_ = 0, misses_ = 0;
};

/// Decoded preview inputs.
class PreviewCache : public BoundedCache<Image> {
public:
    using BoundedCache::BoundedCache;
    /// The key of a decoded part: tenant, name, decode mode (a small integer) and bytes' SHA-256.
    static std::string key(const std::string& tenant, const std::string& part, int decode,
                           const std::string& bytes_sha256);
};

/// Whole preview answers (PNG bytes).
class PreviewResponseCache : public BoundedCache<std::string> {
public:
    using BoundedCache::BoundedCache;
    /// The key of an answer: tenant, the parsed job's canonical text, the images' hash
    /// (Submission::images_sha), the region ("" for the whole output) and the PNG depth.
    static std::string key(const std::string& tenant, const std::string& canonical_job, const std::string& images_sha,
                           const std::string& region, bool png16);
};

}  // namespace procbake
