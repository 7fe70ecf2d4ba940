#pragma once
/// A submission (POST /v1/jobs and /v1/preview): a multipart/form-data body with a part
/// `job` and one part per image the job names, parsed and checked without httplib. The
/// body has already been read under the byte cap (httplib's own streaming multipart
/// parser buffers part headers without bound).
#include <map>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "config.h"
#include "engine/image.h"
#include "engine/refine.h"
#include "job/job_spec.h"
#include "decode_guard.h"
#include "preview_cache.h"
#include "problem.h"

namespace procbake {

struct Part {
    std::string name, filename, content_type, data;
};

/// The boundary parameter of a multipart/form-data Content-Type; 415 otherwise.
std::optional<Problem> parse_boundary(const std::string& content_type, std::string& boundary);

/// Splits `body` into at most 8 parts, each with a name; 400 bad-multipart otherwise.
std::optional<Problem> parse_multipart(const std::string& body, const std::string& boundary, std::vector<Part>& parts);

struct Submission {
    Job job;  ///< image paths empty or the client's names (never opened)
    nlohmann::json doc;  ///< the job as sent, image keys rewritten to server files
    std::map<std::string, std::string> files;  ///< server file name → bytes
    /// Decoded, immutable; shared with the preview cache when a preview found them there.
    std::shared_ptr<const Image> texture, heightfield, labels;
    nlohmann::json plan;
    std::string body_sha;  ///< over part names and contents, not the boundary
    std::string images_sha;  ///< over the image parts' names and contents only
    std::vector<DecodeBudget::Ticket> decoded;  ///< the decode budget the images hold
    std::string tenant;  ///< in (previews): the caller, the scope of its decode-cache entries
    /// In (previews): bake only these output pixels. The whole output may then be any
    /// size the job limits allow; the region must lie inside it (its area is the caller's
    /// check). Unset: the whole output, at most preview-max-side a side.
    std::optional<Region> preview_region;
};

/// The query of POST /v1/preview (docs/api.md): `region` "x,y,w,h" in output pixels of the
/// full-resolution output (x, y in [0, 65535], w, h in [1, 65536], w·h at most
/// max_side², else 413), `depth` "8" (default) or "16" (the PNG's bits, 16 as refined.png).
/// Empty strings: absent. Errors (400 naming region or depth) name the value and the range.
std::optional<Problem> parse_preview_query(const std::string& region, const std::string& depth, int max_side,
                                           std::optional<Region>& out_region, bool& png16);

/// Parses and checks a submission (`body` is consumed: pass it with std::move, so that
/// each upload is held once); nothing is written. `content_type` is the request's
/// original Content-Type; `preview` applies the preview's output limits instead of the
/// job limits. Images are checked from their headers (and a PNG's data for truncation)
/// before each decode takes its pixels from `budget`; `sub` holds them until destroyed.
/// `cache` (previews): decoded images are looked up there by their bytes' hash before any
/// decode (a hit takes nothing from `budget`) and kept there after one; the header
/// checks run either way. `selection` (previews): the plan's selection by colour is looked
/// up there first (engine/selection_memo.h). Threads: any; reads `cfg` only.
std::optional<Problem> parse_submission(std::string body, const std::string& content_type, bool preview,
                                        const ServerConfig& cfg, DecodeBudget& budget, Submission& sub,
                                        PreviewCache* cache = nullptr, SelectionMemo* selection = nullptr);

}  // namespace procbake
