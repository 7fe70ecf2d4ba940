#pragma once
// Small job documents and their error messages, shared by the job spec tests.
#include <string>

#include "job/job_spec.h"

namespace procbake::test {

// The example job of the engine issue, with its LUT period moved to the top-level key
// (issue 13) and without its heightfield (a LUT cannot tabulate a 3-D domain).
inline const char* const kIssueExample = R"({
  "texture": "sample/texture.png",
  "colorspace": "srgb",
  "output": { "scale": 8 },
  "interpolation": { "mode": "fractal", "r_min": 0.1, "octaves": 3, "H": 0.9, "lacunarity": 2.1, "scale": 1.0 },
  "materials": [ { "match": "#3050a0", "function": "water", "coef": 0.4 },
                 { "match": "#c0a870", "function": "sand",  "coef": 0.5 } ],
  "blend": { "mode": "nonuniform", "f2": { "function": "fbm", "octaves": 2, "H": 1.0, "scale": 0.25 } },
  "period": [4, 6],
  "lut": { "size": 256 },
  "outputs": [ "refined", "luts", "normal", "height" ],
  "seed": 7
})";


/// A minimal job with extra top-level members, e.g. with(R"("seed": 3)").
inline std::string with(const std::string& members)
{
    return R"({"texture": "t.png")" + (members.empty() ? std::string() : ", " + members) + "}";
}

/// The message of the error parse_job reports; "" when the job is accepted.
inline std::string error_of(const std::string& text, const ParseLimits& limits = {})
{
    auto job = parse_job(text, "", limits);
    return job ? std::string() : job.error().message;
}

}  // namespace procbake::test
