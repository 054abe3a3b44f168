#include "hjspar/track_csv.hpp"

#include <array>
#include <cerrno>
#include <charconv>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string_view>

namespace hjspar {
namespace {

constexpr std::array<const char*, 4> kColumns = {"x_m", "y_m", "w_tr_right_m", "w_tr_left_m"};

std::string_view trim(std::string_view s) {
  const auto blank = [](char c) { return c == ' ' || c == '\t' || c == '\r' || c == '\v' || c == '\f'; };
  while (!s.empty() && blank(s.front())) s.remove_prefix(1);
  while (!s.empty() && blank(s.back())) s.remove_suffix(1);
  return s;
}

// A field as it may appear in an error message: printable ASCII, other bytes escaped, long ones cut.
std::string quoted(std::string_view s) {
  constexpr std::size_t kMaxShown = 40;
  std::string out = "'";
  for (std::size_t i = 0; i < s.size() && i < kMaxShown; ++i) {
    const auto c = static_cast<unsigned char>(s[i]);
    if (c >= 0x20 && c < 0x7f && c != '\\') {
      out += static_cast<char>(c);
    } else {
      char buf[8];
      std::snprintf(buf, sizeof buf, "\\x%02x", c);
      out += buf;
    }
  }
  if (s.size() > kMaxShown) out += "...";
  return out + "'";
}

double parse_field(std::string_view field, int column, const std::string& where, bool first_row) {
  const std::string_view text = trim(field);
  std::string_view digits = text;
  if (!digits.empty() && digits.front() == '+') {  // from_chars rejects a leading '+'; allow one
    digits.remove_prefix(1);
    if (!digits.empty() && (digits.front() == '-' || digits.front() == '+')) digits = "?";  // "+-1" is no number
  }
  double value = 0;
  const auto [end, error] = std::from_chars(digits.data(), digits.data() + digits.size(), value);
  const std::string name = std::string("field ") + std::to_string(column + 1) + " (" + kColumns[column] + ")";
  if (text.empty()) throw TrackError(where + ": " + name + " is empty");
  if (error == std::errc::result_out_of_range)
    throw TrackError(where + ": " + name + " is out of range: " + quoted(text));
  if (error != std::errc() || end != digits.data() + digits.size()) {
    std::string hint = first_row ? " (a header line must start with '#')" : "";
    throw TrackError(where + ": " + name + " is not a number: " + quoted(text) + hint);
  }
  if (!std::isfinite(value)) throw TrackError(where + ": " + name + " is not finite: " + quoted(text));
  return value;
}

}  // namespace

TrackRows parse_track_csv(const std::string& text, const std::string& source) {
  TrackRows rows;
  std::string_view rest(text);
  if (rest.substr(0, 3) == "\xEF\xBB\xBF") rest.remove_prefix(3);  // UTF-8 byte-order mark
  int line_number = 0;
  while (!rest.empty()) {
    const std::size_t newline = rest.find('\n');
    const std::string_view line = trim(rest.substr(0, newline));
    rest = newline == std::string_view::npos ? std::string_view() : rest.substr(newline + 1);
    ++line_number;
    if (line.empty() || line.front() == '#') continue;
    const std::string where = source + ":" + std::to_string(line_number);
    std::array<std::string_view, 4> fields;
    std::size_t count = 0, start = 0;
    for (std::size_t i = 0; i <= line.size(); ++i) {
      if (i < line.size() && line[i] != ',') continue;
      if (count < fields.size()) fields[count] = line.substr(start, i - start);
      ++count;
      start = i + 1;
    }
    if (count != fields.size())
      throw TrackError(where + ": expected 4 comma-separated fields (x_m, y_m, w_tr_right_m, w_tr_left_m), got " +
                       std::to_string(count));
    const bool first_row = rows.points.empty();
    TrackPoint p{};
    p.x = parse_field(fields[0], 0, where, first_row);
    p.y = parse_field(fields[1], 1, where, first_row);
    p.w_right = parse_field(fields[2], 2, where, first_row);
    p.w_left = parse_field(fields[3], 3, where, first_row);
    rows.points.push_back(p);
    rows.lines.push_back(line_number);
  }
  return rows;
}

TrackRows read_track_csv(const std::string& path) {
  std::error_code ec;
  if (std::filesystem::is_directory(path, ec)) throw TrackError(path + ": is a directory, not a track file");
  std::ifstream in(path, std::ios::binary);
  if (!in) throw TrackError(path + ": cannot open the track file (" + std::strerror(errno) + ")");
  std::ostringstream text;
  text << in.rdbuf();
  if (in.bad()) throw TrackError(path + ": reading the track file failed");
  return parse_track_csv(text.str(), path);
}

}  // namespace hjspar
