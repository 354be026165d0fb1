#include "fullslam/cli.h"

#include <cmath>
#include <cstdarg>
#include <cstdio>
#include <cstdlib>
#include <filesystem>

#include "fullslam/graph/graph.h"
#include "fullslam/interrupt.h"

namespace fullslam::tools {
namespace {

void PrintLine(std::FILE* stream, const char* format, std::va_list args) {
  std::vfprintf(stream, format, args);
  std::fputc('\n', stream);
}

std::string Number(double x) {
  char text[32];
  std::snprintf(text, sizeof(text), "%g", x);
  return text;
}

// The value as a finite number, or an error naming it.
std::string ParseNumber(const std::string& value, double* x) {
  char* end = nullptr;
  *x = std::strtod(value.c_str(), &end);
  if (value.empty() || end != value.c_str() + value.size() || !std::isfinite(*x)) {
    return "'" + value + "' is not a number";
  }
  return {};
}

}  // namespace

void WriteJson(nlohmann::json j, std::ostream& out) {
  j["format_version"] = kJsonFormatVersion;
  out << j.dump(2) << '\n';
}

void Console::Result(const char* format, ...) const {
  std::va_list args;
  va_start(args, format);
  PrintLine(stdout, format, args);
  va_end(args);
}

void Console::Progress(const char* format, ...) const {
  if (quiet_) return;
  std::va_list args;
  va_start(args, format);
  PrintLine(stderr, format, args);
  va_end(args);
  std::fflush(stderr);
}

void Console::Note(const std::string& text) const {
  if (!quiet_) std::fprintf(stderr, "note: %s\n", text.c_str());
}

int Console::UsageError(const std::string& message) const {
  std::fflush(stdout);
  std::fprintf(
      stderr, "fullslam %s: error: %s\n", command_.c_str(), ShortenLongWords(message).c_str());
  return kExitUsage;
}

int Console::Error(const std::string& message) const {
  std::fflush(stdout);
  std::fprintf(
      stderr, "fullslam %s: error: %s\n", command_.c_str(), ShortenLongWords(message).c_str());
  return Interrupted() ? InterruptExitCode() : kExitFailure;
}

int Console::Error(const Status& status) const {
  const int code = Error(status.message());
  return status.code() == StatusCode::kCancelled && code == kExitFailure ? kExitInterrupted : code;
}

void AddQuietFlag(CLI::App* cmd, bool* quiet) {
  cmd->add_flag(
      "-q,--quiet", *quiet, "No progress lines or notes (results and errors still print)");
}

void AddSolverFlags(CLI::App* cmd,
                    std::string* solver,
                    std::string* linear_solver,
                    int* max_iterations,
                    const std::string& iterations_help) {
  cmd->add_option("--solver", *solver, "Minimiser (Gauss-Newton, Levenberg-Marquardt, dogleg)")
      ->check(OneOf({"gn", "lm", "dogleg"}))
      ->capture_default_str();
  cmd->add_option("--linear-solver", *linear_solver, "Linear solver")
      ->check(OneOf({"auto", "cholmod", "schur"}))
      ->capture_default_str();
  cmd->add_option("--max-iterations", *max_iterations, iterations_help)
      ->check(Integer(0, 1e9))
      ->capture_default_str();
}

CLI::Validator OneOf(const std::vector<std::string>& choices) {
  std::string list, comma_list;
  for (const std::string& c : choices) {
    list += (list.empty() ? "" : ",") + c;
    comma_list += (comma_list.empty() ? "" : ", ") + c;
  }
  return CLI::Validator(
      [choices, comma_list](std::string& value) -> std::string {
        for (const std::string& c : choices) {
          if (value == c) return {};
        }
        return "'" + value + "' is not one of " + comma_list;
      },
      "{" + list + "}");
}

CLI::Validator AtLeast(double min) {
  return CLI::Validator(
      [min](std::string& value) -> std::string {
        double x = 0;
        if (std::string e = ParseNumber(value, &x); !e.empty()) return e;
        return x >= min ? std::string() : value + " is not allowed; it must be >= " + Number(min);
      },
      ">=" + Number(min));
}

CLI::Validator Above(double min) {
  return CLI::Validator(
      [min](std::string& value) -> std::string {
        double x = 0;
        if (std::string e = ParseNumber(value, &x); !e.empty()) return e;
        return x > min ? std::string() : value + " is not allowed; it must be > " + Number(min);
      },
      ">" + Number(min));
}

CLI::Validator InRange(double min, double max) {
  const std::string range = "[" + Number(min) + ", " + Number(max) + "]";
  return CLI::Validator(
      [min, max, range](std::string& value) -> std::string {
        double x = 0;
        if (std::string e = ParseNumber(value, &x); !e.empty()) return e;
        return x >= min && x <= max ? std::string()
                                    : value + " is not allowed; it must be in " + range;
      },
      "in " + range);
}

CLI::Validator Probability() {
  return CLI::Validator(
      [](std::string& value) -> std::string {
        double x = 0;
        if (std::string e = ParseNumber(value, &x); !e.empty()) return e;
        return x > 0 && x < 1 ? std::string()
                              : value + " is not allowed; it must be a probability in (0, 1)";
      },
      "in (0, 1)");
}

CLI::Validator Integer(long double min, long double max) {
  // Bounds up to 1e15 in full, larger ones as 1.845e+19 (2^64 - 1).
  auto bound = [](long double x) {
    char text[48];
    std::snprintf(text, sizeof(text), std::fabs(x) < 1e15L ? "%.0Lf" : "%.4Lg", x);
    return std::string(text);
  };
  const std::string range = "[" + bound(min) + ", " + bound(max) + "]";
  return CLI::Validator(
      [min, max, range](std::string& value) -> std::string {
        // Digits with an optional leading minus and nothing else: strtold
        // alone would take "1.5", "1e3" and " 7", and CLI11 wraps "-1"
        // into an unsigned 2^64 - 1.
        const std::size_t digits_from = !value.empty() && value[0] == '-' ? 1 : 0;
        const bool digits = value.size() > digits_from &&
                            value.find_first_not_of("0123456789", digits_from) == std::string::npos;
        const long double x = digits ? std::strtold(value.c_str(), nullptr) : 0;
        if (digits && x >= min && x <= max && value.size() <= 24) return {};
        return "'" + value + "' is not allowed; it must be a whole number in " + range;
      },
      "integer in " + range);
}

std::string ShortenLongWords(const std::string& text) {
  constexpr std::size_t kLongest = 256, kKept = 200;
  std::string out;
  std::size_t i = 0;
  while (i < text.size()) {
    const std::size_t end = text.find_first_of(" \t\n", i);
    const std::size_t stop = end == std::string::npos ? text.size() : end;
    if (stop - i > kLongest) {
      out += text.substr(i, kKept) + "...(" + std::to_string(stop - i) + " characters)";
    } else {
      out += text.substr(i, stop - i);
    }
    if (stop < text.size()) out += text[stop];
    i = stop + 1;
  }
  return out;
}

Status OpenOutputs(const std::vector<std::pair<std::string, std::string>>& inputs,
                   const std::vector<NamedOutput>& outputs) {
  struct Named {
    std::string what, path;
    FileIdentity id;
  };
  std::vector<Named> inputs_seen, outputs_seen;
  for (const auto& [input, what] : inputs) {
    if (input.empty()) continue;
    // A dataset given as a folder: each file in it is an input.
    std::vector<std::string> paths{input};
    std::error_code error;
    if (std::filesystem::is_directory(input, error)) {
      for (const auto& entry : std::filesystem::directory_iterator(input, error)) {
        paths.push_back(entry.path().string());
      }
    }
    for (const std::string& path : paths) {
      ProtectInputFile(path);
      auto id = IdentifyFile(path);
      if (id.ok() && id->exists) inputs_seen.push_back({what, path, *id});
    }
  }
  for (const NamedOutput& output : outputs) {
    if (output.path.empty()) continue;
    auto id = IdentifyFile(output.path);
    if (!id.ok()) return Status(id.status().code(), output.option + ": " + id.status().message());
    const std::string named = output.option + " '" + output.path + "'";
    for (const Named& input : inputs_seen) {
      if (input.id == *id) {
        return Status::InvalidArgument(named + " is the same file as " + input.what + " '" +
                                       input.path + "'; inputs are never overwritten");
      }
    }
    for (const Named& other : outputs_seen) {
      if (other.id == *id && !id->special) {  // Both to /dev/null is fine.
        return Status::InvalidArgument(named + " is the same file as " + other.what + " '" +
                                       other.path + "'; give each output its own file");
      }
    }
    outputs_seen.push_back({output.option, output.path, *id});
  }
  for (const NamedOutput& output : outputs) {
    if (output.path.empty()) continue;
    if (Status s = output.file->Open(output.path); !s.ok()) {
      return Status(s.code(), output.option + ": " + s.message());
    }
  }
  return Status::Ok();
}

CLI::Validator RobustLossSpec() {
  return CLI::Validator(
      [](std::string& value) -> std::string {
        auto parsed = RobustLossFromString(value);
        return parsed.ok() ? std::string() : parsed.status().message();
      },
      "KERNEL[:SCALE]");
}

}  // namespace fullslam::tools
