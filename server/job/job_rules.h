#pragma once
// Internal to job_spec.cpp and job_rules.cpp: the accessors both read a schema-checked job
// document with, and the rules a JSON Schema cannot state (cross-field limits, paths,
// quality vs. lut), checked after the schema and before the document becomes a Job.
#include <cstdint>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "engine/status.h"
#include "job/job_spec.h"
#include "job/messages.h"

namespace procbake::job_rules {

/// The member `key` of an object, or nullptr.
const nlohmann::json* member(const nlohmann::json& obj, const char* key);
/// The number at `key`, or `fallback` when absent.
double number_or(const nlohmann::json& obj, const char* key, double fallback);
/// Only for schema-checked integers: they may arrive as 2.0.
int64_t integer_of(const nlohmann::json& v);

/// Collects rule errors up to a cap, like the schema validator.
struct RuleErrors {
    std::vector<Error>& errors;
    std::size_t max_errors;

    void add(ErrorKind kind, const std::string& field, std::string message)
    {
        if (errors.size() < max_errors)
            errors.push_back(Error{kind, field, std::move(message)});
    }
    void invalid_value(const std::string& field, const nlohmann::json& value, const std::string& what)
    {
        add(ErrorKind::invalid_input, field, field + " " + describe_value(value) + ": " + what);
    }
    void invalid_field(const std::string& field, const std::string& what)
    {
        add(ErrorKind::invalid_input, field, field + ": " + what);
    }
};

/// Appends every rule error of a schema-valid `doc` to `out` (up to its cap).
void check_rules(const nlohmann::json& doc, const ParseLimits& limits, RuleErrors& out);

}  // namespace procbake::job_rules
