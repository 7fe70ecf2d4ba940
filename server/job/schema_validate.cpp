#include "job/schema_validate.h"

#include <algorithm>
#include <charconv>
#include <cmath>
#include <cstdint>
#include <optional>
#include <set>

namespace procbake {

using nlohmann::json;
using nlohmann::ordered_json;

// ---------------------------------------------------------------------------
// Message formatting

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

// ---------------------------------------------------------------------------
// Strict JSON reading

namespace {

/// Builds the DOM from nlohmann's SAX events, refusing what json::parse accepts
/// silently (duplicate keys: last one wins) or reports without a field name
/// (number overflow), and bounding the nesting depth (the rest of the server
/// walks documents recursively).
class StrictDomBuilder {
public:
    StrictDomBuilder(std::string_view root_name, int max_depth) : m_root_name(root_name), m_max_depth(max_depth) {}

    bool null() { return put(json(nullptr)) != nullptr; }
    bool boolean(bool v) { return put(json(v)) != nullptr; }
    bool number_integer(json::number_integer_t v) { return put(json(v)) != nullptr; }
    bool number_unsigned(json::number_unsigned_t v) { return put(json(v)) != nullptr; }
    bool number_float(json::number_float_t v, const std::string&) { return put(json(v)) != nullptr; }
    bool string(std::string& v) { return put(json(std::move(v))) != nullptr; }
    bool binary(json::binary_t&) { return fail(current_path(), "binary values are not JSON"); }

    bool start_object(std::size_t) { return open(json::value_t::object); }
    bool start_array(std::size_t) { return open(json::value_t::array); }
    bool end_object() { return close(); }
    bool end_array() { return close(); }

    bool key(std::string& k)
    {
        Frame& top = m_stack.back();
        top.key = k;
        if (top.node->contains(k))
            return fail(current_path(), "duplicate key");
        return true;
    }

    bool parse_error(std::size_t position, const std::string& last_token, const nlohmann::detail::exception& ex)
    {
        if (ex.id == 406) {
            // The lexer read a number that overflows a double (1e999); name the field.
            const std::string path = current_path();
            m_error = invalid(path, display(path) + " " + escape_for_message(last_token) + ": must be a finite number");
            return false;
        }
        // nlohmann's text: "[json.exception.parse_error.101] parse error at line 1, column 9: detail"
        std::string what = ex.what();
        std::string where;
        const std::string marker = "parse error at ";
        if (auto at = what.find(marker); at != std::string::npos) {
            const std::size_t from = at + marker.size();
            if (auto colon = what.find(": ", from); colon != std::string::npos) {
                where = " (" + what.substr(from, colon - from) + ")";
                what = what.substr(colon + 2);
            }
        } else if (auto bracket = what.find("] "); bracket != std::string::npos) {
            what = what.substr(bracket + 2);
        }
        m_error = invalid("", std::string(m_root_name) + ": malformed JSON at byte " + std::to_string(position) +
                                  where + ": " + escape_for_message(what, 160));
        return false;
    }

    json& root() { return m_root; }
    const std::optional<Error>& error() const { return m_error; }

private:
    struct Frame {
        json* node;
        std::string key;  ///< for objects: the member being read
    };

    std::string display(const std::string& path) const { return path.empty() ? std::string(m_root_name) : path; }

    /// Path of the value being read now (the next element of an open array).
    std::string current_path() const
    {
        std::string path;
        for (std::size_t i = 0; i < m_stack.size(); ++i) {
            const Frame& f = m_stack[i];
            const bool innermost = i + 1 == m_stack.size();
            if (f.node->is_array())
                path = index_path(path, f.node->size() - (innermost ? 0 : 1));
            else
                path = join_path(path, f.key);
        }
        return path;
    }

    bool fail(const std::string& path, const std::string& what)
    {
        m_error = invalid(path, display(path) + ": " + what);
        return false;
    }

    json* put(json&& v)
    {
        if (m_stack.empty()) {
            m_root = std::move(v);
            return &m_root;
        }
        Frame& top = m_stack.back();
        if (top.node->is_array()) {
            top.node->push_back(std::move(v));
            return &top.node->back();
        }
        // Pointers stay valid: object members live in std::map nodes, and an open array
        // is never appended to while one of its elements is still open.
        auto& obj = top.node->get_ref<json::object_t&>();
        return &obj.emplace(top.key, std::move(v)).first->second;
    }

    bool open(json::value_t type)
    {
        if (static_cast<int>(m_stack.size()) >= m_max_depth)
            return fail(current_path(), "nesting deeper than " + std::to_string(m_max_depth) + " levels");
        json* node = put(json(type));
        m_stack.push_back(Frame{node, {}});
        return true;
    }

