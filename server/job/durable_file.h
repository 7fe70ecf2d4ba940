#pragma once
/// Durable files: every artifact and record goes temp → fsync → rename → fsync(dir), so a
/// file under its final name is complete; sha256 and content types of what was written.
/// Errors are ErrorKind::io values naming the file; nothing here throws.
#include <cstdint>
#include <filesystem>
#include <set>
#include <string>
#include <vector>

#include "engine/image.h"
#include "engine/image_io.h"
#include "engine/status.h"

namespace procbake {

/// Writes bytes to dir/name atomically: a temporary file in the same folder, fsync,
/// rename, fsync of the folder. Creates intermediate folders of `name`.
Status write_file_atomic(const std::string& dir, const std::string& name, const std::string& bytes);

/// A fresh temporary name beside `final_path` (hidden, unique in this process).
std::string temp_name(const std::filesystem::path& final_path);

/// Moves a finished temporary file into place: fsync(file) → rename → fsync(dir). On
/// failure the temporary file is removed.
Status commit_temp(const std::string& tmp, const std::filesystem::path& final_path);

/// fsync of a file or (directory = true) a folder.
Status fsync_path(const std::string& path, bool directory);

/// sha256 of a file's content (lowercase hex); empty on read failure.
std::string sha256_file(const std::string& path);
std::string sha256_hex(const std::string& bytes);

/// Content-Type of an artifact name, from its extension.
std::string content_type_of(const std::string& name);

struct ArtifactInfo {
    std::string name;  ///< relative to the output folder, e.g. "refined.exr", "pov/verify.pov"
    int64_t bytes = 0;
    std::string sha256;  ///< lowercase hex
    std::string content_type;
    std::string colorspace;  ///< linear, srgb, data, or "" for non-images
};

/// Writes artifacts durably into `dir` and lists each (size, sha256 read back from disk)
/// in the order written.
struct ArtifactWriter {
    std::filesystem::path dir;
    std::vector<ArtifactInfo> artifacts;
    const std::set<std::string>* prewritten = nullptr;  ///< already in `dir` (streamed): listed, not written

    Status image(const std::string& name, const Image& img, FileFormat format, ColorSpace cs);
    Status bytes(const std::string& name, const std::string& data, const std::string& colorspace = "");
    /// Lists dir/name, which is already durable.
    Status record(const std::string& name, const std::string& colorspace);
};

}  // namespace procbake
