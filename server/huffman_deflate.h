#pragma once
/// A zlib stream (RFC 1950) holding one deflate block (RFC 1951 §3.2.7) of literals only,
/// Huffman-coded with a table fitted to the whole input: what zlib's Z_HUFFMAN_ONLY does,
/// without its per-symbol bookkeeping (preview PNGs of noise, where LZ77 finds little;
/// server/preview_png.cpp has the measurements). Any inflater reads it.
///  - Input: any bytes, n ≥ 0. Output: appended to `out`, sized exactly before it is
///    written (one allocation).
///  - Threads: any. Deterministic.
#include <cstddef>
#include <cstdint>
#include <string>

namespace procbake {

void huffman_zlib(const uint8_t* data, size_t n, std::string& out);

}  // namespace procbake
