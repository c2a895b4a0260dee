// The `--json` contract: exactly one JSON object on stdout; progress and logs go to stderr.
#pragma once

#include <nlohmann/json.hpp>

namespace ts::io {

/// Writes `object` (must be a JSON object) as one line on stdout and flushes. Throws
/// std::logic_error if `object` is not an object (a programming error, never user input).
void emit_json_object(const nlohmann::json& object);

}  // namespace ts::io