    bool close()
    {
        m_stack.pop_back();
        return true;
    }

    std::string_view m_root_name;
    int m_max_depth;
    json m_root;
    std::vector<Frame> m_stack;
    std::optional<Error> m_error;
};

}  // namespace

Result<json> parse_json_strict(std::string_view text, std::string_view root_name, int max_depth)
{
    StrictDomBuilder builder(root_name, max_depth);
    try {
        const bool ok = json::sax_parse(text.data(), text.data() + text.size(), &builder);
        if (builder.error())
            return *builder.error();
        if (!ok)
            return invalid("", std::string(root_name) + ": malformed JSON");
    } catch (const std::exception& e) {
        return Error{ErrorKind::internal, "", std::string(root_name) + ": JSON reader failed: " + e.what()};
    }
    return std::move(builder.root());
}

// ---------------------------------------------------------------------------
// Schema compilation

namespace {

const std::set<std::string, std::less<>>& known_keywords()
{
    static const std::set<std::string, std::less<>> k = {"$schema",
                                                         "$id",
                                                         "$defs",
                                                         "$ref",
                                                         "$comment",
                                                         "title",
                                                         "description",
                                                         "default",
                                                         "examples",
                                                         "type",
                                                         "properties",
                                                         "required",
                                                         "additionalProperties",
                                                         "enum",
                                                         "const",
                                                         "minimum",
                                                         "maximum",
                                                         "exclusiveMinimum",
                                                         "exclusiveMaximum",
                                                         "minLength",
                                                         "maxLength",
                                                         "pattern",
                                                         "minItems",
                                                         "maxItems",
                                                         "uniqueItems",
                                                         "items"};
    return k;
}

bool is_type_name(const ordered_json& t)
{
    static const std::set<std::string, std::less<>> names = {"object",  "array",   "string", "number",
                                                             "integer", "boolean", "null"};
    return t.is_string() && names.count(t.get_ref<const std::string&>()) != 0;
}

const std::string kRefPrefix = "#/$defs/";

/// Checks one schema node and everything below it; collects patterns to compile.
std::optional<std::string> check_schema(const ordered_json& node, const ordered_json& root, const std::string& where,
                                        std::set<std::string>& patterns)
{
    if (!node.is_object())
        return where + ": a schema must be an object";
    for (auto it = node.begin(); it != node.end(); ++it) {
        const std::string& kw = it.key();
        const ordered_json& val = it.value();
        const std::string here = where + "/" + kw;
        if (known_keywords().count(kw) == 0)
            return here + ": keyword not supported by this validator";
        if (kw == "properties" || kw == "$defs") {
            if (!val.is_object())
                return here + ": must be an object";
            for (auto p = val.begin(); p != val.end(); ++p)
                if (auto e = check_schema(p.value(), root, here + "/" + p.key(), patterns))
                    return e;
        } else if (kw == "items") {
            if (auto e = check_schema(val, root, here, patterns))
                return e;
        } else if (kw == "$ref") {
            if (!val.is_string() || val.get_ref<const std::string&>().rfind(kRefPrefix, 0) != 0)
                return here + ": only local \"#/$defs/NAME\" references are supported";
            const std::string name = val.get<std::string>().substr(kRefPrefix.size());
            if (!root.contains("$defs") || !root["$defs"].contains(name))
                return here + ": unresolved reference";
        } else if (kw == "type") {
            if (val.is_array()) {
                for (const auto& t : val)
                    if (!is_type_name(t))
                        return here + ": unknown type";
            } else if (!is_type_name(val)) {
                return here + ": unknown type";
            }
        } else if (kw == "required") {
            if (!val.is_array())
                return here + ": must be an array";
            for (const auto& r : val)
                if (!r.is_string())
                    return here + ": entries must be strings";
        } else if (kw == "additionalProperties" || kw == "uniqueItems") {
            // A schema-valued additionalProperties is legal JSON Schema, but this
            // validator only implements the closed/open switch.
            if (!val.is_boolean())
                return here + ": only true or false is supported";
        } else if (kw == "enum") {
            if (!val.is_array() || val.empty())
                return here + ": must be a non-empty array";
        } else if (kw == "minimum" || kw == "maximum" || kw == "exclusiveMinimum" || kw == "exclusiveMaximum") {
            if (!val.is_number())
                return here + ": must be a number";
        } else if (kw == "minLength" || kw == "maxLength" || kw == "minItems" || kw == "maxItems") {
            if (!val.is_number_unsigned() && !(val.is_number_integer() && val.get<int64_t>() >= 0))
                return here + ": must be a non-negative integer";
        } else if (kw == "pattern") {
            if (!val.is_string())
                return here + ": must be a string";
            patterns.insert(val.get<std::string>());
        }
    }
    return std::nullopt;
}

}  // namespace

Result<SchemaValidator> SchemaValidator::compile(std::string_view schema_text)
{
    SchemaValidator v;
    try {
        v.m_schema = ordered_json::parse(schema_text.begin(), schema_text.end());
    } catch (const std::exception& e) {
        return Error{ErrorKind::internal, "schema", std::string("schema: not valid JSON: ") + e.what()};
    }
    std::set<std::string> patterns;
    if (auto e = check_schema(v.m_schema, v.m_schema, "#", patterns))
        return Error{ErrorKind::internal, "schema", "schema: " + *e};
    for (const std::string& p : patterns) {
        try {
            v.m_patterns.emplace(p, std::regex(p, std::regex::ECMAScript));
        } catch (const std::regex_error& e) {
            return Error{ErrorKind::internal, "schema", "schema: bad pattern " + p + ": " + e.what()};
        }
    }
    return v;
}

// ---------------------------------------------------------------------------
// Validation

namespace {

/// JSON Schema equality: numbers compare by value (1 == 1.0), containers deeply.
bool json_equal(const ordered_json& a, const json& b)
{
    if (a.is_number() && b.is_number()) {
        // long double holds every int64/uint64 exactly on the platforms we build for.
        const auto as_ld = [](const auto& n) -> long double {
            if (n.is_number_unsigned())
                return static_cast<long double>(n.template get<uint64_t>());
            if (n.is_number_integer())
                return static_cast<long double>(n.template get<int64_t>());
            return static_cast<long double>(n.template get<double>());
        };
        return as_ld(a) == as_ld(b);
    }
    if (a.is_string() && b.is_string())
        return a.get_ref<const std::string&>() == b.get_ref<const std::string&>();
    if (a.is_boolean() && b.is_boolean())
        return a.get<bool>() == b.get<bool>();
    if (a.is_null() && b.is_null())
        return true;
    if (a.is_array() && b.is_array()) {
        if (a.size() != b.size())
            return false;
        for (std::size_t i = 0; i < a.size(); ++i)
            if (!json_equal(a[i], b[i]))
                return false;
        return true;
    }
    if (a.is_object() && b.is_object()) {
        if (a.size() != b.size())
            return false;
        for (auto it = a.begin(); it != a.end(); ++it) {
            auto f = b.find(it.key());
            if (f == b.end() || !json_equal(it.value(), *f))
                return false;
        }
        return true;
    }
    return false;
}

/// A schema literal (enum entry, bound) as a message shows it: strings unquoted.
std::string literal_text(const ordered_json& v)
{
    if (v.is_string())
        return v.get<std::string>();
    if (v.is_number_float())
        return format_number(v.get<double>());
    return v.dump();
}

bool is_integral(const json& v)
{
    if (v.is_number_integer() || v.is_number_unsigned())
        return true;
    if (!v.is_number_float())
        return false;
    const double x = v.get<double>();
    return std::isfinite(x) && x == std::floor(x);
}

bool has_type(const json& v, const std::string& t)
{
    if (t == "object")
        return v.is_object();
    if (t == "array")
        return v.is_array();
    if (t == "string")
        return v.is_string();
    if (t == "boolean")
        return v.is_boolean();
    if (t == "null")
        return v.is_null();
    if (t == "number")
        return v.is_number();
    if (t == "integer")
        return is_integral(v);
    return false;
}

std::string with_article(const std::string& t)
{
    if (t == "null")
        return "null";
    const bool vowel = t[0] == 'a' || t[0] == 'i' || t[0] == 'o';
    return (vowel ? "an " : "a ") + t;
}

std::size_t utf8_length(const std::string& s)
{
    std::size_t n = 0;
    for (unsigned char c : s)
        n += (c & 0xC0) != 0x80;
    return n;
}

struct Walker {
    const ordered_json& root;
    const std::map<std::string, std::regex>& patterns;
    std::vector<Error>& errors;
    std::size_t max_errors;

