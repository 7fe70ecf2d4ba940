#pragma once
/// A zlib stream (RFC 1950) holding one deflate block (RFC 1951 §3.2.7) of literals only,
/// Huffman-coded with a table fitted to the whole input: what zlib's Z_HUFFMAN_ONLY does,
/// without its per-symbol bookkeeping (preview PNGs of noise, where LZ77 finds little;
/// server/preview_png.cpp has the measurements). Any inflater reads it.
///  - Input: any bytes, n ≥ 0. Output: appended to `out`, whose capacity is grown once to
///    the stream's exact size plus max(8, append_after) bytes (what the caller appends
///    next, e.g. a PNG's CRC and IEND, needs no second allocation).
///  - Threads: any. Deterministic.
#include <cstddef>
#include <cstdint>
#include <string>

namespace procbake {

void huffman_zlib(const uint8_t* data, size_t n, std::string& out, size_t append_after = 0);

}  // namespace procbake
