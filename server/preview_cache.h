#pragma once
/// The decoded-input cache of POST /v1/preview (issue 17 item 4): a tuning page sends the
/// same texture (and label map, heightfield) with every slider move, so a preview keeps
/// the decoded images and skips the PNG/EXR decode when the bytes come again.
///  - Key: the part name, the decode mode and the SHA-256 of the part's bytes, so a
///    changed texel, another colour space or another part is another entry; a hit gives
///    the very pixels a decode of those bytes gives (decoding is deterministic).
///  - Bounds: at most `max_bytes` of pixels and `max_entries` images (daemon flags
///    preview-cache-mb, preview-cache-entries); least recently used entries go first; an
///    image over the byte bound is not kept. max_bytes 0 turns the cache off.
///  - Threads: any; one mutex, held for the look-up or the insertion only. Entries are
///    immutable and shared: an evicted image stays alive while a preview still uses it.
#include <cstdint>
#include <list>
#include <memory>
#include <mutex>
#include <string>
#include <unordered_map>

#include "engine/image.h"

namespace procbake {

class PreviewCache {
public:
    PreviewCache(int64_t max_bytes, int max_entries);

    /// The cached image of `key`, marked most recently used; nullptr on a miss.
    std::shared_ptr<const Image> find(const std::string& key);
    /// Keeps `img` under `key` (replacing an entry of that key), evicting the least
    /// recently used entries until both bounds hold. No-op when it alone exceeds them.
    void insert(const std::string& key, std::shared_ptr<const Image> img);

    /// The key of a decoded part: tenant, name, decode mode (a small integer) and bytes' SHA-256.
    /// Scoped by tenant: one tenant cannot learn from a fast preview that another sent the
    /// same bytes.
    static std::string key(const std::string& tenant, const std::string& part, int decode,
                           const std::string& bytes_sha256);

    uint64_t hits() const;
    uint64_t misses() const;
    int64_t bytes() const;  ///< pixel bytes held now
    int entries() const;
    int64_t max_bytes() const { return max_bytes_; }

private:
    struct Entry {
        std::string key;
        std::shared_ptr<const Image> img;
        int64_t bytes = 0;
    };
    const int64_t max_bytes_;
    const int max_entries_;
    mutable std::mutex mu_;
    std::list<Entry> lru_;  ///< front: most recently used
    std::unordered_map<std::string, std::list<Entry>::iterator> index_;
    int64_t bytes_ = 0;
    uint64_t hits_ = 0, misses_ = 0;
};

}  // namespace procbake
