#include "huffman_deflate.h"

#include <algorithm>
#include <bit>
#include <cstring>
#include <functional>
#include <queue>
#include <utility>
#include <vector>

namespace procbake {

// Reimplemented from RFC 1951 (deflate: §3.2.2 canonical codes, §3.2.7 the dynamic block
// header) and RFC 1950 (the zlib wrapper); no code taken from zlib or elsewhere.

namespace {

// Huffman code lengths of `freq` (0 for unused symbols), none over `limit` bits. At least
// two symbols get a code (inflaters want a complete code). Over the limit, the counts
// are halved (rounding up, so used symbols stay used) until the tree fits: all-equal
// counts give a balanced tree, ⌈log2(symbols)⌉ ≤ limit for both alphabets here.
std::vector<int> code_lengths(std::vector<uint64_t> freq, int limit)
{
    const int n = static_cast<int>(freq.size());
    for (int s = 0, used = static_cast<int>(std::count_if(freq.begin(), freq.end(), [](uint64_t f) { return f; }));
         used < 2 && s < n; ++s)
        if (!freq[s]) {
            freq[s] = 1;
            ++used;
        }
    for (;;) {
        // Nodes 0..n-1 are the symbols; pairs (weight, node) ordered, so ties break the same
        // way every time.
        using Item = std::pair<uint64_t, int>;
        std::priority_queue<Item, std::vector<Item>, std::greater<Item>> heap;
        std::vector<int> parent(n, -1);
        for (int s = 0; s < n; ++s)
            if (freq[s])
                heap.push({freq[s], s});
        while (heap.size() > 1) {
            auto [wa, a] = heap.top();
            heap.pop();
            auto [wb, b] = heap.top();
            heap.pop();
            const int node = static_cast<int>(parent.size());
            parent.push_back(-1);
            parent[a] = parent[b] = node;
            heap.push({wa + wb, node});
        }
        std::vector<int> len(n, 0);
        int longest = 0;
        for (int s = 0; s < n; ++s) {
            if (!freq[s])
                continue;
            for (int p = parent[s]; p >= 0; p = parent[p])
                ++len[s];
            longest = std::max(longest, len[s]);
        }
        if (longest <= limit)
            return len;
        for (auto& f : freq)
            f = (f + 1) / 2;
    }
}

// Canonical codes of `len` (§3.2.2), bit-reversed: deflate sends Huffman codes from the
// most significant bit, into a stream packed from the least significant.
std::vector<uint32_t> canonical_codes(const std::vector<int>& len)
{
    int count[16] = {}, next[16] = {};
    for (int l : len)
        if (l)
            ++count[l];
    for (int bits = 1, code = 0; bits < 16; ++bits) {
        code = (code + count[bits - 1]) << 1;
        next[bits] = code;
    }
    std::vector<uint32_t> codes(len.size(), 0);
    for (size_t s = 0; s < len.size(); ++s) {
        if (!len[s])
            continue;
        uint32_t c = static_cast<uint32_t>(next[len[s]]++), r = 0;
        for (int b = 0; b < len[s]; ++b, c >>= 1)
            r = (r << 1) | (c & 1);
        codes[s] = r;
    }
    return codes;
}

// LSB-first bit packing into a buffer sized in advance with 8 bytes of slack: the
// accumulator holds < 8 bits after each flush, which stores all 8 of its bytes at once
// and advances by the whole bytes held (the slack takes the rest, overwritten later).
struct BitWriter {
    uint8_t* p;
    uint64_t acc = 0;
    int n = 0;
    void add(uint32_t v, int bits)  // at most 64 − n bits
    {
        acc |= static_cast<uint64_t>(v) << n;
        n += bits;
    }
    void flush()
    {
        if constexpr (std::endian::native == std::endian::little) {
            std::memcpy(p, &acc, 8);
        } else {
            for (int k = 0; k < 8; ++k)
                p[k] = static_cast<uint8_t>(acc >> (8 * k));
        }
        p += n >> 3;
        acc = n >= 64 ? 0 : acc >> (n & ~7);
        n &= 7;
    }
    void put(uint32_t v, int bits)  // bits ≤ 32
    {
        add(v, bits);
        flush();
    }
    void finish()  // the last partial byte
    {
        flush();
        if (n > 0)
            *p++ = static_cast<uint8_t>(acc);
        n = 0;
    }
};

// RFC 1950 §8.2's Adler-32, summed beside the literals (one pass over the data instead of
// two). The sums are reduced mod 65521 at least every 5552 bytes, the most after which s2
// (< 65521 + n·65520 + 255·n(n+1)/2) still fits in 32 bits.
constexpr uint32_t kAdlerMod = 65521;
constexpr size_t kAdlerBlock = 5552;

struct Adler {
    uint32_t s1 = 1, s2 = 0;
    void reduce()
    {
        s1 %= kAdlerMod;
        s2 %= kAdlerMod;
    }
    uint32_t value() const { return s2 << 16 | s1; }
};

// The literals of data[0..n): `per` codes (≤ maxlen bits each, per·maxlen ≤ 57) between
// flushes, each code and its length from one table entry; the bytes summed into `adler`.
template <int per>
void put_literals(BitWriter& w, const uint32_t* sym, const uint8_t* data, size_t n, Adler& adler)
{
    // Blocks of a multiple of `per` bytes, at most kAdlerBlock, between reductions.
    constexpr size_t block = kAdlerBlock / per * per;
    for (size_t at = 0; at < n; at += block) {
        const size_t end = std::min(n, at + block);
        uint32_t s1 = adler.s1, s2 = adler.s2;
        size_t i = at;
        for (; i + per <= end; i += per) {
#pragma GCC unroll 4
            for (int k = 0; k < per; ++k) {
                const uint8_t b = data[i + static_cast<size_t>(k)];
                const uint32_t s = sym[b];
                w.add(s & 0xffff, static_cast<int>(s >> 16));
                s1 += b;
                s2 += s1;
            }
            w.flush();
        }
        for (; i < end; ++i) {
            const uint32_t s = sym[data[i]];
            w.put(s & 0xffff, static_cast<int>(s >> 16));
            s1 += data[i];
            s2 += s1;
        }
        adler.s1 = s1;
        adler.s2 = s2;
        adler.reduce();
    }
}

}  // namespace

void huffman_zlib(const uint8_t* data, size_t n, std::string& out, size_t append_after)
{
    // Literal/length alphabet 0..256 (256: end of block); HLIT = 257, one distance code.
    // Four counts per byte value, summed after: a run of equal bytes would otherwise wait on
    // its own previous increment. 32-bit counts, added to the totals every 2^30 bytes.
    std::vector<uint64_t> freq(257, 0);
    uint32_t part[4][256];
    for (size_t at = 0; at < n; at += size_t(1) << 30) {
        const uint8_t* d = data + at;
        const size_t m = std::min(n - at, size_t(1) << 30);
        std::memset(part, 0, sizeof part);
        size_t i4 = 0;
        for (; i4 + 4 <= m; i4 += 4) {
            ++part[0][d[i4]];
            ++part[1][d[i4 + 1]];
            ++part[2][d[i4 + 2]];
            ++part[3][d[i4 + 3]];
        }
        for (; i4 < m; ++i4)
            ++part[0][d[i4]];
        for (size_t s = 0; s < 256; ++s)
            freq[s] += uint64_t{part[0][s]} + part[1][s] + part[2][s] + part[3][s];
    }
    freq[256] = 1;
    const std::vector<int> len = code_lengths(freq, 15);
    const std::vector<uint32_t> code = canonical_codes(len);
    // The code lengths sent: the 257 literal/length ones, then the distance code's (one
    // code of one bit: §3.2.7 allows it, and no distance is ever used).
    std::vector<int> seq(len);
    seq.push_back(1);
    std::vector<uint64_t> cl_freq(19, 0);
    for (int l : seq)
        ++cl_freq[l];
    const std::vector<int> cl_len = code_lengths(cl_freq, 7);
    const std::vector<uint32_t> cl_code = canonical_codes(cl_len);
    static constexpr int kOrder[19] = {16, 17, 18, 0, 8, 7, 9, 6, 10, 5, 11, 4, 12, 3, 13, 2, 14, 1, 15};
    int hclen = 19;
    while (hclen > 4 && cl_len[kOrder[hclen - 1]] == 0)
        --hclen;

    // The stream's exact size: header, block header, code lengths, symbols, adler.
    uint64_t bits = 3 + 5 + 5 + 4 + 3 * static_cast<uint64_t>(hclen);
    for (int l : seq)
        bits += static_cast<uint64_t>(cl_len[l]);
    for (int s = 0; s < 257; ++s)
        bits += freq[s] * static_cast<uint64_t>(len[s]);
    const size_t start = out.size();
    const size_t size = 2 + static_cast<size_t>((bits + 7) / 8) + 4;
    out.reserve(start + size + std::max<size_t>(8, append_after));
    out.resize(start + size + 8);  // + the writer's slack
    auto* base = reinterpret_cast<uint8_t*>(out.data() + start);
    base[0] = 0x78;  // CMF: deflate, 32 KiB window
    base[1] = 0x01;  // FLG: fastest, (0x7801 % 31 == 0)
    BitWriter w{base + 2};
    w.put(1, 1);  // BFINAL
    w.put(2, 2);  // BTYPE 10: dynamic Huffman
    w.put(257 - 257, 5);  // HLIT
    w.put(1 - 1, 5);  // HDIST
    w.put(static_cast<uint32_t>(hclen - 4), 4);
    for (int i = 0; i < hclen; ++i)
        w.put(static_cast<uint32_t>(cl_len[kOrder[i]]), 3);
    for (int l : seq)
        w.put(cl_code[l], cl_len[l]);
    // Four codes between flushes where they fit in 57 bits (the accumulator keeps < 8),
    // else three (15 bits at most each).
    uint32_t sym[256];
    int longest = 0;
    for (int s = 0; s < 256; ++s) {
        sym[s] = code[s] | static_cast<uint32_t>(len[s]) << 16;
        longest = std::max(longest, len[s]);
    }
    Adler adler;
    if (4 * longest <= 57)
        put_literals<4>(w, sym, data, n, adler);
    else
        put_literals<3>(w, sym, data, n, adler);
    w.put(code[256], len[256]);
    w.finish();
    for (int k = 3; k >= 0; --k)
        *w.p++ = static_cast<uint8_t>(adler.value() >> (8 * k));
    out.resize(static_cast<size_t>(w.p - reinterpret_cast<uint8_t*>(out.data())));  // start + size
}

}  // namespace procbake
