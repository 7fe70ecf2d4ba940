#include <charconv>
#include <cmath>
#include <limits>
#include <set>

#include "job/pov.h"
#include "job/pov_sdl.h"

// POV-Ray scene templates (pov.h): the slot values and the filler of `{{…}}` sections.
namespace procbake {

namespace {

Error template_error(const std::string& what)
{
    return Error{ErrorKind::internal, "pov", "pov template: " + what};
}

using Chain = std::vector<const PovScope*>;

const PovValue* find_slot(const Chain& chain, const std::string& name)
{
    for (auto it = chain.rbegin(); it != chain.rend(); ++it)
        if (auto f = (*it)->slots.find(name); f != (*it)->slots.end())
            return &f->second;
    return nullptr;
}

const std::vector<PovScope>* find_list(const Chain& chain, const std::string& name)
{
    for (auto it = chain.rbegin(); it != chain.rend(); ++it)
        if (auto f = (*it)->lists.find(name); f != (*it)->lists.end())
            return &f->second;
    return nullptr;
}

const bool* find_flag(const Chain& chain, const std::string& name)
{
    for (auto it = chain.rbegin(); it != chain.rend(); ++it)
        if (auto f = (*it)->flags.find(name); f != (*it)->flags.end())
            return &f->second;
    return nullptr;
}

bool valid_name(std::string_view s)
{
    if (s.empty())
        return false;
    for (char c : s)
        if (!((c >= 'a' && c <= 'z') || (c >= '0' && c <= '9') || c == '_'))
            return false;
    return true;
}

// A section tag alone on its line takes its line break with it, so the output has no
// blank lines where sections were.
bool standalone(std::string_view src, size_t open, size_t close_end)
{
    bool line_start = open == 0 || src[open - 1] == '\n';
    return line_start && close_end < src.size() && src[close_end] == '\n';
}

Status render_into(std::string_view src, Chain& chain, std::string& out)
{
    size_t pos = 0;
    for (;;) {
        size_t open = src.find("{{", pos);
        if (open == std::string_view::npos) {
            out.append(src.substr(pos));
            return {};
        }
        out.append(src.substr(pos, open - pos));
        size_t close = src.find("}}", open + 2);
        if (close == std::string_view::npos)
            return template_error("unterminated tag");
        std::string_view tag = src.substr(open + 2, close - open - 2);
        size_t after = close + 2;
        if (tag.empty())
            return template_error("empty tag");
        const char kind = tag[0];
        if (kind == '/')
            return template_error("unbalanced {{" + std::string(tag) + "}}");
        if (kind != '#' && kind != '^') {
            std::string name(tag);
            const PovValue* v = valid_name(name) ? find_slot(chain, name) : nullptr;
            if (!v)
                return template_error("unknown slot \"" + name + "\"");
            auto t = v->text();
            if (!t)
                return template_error("slot " + name + ": " + t.error().message);
            out += *t;
            pos = after;
            continue;
        }
        std::string name(tag.substr(1));
        if (!valid_name(name))
            return template_error("bad section name");
        size_t body_begin = standalone(src, open, after) ? after + 1 : after;
        // Find the matching {{/name}}, counting nested sections of the same name.
        int depth = 1;
        size_t scan = after, end_open = 0, end_after = 0;
        while (depth > 0) {
            size_t o = src.find("{{", scan);
            if (o == std::string_view::npos)
                return template_error("section " + name + " is not closed");
            size_t c = src.find("}}", o + 2);
            if (c == std::string_view::npos)
                return template_error("unterminated tag");
            std::string_view t = src.substr(o + 2, c - o - 2);
            if ((t[0] == '#' || t[0] == '^') && t.substr(1) == name)
                ++depth;
            else if (t[0] == '/' && t.substr(1) == name && --depth == 0) {
                end_open = o;
                end_after = c + 2;
            }
            scan = c + 2;
        }
        std::string_view body = src.substr(body_begin, end_open - body_begin);
        pos = standalone(src, end_open, end_after) ? end_after + 1 : end_after;

        const std::vector<PovScope>* list = find_list(chain, name);
        const bool* flag = list ? nullptr : find_flag(chain, name);
        if (!list && !flag)
            return template_error("unknown section \"" + name + "\"");
        if (kind == '^') {
            if ((list && list->empty()) || (flag && !*flag))
                if (Status s = render_into(body, chain, out); !s)
                    return s;
            continue;
        }
        if (flag) {
            if (*flag)
                if (Status s = render_into(body, chain, out); !s)
                    return s;
            continue;
        }
        for (const PovScope& item : *list) {
            chain.push_back(&item);
            Status s = render_into(body, chain, out);
            chain.pop_back();
            if (!s)
                return s;
        }
    }
}

}  // namespace


namespace pov_detail {

// Every quoted string of a generated file must be one of the fixed file names the
// emitter writes: a last line of defence should a template ever change.
Status check_strings(const std::string& text, const std::set<std::string>& allowed, const std::string& file)
{
    size_t pos = 0;
    for (;;) {
        size_t a = text.find('"', pos);
        if (a == std::string::npos)
            return {};
        size_t b = text.find('"', a + 1);
        if (b == std::string::npos)
            return Error{ErrorKind::internal, "pov", file + ": unbalanced quote"};
        std::string s = text.substr(a + 1, b - a - 1);
        if (!allowed.count(s))
            return Error{ErrorKind::internal, "pov", file + ": quoted text that is not an emitted file name"};
        pos = b + 1;
    }
}

}  // namespace pov_detail

const char* to_string(PovKeyword k)
{
    switch (k) {
        case PovKeyword::red:
            return "red";
        case PovKeyword::green:
            return "green";
        case PovKeyword::blue:
            return "blue";
        case PovKeyword::repeat:
            return "repeat";
        case PovKeyword::clamp:
            return "clamp";
        case PovKeyword::mirror:
            return "mirror";
    }
    return "red";
}

PovValue PovValue::number(double v)
{
    PovValue p;
    p.m_kind = Kind::number;
    p.m_number = v;
    return p;
}

PovValue PovValue::integer(int64_t v)
{
    PovValue p;
    p.m_kind = Kind::integer;
    p.m_integer = v;
    return p;
}

PovValue PovValue::keyword(PovKeyword k)
{
    PovValue p;
    p.m_kind = Kind::keyword;
    p.m_keyword = k;
    return p;
}

Result<std::string> PovValue::text() const
{
    char buf[64];
    switch (m_kind) {
        case Kind::number: {
            if (!std::isfinite(m_number))
                return Error{ErrorKind::internal, "pov", "not a finite number"};
            // to_chars ignores the locale; 17 significant digits round-trip a double.
            auto r = std::to_chars(buf, buf + sizeof buf, m_number, std::chars_format::general, 17);
            return std::string(buf, r.ptr);
        }
        case Kind::integer: {
            auto r = std::to_chars(buf, buf + sizeof buf, m_integer);
            return std::string(buf, r.ptr);
        }
        case Kind::keyword:
            return std::string(to_string(m_keyword));
    }
    return std::string();
}

Result<std::string> render_pov_template(std::string_view source, const PovScope& root)
{
    std::string out;
    Chain chain{&root};
    if (Status s = render_into(source, chain, out); !s)
        return s.error();
    return out;
}

}  // namespace procbake