    bool full() const { return errors.size() >= max_errors; }

    void report(const std::string& path, const json* value, const std::string& what)
    {
        if (full())
            return;
        std::string msg = display_path(path);
        if (value)
            msg += " " + describe_value(*value);
        msg += ": " + what;
        errors.push_back(invalid(path, std::move(msg)));
    }

    void walk(const ordered_json& schema, const json& v, const std::string& path, int depth)
    {
        if (full())
            return;
        if (depth > 64) {
            report(path, nullptr, "schema references nest too deeply");
            return;
        }
        if (auto ref = schema.find("$ref"); ref != schema.end()) {
            const std::string name = ref->get<std::string>().substr(kRefPrefix.size());
            walk(root.at("$defs").at(name), v, path, depth + 1);
        }
        if (!check_type(schema, v, path))
            return;

        if (auto e = schema.find("enum"); e != schema.end()) {
            bool found = false;
            std::string names;
            std::vector<std::string> strings;
            for (const auto& c : *e) {
                found = found || json_equal(c, v);
                names += (names.empty() ? "" : ", ") + literal_text(c);
                if (c.is_string())
                    strings.push_back(c.get<std::string>());
            }
            const std::string hint = v.is_string() ? closest_name(v.get<std::string>(), strings) : "";
            if (!found)
                report(path, &v, (hint.empty() ? "" : "did you mean \"" + hint + "\"? ") + "must be one of " + names);
        }
        if (auto c = schema.find("const"); c != schema.end() && !json_equal(*c, v))
            report(path, &v, "must be " + literal_text(*c));
        if (v.is_number())
            check_range(schema, v, path);
        if (v.is_string())
            check_string(schema, v, path);
        if (v.is_array())
            check_array(schema, v, path, depth);
        if (v.is_object())
            check_object(schema, v, path, depth);
    }

