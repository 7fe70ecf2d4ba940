#include "submission.h"

#include <sstream>

#include "engine/image_io.h"
#include "engine/plan.h"
#include "engine/refine.h"
#include "job/durable_file.h"
#include "job/report.h"
#include "job/schema_validate.h"

namespace procbake {

using json = nlohmann::json;

namespace {

// Image parts a job may carry, named after the job keys that refer to them.
constexpr const char* kImageParts[] = {"texture", "heightfield", "labels"};
// A preview's LUT stage reports no progress, so the preview timeout cannot stop it: its
// cost (≈ lut.size² · octaves · materials) is bounded up front instead (docs/api.md).
constexpr int kPreviewMaxLutSize = 512;
constexpr double kPreviewMaxOctaves = 8;
constexpr int kPreviewMaxMaterials = 16;
// How long a decode waits for room in the decode budget before it is answered 503.
constexpr std::chrono::milliseconds kDecodeWait{5000};

std::string header_param(const std::string& header, const std::string& key)
{
    // key="value" (or key=value) inside a Content-Disposition header.
    std::string lh = ascii_lower(header);
    size_t p = 0;
    while ((p = lh.find(key + "=", p)) != std::string::npos) {
        if (p > 0 && lh[p - 1] != ' ' && lh[p - 1] != ';') {
            ++p;
            continue;
        }
        size_t v = p + key.size() + 1;
        if (v < header.size() && header[v] == '"') {
            size_t e = header.find('"', v + 1);
            return e == std::string::npos ? std::string() : header.substr(v + 1, e - v - 1);
        }
        size_t e = header.find(';', v);
        return header.substr(v, e == std::string::npos ? std::string::npos : e - v);
    }
    return {};
}

const char* extension_of(const std::string& format)
{
    if (format == "png")
        return ".png";
    if (format == "jpeg")
        return ".jpg";
    if (format == "tiff")
        return ".tif";
    if (format == "openexr")
        return ".exr";
    return nullptr;
}

}  // namespace

std::optional<Problem> parse_boundary(const std::string& content_type, std::string& boundary)
{
    std::string ct = ascii_lower(content_type);
    auto bad = [&](const std::string& why) {
        return problem(415, "unsupported-media-type", "Unsupported media type", "Content-Type",
                       "Content-Type " + quote_for_message(content_type) + ": " + why);
    };
    if (ct.rfind("multipart/form-data", 0) != 0)
        return bad("must be multipart/form-data with a part `job` and one part per image");
    auto p = ct.find("boundary=");
    if (p == std::string::npos)
        return bad("multipart/form-data needs a boundary parameter");
    boundary = content_type.substr(p + 9);
    if (auto semi = boundary.find(';'); semi != std::string::npos)
        boundary.resize(semi);
    if (boundary.size() >= 2 && boundary.front() == '"' && boundary.back() == '"')
        boundary = boundary.substr(1, boundary.size() - 2);
    if (boundary.empty() || boundary.size() > 70)
        return bad("boundary must be 1 to 70 characters");
    return std::nullopt;
}

std::optional<Problem> parse_multipart(const std::string& body, const std::string& boundary, std::vector<Part>& parts)
{
    auto bad = [](const std::string& why) {
        return problem(400, "bad-multipart", "Malformed multipart body", "body", "multipart body: " + why);
    };
    const std::string delim = "--" + boundary;
    size_t pos = body.find(delim);
    if (pos == std::string::npos)
        return bad("no boundary " + quote_for_message(boundary) + " found");
    pos += delim.size();
    for (;;) {
        if (body.compare(pos, 2, "--") == 0)
            return std::nullopt;
        if (body.compare(pos, 2, "\r\n") != 0)
            return bad("a boundary must be followed by CRLF or --");
        pos += 2;
        size_t head_end = body.find("\r\n\r\n", pos);
        if (head_end == std::string::npos || head_end - pos > 8192)
            return bad("part headers must end with an empty line within 8192 bytes");
        Part part;
        std::istringstream heads(body.substr(pos, head_end - pos));
        std::string line;
        while (std::getline(heads, line)) {
            if (!line.empty() && line.back() == '\r')
                line.pop_back();
            auto colon = line.find(':');
            if (colon == std::string::npos)
                continue;
            std::string key = ascii_lower(line.substr(0, colon));
            std::string value = line.substr(colon + 1);
            value.erase(0, value.find_first_not_of(' '));
            if (key == "content-disposition") {
                part.name = header_param(value, "name");
                part.filename = header_param(value, "filename");
            } else if (key == "content-type") {
                part.content_type = value;
            }
        }
        size_t data_start = head_end + 4;
        size_t data_end = body.find("\r\n" + delim, data_start);
        if (data_end == std::string::npos)
            return bad("part " + quote_for_message(part.name) + " is not closed by the boundary");
        part.data = body.substr(data_start, data_end - data_start);
        if (part.name.empty())
            return bad("every part needs a Content-Disposition with a name");
        parts.push_back(std::move(part));
        if (parts.size() > 8)
            return bad("at most 8 parts: job, texture, heightfield, labels");
        pos = data_end + 2 + delim.size();
    }
}

namespace {

// Indexes the parts by name: each known name at most once, a part `job` present.
std::optional<Problem> index_parts(std::vector<Part>& parts, std::map<std::string, Part*>& by_name)
{
    for (auto& part : parts) {
        bool known = part.name == "job";
        for (const char* k : kImageParts)
            known |= part.name == k;
        if (!known)
            return problem(
                422, "invalid-input", "Invalid input", escape_for_message(part.name),
                "part " + quote_for_message(part.name) + ": unknown; must be one of job, texture, heightfield, labels");
        if (by_name.count(part.name))
            return problem(422, "invalid-input", "Invalid input", escape_for_message(part.name),
                           "part " + quote_for_message(part.name) + ": sent twice; send each part once");
        by_name[part.name] = &part;
    }
    auto job_part = by_name.find("job");
    if (job_part == by_name.end())
        return problem(422, "invalid-input", "Invalid input", "job",
                       "part \"job\": missing; send the job JSON as a multipart part named job");
    if (std::string ct = ascii_lower(job_part->second->content_type);
        !ct.empty() && ct.rfind("application/json", 0) != 0 && ct.rfind("text/plain", 0) != 0 &&
        ct != "application/octet-stream")
        return problem(415, "unsupported-media-type", "Unsupported media type", "job",
                       "part \"job\" Content-Type " + quote_for_message(job_part->second->content_type) +
                           ": must be application/json");
    return std::nullopt;
}

// The job part: strict JSON (syntax errors are 400), then the schema and the rules (422/413).
std::optional<Problem> parse_job_part(const std::string& text, bool preview, const ServerConfig& cfg,
                                      ParseLimits& limits, Submission& sub)
{
    auto doc = parse_json_strict(text);
    if (!doc) {
        const Error& e = doc.error();
        if (e.field.empty() || e.field == "job")
            return problem(400, "malformed-json", "Malformed JSON", "job", e.message);
        return from_error(e);
    }
    if (!doc->is_object())
        return problem(422, "invalid-input", "Invalid input", "job", "job: must be a JSON object");
    limits = cfg.parse_limits;
    if (preview) {
        limits.max_lut_size = std::min(limits.max_lut_size, kPreviewMaxLutSize);
        limits.max_octaves = std::min(limits.max_octaves, kPreviewMaxOctaves);
        limits.max_materials = std::min(limits.max_materials, kPreviewMaxMaterials);
    }
    auto job = parse_job_value(*doc, "", limits);
    if (!job) {
        Problem p = from_error(job.error());
        // A job only a preview refuses: say so, and where it fits.
        if (preview && parse_job_value(*doc, "", cfg.parse_limits))
            p.detail += "; a preview allows at most lut.size " + std::to_string(limits.max_lut_size) + ", " +
                        std::to_string(limits.max_materials) + " materials and " + format_number(limits.max_octaves) +
                        " octaves; use POST /v1/jobs for more";
        return p;
    }
    sub.job = std::move(*job);
    sub.doc = std::move(*doc);
    return std::nullopt;
}

// One image part the job names: header checks (size limits, the output size that follows
// from the texture) before anything is decoded, then the decode.
std::optional<Problem> read_image_part(const char* key, std::string& bytes, const std::string& sha, bool preview,
                                       const ServerConfig& cfg, const ParseLimits& limits, DecodeBudget& budget,
                                       PreviewCache* cache, Submission& sub)
{
    auto info = probe_image_memory(bytes, key);
    if (!info)
        return problem(422, "invalid-input", "Invalid input", key, info.error().message);
    const char* ext = extension_of(info->format);
    if (!ext)
        return problem(415, "unsupported-media-type", "Unsupported media type", key,
                       std::string(key) + " format " + quote_for_message(info->format) +
                           ": must be one of png, jpeg, tiff, openexr");
    const ReadLimits& rl = cfg.read_limits;
    if (info->width <= 0 || info->height <= 0)
        return problem(422, "invalid-input", "Invalid input", key,
                       std::string(key) + " " + std::to_string(info->width) + "x" + std::to_string(info->height) +
                           ": an image needs at least 1x1 pixels");
    if (info->width > rl.max_width || info->height > rl.max_height ||
        int64_t(info->width) * info->height > rl.max_pixels)
        return problem(413, "too-large", "Image too large", key,
                       std::string(key) + " " + std::to_string(info->width) + "x" + std::to_string(info->height) +
                           ": must be at most " + std::to_string(rl.max_width) + "x" + std::to_string(rl.max_height) +
                           " and " + std::to_string(rl.max_pixels) + " pixels");
    if (std::string(key) == "texture") {
        // The output's size follows from the header: refused before anything is decoded.
        if (Status st = check_output_size(sub.job, info->width, info->height, limits); !st)
            return from_error(st.error());
        if (preview) {
            int w = 0, h = 0;
            output_size(sub.job, info->width, info->height, &w, &h);
            int side = cfg.preview_max_side;
            if (const auto& r = sub.preview_region; r && (r->x1 > w || r->y1 > h))
                return problem(400, "invalid-input", "Invalid region", "region",
                               "region " + std::to_string(r->x0) + "," + std::to_string(r->y0) + "," +
                                   std::to_string(r->width()) + "," + std::to_string(r->height()) +
                                   ": must lie inside the output " + std::to_string(w) + "x" + std::to_string(h) +
                                   " (x + w <= " + std::to_string(w) + ", y + h <= " + std::to_string(h) + ")");
            if (!sub.preview_region && (w > side || h > side))
                return problem(413, "too-large", "Preview too large", "output",
                               "output " + std::to_string(w) + "x" + std::to_string(h) +
                                   ": a preview must be at most " + std::to_string(side) + "x" + std::to_string(side) +
                                   "; preview a region of it (?region=x,y,w,h) or use POST /v1/jobs");
        }
    }
    // A header over a few bytes of data is refused here, before the decoder allocates
    // width × height; then the decode waits for its pixels in the process-wide budget.
    if (auto truncated = check_png_data(bytes, key))
        return problem(422, "invalid-input", "Invalid input", key, *truncated);
    Decode decode = Decode::data;
    if (std::string(key) == "texture")
        parse_decode(sub.job.colorspace, &decode);
    const std::string cache_key = PreviewCache::key(sub.tenant, key, static_cast<int>(decode), sha);
    std::shared_ptr<const Image> img = cache ? cache->find(cache_key) : nullptr;
    if (!img) {
        Problem refused;
        auto ticket = budget.acquire(int64_t(info->width) * info->height, key, kDecodeWait, refused);
        if (!ticket)
            return refused;
        sub.decoded.push_back(std::move(ticket));
        auto decoded = read_image_memory(bytes, key, decode, rl);
        if (!decoded)
            return from_error(decoded.error());
        img = std::make_shared<const Image>(std::move(*decoded));
        if (cache)
            cache->insert(cache_key, img);
    }
    if (std::string(key) == "texture") {
        sub.texture = std::move(img);
    } else if (std::string(key) == "heightfield") {
        sub.heightfield = std::move(img);
    } else {
        sub.labels = std::move(img);
    }
    std::string file = std::string(key) + ext;
    sub.doc[key] = file;
    sub.files[file] = std::move(bytes);
    return std::nullopt;
}

}  // namespace

std::optional<Problem> parse_preview_query(const std::string& region, const std::string& depth, int max_side,
                                           std::optional<Region>& out_region, bool& png16)
{
    png16 = depth == "16";
    if (!depth.empty() && depth != "8" && depth != "16")
        return problem(400, "invalid-input", "Invalid depth", "depth",
                       "depth " + quote_for_message(depth) + ": must be 8 or 16");
    if (region.empty())
        return std::nullopt;
    int64_t v[4] = {0, 0, 0, 0};
    size_t pos = 0;
    for (int i = 0; i < 4; ++i) {
        size_t end = region.find(',', pos);
        std::string part = region.substr(pos, end == std::string::npos ? std::string::npos : end - pos);
        bool digits = !part.empty() && part.size() <= 9 && part.find_first_not_of("0123456789") == std::string::npos;
        if (!digits || (i < 3) == (end == std::string::npos))
            return problem(400, "invalid-input", "Invalid region", "region",
                           "region " + quote_for_message(region) +
                               ": must be x,y,w,h (four non-negative integers, output pixels)");
        v[i] = std::stoll(part);
        pos = end + 1;
    }
    static const char* names[4] = {"x", "y", "w", "h"};
    for (int i = 0; i < 4; ++i) {
        int64_t lo = i < 2 ? 0 : 1, hi = i < 2 ? kMaxDimension - 1 : kMaxDimension;
        if (v[i] < lo || v[i] > hi)
            return problem(400, "invalid-input", "Invalid region", std::string("region.") + names[i],
                           std::string("region.") + names[i] + " " + std::to_string(v[i]) + ": must be in [" +
                               std::to_string(lo) + ", " + std::to_string(hi) + "]");
    }
    const int64_t limit = int64_t(max_side) * max_side;
    if (v[2] * v[3] > limit)
        return problem(413, "too-large", "Preview too large", "region",
                       "region " + std::to_string(v[2]) + "x" + std::to_string(v[3]) + ": " +
                           std::to_string(v[2] * v[3]) + " pixels exceed the preview limit of " +
                           std::to_string(limit) + " (preview-max-side " + std::to_string(max_side) + ", squared)");
    out_region = Region{int(v[0]), int(v[1]), int(v[0] + v[2]), int(v[1] + v[3])};
    return std::nullopt;
}

std::optional<Problem> parse_submission(std::string body, const std::string& content_type, bool preview,
                                        const ServerConfig& cfg, DecodeBudget& budget, Submission& sub,
                                        PreviewCache* cache, SelectionMemo* selection)
{
    std::string boundary;
    if (auto p = parse_boundary(content_type, boundary))
        return p;
    std::vector<Part> parts;
    if (auto p = parse_multipart(body, boundary, parts))
        return p;
    // Each buffer is held once (issue 15, D1): the body is dropped once split into parts,
    // the job text once parsed and hashed, each image's bytes move to `sub.files`.
    std::string().swap(body);
    std::map<std::string, Part*> by_name;
    if (auto p = index_parts(parts, by_name))
        return p;
    Part& job_part = *by_name.at("job");
    // A job is a few kB; a parsed JSON document takes ~5 × its text (one DOM node per
    // value), so a large part is refused before it is parsed (issue 15, D1).
    if (int64_t(job_part.data.size()) > cfg.max_job_bytes)
        return problem(413, "too-large", "Payload too large", "job",
                       "job: " + std::to_string(job_part.data.size()) + " bytes; at most " +
                           std::to_string(cfg.max_job_bytes) + " (max-job-bytes)");
    ParseLimits limits;
    if (auto p = parse_job_part(job_part.data, preview, cfg, limits, sub))
        return p;
    const std::string job_sha = sha256_hex(job_part.data);
    std::string().swap(job_part.data);

    // Images: exactly the parts the job names; the client's file names are never opened.
    const json& doc = sub.doc;
    std::string hash_input = "job\n" + job_sha + "\n", images;
    for (const char* key : kImageParts) {
        bool named = doc.contains(key) && doc[key].is_string() && !doc[key].get<std::string>().empty();
        auto it = by_name.find(key);
        if (named && it == by_name.end())
            return problem(422, "invalid-input", "Invalid input", key,
                           std::string(key) + " " + quote_for_message(doc[key].get<std::string>()) +
                               ": the job names it but the part \"" + key +
                               "\" is missing; send the image as a multipart part named " + key);
        if (!named && it != by_name.end())
            return problem(422, "invalid-input", "Invalid input", key,
                           std::string("part \"") + key + "\": the job has no key " + key +
                               "; name the image in the job or leave the part out");
        if (!named)
            continue;
        std::string& bytes = it->second->data;
        const std::string sha = sha256_hex(bytes);
        hash_input += std::string(key) + "\n" + sha + "\n";
        images += std::string(key) + "\n" + sha + "\n";
        if (auto p = read_image_part(key, bytes, sha, preview, cfg, limits, budget, cache, sub))
            return p;
    }
    if (!sub.texture)
        return problem(422, "invalid-input", "Invalid input", "texture", "texture: missing; the job must name one");
    BakeInputs in{&*sub.texture, sub.heightfield ? &*sub.heightfield : nullptr, sub.labels ? &*sub.labels : nullptr,
                  selection, &sub.tenant};
    auto plan = make_plan(sub.job, in);
    if (!plan)
        return from_error(plan.error());
    sub.plan = plan_to_json(*plan, sub.job);
    sub.body_sha = sha256_hex(hash_input);
    sub.images_sha = sha256_hex(images);
    return std::nullopt;
}

}  // namespace procbake