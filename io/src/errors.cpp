#include "ts/io/errors.hpp"

#include <cerrno>
#include <cstring>
#include <fstream>
#include <sstream>

#include "ts/core/errno_text.hpp"

namespace ts::io {

std::string read_text_file(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) {
    throw InputError("cannot open '" + path + "': " + ts::errno_text(errno).c_str() +
                     " (check the path and its permissions)");
  }
  std::ostringstream ss;
  ss << in.rdbuf();
  if (in.bad()) {
    throw InputError("cannot read '" + path + "': " + ts::errno_text(errno).c_str());
  }
  return ss.str();
}

}  // namespace ts::io
