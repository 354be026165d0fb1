// Tokenising and number parsing shared by the text readers (graph_reader.cc,
// sensor_log.cc): whitespace-separated tokens, CR and trailing blanks
// ignored, numbers parsed exactly (std::from_chars) and required finite.
#ifndef FULLSLAM_SRC_IO_TEXT_PARSING_H_
#define FULLSLAM_SRC_IO_TEXT_PARSING_H_

#include <charconv>
#include <cmath>
#include <string_view>
#include <vector>

namespace fullslam::internal {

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

// Parses the whole token as an integer.
template <typename Int>
bool ParseInteger(std::string_view token, Int* out) {
  const auto [end, ec] = std::from_chars(token.data(), token.data() + token.size(), *out);
  return ec == std::errc() && end == token.data() + token.size();
}

}  // namespace fullslam::internal

#endif  // FULLSLAM_SRC_IO_TEXT_PARSING_H_
