// Tokenising and number parsing shared by the text readers (graph_reader.cc,
// sensor_log.cc, dataset_import.cc, data_lines.cc): whitespace-separated
// tokens, CR and trailing blanks ignored, a UTF-8 byte-order mark before the
// first line skipped, numbers parsed exactly (std::from_chars) and required
// finite, and tokens echoed in errors capped in length.
#ifndef FULLSLAM_SRC_IO_TEXT_PARSING_H_
#define FULLSLAM_SRC_IO_TEXT_PARSING_H_

#include <charconv>
#include <cmath>
#include <limits>
#include <string>
#include <string_view>
#include <vector>

namespace fullslam::internal {

// Editors on Windows start UTF-8 files with EF BB BF; it is not part of the
// first token. Call on the first line of every text input.
inline void SkipByteOrderMark(std::string* first_line) {
  if (first_line->compare(0, 3, "\xEF\xBB\xBF") == 0) first_line->erase(0, 3);
}

// A token quoted for an error message. A hostile or broken file can hold a
// token of megabytes (a line with no blanks): echo only its start, and say
// how long it was, so that the message stays readable and small.
inline std::string Quote(std::string_view token) {
  constexpr std::size_t kMaxEchoed = 64;
  if (token.size() <= kMaxEchoed) return "'" + std::string(token) + "'";
  return "'" + std::string(token.substr(0, kMaxEchoed)) + "'…(" + std::to_string(token.size()) +
         " bytes)";
}

inline bool IsBlank(char c) { return c == ' ' || c == '\t' || c == '\r' || c == '\v' || c == '\f'; }

// Splits a line into whitespace-separated tokens (views into the line).
inline void Tokenize(std::string_view line, std::vector<std::string_view>* tokens) {
  tokens->clear();
  std::size_t i = 0;
  const std::size_t n = line.size();
  while (i < n) {
    while (i < n && IsBlank(line[i])) ++i;
    if (i == n) break;
    const std::size_t start = i;
    while (i < n && !IsBlank(line[i])) ++i;
    tokens->push_back(line.substr(start, i - start));
  }
}

enum class NumberError { kNone, kNotANumber, kOutOfRange, kNotFinite };

// Parses the whole token as a double ("+1.5", "1e-3"; not "nan" or "inf").
inline NumberError ParseDouble(std::string_view token, double* out) {
  if (!token.empty() && token[0] == '+') token.remove_prefix(1);
  const auto [end, ec] = std::from_chars(token.data(), token.data() + token.size(), *out);
  if (ec == std::errc::result_out_of_range) return NumberError::kOutOfRange;
  if (ec != std::errc() || end != token.data() + token.size()) return NumberError::kNotANumber;
  if (!std::isfinite(*out)) return NumberError::kNotFinite;
  return NumberError::kNone;
}

inline const char* Describe(NumberError error) {
  switch (error) {
    case NumberError::kNone:
    case NumberError::kNotANumber:
      return "a number";
    case NumberError::kOutOfRange:
      return "a number in double range";
    case NumberError::kNotFinite:
      return "a finite number";
  }
  return "a number";
}

// Parses the whole token as an integer of type Int; a number Int cannot
// hold is kOutOfRange (never wrapped or truncated).
template <typename Int>
NumberError ParseIntegerToken(std::string_view token, Int* out) {
  const auto [end, ec] = std::from_chars(token.data(), token.data() + token.size(), *out);
  if (end != token.data() + token.size()) return NumberError::kNotANumber;
  if (ec == std::errc::result_out_of_range) return NumberError::kOutOfRange;
  return ec == std::errc() ? NumberError::kNone : NumberError::kNotANumber;
}

template <typename Int>
bool ParseInteger(std::string_view token, Int* out) {
  return ParseIntegerToken(token, out) == NumberError::kNone;
}

// A double column that holds an integer id (the datasets' tables are read
// as doubles): true when `value` is a whole number that Int holds, so that
// a cast never truncates 6.5 to 6 or wraps 1e10.
// Int is signed; its range is [min, -min), both bounds exact as doubles.
template <typename Int>
bool WholeNumberIn(double value, Int* out) {
  static_assert(std::numeric_limits<Int>::is_signed, "a signed integer type");
  const auto min = static_cast<double>(std::numeric_limits<Int>::min());
  if (!(value == std::floor(value) && value >= min && value < -min)) return false;
  *out = static_cast<Int>(value);
  return true;
}

}  // namespace fullslam::internal

#endif  // FULLSLAM_SRC_IO_TEXT_PARSING_H_
