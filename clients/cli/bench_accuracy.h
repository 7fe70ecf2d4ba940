#pragma once
/// `procbake bench accuracy [--quick] [--out DIR] [--sample JOB.json] [--threads N]`:
/// what accuracy costs in time (issue 5). Bakes three jobs while sweeping each knob on
/// its own and writes DIR/accuracy.csv, DIR/accuracy.md and DIR/accuracy.svg.
#include <string>
#include <vector>

namespace procbake {

/// Exit code: 0 ok, 2 bad arguments or job, 1 a bake or a write failed.
int cmd_bench(const std::vector<std::string>& args);

}  // namespace procbake
