// A file with the given text in the system's temporary directory, for tests of file readers.
#pragma once

#include <filesystem>
#include <fstream>
#include <string>

namespace ts::test {

inline std::string temp_file(const std::string& name, const std::string& text) {
  const auto p = std::filesystem::temp_directory_path() / name;
  std::ofstream(p) << text;
  return p.string();
}

}  // namespace ts::test
