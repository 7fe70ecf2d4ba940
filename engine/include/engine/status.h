#pragma once
/// Errors are values, never exceptions across the engine API (OpenImageIO's rule).
/// A message names the field, the value and what is allowed, e.g.
///   `interpolation.mode "cubic": must be one of nearest, bilinear, fractal`.
#include <string>
#include <utility>
#include <variant>

namespace procbake {

enum class ErrorKind {
    invalid_input,  ///< the caller's data is wrong (exit code 2, HTTP 4xx)
    too_large,  ///< a size limit was exceeded (HTTP 413)
    io,  ///< a file could not be read or written
    canceled,  ///< the caller asked to stop
    internal  ///< a bug or an unexpected failure (exit code 1, HTTP 500)
};

struct Error {
    ErrorKind kind = ErrorKind::internal;
    std::string field;  ///< dotted path of the offending field, may be empty
    std::string message;  ///< full human-readable message (already names field and value)
};

inline Error invalid(std::string field, std::string message)
{
    return Error{ErrorKind::invalid_input, std::move(field), std::move(message)};
}

/// A value or an Error.
template <typename T>
class Result {
public:
    Result(T value) : m_v(std::move(value)) {}
    Result(Error e) : m_v(std::move(e)) {}
    bool ok() const { return m_v.index() == 0; }
    explicit operator bool() const { return ok(); }
    T& value() { return std::get<0>(m_v); }
    const T& value() const { return std::get<0>(m_v); }
    T& operator*() { return value(); }
    const T& operator*() const { return value(); }
    T* operator->() { return &value(); }
    const T* operator->() const { return &value(); }
    const Error& error() const { return std::get<1>(m_v); }

private:
    std::variant<T, Error> m_v;
};

/// Success or an Error.
class Status {
public:
    Status() = default;
    Status(Error e) : m_err(std::move(e)), m_ok(false) {}
    bool ok() const { return m_ok; }
    explicit operator bool() const { return m_ok; }
    const Error& error() const { return m_err; }

private:
    Error m_err;
    bool m_ok = true;
};

}  // namespace procbake
