#include "preview_cache.h"

namespace procbake {

std::string PreviewCache::key(const std::string& tenant, const std::string& part, int decode,
                              const std::string& bytes_sha256)
{
    return tenant + "\n" + part + "\n" + std::to_string(decode) + "\n" + bytes_sha256;
}

std::string PreviewResponseCache::key(const std::string& tenant, const std::string& canonical_job,
                                      const std::string& images_sha, const std::string& region, bool png16)
{
    // The job text is JSON (no raw newline inside a dump), so "\n" separates the fields.
    return tenant + "\n" + images_sha + "\n" + region + "\n" + (png16 ? "16" : "8") + "\n" + canonical_job;
}

}  // namespace procbake
