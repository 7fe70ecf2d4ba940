#include "static_files.h"

namespace procbake {

const EmbeddedFile* find_static_file(std::string_view url_path)
{
    if (url_path.empty() || url_path.front() != '/')
        return nullptr;
    std::string_view name = url_path.substr(1);
    if (name.empty())
        name = "index.html";
    for (const EmbeddedFile* f = kWebFiles; f->name; ++f)
        if (name == f->name)
            return f;
    return nullptr;
}

const char* static_content_type(std::string_view name)
{
    auto ends = [&](std::string_view ext) {
        return name.size() >= ext.size() && name.substr(name.size() - ext.size()) == ext;
    };
    if (ends(".html"))
        return "text/html; charset=utf-8";
    if (ends(".js"))
        return "text/javascript; charset=utf-8";
    if (ends(".css"))
        return "text/css; charset=utf-8";
    if (ends(".png"))
        return "image/png";
    return "application/octet-stream";
}

}  // namespace procbake
