// The conventions every fullslam subcommand follows, in one place
// (docs/cli.md): exit codes, which stream a line goes to, --quiet, flag
// validators that say what is allowed, and the JSON outputs' format version.
#ifndef FULLSLAM_TOOLS_CLI_H_
#define FULLSLAM_TOOLS_CLI_H_

#include <ostream>
#include <string>
#include <utility>
#include <vector>

#include <CLI/CLI.hpp>
#include <nlohmann/json.hpp>

#include "fullslam/common/status.h"
#include "fullslam/io/atomic_file.h"

namespace fullslam::tools {

// Exit codes. 0: success. 1: a data or runtime error (a file that cannot be
// read or written or does not follow its format, an invalid graph, a
// failed solve). 2: a usage error (an unknown flag, a missing or malformed
// value, a value out of range, options that do not go together). 128 + the
// signal number when a run was interrupted (130 for Ctrl-C, 143 for
// SIGTERM); a second signal also exits with it, at once.
inline constexpr int kExitOk = 0;
inline constexpr int kExitFailure = 1;
inline constexpr int kExitUsage = 2;
inline constexpr int kExitInterrupted = 130;  // 128 + SIGINT.

// Every JSON file the program writes carries this as "format_version"; it
// changes when a key changes meaning or goes away (docs/formats.md).
inline constexpr int kJsonFormatVersion = 1;
// Writes `j` with "format_version" set, indented by 2, and a newline.
void WriteJson(nlohmann::json j, std::ostream& out);

// A subcommand's console. Results (the final report lines, tables of
// figures) go to stdout; progress lines, notes and errors to stderr.
// --quiet silences progress and notes, never results or errors.
class Console {
 public:
  // `command` names the subcommand in error lines ("fullslam optimize: …").
  explicit Console(std::string command, bool quiet = false)
      : command_(std::move(command)), quiet_(quiet) {}
  void set_quiet(bool quiet) { quiet_ = quiet; }
  bool quiet() const { return quiet_; }

  // A result line (printf format, a newline added) on stdout.
  void Result(const char* format, ...) const __attribute__((format(printf, 2, 3)));
  // A progress line (printf format, a newline added) on stderr, flushed.
  void Progress(const char* format, ...) const __attribute__((format(printf, 2, 3)));
  // "note: TEXT" on stderr.
  void Note(const std::string& text) const;
  // "fullslam COMMAND: error: MESSAGE" on stderr; returns kExitUsage.
  int UsageError(const std::string& message) const;
  int UsageError(const Status& status) const { return UsageError(status.message()); }
  // The same line; returns the interrupt's exit code when the run was
  // interrupted (or `status` is kCancelled), else kExitFailure.
  int Error(const std::string& message) const;
  int Error(const Status& status) const;
  // UsageError for an kInvalidArgument status (options that do not go
  // together, as OpenOutputs reports them), else Error.
  int ErrorOrUsage(const Status& status) const {
    return status.code() == StatusCode::kInvalidArgument ? UsageError(status) : Error(status);
  }

 private:
  std::string command_;
  bool quiet_;
};

// Adds -q,--quiet to `cmd`, bound to `quiet`.
void AddQuietFlag(CLI::App* cmd, bool* quiet);

// --solver, --linear-solver and --max-iterations, with their choices and
// defaults (optimize and run share them); `iterations_help` says what the
// limit counts.
void AddSolverFlags(CLI::App* cmd,
                    std::string* solver,
                    std::string* linear_solver,
                    int* max_iterations,
                    const std::string& iterations_help);

// Validators whose --help text says what is allowed and whose errors say
// what was given (CLI11 puts the option's name in front):
// "{a,b,c}"; "--method: 'hough' is not one of spike, trees, lines".
CLI::Validator OneOf(const std::vector<std::string>& choices);
// A number at least `min` (">= min"), or above it ("> min").
CLI::Validator AtLeast(double min);
CLI::Validator Above(double min);
// A number in [min, max] ("in [min, max]").
CLI::Validator InRange(double min, double max);
// A probability strictly between 0 and 1 ("in (0, 1)"): a chi-square gate
// of 0 or 1 has no finite threshold.
CLI::Validator Probability();
// A whole number in [min, max] (no sign for min >= 0, no fraction, no
// overflow): counts, seeds, indices. "--seed: '-1' is not allowed; it must
// be a whole number in [0, 18446744073709551615]".
CLI::Validator Integer(long double min, long double max);
// A robust kernel KERNEL[:SCALE] as RobustLossFromString reads it.
CLI::Validator RobustLossSpec();

// `text` with every word (a run of non-space characters) longer than 256
// characters cut to its first 200 and its length: an error message never echoes
// a megabyte-long token.
std::string ShortenLongWords(const std::string& text);

// An output of a command, with the option that names it.
struct NamedOutput {
  AtomicFile* file;
  std::string path;    // Empty: not asked for; skipped.
  std::string option;  // "-o", "--json", ...
};
// Before any work: protects every input from being written
// (ProtectInputFile), then checks that no output is an input or another
// output under any spelling (same file by device and inode, or the same
// folder and name), and opens every output. The error names the options:
// "--json './a.g2o' is the same file as the input 'a.g2o'".
Status OpenOutputs(const std::vector<std::pair<std::string, std::string>>& inputs,
                   const std::vector<NamedOutput>& outputs);

}  // namespace fullslam::tools

#endif  // FULLSLAM_TOOLS_CLI_H_
