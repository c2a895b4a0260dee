#include "ts/io/json_output.hpp"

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
