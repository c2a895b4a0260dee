// CSV tables (RFC 4180): a header row, then records; fields separated by commas, optionally
// double-quoted (a quote inside a quoted field is doubled). CRLF and LF line ends; blank lines
// are skipped. Used for batch inputs and outputs of the command line (e.g. `tissue-scan track`).
#pragma once

#include <string>
#include <string_view>
#include <vector>

namespace ts::io {

struct CsvTable {
  std::string path;  ///< the file it was read from (for messages)
  std::vector<std::string> header;
  std::vector<std::vector<std::string>> rows;  ///< every row has header.size() fields
  std::vector<int> lines;                      ///< 1-based source line of each row

  /// Index of the column called `name`. Throws InputError naming the file, the column and the
  /// header it has when there is none.
  [[nodiscard]] std::size_t column(std::string_view name) const;
  /// Field `col` of row `row` as a finite number. Throws InputError naming file:line, the column
  /// and the text when it is not one.
  [[nodiscard]] double number(std::size_t row, std::size_t col) const;
};

/// Reads a CSV file. Throws InputError naming the file (and line) when it cannot be read, is
/// empty, has an unterminated quote or a row with a different field count than the header.
[[nodiscard]] CsvTable read_csv(const std::string& path);

/// A field as CSV writes it: quoted (with doubled quotes) when it holds a comma, quote or line end.
[[nodiscard]] std::string csv_field(std::string_view text);

}  // namespace ts::io
