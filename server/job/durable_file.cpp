#include "job/durable_file.h"

#include <fcntl.h>
#include <openssl/evp.h>
#include <unistd.h>

#include <atomic>
#include <fstream>

namespace procbake {

namespace fs = std::filesystem;

namespace {

std::string hex(const unsigned char* d, size_t n)
{
    static const char* digits = "0123456789abcdef";
    std::string s(n * 2, '0');
    for (size_t i = 0; i < n; ++i) {
        s[2 * i] = digits[d[i] >> 4];
        s[2 * i + 1] = digits[d[i] & 15];
    }
    return s;
}

Status io_error(const std::string& what)
{
    return Error{ErrorKind::io, "", what};
}

}  // namespace

Status fsync_path(const std::string& path, bool directory)
{
    int fd = ::open(path.c_str(), directory ? (O_RDONLY | O_DIRECTORY) : O_RDONLY);
    if (fd < 0)
        return io_error("cannot open for fsync: " + fs::path(path).filename().string());
    int rc = ::fsync(fd);
    ::close(fd);
    if (rc != 0)
        return io_error("fsync failed: " + fs::path(path).filename().string());
    return {};
}

std::string temp_name(const fs::path& final_path)
{
    static std::atomic<uint64_t> counter{0};
    return (final_path.parent_path() / ("." + final_path.filename().string() + ".tmp-" + std::to_string(::getpid()) +
                                        "-" + std::to_string(counter.fetch_add(1))))
        .string();
}

Status commit_temp(const std::string& tmp, const fs::path& final_path)
{
    if (Status s = fsync_path(tmp, false); !s) {
        std::error_code ec;
        fs::remove(tmp, ec);
        return s;
    }
    std::error_code ec;
    fs::rename(tmp, final_path, ec);
    if (ec) {
        fs::remove(tmp, ec);
        return io_error("cannot rename into place: " + final_path.filename().string());
    }
    return fsync_path(final_path.parent_path().string(), true);
}

std::string sha256_hex(const std::string& bytes)
{
    unsigned char md[EVP_MAX_MD_SIZE];
    unsigned int len = 0;
    EVP_Digest(bytes.data(), bytes.size(), md, &len, EVP_sha256(), nullptr);
    return hex(md, len);
}

std::string sha256_file(const std::string& path)
{
    std::ifstream f(path, std::ios::binary);
    if (!f)
        return {};
    EVP_MD_CTX* ctx = EVP_MD_CTX_new();
    EVP_DigestInit_ex(ctx, EVP_sha256(), nullptr);
    std::vector<char> buf(1 << 16);
    while (f) {
        f.read(buf.data(), static_cast<std::streamsize>(buf.size()));
        if (f.gcount() > 0)
            EVP_DigestUpdate(ctx, buf.data(), static_cast<size_t>(f.gcount()));
    }
    unsigned char md[EVP_MAX_MD_SIZE];
    unsigned int len = 0;
    EVP_DigestFinal_ex(ctx, md, &len);
    EVP_MD_CTX_free(ctx);
    return hex(md, len);
}

std::string content_type_of(const std::string& name)
{
    std::string ext = fs::path(name).extension().string();
    if (ext == ".png")
        return "image/png";
    if (ext == ".exr")
        return "image/x-exr";
    if (ext == ".json")
        return "application/json";
    if (ext == ".pov" || ext == ".ini" || ext == ".inc" || ext == ".txt")
        return "text/plain; charset=utf-8";
    return "application/octet-stream";
}

Status write_file_atomic(const std::string& dir, const std::string& name, const std::string& bytes)
{
    fs::path final_path = fs::path(dir) / name;
    std::error_code ec;
    fs::create_directories(final_path.parent_path(), ec);
    std::string tmp = temp_name(final_path);
    {
        std::ofstream f(tmp, std::ios::binary | std::ios::trunc);
        if (!f)
            return io_error("cannot create " + name);
        f.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
        f.flush();
        if (!f) {
            f.close();
            fs::remove(tmp, ec);
            return io_error("cannot write " + name);
        }
    }
    return commit_temp(tmp, final_path);
}

Status ArtifactWriter::image(const std::string& name, const Image& img, FileFormat format, ColorSpace cs)
{
    if (prewritten && prewritten->count(name))
        return record(name, to_string(cs));
    fs::path final_path = dir / name;
    std::error_code ec;
    fs::create_directories(final_path.parent_path(), ec);
    std::string tmp = temp_name(final_path);
    if (Status s = write_image(tmp, img, format, cs); !s) {
        fs::remove(tmp, ec);
        return s;
    }
    if (Status s = commit_temp(tmp, final_path); !s)
        return s;
    return record(name, to_string(cs));
}

Status ArtifactWriter::bytes(const std::string& name, const std::string& data, const std::string& colorspace)
{
    if (Status s = write_file_atomic(dir.string(), name, data); !s)
        return s;
    return record(name, colorspace);
}

Status ArtifactWriter::record(const std::string& name, const std::string& colorspace)
{
    ArtifactInfo a;
    a.name = name;
    fs::path p = dir / name;
    std::error_code ec;
    a.bytes = static_cast<int64_t>(fs::file_size(p, ec));
    a.sha256 = sha256_file(p.string());
    if (ec || a.sha256.empty())
        return io_error("cannot read back artifact " + name);
    a.content_type = content_type_of(name);
    a.colorspace = colorspace;
    artifacts.push_back(a);
    return {};
}

}  // namespace procbake
