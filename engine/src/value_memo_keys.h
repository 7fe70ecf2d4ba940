#pragma once
// What a bake hands refine_row when BakeOptions::value_memo is set (engine/value_memo.h):
// the memo, the caller's scope and one fingerprint per function the plan evaluates.
// Internal to the engine.
#include <string>
#include <vector>

#include "engine/value_memo.h"
#include "refine_internal.h"

namespace procbake {

struct MemoKeys {
    std::vector<MemoFunction> material;  // by material index (empty where unused)
    MemoFunction f2, r;
};

struct MemoUse {
    ValueMemo* memo = nullptr;
    std::string scope;
    MemoKeys keys;
};

/// The fingerprints of the functions `src` holds as refine_row evaluates them for `job`
/// and `plan` at `precision`: the pattern (every field), its domain offset, dims and
/// precision, and its tile's N and period when `src.lut`; R adds what places its corner
/// points (texture size, wrap, interpolation scale, seed). Deterministic.
MemoKeys make_memo_keys(const Job& job, const Plan& plan, const Sources& src, NoisePrecision precision,
                        ValueMemo& memo);

/// The memo's row id of refine_row's points, or 0 (no memo: `use` null, or a 3-D plan
/// with a heightfield, whose z the row key does not hold).
uint64_t memo_row(const MemoUse* use, const Plan& plan, bool has_height, const double* us, const double* vs,
                  size_t count);

}  // namespace procbake
