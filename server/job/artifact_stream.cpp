#include "job/artifact_stream.h"

#include <algorithm>
#include <exception>
#include <filesystem>
#include <thread>

#include "job/durable_file.h"

namespace procbake {

namespace fs = std::filesystem;

std::vector<ImageArtifact> image_artifacts(const Job& job, int out_w, int out_h)
{
    static const ImageArtifact kAll[] = {{"refined.exr", 0, FileFormat::exr_half, ColorSpace::linear},
                                         {"refined.png", 0, FileFormat::png16, ColorSpace::srgb},
                                         {"height.exr", 1, FileFormat::exr_float, ColorSpace::data},
                                         {"height.png", 1, FileFormat::png16, ColorSpace::data},
                                         {"normal.png", 2, FileFormat::png16, ColorSpace::data},
                                         {"normal.exr", 2, FileFormat::exr_half, ColorSpace::data}};
    const unsigned formats = resolved_formats(job.output, out_w, out_h);
    const bool wanted[3] = {job.outputs.refined, job.outputs.height, job.outputs.normal};
    std::vector<ImageArtifact> out;
    for (const auto& a : kAll)
        if (wanted[a.plane] && (formats & (a.format == FileFormat::png16 ? kFormatPng : kFormatExr)))
            out.push_back(a);
    return out;
}

Status ArtifactStream::named(const File& f, const Status& s) const
{
    // The writer's message names its field ("output: cannot write the openexr image: …");
    // say which file instead.
    std::string msg = s.error().message;
    const std::string field = s.error().field + ": ";
    if (msg.rfind(field, 0) == 0)
        msg.erase(0, field.size());
    return Error{s.error().kind, s.error().field, std::string(f.a.name) + ": " + msg};
}

Status ArtifactStream::open(const Job& job, const std::string& out_dir, int out_w, int out_h,
                            std::array<int, 3> channels, bool keep_refined)
{
    abandon();
    m_files.clear();
    m_committed.clear();
    m_dir = out_dir;
    m_width = out_w;
    m_channels = channels;
    std::error_code ec;
    fs::create_directories(out_dir, ec);
    if (ec)
        return Error{ErrorKind::io, "out", "cannot create the output folder"};
    for (const auto& a : image_artifacts(job, out_w, out_h)) {
        if (channels[a.plane] < 1) {
            abandon();
            return Error{ErrorKind::io, "out", std::string(a.name) + ": no such plane to write"};
        }
        m_files.push_back({a, temp_name(fs::path(out_dir) / a.name), {}});
        File& f = m_files.back();
        if (Status s = f.out.open(f.tmp, out_w, out_h, channels[a.plane], a.format, a.colorspace); !s) {
            abandon();
            return named(f, s);
        }
    }
    // Not zero-filled: write_rows copies every row in before take_refined() is called
    // (a stream is committed only after all its rows; huge buffers skip the memset).
    m_refined = keep_refined ? Image(out_w, out_h, channels[0], ColorSpace::linear, Image::uninitialized) : Image();
    return {};
}

Status ArtifactStream::write_rows(size_t i, int y0, int y1, const float* rows)
{
    File& f = m_files[i];
    if (Status s = f.out.write_rows(y0, y1, rows); !s)
        return named(f, s);
    return {};
}

Status ArtifactStream::write_rows(int y0, int y1, const std::array<const float*, 3>& planes, bool file_per_thread)
{
    if (!m_refined.empty() && planes[0])
        std::copy(planes[0], planes[0] + size_t(y1 - y0) * m_width * m_channels[0], m_refined.at(0, y0));
    std::vector<Status> st(m_files.size());
    auto write_one = [&](size_t i) {
        try {
            st[i] = write_rows(i, y0, y1, planes[m_files[i].a.plane]);
        } catch (const std::exception& e) {
            st[i] = Error{ErrorKind::internal, m_files[i].a.name, std::string(m_files[i].a.name) + ": " + e.what()};
        }
    };
    std::vector<std::thread> pool;
    size_t started = 1;
    if (file_per_thread) {
        try {
            for (; started < m_files.size(); ++started)
                pool.emplace_back(write_one, started);
        } catch (const std::exception&) {
        }
    }
    if (!m_files.empty())
        write_one(0);
    for (size_t i = started; i < m_files.size(); ++i)
        write_one(i);
    for (auto& th : pool)
        th.join();
    for (auto& s : st)
        if (!s)
            return s;
    return {};
}

Status ArtifactStream::commit_all()
{
    for (auto& f : m_files) {
        Status s = f.out.close();
        if (!s)
            s = named(f, s);
        else
            s = commit_temp(f.tmp, fs::path(m_dir) / f.a.name);
        if (!s) {
            abandon();
            return s;
        }
        m_committed.insert(f.a.name);
    }
    return {};
}

void ArtifactStream::abandon()
{
    for (auto& f : m_files)
        f.out.abandon();
}

size_t ArtifactStream::buffer_bytes() const
{
    size_t n = 0;
    for (const auto& f : m_files)
        n += f.out.buffer_bytes();
    return n;
}

}  // namespace procbake
