#include "ts/io/csv.hpp"

#include <cerrno>
#include <cmath>
#include <cstdlib>

#include "ts/io/errors.hpp"

namespace ts::io {

namespace {

// Splits text into records of fields; `lines` gets each record's first line number.
std::vector<std::vector<std::string>> parse(const std::string& text, const std::string& path, std::vector<int>& lines) {
  std::vector<std::vector<std::string>> records;
  std::vector<std::string> fields;
  std::string field;
  bool quoted = false, field_started = false, record_has_content = false;
  int line = 1, record_line = 1, quote_line = 0;
  auto end_field = [&] {
    fields.push_back(field);
    field.clear();
    field_started = false;
  };
  auto end_record = [&] {
    end_field();
    const bool blank = fields.size() == 1 && fields[0].empty() && !record_has_content;
    if (!blank) {
      records.push_back(std::move(fields));
      lines.push_back(record_line);
    }
    fields.clear();
    record_has_content = false;
  };
  for (std::size_t i = 0; i < text.size(); ++i) {
    const char c = text[i];
    if (quoted) {
      if (c == '"') {
        if (i + 1 < text.size() && text[i + 1] == '"') {
          field += '"';
          ++i;
        } else {
          quoted = false;
        }
      } else {
        if (c == '\n') ++line;
        field += c;
      }
      continue;
    }
    if (fields.empty() && field.empty() && !field_started && !record_has_content) record_line = line;
    if (c == '"' && !field_started && field.empty()) {
      quoted = true;
      field_started = true;
      record_has_content = true;
      quote_line = line;
    } else if (c == ',') {
      record_has_content = true;
      end_field();
    } else if (c == '\r' && i + 1 < text.size() && text[i + 1] == '\n') {
      continue;
    } else if (c == '\n') {
      end_record();
      ++line;
    } else {
      field += c;
      field_started = true;
      record_has_content = true;
    }
  }
  if (quoted) {
    throw InputError(path + ":" + std::to_string(quote_line) +
                     ": a quoted field is never closed (add the closing '\"')");
  }
  if (!field.empty() || !fields.empty() || record_has_content) end_record();
  return records;
}

}  // namespace

CsvTable read_csv(const std::string& path) {
  CsvTable t;
  t.path = path;
  std::vector<int> lines;
  auto records = parse(read_text_file(path), path, lines);
  if (records.empty()) throw InputError(path + ": the file is empty (expected a header row)");
  t.header = std::move(records.front());
  for (auto& h : t.header) {
    while (!h.empty() && (h.back() == ' ' || h.back() == '\t')) h.pop_back();
    while (!h.empty() && (h.front() == ' ' || h.front() == '\t')) h.erase(h.begin());
  }
  for (std::size_t r = 1; r < records.size(); ++r) {
    if (records[r].size() != t.header.size()) {
      throw InputError(path + ":" + std::to_string(lines[r]) + ": " + std::to_string(records[r].size()) +
                       " fields, but the header has " + std::to_string(t.header.size()));
    }
    t.rows.push_back(std::move(records[r]));
    t.lines.push_back(lines[r]);
  }
  return t;
}

std::size_t CsvTable::column(std::string_view name) const {
  for (std::size_t i = 0; i < header.size(); ++i) {
    if (header[i] == name) return i;
  }
  std::string have;
  for (const auto& h : header) have += (have.empty() ? "" : ",") + h;
  throw InputError(path + ": no column '" + std::string(name) + "' in the header (it has: " + have + ")");
}

double CsvTable::number(std::size_t row, std::size_t col) const {
  const std::string& s = rows.at(row).at(col);
  const char* begin = s.c_str();
  char* parsed_end = nullptr;
  errno = 0;
  const double v = std::strtod(begin, &parsed_end);
  const char* end = parsed_end != nullptr ? parsed_end : begin;  // strtod sets it
  while (*end == ' ' || *end == '\t') ++end;
  if (s.empty() || end == begin || *end != '\0' || errno == ERANGE || !std::isfinite(v)) {
    throw InputError(path + ":" + std::to_string(lines.at(row)) + ": column '" + header.at(col) + "' is '" + s +
                     "', not a finite number");
  }
  return v;
}

std::string csv_field(std::string_view text) {
  if (text.find_first_of(",\"\r\n") == std::string_view::npos) return std::string(text);
  std::string out = "\"";
  for (const char c : text) {
    if (c == '"') out += '"';
    out += c;
  }
  out += '"';
  return out;
}

}  // namespace ts::io
