#pragma once
// Runs a Catch2 check once per SIMD target this machine runs (HWY_DYNAMIC_DISPATCH
// follows set_simd_target), then restores the best target.
#include <catch2/catch.hpp>

#include <string>

#include "engine/noise_batch.h"

namespace procbake::test {

inline void on_every_simd_target(void (*check)())
{
    struct Guard {
        ~Guard() { set_simd_target("best"); }
    } guard;
    REQUIRE(!simd_targets().empty());
    for (const std::string& target : simd_targets()) {
        INFO("target " << target);
        REQUIRE(set_simd_target(target));
        check();
    }
}

}  // namespace procbake::test
