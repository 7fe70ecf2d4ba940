#include "batch.h"
#include "cli_util.h"

#include <filesystem>
#include <fstream>
#include <set>
#include <sstream>

#include "engine/util.h"
#include "job/job_spec.h"
#include "job/run_job.h"
#include "job/schema_validate.h"

// The manifest side of `procbake batch` (docs/clients.md): loading and checking a
// manifest, each asset's key, and whether an asset's outputs are stale. Split from
// batch.cpp (issue 12: files under ~700 lines); the running side stays there.

namespace procbake {

namespace fs = std::filesystem;
using json = nlohmann::json;
using namespace batch_detail;

namespace {

bool valid_asset_name(const std::string& n)
{
    if (n.empty() || n.size() > 64 || n.front() == '.')
        return false;
    for (char c : n)
        if (!(std::isalnum(static_cast<unsigned char>(c)) || c == '_' || c == '-' || c == '.'))
            return false;
    return true;
}

// Image paths of a job document, made absolute against `base` (the folder of the document
// that wrote them), so that template, job file and overrides can each be relative to
// their own file.
void absolutize_paths(json& doc, const fs::path& base)
{
    if (!doc.is_object())
        return;
    for (const char* key : kImageKeys) {
        if (!doc.contains(key) || !doc[key].is_string())
            continue;
        fs::path p = doc[key].get<std::string>();
        if (!p.empty() && p.is_relative())
            doc[key] = (base / p).lexically_normal().string();
    }
}

// A job given as a file name (relative to `base`) or inline; its paths made absolute.
Result<json> load_job_doc(const json& v, const fs::path& base, const std::string& field)
{
    if (v.is_object()) {
        json doc = v;
        absolutize_paths(doc, base);
        return doc;
    }
    if (!v.is_string())
        return invalid(field, field + ": must be a job object or the path of a job file");
    fs::path p = v.get<std::string>();
    if (p.is_relative())
        p = base / p;
    std::string text;
    if (!cli::read_file(p.string(), text))
        return Error{ErrorKind::io, field, field + " \"" + v.get<std::string>() + "\": cannot read the job file"};
    auto doc = parse_json_strict(text, field);
    if (!doc)
        return Error{ErrorKind::invalid_input, field,
                     field + " \"" + v.get<std::string>() + "\": " + doc.error().message};
    if (!doc->is_object())
        return invalid(field, field + " \"" + v.get<std::string>() + "\": must hold a JSON object");
    absolutize_paths(*doc, p.parent_path());
    return *doc;
}

}  // namespace

// ---------------------------------------------------------------------------------------

Result<Manifest> load_manifest(const std::string& path)
{
    std::string text;
    if (!cli::read_file(path, text))
        return Error{ErrorKind::io, "manifest", "manifest: cannot read " + path};
    auto doc = parse_json_strict(text, "manifest");
    if (!doc)
        return doc.error();
    if (!doc->is_object())
        return invalid("manifest", "manifest: must be a JSON object with an \"assets\" array");
    const fs::path base = fs::absolute(fs::path(path)).parent_path();
    for (const auto& [k, v] : doc->items())
        if (k != "assets" && k != "template" && k != "jobs" && k != "$schema" && k != "version")
            return invalid(k, "manifest." + k + ": unknown key; allowed keys: version, template, assets, jobs");
    Manifest m;
    if (doc->contains("version") && (*doc)["version"] != 1)
        return invalid("version", "manifest.version " + (*doc)["version"].dump() + ": must be 1");
    if (doc->contains("jobs")) {
        const json& j = (*doc)["jobs"];
        if (!j.is_number() || j.get<double>() != std::floor(j.get<double>()) || j.get<double>() < 1 ||
            j.get<double>() > 256)
            return invalid("jobs", "manifest.jobs " + j.dump() + ": must be an integer in [1, 256]");
        m.jobs = j.get<int>();
    }
    std::optional<json> tmpl;
    if (doc->contains("template")) {
        auto t = load_job_doc((*doc)["template"], base, "template");
        if (!t)
            return t.error();
        tmpl = *t;
    }
    if (!doc->contains("assets") || !(*doc)["assets"].is_array() || (*doc)["assets"].empty())
        return invalid("assets", "manifest.assets: required; must be a non-empty array of assets");
    const json& assets = (*doc)["assets"];
    std::vector<std::string> errors;
    std::set<std::string> names;
    for (size_t i = 0; i < assets.size() && errors.size() < kMaxReportedErrors; ++i) {
        const json& a = assets[i];
        std::string at = "assets[" + std::to_string(i) + "]";
        if (!a.is_object()) {
            errors.push_back(at + ": must be an object with name and job or overrides");
            continue;
        }
        std::string bad_key;
        for (const auto& [k, v] : a.items())
            if (k != "name" && k != "job" && k != "overrides")
                bad_key = k;
        if (!bad_key.empty()) {
            errors.push_back(at + "." + bad_key + ": unknown key; allowed keys: name, job, overrides");
            continue;
        }
        if (!a.contains("name") || !a["name"].is_string() || !valid_asset_name(a["name"].get<std::string>())) {
            errors.push_back(at + ".name " + (a.contains("name") ? a["name"].dump() : std::string("(missing)")) +
                             ": must be 1 to 64 characters of A-Z a-z 0-9 _ - . (not starting with '.')");
            continue;
        }
        std::string name = a["name"].get<std::string>();
        at += " (" + name + ")";
        if (!names.insert(name).second) {
            errors.push_back(at + ".name: duplicate of an earlier asset; names must be unique");
            continue;
        }
        json job;
        if (a.contains("job")) {
            auto d = load_job_doc(a["job"], base, "job");
            if (!d) {
                errors.push_back(at + "." + d.error().message);
                continue;
            }
            job = *d;
        } else if (tmpl) {
            job = *tmpl;
        } else {
            errors.push_back(at + ": needs \"job\", or a manifest \"template\" for its overrides");
            continue;
        }
        if (a.contains("overrides")) {
            if (!a["overrides"].is_object()) {
                errors.push_back(at + ".overrides: must be an object (a JSON merge patch of the job)");
                continue;
            }
            json patch = a["overrides"];
            absolutize_paths(patch, base);
            job.merge_patch(patch);
        }
        auto parsed = parse_job_value(job, "");
        if (!parsed) {
            errors.push_back(at + ": " + parsed.error().message);
            continue;
        }
        m.assets.push_back(BatchAsset{name, *parsed, job});
    }
    if (!errors.empty()) {
        std::string msg;
        for (const auto& e : errors)
            msg += (msg.empty() ? "" : "\n") + e;
        return invalid("assets", msg);
    }
    return m;
}

Result<std::string> asset_key(const BatchAsset& asset, const std::string& engine_version)
{
    std::string text =
        std::string(kKeyFormat) + "\nengine " + engine_version + "\njob " + job_to_json(asset.job).dump() + "\n";
    const std::pair<const char*, const std::string*> inputs[] = {
        {"texture", &asset.job.texture}, {"heightfield", &asset.job.heightfield}, {"labels", &asset.job.labels}};
    for (const auto& [key, path] : inputs) {
        if (path->empty())
            continue;
        std::string sha = sha256_file(*path);
        if (sha.empty())
            return Error{ErrorKind::io, key,
                         std::string(key) + " \"" + fs::path(*path).filename().string() + "\": cannot read"};
        text += std::string(key) + " " + sha + "\n";
    }
    return sha256_hex(text);
}

std::string outputs_stale_reason(const std::string& dir, const std::string& key)
{
    const fs::path d(dir);
    std::error_code ec;
    if (!fs::is_directory(d, ec))
        return "no outputs yet";
    std::string text;
    if (!cli::read_file((d / kStampName).string(), text))
        return std::string(kStampName) + " missing";
    json stamp = json::parse(text, nullptr, false);
    if (!stamp.is_object() || !stamp.contains("key") || !stamp["key"].is_string())
        return std::string(kStampName) + " unreadable";
    if (stamp["key"].get<std::string>() != key)
        return "inputs, parameters or engine version changed";
    std::string report_text;
    if (!cli::read_file((d / "report.json").string(), report_text))
        return "report.json missing";
    if (sha256_hex(report_text) != cli::json_string(stamp, "report_sha256"))
        return "report.json changed";
    json report = json::parse(report_text, nullptr, false);
    if (!report.is_object() || !report.contains("artifacts") || !report["artifacts"].is_array())
        return "report.json unreadable";
    for (const auto& a : report["artifacts"]) {
        std::string name = cli::json_string(a, "name");
        fs::path p = d / name;
        if (name.empty() || name.find("..") != std::string::npos || !fs::is_regular_file(p, ec))
            return name + " missing";
        if (int64_t(fs::file_size(p, ec)) != cli::json_integer(a, "bytes", -1))
            return name + " has the wrong size";
        if (sha256_file(p.string()) != cli::json_string(a, "sha256"))
            return name + " sha256 mismatch";
    }
    return "";
}


}  // namespace procbake
