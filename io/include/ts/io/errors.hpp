// Errors a user can cause (a missing file, a bad field, an unreachable device), raised during
// configuration and start-up and turned into a message + non-zero exit by apps/.
#pragma once

#include <stdexcept>
#include <string>

namespace ts::io {

/// Bad input: `what()` names the file, field or value, says what was wrong and what to do.
class InputError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

/// Reads a whole file. Throws InputError naming the path and the OS reason when it cannot.
[[nodiscard]] std::string read_text_file(const std::string& path);

}  // namespace ts::io
