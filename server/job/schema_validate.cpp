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
