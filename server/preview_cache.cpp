#include "preview_cache.h"

namespace procbake {

namespace {
int64_t pixel_bytes(const Image& img)
{
    return static_cast<int64_t>(img.pixels.size() * sizeof(float));
}
}  // namespace

PreviewCache::PreviewCache(int64_t max_bytes, int max_entries)
    : max_bytes_(max_bytes < 0 ? 0 : max_bytes), max_entries_(max_entries < 1 ? 1 : max_entries)
{
}

std::string PreviewCache::key(const std::string& tenant, const std::string& part, int decode,
                              const std::string& bytes_sha256)
{
    return tenant + "\n" + part + "\n" + std::to_string(decode) + "\n" + bytes_sha256;
}

std::shared_ptr<const Image> PreviewCache::find(const std::string& key)
{
    std::lock_guard<std::mutex> lock(mu_);
    auto it = index_.find(key);
    if (it == index_.end()) {
        ++misses_;
        return nullptr;
    }
    ++hits_;
    lru_.splice(lru_.begin(), lru_, it->second);
    return it->second->img;
}

void PreviewCache::insert(const std::string& key, std::shared_ptr<const Image> img)
{
    if (!img)
        return;
    const int64_t b = pixel_bytes(*img);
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
    lru_.push_front(Entry{key, std::move(img), b});
    index_[key] = lru_.begin();
    bytes_ += b;
}

uint64_t PreviewCache::hits() const
{
    std::lock_guard<std::mutex> lock(mu_);
    return hits_;
}

uint64_t PreviewCache::misses() const
{
    std::lock_guard<std::mutex> lock(mu_);
    return misses_;
}

int64_t PreviewCache::bytes() const
{
    std::lock_guard<std::mutex> lock(mu_);
    return bytes_;
}

int PreviewCache::entries() const
{
    std::lock_guard<std::mutex> lock(mu_);
    return static_cast<int>(lru_.size());
}

}  // namespace procbake
