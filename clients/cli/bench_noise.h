#pragma once
#include <string>
#include <vector>

namespace procbake {
/// `procbake bench noise …`: prints ns per sample and Msamples/s. Exit 0, or 2 on bad options.
int bench_noise_command(const std::vector<std::string>& args);
}  // namespace procbake