    /// False when the value has the wrong type (the other keywords would only add noise).
    bool check_type(const ordered_json& schema, const json& v, const std::string& path)
    {
        auto t = schema.find("type");
        if (t == schema.end())
            return true;
        std::vector<std::string> types;
        if (t->is_array())
            for (const auto& e : *t)
                types.push_back(e.get<std::string>());
        else
            types.push_back(t->get<std::string>());
        bool numeric = false;
        for (const auto& name : types)
            numeric = numeric || name == "number" || name == "integer";
        if (numeric && v.is_number_float() && !std::isfinite(v.get<double>())) {
            report(path, &v, "must be a finite number");
            return false;
        }
        for (const auto& name : types)
            if (has_type(v, name))
                return true;
        std::string allowed;
        for (std::size_t i = 0; i < types.size(); ++i)
            allowed += (i == 0 ? "" : " or ") + with_article(types[i]);
        report(path, &v, "must be " + allowed);
        return false;
    }

    void check_range(const ordered_json& schema, const json& v, const std::string& path)
    {
        const double x = v.get<double>();
        if (!std::isfinite(x)) {
            report(path, &v, "must be a finite number");
            return;
        }
        const ordered_json* lo = nullptr;
        const ordered_json* hi = nullptr;
        bool lo_open = false, hi_open = false, bad = false;
        if (auto m = schema.find("minimum"); m != schema.end()) {
            lo = &*m;
            bad = bad || x < m->get<double>();
        }
        if (auto m = schema.find("exclusiveMinimum"); m != schema.end()) {
            if (!lo || m->get<double>() >= lo->get<double>()) {
                lo = &*m;
                lo_open = true;
            }
            bad = bad || x <= m->get<double>();
        }
        if (auto m = schema.find("maximum"); m != schema.end()) {
            hi = &*m;
            bad = bad || x > m->get<double>();
        }
        if (auto m = schema.find("exclusiveMaximum"); m != schema.end()) {
            if (!hi || m->get<double>() <= hi->get<double>()) {
                hi = &*m;
                hi_open = true;
            }
            bad = bad || x >= m->get<double>();
        }
        if (!bad)
            return;
        std::string allowed;
        if (lo && hi)
            allowed = "must be in " + std::string(lo_open ? "(" : "[") + literal_text(*lo) + ", " + literal_text(*hi) +
                      (hi_open ? ")" : "]");
        else if (lo)
            allowed = std::string("must be ") + (lo_open ? "> " : ">= ") + literal_text(*lo);
        else
            allowed = std::string("must be ") + (hi_open ? "< " : "<= ") + literal_text(*hi);
        report(path, &v, allowed);
    }

