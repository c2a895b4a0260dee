// The `--json` contract: exactly one JSON object on stdout; progress and logs go to stderr. And
// the JSON input files the dVRK writes (with // and /* */ comments).
#pragma once

#include <nlohmann/json.hpp>
#include <string>

namespace ts::io {

/// Writes `object` (must be a JSON object) as one line on stdout and flushes. Throws
/// std::logic_error if `object` is not an object (a programming error, never user input).
void emit_json_object(const nlohmann::json& object);

/// Parses `text` (read from `path`) as JSON with comments; throws InputError "PATH: not a KIND
/// JSON file: <parser message>" when it is not JSON, or "PATH: not a KIND (expected EXPECTED)" when
/// it is not an object.
[[nodiscard]] nlohmann::json parse_json_object(const std::string& text, const std::string& path,
                                               const std::string& kind, const std::string& expected);

}  // namespace ts::io
