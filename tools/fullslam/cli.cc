#include "fullslam/cli.h"

#include <cmath>
#include <cstdarg>
#include <cstdio>
#include <cstdlib>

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

int UsageExitCode(int cli11_exit_code) {
  return cli11_exit_code == static_cast<int>(CLI::ExitCodes::Success) ? kExitOk : kExitUsage;
}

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
  std::fprintf(stderr, "fullslam %s: error: %s\n", command_.c_str(), message.c_str());
  return kExitUsage;
}

int Console::Error(const std::string& message) const {
  std::fflush(stdout);
  std::fprintf(stderr, "fullslam %s: error: %s\n", command_.c_str(), message.c_str());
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
      ->check(AtLeast(0))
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

CLI::Validator RobustLossSpec() {
  return CLI::Validator(
      [](std::string& value) -> std::string {
        auto parsed = RobustLossFromString(value);
        return parsed.ok() ? std::string() : parsed.status().message();
      },
      "KERNEL[:SCALE]");
}

}  // namespace fullslam::tools