    void check_string(const ordered_json& schema, const json& v, const std::string& path)
    {
        const std::string& s = v.get_ref<const std::string&>();
        const std::size_t n = utf8_length(s);
        bool too_short = false, too_long = false;
        std::size_t min_len = 0, max_len = 0;
        if (auto m = schema.find("minLength"); m != schema.end()) {
            min_len = m->get<std::size_t>();
            too_short = n < min_len;
        }
        if (auto m = schema.find("maxLength"); m != schema.end()) {
            max_len = m->get<std::size_t>();
            too_long = n > max_len;
        }
        if (auto p = schema.find("pattern"); p != schema.end()) {
            // With a pattern, its message says more than a length; a too-long string is
            // never handed to std::regex (its matcher recurses per character).
            const std::string& pat = p->get_ref<const std::string&>();
            if (too_short || too_long || !std::regex_search(s, patterns.at(pat))) {
                std::string what = "must match " + pat;
                if (auto ex = schema.find("examples"); ex != schema.end() && ex->is_array() && !ex->empty())
                    what += ", e.g. " + (*ex)[0].dump();
                report(path, &v, what);
            }
            return;
        }
        if (too_short)
            report(path, &v,
                   min_len == 1 ? std::string("must not be empty")
                                : "must be at least " + std::to_string(min_len) + " characters long");
        if (too_long)
            report(path, &v, "must be at most " + std::to_string(max_len) + " characters long");
    }

    void check_array(const ordered_json& schema, const json& v, const std::string& path, int depth)
    {
        const std::size_t n = v.size();
        std::size_t min_items = 0;
        std::size_t max_items = SIZE_MAX;
        if (auto m = schema.find("minItems"); m != schema.end())
            min_items = m->get<std::size_t>();
        if (auto m = schema.find("maxItems"); m != schema.end())
            max_items = m->get<std::size_t>();
        const std::string has = " (has " + std::to_string(n) + ")";
        const auto items = [](std::size_t k) { return std::to_string(k) + (k == 1 ? " item" : " items"); };
        if (n < min_items || n > max_items) {
            if (min_items == max_items)
                report(path, nullptr, "must have exactly " + items(min_items) + has);
            else if (n < min_items)
                report(path, nullptr, "must have at least " + items(min_items) + has);
            else
                report(path, nullptr, "must have at most " + items(max_items) + has);
            // An oversized array is not worth walking: the request is wrong already.
            if (n > max_items)
                return;
        }
        if (auto item = schema.find("items"); item != schema.end())
            for (std::size_t i = 0; i < n && !full(); ++i)
                walk(*item, v[i], index_path(path, i), depth + 1);
        if (auto u = schema.find("uniqueItems"); u != schema.end() && u->get<bool>()) {
            // Ordered set: O(n log n) even for a hostile array.
            const auto less = [](const json* a, const json* b) { return *a < *b; };
            std::map<const json*, std::size_t, decltype(less)> seen(less);
            for (std::size_t i = 0; i < n && !full(); ++i) {
                if (v[i].is_number_float() && !std::isfinite(v[i].get<double>()))
                    continue;  // NaN breaks ordering
                auto [it, fresh] = seen.emplace(&v[i], i);
                if (!fresh)
                    report(index_path(path, i), &v[i], "duplicate of " + index_path(path, it->second));
            }
        }
    }

    void check_object(const ordered_json& schema, const json& v, const std::string& path, int depth)
    {
        const auto props = schema.find("properties");
        if (auto req = schema.find("required"); req != schema.end())
            for (const auto& r : *req)
                if (!v.contains(r.get<std::string>()))
                    report(join_path(path, r.get<std::string>()), nullptr, "required key is missing");
        if (auto ap = schema.find("additionalProperties"); ap != schema.end() && !ap->get<bool>()) {
            for (auto it = v.begin(); it != v.end() && !full(); ++it) {
                if (props != schema.end() && props->contains(it.key()))
                    continue;
                std::string allowed;
                std::vector<std::string> keys;
                if (props != schema.end())
                    for (auto p = props->begin(); p != props->end(); ++p) {
                        allowed += (allowed.empty() ? "" : ", ") + p.key();
                        keys.push_back(p.key());
                    }
                const std::string hint = closest_name(it.key(), keys);
                report(join_path(path, it.key()), nullptr,
                       allowed.empty() ? std::string("unknown key; no keys are allowed here")
                                       : "unknown key; " + (hint.empty() ? "" : "did you mean \"" + hint + "\"? ") +
                                             "allowed keys: " + allowed);
            }
        }
        if (props == schema.end())
            return;
        for (auto p = props->begin(); p != props->end() && !full(); ++p) {
            auto member = v.find(p.key());
            if (member != v.end())
                walk(p.value(), *member, join_path(path, p.key()), depth + 1);
        }
    }
};

}  // namespace

std::vector<Error> SchemaValidator::validate(const json& doc, std::size_t max_errors) const
{
    std::vector<Error> errors;
    if (max_errors == 0)
        return errors;
    Walker w{m_schema, m_patterns, errors, max_errors};
    w.walk(m_schema, doc, "", 0);
    return errors;
}

}  // namespace procbake
