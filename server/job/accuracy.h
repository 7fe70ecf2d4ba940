#pragma once
/// report.json's "accuracy" and "quality" sections (issue 5) from a MeasuredBake
/// (engine/quality.h: the bake, its error against the reference and, with an error
/// budget, the search that chose lut.size and octaves).
#include <nlohmann/json.hpp>

#include "engine/quality.h"

namespace procbake {

/// "accuracy": the reference in words, pixels and values measured, rmse, max, psnr_db
/// (null when the bake equals its reference).
nlohmann::json accuracy_json(const MeasuredBake& m);

/// "quality": the budget, the chosen candidate, predicted and measured RMSE, the floor,
/// every attempt and the model; null without a budget.
nlohmann::json quality_json(const MeasuredBake& m);

}  // namespace procbake
