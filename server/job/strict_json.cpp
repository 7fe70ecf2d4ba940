#include "job/strict_json.h"

#include <optional>
#include <vector>

#include "job/messages.h"

namespace procbake {

using nlohmann::json;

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

}  // namespace procbake
