#pragma once
/// The tuning page (clients/web) served by procbaked at `/`: a fixed set of files embedded
/// at build time (clients/web/embed.cmake), looked up by exact name — no file system access,
/// so no path can escape. Public (no token): the page asks for the token itself and sends it
/// on its /v1 calls. No httplib here: serve_static() works on any response type with
/// set_header() and set_content(), so routes.cpp needs one line (see docs/clients.md).
#include <cstddef>
#include <string>
#include <string_view>

namespace procbake {

struct EmbeddedFile {
    const char* name;  ///< "index.html", "app.js", "style.css", "sample/texture.png"
    const unsigned char* data;
    std::size_t size;
};
extern const EmbeddedFile kWebFiles[];  ///< ends with {nullptr, nullptr, 0}

/// The embedded file for a URL path ("/" is index.html); nullptr when there is none.
const EmbeddedFile* find_static_file(std::string_view url_path);

/// Content-Type from the file name's extension.
const char* static_content_type(std::string_view name);

/// Answers a GET for a page file: headers (no-cache, nosniff, a same-origin content security
/// policy) and the bytes. False when the path names no page file (answer 404).
template <typename Response>
bool serve_static(std::string_view url_path, Response& res)
{
    const EmbeddedFile* f = find_static_file(url_path);
    if (!f)
        return false;
    res.set_header("Cache-Control", "no-cache");
    res.set_header("X-Content-Type-Options", "nosniff");
    res.set_header("Content-Security-Policy",
                   "default-src 'self'; img-src 'self' blob: data:; connect-src 'self' blob:; script-src 'self'; "
                   "style-src 'self'; "
                   "frame-ancestors 'none'");
    res.set_content(std::string(reinterpret_cast<const char*>(f->data), f->size), static_content_type(f->name));
    return true;
}

}  // namespace procbake
