#include "job/messages.h"

#include <algorithm>
#include <charconv>
#include <cmath>
#include <cstdint>

namespace procbake {

using nlohmann::json;

namespace {

/// Decodes one UTF-8 sequence at s[i]; returns its length, or 0 when the byte at s[i]
/// does not start a valid, shortest-form sequence.
std::size_t decode_utf8(std::string_view s, std::size_t i, uint32_t* cp)
{
    const auto byte = [&](std::size_t k) { return static_cast<unsigned char>(s[k]); };
    const unsigned char b0 = byte(i);
    std::size_t len = 0;
    uint32_t c = 0;
    if (b0 < 0x80) {
        *cp = b0;
        return 1;
    } else if (b0 >= 0xC2 && b0 <= 0xDF) {
        len = 2;
        c = b0 & 0x1F;
    } else if (b0 >= 0xE0 && b0 <= 0xEF) {
        len = 3;
        c = b0 & 0x0F;
    } else if (b0 >= 0xF0 && b0 <= 0xF4) {
        len = 4;
        c = b0 & 0x07;
    } else {
        return 0;
    }
    if (i + len > s.size())
        return 0;
    for (std::size_t k = 1; k < len; ++k) {
        if ((byte(i + k) & 0xC0) != 0x80)
            return 0;
        c = (c << 6) | (byte(i + k) & 0x3F);
    }
    // Reject overlong forms, surrogates and code points past U+10FFFF.
    static constexpr uint32_t kMinForLength[5] = {0, 0, 0x80, 0x800, 0x10000};
    if (c < kMinForLength[len] || (c >= 0xD800 && c <= 0xDFFF) || c > 0x10FFFF)
        return 0;
    *cp = c;
    return len;
}

/// Code points that must not reach a terminal, a log line or a browser verbatim:
/// C0/C1 controls, DEL, line separators, bidi overrides (they can disguise a message).
bool needs_escape(uint32_t cp)
{
    return cp < 0x20 || (cp >= 0x7F && cp <= 0x9F) || cp == 0x2028 || cp == 0x2029 || (cp >= 0x202A && cp <= 0x202E) ||
           (cp >= 0x2066 && cp <= 0x2069) || cp == 0x200E || cp == 0x200F || cp == 0xFEFF;
}

void append_hex(std::string& out, const char* prefix, uint32_t v, int digits)
{
    static constexpr char kHex[] = "0123456789abcdef";
    out += prefix;
    for (int k = digits - 1; k >= 0; --k)
        out += kHex[(v >> (4 * k)) & 0xF];
}

std::string escape_impl(std::string_view s, std::size_t max_chars, bool quoted)
{
    std::string out;
    std::size_t shown = 0;
    std::size_t i = 0;
    while (i < s.size()) {
        if (shown >= max_chars) {
            out += "...";
            break;
        }
        uint32_t cp = 0;
        const std::size_t len = decode_utf8(s, i, &cp);
        if (len == 0) {
            append_hex(out, "\\x", static_cast<unsigned char>(s[i]), 2);
            i += 1;
        } else {
            switch (cp) {
                case '"':
                    out += quoted ? "\\\"" : "\"";
                    break;
                case '\\':
                    out += "\\\\";
                    break;
                case '\n':
                    out += "\\n";
                    break;
                case '\r':
                    out += "\\r";
                    break;
                case '\t':
                    out += "\\t";
                    break;
                default:
                    if (needs_escape(cp))
                        append_hex(out, "\\u", cp, 4);
                    else
                        out.append(s.substr(i, len));
            }
            i += len;
        }
        ++shown;
    }
    return out;
}

void describe_into(const json& v, std::string& out, std::size_t budget)
{
    if (out.size() >= budget) {
        out += "...";
        return;
    }
    const std::size_t left = budget - out.size();
    switch (v.type()) {
        case json::value_t::null:
            out += "null";
            break;
        case json::value_t::boolean:
            out += v.get<bool>() ? "true" : "false";
            break;
        case json::value_t::number_integer:
            out += std::to_string(v.get<int64_t>());
            break;
        case json::value_t::number_unsigned:
            out += std::to_string(v.get<uint64_t>());
            break;
        case json::value_t::number_float:
            out += format_number(v.get<double>());
            break;
        case json::value_t::string:
            out += quote_for_message(v.get_ref<const std::string&>(), left);
            break;
        case json::value_t::array: {
            out += '[';
            bool first = true;
            for (const json& e : v) {
                if (!first)
                    out += ", ";
                first = false;
                if (out.size() >= budget) {
                    out += "...";
                    break;
                }
                describe_into(e, out, budget);
            }
            out += ']';
            break;
        }
        case json::value_t::object: {
            out += '{';
            bool first = true;
            for (auto it = v.begin(); it != v.end(); ++it) {
                if (!first)
                    out += ", ";
                first = false;
                if (out.size() >= budget) {
                    out += "...";
                    break;
                }
                out += quote_for_message(it.key(), budget - out.size());
                out += ": ";
                describe_into(it.value(), out, budget);
            }
            out += '}';
            break;
        }
        default:
            out += "<binary>";
            break;
    }
}

}  // namespace

std::string escape_for_message(std::string_view s, std::size_t max_chars)
{
    return escape_impl(s, max_chars, false);
}

std::string quote_for_message(std::string_view s, std::size_t max_chars)
{
    return '"' + escape_impl(s, max_chars, true) + '"';
}

std::string format_number(double x)
{
    char buf[64];
    std::to_chars_result r;
    // std::to_chars ignores the C locale (a "0,5" would confuse every reader) and its
    // shortest form reads back exactly.
    if (std::isfinite(x) && x == std::floor(x) && std::fabs(x) < 1e15)
        r = std::to_chars(buf, buf + sizeof buf, x, std::chars_format::fixed);
    else
        r = std::to_chars(buf, buf + sizeof buf, x);
    return std::string(buf, r.ptr);
}

std::string describe_value(const json& v, std::size_t max_chars)
{
    std::string out;
    describe_into(v, out, max_chars);
    return out;
}

std::string join_path(const std::string& parent, std::string_view key)
{
    std::string k = escape_for_message(key);
    return parent.empty() ? k : parent + "." + k;
}

std::string index_path(const std::string& parent, std::size_t index)
{
    return parent + "[" + std::to_string(index) + "]";
}

std::string display_path(const std::string& path)
{
    return path.empty() ? std::string("job") : path;
}

std::string closest_name(std::string_view word, const std::vector<std::string>& names)
{
    // Levenshtein distance with one rolling row; words are short keys, so O(n·m) is nothing.
    const auto lower = [](char ch) { return ch >= 'A' && ch <= 'Z' ? static_cast<char>(ch - 'A' + 'a') : ch; };
    const auto distance = [&](std::string_view a, std::string_view b) {
        std::vector<std::size_t> row(b.size() + 1);
        for (std::size_t k = 0; k <= b.size(); ++k)
            row[k] = k;
        for (std::size_t i = 1; i <= a.size(); ++i) {
            std::size_t diag = row[0];
            row[0] = i;
            for (std::size_t k = 1; k <= b.size(); ++k) {
                const std::size_t up = row[k];
                row[k] = std::min({row[k] + 1, row[k - 1] + 1, diag + (lower(a[i - 1]) == lower(b[k - 1]) ? 0 : 1)});
                diag = up;
            }
        }
        return row[b.size()];
    };
    if (word.empty() || word.size() > 64)
        return "";
    const std::size_t limit = word.size() <= 4 ? 1 : word.size() <= 8 ? 2 : 3;
    std::string best;
    std::size_t best_d = limit + 1;
    bool tie = false;
    for (const auto& n : names) {
        const std::size_t d = distance(word, n);
        if (d < best_d) {
            best_d = d;
            best = n;
            tie = false;
        } else if (d == best_d) {
            tie = true;
        }
    }
    return best_d <= limit && !tie ? best : "";
}

}  // namespace procbake
