#include "ts/io/json_output.hpp"

#include "ts/io/errors.hpp"

#include <cstdio>
#include <stdexcept>
#include <string>

namespace ts::io {

void emit_json_object(const nlohmann::json& object) {
  if (!object.is_object()) {
    throw std::logic_error("emit_json_object: the --json output must be a JSON object");
  }
  const std::string text = object.dump(-1, ' ', false, nlohmann::json::error_handler_t::replace);
  std::fwrite(text.data(), 1, text.size(), stdout);
  std::fputc('\n', stdout);
  std::fflush(stdout);
}

}  // namespace ts::io

namespace ts::io {

nlohmann::json parse_json_object(const std::string& text, const std::string& path, const std::string& kind,
                                 const std::string& expected) {
  nlohmann::json doc;
  try {
    doc = nlohmann::json::parse(text, nullptr, true, /*ignore_comments=*/true);
  } catch (const nlohmann::json::parse_error& e) {
    throw InputError(path + ": not a " + kind + " JSON file: " + e.what());
  }
  if (!doc.is_object()) {
    throw InputError(path + ": not a " + kind + " (expected " + expected + ")");
  }
  return doc;
}

}  // namespace ts::io
