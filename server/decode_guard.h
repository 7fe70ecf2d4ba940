#pragma once
/// What an uploaded image may cost before it is decoded (issue 15, D2). Threads: any.
///
/// - check_png_data(): a PNG's compressed data is inflated in a stream (64 KiB at a time,
///   nothing kept) and counted against the rows its header promises, so a header that
///   claims 8000×8000 over a few bytes of data is refused without allocating the image.
/// - DecodeBudget: decoded pixels in flight across the whole process (every upload and
///   preview holding a decoded image). A decode waits up to `wait` for room, then is
///   refused (503 + Retry-After); one larger than the whole budget is refused (413).
#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <string_view>

#include "problem.h"

namespace procbake {

/// For PNG bytes: an error message naming `field` when the image data ends before the
/// last row (or the zlib stream is corrupt); nullopt when the data is complete or the bytes
/// are not a PNG (other formats are the decoder's). Memory: O(1) (zlib window + 64 KiB).
std::optional<std::string> check_png_data(std::string_view bytes, const std::string& field);

class DecodeBudget {
public:
    /// `max_pixels` ≥ 1: decoded pixels in flight at once.
    explicit DecodeBudget(int64_t max_pixels) : m_max(max_pixels) {}
    /// A reservation; released when the last copy is destroyed.
    using Ticket = std::shared_ptr<void>;
    /// Reserves `pixels` for `field`, waiting up to `wait` for room. On refusal, `problem`
    /// is 413 (more than the whole budget) or 503 with Retry-After (budget busy).
    Ticket acquire(int64_t pixels, const std::string& field, std::chrono::milliseconds wait, Problem& refused);
    int64_t in_flight() const;
    /// The most pixels ever in flight at once (the metric that shows the budget holds).
    int64_t high_water() const;
    int64_t max_pixels() const { return m_max; }
    uint64_t refused() const;

private:
    const int64_t m_max;
    mutable std::mutex m_mutex;
    std::condition_variable m_room;
    int64_t m_in_flight = 0;
    int64_t m_high_water = 0;
    uint64_t m_refused = 0;
};

}  // namespace procbake
