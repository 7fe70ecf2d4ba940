#include "job/tiles.h"

#include <fcntl.h>
#include <unistd.h>

#include <algorithm>
#include <array>
#include <bit>
#include <chrono>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <memory>
#include <set>
#include <sstream>

#include "engine/color.h"
#include "engine/image_io.h"
#include "engine/util.h"
#include "job/artifact_stream.h"
#include "job/durable_file.h"
#include "job/job_spec.h"
#include "job/run_job.h"

namespace procbake {

namespace fs = std::filesystem;

// Tiles hold floats as the machine does; every platform Slurm runs procbake on
// is little-endian, and a mixed cluster would fail verification rather than mix
// bytes.
static_assert(std::endian::native == std::endian::little, "tile files are little-endian");

namespace {

constexpr char kMagic[8] = {'P', 'B', 'T', 'I', 'L', 'E', '1', '\0'};
constexpr int64_t kHeaderBytes = 64;
constexpr int kHeaderInts = 10;  // index, x0, y0, x1, y1, out_w, out_h, refined, height, normal

Error io(const std::string& msg)
{
    return Error{ErrorKind::io, "tile", msg};
}

std::string tile_name(int index)
{
    return std::to_string(index) + ".tile";
}
std::string sidecar_name(int index)
{
    return std::to_string(index) + ".json";
}
fs::path tiles_dir(const std::string& job_dir)
{
    return fs::path(job_dir) / "tiles";
}

std::string read_text(const fs::path& p, bool* ok)
{
    std::ifstream f(p, std::ios::binary);
    *ok = bool(f);
    std::stringstream ss;
    ss << f.rdbuf();
    return ss.str();
}

nlohmann::json counts_json(const EvalCounts& c)
{
    return {{"samples", c.samples}, {"f2", c.f2}, {"r", c.r}, {"lut_samples", c.lut_samples}, {"material", c.material}};
}

bool counts_from_json(const nlohmann::json& j, EvalCounts* c)
{
    if (!j.is_object())
        return false;
    auto u64 = [&](const char* k, uint64_t* v) {
        if (!j.contains(k) || !j[k].is_number_unsigned())
            return false;
        *v = j[k].get<uint64_t>();
        return true;
    };
    if (!u64("samples", &c->samples) || !u64("f2", &c->f2) || !u64("r", &c->r) ||
        !u64("lut_samples", &c->lut_samples) || !j.contains("material") || !j["material"].is_array())
        return false;
    c->material.clear();
    for (const auto& m : j["material"]) {
        if (!m.is_number_unsigned())
            return false;
        c->material.push_back(m.get<uint64_t>());
    }
    return true;
}

std::string encode_header(int index, const Region& r, const TileGrid& g, const TilePlanes& p)
{
    std::string h(kHeaderBytes, '\0');
    std::memcpy(h.data(), kMagic, sizeof kMagic);
    const int32_t v[kHeaderInts] = {index, r.x0, r.y0, r.x1, r.y1, g.out_w, g.out_h, p.refined, p.height, p.normal};
    std::memcpy(h.data() + 8, v, sizeof v);
    return h;
}

}  // namespace

Region TileGrid::region(int index) const
{
    const int c = index % cols(), r = index / cols();
    return {c * tile, r * tile, std::min(out_w, (c + 1) * tile), std::min(out_h, (r + 1) * tile)};
}

std::string TileGrid::to_string() const
{
    return std::to_string(out_w) + "x" + std::to_string(out_h) + " in " + std::to_string(cols()) + "x" +
           std::to_string(rows()) + " tiles of " + std::to_string(tile);
}

int64_t tile_file_bytes(const TileGrid& grid, int index, const TilePlanes& planes)
{
    Region r = grid.region(index);
    return kHeaderBytes + int64_t(r.width()) * r.height() * planes.per_pixel() * int64_t(sizeof(float));
}

TilePlanes tile_planes_of(const BakeResult& r)
{
    TilePlanes p;
    p.refined = r.refined.channels;
    p.height = r.height.empty() ? 0 : r.height.channels;
    p.normal = r.normal.empty() ? 0 : r.normal.channels;
    return p;
}

Status write_manifest(const std::string& job_dir, const TileManifest& m)
{
    nlohmann::json j = {{"version", 1},
                        {"job_id", m.job_id},
                        {"grid", {{"width", m.grid.out_w}, {"height", m.grid.out_h}, {"tile", m.grid.tile}}},
                        {"read_limits",
                         {{"max_width", m.read_limits.max_width},
                          {"max_height", m.read_limits.max_height},
                          {"max_pixels", m.read_limits.max_pixels}}},
                        {"parse_limits",
                         {{"max_output_pixels", m.parse_limits.max_output_pixels},
                          {"max_lut_size", m.parse_limits.max_lut_size},
                          {"max_octaves", m.parse_limits.max_octaves},
                          {"max_materials", m.parse_limits.max_materials}}}};
    return write_file_atomic(job_dir, "tiles.json", j.dump(2) + "\n");
}

Result<TileManifest> read_manifest(const std::string& job_dir)
{
    bool ok;
    std::string text = read_text(fs::path(job_dir) / "tiles.json", &ok);
    if (!ok)
        return io("tiles.json: cannot be read in the job folder");
    auto j = nlohmann::json::parse(text, nullptr, false);
    TileManifest m;
    try {
        if (j.is_discarded() || j.at("version").get<int>() != 1)
            return io("tiles.json: not a version 1 manifest");
        m.job_id = j.at("job_id").get<std::string>();
        m.grid.out_w = j.at("grid").at("width").get<int>();
        m.grid.out_h = j.at("grid").at("height").get<int>();
        m.grid.tile = j.at("grid").at("tile").get<int>();
        m.read_limits.max_width = j.at("read_limits").at("max_width").get<int64_t>();
        m.read_limits.max_height = j.at("read_limits").at("max_height").get<int64_t>();
        m.read_limits.max_pixels = j.at("read_limits").at("max_pixels").get<int64_t>();
        m.parse_limits.max_output_pixels = j.at("parse_limits").at("max_output_pixels").get<int64_t>();
        m.parse_limits.max_lut_size = j.at("parse_limits").at("max_lut_size").get<int>();
        m.parse_limits.max_octaves = j.at("parse_limits").at("max_octaves").get<double>();
        m.parse_limits.max_materials = j.at("parse_limits").at("max_materials").get<int>();
    } catch (const nlohmann::json::exception&) {
        return io("tiles.json: a key is missing or has the wrong type");
    }
    if (m.grid.out_w < 1 || m.grid.out_h < 1 || m.grid.tile < 1)
        return io("tiles.json: grid " + m.grid.to_string() + ": sides must be positive");
    return m;
}

Result<Job> read_tile_job(const std::string& job_dir, const TileManifest& m)
{
    bool ok;
    std::string text = read_text(fs::path(job_dir) / "job.json", &ok);
    if (!ok)
        return io("job.json: cannot be read in the job folder");
    return parse_job(text, (fs::path(job_dir) / "input").string(), m.parse_limits);
}

bool tile_present(const std::string& job_dir, int index)
{
    std::error_code ec;
    return fs::exists(tiles_dir(job_dir) / sidecar_name(index), ec);
}

void remove_tile(const std::string& job_dir, int index)
{
    std::error_code ec;
    fs::remove(tiles_dir(job_dir) / sidecar_name(index), ec);
    fs::remove(tiles_dir(job_dir) / tile_name(index), ec);
}

Result<TileInfo> verify_tile(const std::string& job_dir, const TileManifest& m, int index, const TilePlanes& planes)
{
    const std::string what = "tile " + std::to_string(index);
    if (index < 0 || index >= m.grid.count())
        return io(what + ": outside the grid " + m.grid.to_string());
    bool ok;
    std::string text = read_text(tiles_dir(job_dir) / sidecar_name(index), &ok);
    if (!ok)
        return io(what + ": missing");
    auto j = nlohmann::json::parse(text, nullptr, false);
    TileInfo t;
    t.index = index;
    t.region = m.grid.region(index);
    if (j.is_discarded() || !j.is_object() || !j.contains("sha256") || !j["sha256"].is_string() ||
        !j.contains("bytes") || !j["bytes"].is_number_integer() || !j.contains("index") || j["index"] != index ||
        !j.contains("counts") || !counts_from_json(j["counts"], &t.counts))
        return io(what + ": its sidecar is malformed");
    t.sha256 = j["sha256"].get<std::string>();
    t.bytes = j["bytes"].get<int64_t>();
    t.seconds = j.value("seconds", 0.0);
    const int64_t expected = tile_file_bytes(m.grid, index, planes);
    const fs::path file = tiles_dir(job_dir) / tile_name(index);
    std::error_code ec;
    const int64_t size = int64_t(fs::file_size(file, ec));
    if (ec)
        return io(what + ": its file is missing");
    if (t.bytes != expected || size != expected)
        return io(what + ": " + std::to_string(size) + " bytes, sidecar says " + std::to_string(t.bytes) +
                  ", the grid needs " + std::to_string(expected));
    std::ifstream f(file, std::ios::binary);
    std::string head(kHeaderBytes, '\0');
    if (!f.read(head.data(), kHeaderBytes))
        return io(what + ": header unreadable");
    const Region& r = t.region;
    if (head != encode_header(index, r, m.grid, planes))
        return io(what + ": header does not match region [" + std::to_string(r.x0) + ", " + std::to_string(r.x1) +
                  ") x [" + std::to_string(r.y0) + ", " + std::to_string(r.y1) + ") and the job's planes");
    if (sha256_file(file.string()) != t.sha256)
        return io(what + ": sha256 differs from its sidecar");
    return t;
}

std::optional<TilePlanes> tile_header_planes(const std::string& job_dir, int index)
{
    std::ifstream f(tiles_dir(job_dir) / tile_name(index), std::ios::binary);
    std::string head(kHeaderBytes, '\0');
    if (!f.read(head.data(), kHeaderBytes))
        return std::nullopt;
    int32_t v[kHeaderInts];
    std::memcpy(v, head.data() + 8, sizeof v);
    return TilePlanes{v[7], v[8], v[9]};
}

Result<TileInfo> bake_tile(const std::string& job_dir, int index, int threads)
{
    auto t0 = Clock::now();
    auto m = read_manifest(job_dir);
    if (!m)
        return m.error();
    if (index < 0 || index >= m->grid.count())
        return Error{ErrorKind::invalid_input, "tile",
                     "--tile " + std::to_string(index) + ": must be in [0, " + std::to_string(m->grid.count() - 1) +
                         "] (grid " + m->grid.to_string() + ")"};
    if (tile_present(job_dir, index)) {
        // A requeued task whose tile was written: keep it when it verifies with the
        // planes its header names (the daemon verifies again with the job's).
        if (auto planes = tile_header_planes(job_dir, index))
            if (auto done = verify_tile(job_dir, *m, index, *planes))
                return done;
    }
    auto job = read_tile_job(job_dir, *m);
    if (!job)
        return job.error();
    RunOptions ro;
    ro.read_limits = m->read_limits;
    ro.parse_limits = m->parse_limits;
    auto ji = read_job_inputs(*job, ro);
    if (!ji)
        return ji.error();
    BakeOptions bo;
    bo.threads = std::max(1, threads);
    bo.region = m->grid.region(index);
    // The same call as run_job (an error budget resolves the same lut.size and
    // octaves), over this tile's pixels only.
    auto measured = bake_measured(*job, ji->view(), bo, m->parse_limits.max_lut_size);
    if (!measured)
        return measured.error();
    const BakeResult& r = measured->result;
    if (r.plan.out_w != m->grid.out_w || r.plan.out_h != m->grid.out_h)
        return io("tile " + std::to_string(index) + ": the job bakes " + std::to_string(r.plan.out_w) + "x" +
                  std::to_string(r.plan.out_h) + ", the grid is " + m->grid.to_string());
    const TilePlanes planes = tile_planes_of(r);

    std::string bytes = encode_header(index, r.region, m->grid, planes);
    auto append = [&](const Image& img) {
        bytes.append(reinterpret_cast<const char*>(img.pixels.data()), img.pixels.size() * sizeof(float));
    };
    append(r.refined);
    if (planes.height)
        append(r.height);
    if (planes.normal)
        append(r.normal);
    TileInfo t;
    t.index = index;
    t.region = r.region;
    t.bytes = int64_t(bytes.size());
    t.sha256 = sha256_hex(bytes);
    t.counts = r.counts;
    t.seconds = seconds_since(t0);
    const std::string dir = tiles_dir(job_dir).string();
    if (Status s = write_file_atomic(dir, tile_name(index), bytes); !s)
        return s.error();
    char host[256] = {};
    ::gethostname(host, sizeof host - 1);
    nlohmann::json side = {{"index", index},
                           {"region", {r.region.x0, r.region.y0, r.region.x1, r.region.y1}},
                           {"bytes", t.bytes},
                           {"sha256", t.sha256},
                           {"counts", counts_json(t.counts)},
                           {"seconds", t.seconds},
                           {"threads", bo.threads},
                           {"host", std::string(host)}};
    if (Status s = write_file_atomic(dir, sidecar_name(index), side.dump() + "\n"); !s)
        return s.error();
    return t;
}

namespace {

// Tile row `ty` of the grid into `images`, scanline by scanline through `line` (one
// output row per plane): its tiles verified (size, header, sha256) just before
// they are read, their counts and bytes added.
Status stream_tile_row(const std::string& job_dir, const TileManifest& m, const TilePlanes& planes, int ty,
                       std::vector<float> (&line)[3], ArtifactStream& images, EvalCounts& counts, int64_t& tile_bytes)
{
    const TileGrid& g = m.grid;
    const int plane_ch[3] = {planes.refined, planes.height, planes.normal};
    std::vector<int> fds;
    struct CloseAll {
        std::vector<int>& fds;
        ~CloseAll()
        {
            for (int fd : fds)
                ::close(fd);
        }
    } close_all{fds};
    for (int tx = 0; tx < g.cols(); ++tx) {
        const int index = ty * g.cols() + tx;
        auto t = verify_tile(job_dir, m, index, planes);
        if (!t)
            return t.error();
        add_counts(counts, t->counts);
        tile_bytes += t->bytes;
        int fd = ::open((tiles_dir(job_dir) / tile_name(index)).c_str(), O_RDONLY);
        if (fd < 0)
            return io("tile " + std::to_string(index) + ": cannot be opened");
        fds.push_back(fd);
    }
    const Region row = g.region(ty * g.cols());
    for (int y = row.y0; y < row.y1; ++y) {
        for (int tx = 0; tx < g.cols(); ++tx) {
            const Region r = g.region(ty * g.cols() + tx);
            const int64_t px = int64_t(r.width()) * r.height();
            int64_t plane_off = kHeaderBytes;
            for (int p = 0; p < 3; ++p) {
                if (plane_ch[p] == 0)
                    continue;
                const size_t n = size_t(r.width()) * size_t(plane_ch[p]) * sizeof(float);
                const int64_t off = plane_off + int64_t(y - r.y0) * int64_t(n);
                char* dst = reinterpret_cast<char*>(line[p].data() + size_t(r.x0) * size_t(plane_ch[p]));
                if (::pread(fds[size_t(tx)], dst, n, off) != ssize_t(n))
                    return io("tile " + std::to_string(ty * g.cols() + tx) + ": short read");
                plane_off += px * plane_ch[p] * int64_t(sizeof(float));
            }
        }
        if (Status s = images.write_rows(y, y + 1, {line[0].data(), line[1].data(), line[2].data()}); !s)
            return s;
    }
    return {};
}

}  // namespace

Result<RunResult> assemble_tiles(const std::string& job_dir, const std::string& out_dir, const RunOptions& opt_in,
                                 AssemblyStats* stats)
{
    AssemblyStats st;
    auto t0 = Clock::now();
    auto m = read_manifest(job_dir);
    if (!m)
        return m.error();
    auto job = read_tile_job(job_dir, *m);
    if (!job)
        return job.error();
    RunOptions opt = opt_in;
    opt.read_limits = m->read_limits;
    opt.parse_limits = m->parse_limits;
    // The inputs and the one-pixel measured bake, as run_job has them.
    auto p = prepare_run(*job, opt);
    if (!p)
        return p.error();
    const BakeResult& r = p->measured.result;
    const TilePlanes planes = tile_planes_of(r);
    const TileGrid& g = m->grid;
    if (r.plan.out_w != g.out_w || r.plan.out_h != g.out_h)
        return io("the job bakes " + std::to_string(r.plan.out_w) + "x" + std::to_string(r.plan.out_h) +
                  ", the tiles cover " + g.to_string());
    for (int i = 0; i < g.count(); ++i) {
        std::error_code ec;
        if (!tile_present(job_dir, i) ||
            int64_t(fs::file_size(tiles_dir(job_dir) / tile_name(i), ec)) != tile_file_bytes(g, i, planes) || ec)
            return io("tile " + std::to_string(i) + ": missing or of the wrong size");
    }
    st.prepare_s = seconds_since(t0);

    // The streamed images, in run_job's order and formats.
    t0 = Clock::now();
    const std::array<int, 3> plane_ch = {planes.refined, planes.height, planes.normal};
    ArtifactStream images;
    if (Status s = open_image_stream(*p, out_dir, plane_ch, images); !s)
        return s.error();
    std::vector<float> line[3];
    for (int q = 0; q < 3; ++q)
        line[q].resize(size_t(g.out_w) * size_t(plane_ch[q]));
    int64_t buffers = 0;
    for (int q = 0; q < 3; ++q)
        buffers += int64_t(line[q].size() * sizeof(float));
    buffers += int64_t(images.buffer_bytes());
    st.peak_buffer_bytes = buffers;

    EvalCounts counts;
    for (int ty = 0; ty < g.rows(); ++ty)
        if (Status s = stream_tile_row(job_dir, *m, planes, ty, line, images, counts, st.tile_bytes); !s)
            return s.error();
    if (Status s = images.commit_all(); !s)
        return s.error();
    st.stream_s = seconds_since(t0);

    // The rest as run_job writes it: LUTs, offsets, pov/, report.json.
    t0 = Clock::now();
    std::vector<StageTime> stages;
    for (const auto& s : r.stages)
        if (s.name != "refine" && s.name != "normal")  // those ran in the tiles
            stages.push_back(s);
    stages.push_back({"assemble", st.prepare_s + st.stream_s});
    if (opt.report_extra.contains("cluster"))
        opt.report_extra["cluster"]["assembly"] = {{"tiles", g.count()},
                                                   {"tile_bytes", st.tile_bytes},
                                                   {"prepare_seconds", st.prepare_s},
                                                   {"stream_seconds", st.stream_s},
                                                   {"scanline_buffer_bytes", st.peak_buffer_bytes},
                                                   {"refined_in_memory", p->measured.job.outputs.pov}};
    auto out = finish_run(*p, images, counts, std::move(stages), out_dir, opt);
    st.write_s = seconds_since(t0);
    if (stats)
        *stats = st;
    return out;
}

}  // namespace procbake
