#pragma once
/// The one way a job's images reach their files: every image artifact (refined, height,
/// normal in each format the job resolves to) opened as a temporary file, written row by
/// row in order (engine/image_io.h's ImageStreamWriter: byte for byte what write_image
/// writes), then committed together (fsync → rename → fsync of the folder) or abandoned.
/// Used by run_job (strips of a streamed bake) and the tile assembly (rows read from
/// tiles). Errors are values naming the file; nothing here throws.
#include <array>
#include <cstddef>
#include <set>
#include <string>
#include <vector>

#include "engine/image.h"
#include "engine/image_io.h"
#include "engine/job.h"
#include "engine/status.h"

namespace procbake {

/// One image artifact: refined, height or normal (`plane` 0, 1, 2) in one file format.
struct ImageArtifact {
    const char* name;
    int plane;
    FileFormat format;
    ColorSpace colorspace;
};

/// The image artifacts `job` asks for at out_w × out_h, in the formats resolved_formats
/// gives, in the order report.json lists them (refined, then height, then normal; the
/// LUT images come between refined and height). Shared by the stream and the report, so
/// both write and list the same files.
std::vector<ImageArtifact> image_artifacts(const Job& job, int out_w, int out_h);

class ArtifactStream {
public:
    ArtifactStream() = default;
    ArtifactStream(const ArtifactStream&) = delete;
    ArtifactStream& operator=(const ArtifactStream&) = delete;
    ~ArtifactStream() { abandon(); }

    /// Opens every image artifact of `job` at out_w × out_h as a temporary file in
    /// `out_dir` (created if missing); `channels`: floats per pixel of the refined,
    /// height and normal planes. `keep_refined`: also keep the refined rows as one
    /// whole image (a `pov` job's scene reference needs it). On error nothing stays open.
    Status open(const Job& job, const std::string& out_dir, int out_w, int out_h, std::array<int, 3> channels,
                bool keep_refined);

    size_t size() const { return m_files.size(); }
    const ImageArtifact& artifact(size_t i) const { return m_files[i].a; }

    /// Rows [y0, y1) of file i: (y1 − y0)·out_w·channels floats of its plane; y0 is the
    /// first row that file has not had yet. Thread-safe for distinct i.
    Status write_rows(size_t i, int y0, int y1, const float* rows);
    /// Rows [y0, y1) of every file (and the kept refined image) from one buffer per plane
    /// (planes not written may be null). `file_per_thread`: each file on its own thread
    /// (PNG compression is single-threaded); a thread that cannot start leaves its file
    /// to the calling one.
    Status write_rows(int y0, int y1, const std::array<const float*, 3>& planes, bool file_per_thread = false);

    /// Closes and commits every file under its final name; afterwards committed() lists
    /// them. On error the files not yet committed are removed.
    Status commit_all();
    /// Removes every file not yet committed (no-op after commit_all).
    void abandon();

    const std::set<std::string>& committed() const { return m_committed; }
    /// The refined image kept whole (empty unless keep_refined); moves it out.
    Image take_refined() { return std::move(m_refined); }
    /// Conversion buffers the writers hold now.
    size_t buffer_bytes() const;

private:
    struct File {
        ImageArtifact a;
        std::string tmp;
        ImageStreamWriter out;
    };
    Status named(const File& f, const Status& s) const;

    std::string m_dir;
    int m_width = 0;
    std::array<int, 3> m_channels{};
    std::vector<File> m_files;
    Image m_refined;
    std::set<std::string> m_committed;
};

}  // namespace procbake
