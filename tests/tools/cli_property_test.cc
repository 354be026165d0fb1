// The CLI's promises, checked mechanically over a corpus of hostile
// invocations of every subcommand (docs/cli.md):
//  - no crash, no hang, no signal death: exit 0, 1 or 2 within a time bound
//    and (outside the sanitizers) under a 2 GiB address-space cap;
//  - every input byte-identical afterwards (same inode, same bytes);
//  - refused (exit != 0): a message on stderr that names the file or option,
//    never longer than a few lines, and no output or temporary file left;
//  - accepted (exit 0): no temporary file left, and every output readable by
//    the project's own readers with no NaN or infinity in it.
// Plus one signal test per long-running subcommand: SIGINT or SIGTERM while
// it works leaves no output and no temporary file, exit 128 + signal.
#include <dirent.h>
#include <fcntl.h>
#include <signal.h>
#include <sys/resource.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <functional>
#include <map>
#include <regex>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "fullslam/eval/trajectory_file.h"
#include "fullslam/io/graph_io.h"
#include "fullslam/io/sensor_log.h"
#include "testing/cli_commands.h"

namespace {

using ::testing::HasSubstr;

// The CLI is built like this test: under AddressSanitizer (whose shadow
// memory needs terabytes of address space) no cap, and more time.
#if defined(__SANITIZE_ADDRESS__)
constexpr bool kSanitized = true;
#elif defined(__has_feature)
#if __has_feature(address_sanitizer)
constexpr bool kSanitized = true;
#else
constexpr bool kSanitized = false;
#endif
#else
constexpr bool kSanitized = false;
#endif
constexpr double kTimeBoundS = kSanitized ? 240.0 : 60.0;
constexpr rlim_t kAddressSpaceCap = rlim_t{2} << 30;  // 2 GiB.

struct Outcome {
  int exit_code = -1;  // -1: killed by a signal or by the time bound.
  int signal = 0;      // The signal that ended it, if any.
  bool timed_out = false;
  std::string err;
  double seconds = 0;
};

std::string ReadAll(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  std::stringstream text;
  text << in.rdbuf();
  return text.str();
}

void WriteAll(const std::string& path, const std::string& text) {
  std::ofstream(path, std::ios::binary) << text;
}

// Runs the CLI in `cwd` with `args`; stdout is discarded, stderr kept.
// `while_running`, if given, is called every 5 ms with the child's pid until
// it exits (signal tests).
Outcome RunCli(const std::vector<std::string>& args,
               const std::string& cwd,
               const std::function<void(pid_t)>& while_running = {}) {
  const std::string err_path = cwd + "/.stderr";
  const auto start = std::chrono::steady_clock::now();
  const pid_t pid = ::fork();
  if (pid == 0) {
    if (::chdir(cwd.c_str()) != 0) ::_exit(126);
    const int err = ::open(err_path.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
    const int null = ::open("/dev/null", O_RDWR);
    ::dup2(null, 0);
    ::dup2(null, 1);
    ::dup2(err, 2);
    if (!kSanitized) {
      const rlimit cap{kAddressSpaceCap, kAddressSpaceCap};
      ::setrlimit(RLIMIT_AS, &cap);
    }
    std::vector<char*> argv{const_cast<char*>(FULLSLAM_CLI)};
    for (const std::string& a : args) argv.push_back(const_cast<char*>(a.c_str()));
    argv.push_back(nullptr);
    ::execv(FULLSLAM_CLI, argv.data());
    ::_exit(127);
  }
  Outcome outcome;
  int status = 0;
  while (true) {
    const pid_t done = ::waitpid(pid, &status, WNOHANG);
    if (done == pid) break;
    outcome.seconds =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    if (outcome.seconds > kTimeBoundS) {
      outcome.timed_out = true;
      ::kill(pid, SIGKILL);
      ::waitpid(pid, &status, 0);
      break;
    }
    if (while_running) while_running(pid);
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
  }
  outcome.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  if (WIFEXITED(status)) outcome.exit_code = WEXITSTATUS(status);
  if (WIFSIGNALED(status)) outcome.signal = WTERMSIG(status);
  outcome.err = ReadAll(err_path);
  std::remove(err_path.c_str());
  return outcome;
}

// Every entry under `dir` (recursively), as "relative/path".
std::vector<std::string> Tree(const std::string& dir, const std::string& prefix = "") {
  std::vector<std::string> names;
  DIR* d = ::opendir(dir.c_str());
  if (d == nullptr) return names;
  while (dirent* e = ::readdir(d)) {
    const std::string name = e->d_name;
    if (name == "." || name == ".." || name == ".stderr") continue;
    names.push_back(prefix + name);
    struct stat st {};
    if (::lstat((dir + "/" + name).c_str(), &st) == 0 && S_ISDIR(st.st_mode)) {
      for (const std::string& sub : Tree(dir + "/" + name, prefix + name + "/")) {
        names.push_back(sub);
      }
    }
  }
  ::closedir(d);
  return names;
}

// What an input is: its type, inode and bytes.
std::map<std::string, std::string> Snapshot(const std::string& dir) {
  std::map<std::string, std::string> snapshot;
  for (const std::string& name : Tree(dir)) {
    struct stat st {};
    const std::string path = dir + "/" + name;
    if (::lstat(path.c_str(), &st) != 0) continue;
    std::string what = std::to_string(st.st_mode) + ":" + std::to_string(st.st_ino) + ":";
    if (S_ISREG(st.st_mode)) what += ReadAll(path);
    snapshot[name] = what;
  }
  return snapshot;
}

bool IsTemporary(const std::string& name) {
  const std::string base = name.substr(name.find_last_of('/') + 1);
  return base.rfind(".fullslam-", 0) == 0 || name.find(".tmp") != std::string::npos;
}

// An output's problem, or "" when the project's readers accept it.
std::string CheckOutput(const std::string& path) {
  struct stat st {};
  if (::stat(path.c_str(), &st) != 0 || !S_ISREG(st.st_mode)) return {};
  const std::string text = ReadAll(path);
  static const std::regex non_finite(R"((^|[\s,:\[])[-+]?(nan|inf|infinity)([\s,\]]|$))",
                                     std::regex::icase);
  if (std::regex_search(text, non_finite)) return "a NaN or infinity in it";
  auto ends = [&path](const char* ext) {
    const std::string e(ext);
    return path.size() > e.size() && path.compare(path.size() - e.size(), e.size(), e) == 0;
  };
  if (ends(".g2o")) {
    auto read = fullslam::ReadGraphFile(path);
    if (!read.ok()) return read.status().message();
  } else if (ends(".log")) {
    auto read = fullslam::ReadSensorLogFile(path);
    if (!read.ok()) return read.status().message();
  } else if (ends(".tum")) {
    auto read = fullslam::ReadTumFile(path);
    if (!read.ok()) return read.status().message();
  } else if (ends(".json")) {
    if (!nlohmann::json::accept(text)) return "not JSON";
  }
  return {};
}

enum class Expect { kRefused, kAccepted, kEither };

struct Case {
  std::vector<std::string> args;
  Expect expect;
  std::string message;  // Refused: stderr names this (a file or an option).
};

// The corpus's folders: in/ (inputs, never to change) and out/ (emptied
// after every case).
class CliPropertyTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite();
  static void TearDownTestSuite() { std::filesystem::remove_all(root_); }
  static std::string root_, in_, out_;
  static std::vector<Case> cases_;
  static std::map<std::string, int> cases_per_command_;

  static void Add(std::vector<std::string> args, Expect expect, std::string message = {}) {
    ++cases_per_command_[args[0]];
    cases_.push_back({std::move(args), expect, std::move(message)});
  }
  static void AddInputVariants(const std::vector<std::string>& before,
                               const std::vector<std::string>& after,
                               const std::string& good_input,
                               bool bom_accepted);
  static void AddOutputVariants(const std::vector<std::string>& base,
                                std::size_t output_index,
                                const std::string& input,
                                bool folder_output);
  static void AddNumericOptionVariants(const std::vector<std::string>& base);
  static void RemoveOutputs();
  void Check(const Case& c);
};

std::string CliPropertyTest::root_, CliPropertyTest::in_, CliPropertyTest::out_;
std::vector<Case> CliPropertyTest::cases_;
std::map<std::string, int> CliPropertyTest::cases_per_command_;

void CliPropertyTest::RemoveOutputs() {
  std::filesystem::remove_all(out_);
  std::filesystem::create_directories(out_);
}

void CliPropertyTest::Check(const Case& c) {
  std::string line;
  for (const std::string& a : c.args) line += (a.size() > 80 ? a.substr(0, 80) + "..." : a) + " ";
  const auto inputs_before = Snapshot(in_);
  const Outcome o = RunCli(c.args, root_);
  SCOPED_TRACE("fullslam " + line + "\nstderr: " + o.err.substr(0, 2000));
  EXPECT_FALSE(o.timed_out) << "over " << kTimeBoundS << " s";
  EXPECT_EQ(o.signal, 0) << "killed by signal " << o.signal;
  EXPECT_TRUE(o.exit_code == 0 || o.exit_code == 1 || o.exit_code == 2) << o.exit_code;
  EXPECT_TRUE(Snapshot(in_) == inputs_before) << "an input changed";
  EXPECT_LT(o.err.size(), 4000u) << "stderr too long";
  const std::vector<std::string> outputs = Tree(out_);
  if (o.exit_code != 0) {
    EXPECT_NE(c.expect, Expect::kAccepted) << "refused";
    EXPECT_THAT(o.err, HasSubstr("error")) << "no error line";
    if (!c.message.empty()) {
      EXPECT_THAT(o.err, HasSubstr(c.message));
    }
    for (const std::string& name : outputs) {
      struct stat st {};
      ::lstat((out_ + "/" + name).c_str(), &st);
      // An output folder may be created before the refusal; no file in it.
      EXPECT_TRUE(S_ISDIR(st.st_mode)) << "left behind: " << name;
    }
  } else {
    EXPECT_NE(c.expect, Expect::kRefused) << "accepted";
    for (const std::string& name : outputs) {
      EXPECT_FALSE(IsTemporary(name)) << "temporary file left: " << name;
      EXPECT_EQ(CheckOutput(out_ + "/" + name), "") << name;
    }
  }
  RemoveOutputs();
}

// Inputs that must be refused (missing, a folder, garbage, a megabyte-long
// token) or accepted (a UTF-8 byte-order mark).
void CliPropertyTest::AddInputVariants(const std::vector<std::string>& before,
                                       const std::vector<std::string>& after,
                                       const std::string& good_input,
                                       bool bom_accepted) {
  auto with = [&](const std::string& input) {
    std::vector<std::string> args = before;
    args.push_back(input);
    args.insert(args.end(), after.begin(), after.end());
    return args;
  };
  Add(with("in/missing.file"), Expect::kRefused, "in/missing.file");
  Add(with("in/folder"), Expect::kRefused, "in/folder");
  Add(with("in/garbage.bin"), Expect::kRefused, "in/garbage.bin");
  Add(with("in/long_token.txt"), Expect::kRefused, "in/long_token.txt");
  Add(with("in/empty.txt"), Expect::kEither);
  if (bom_accepted) Add(with("in/bom_" + good_input), Expect::kAccepted);
  Add(with("in/" + good_input), Expect::kAccepted);
}

// The output at `output_index` of `base` replaced by every hostile spelling:
// the input itself (as given, with ./, absolute, through a symbolic or a hard
// link), a missing folder, a folder, a FIFO nobody reads; and the accepted
// ones: /dev/null (file outputs) and a 255-character name.
void CliPropertyTest::AddOutputVariants(const std::vector<std::string>& base,
                                        std::size_t output_index,
                                        const std::string& input,
                                        bool folder_output) {
  auto with = [&](const std::string& output) {
    std::vector<std::string> args = base;
    args[output_index] = output;
    return args;
  };
  if (!input.empty() && !folder_output) {
    for (const std::string& spelling : {"in/" + input,
                                        "./in/" + input,
                                        in_ + "/" + input,
                                        "in/link_" + input,
                                        "in/hard_" + input}) {
      Add(with(spelling), Expect::kRefused, spelling);
    }
  }
  Add(with("out/no/such/folder/x"), Expect::kRefused, "out/no/such/folder");
  if (!folder_output) {
    Add(with("out"), Expect::kRefused, "out");
    Add(with("in/fifo"), Expect::kRefused, "in/fifo");
    Add(with("/dev/null"), Expect::kAccepted);
    Add(with("out/" + std::string(250, 'n') + ".txt"), Expect::kAccepted);
  } else {
    Add(with("in/garbage.bin"), Expect::kRefused, "in/garbage.bin");  // A file, not a folder.
  }
}

// Every FLOAT and INT option in the command's --help, with values no option
// takes: not a number, NaN, infinities, overflow; for whole numbers also a
// fraction; and values that may be taken (huge, negative) whose run must
// still keep every promise.
void CliPropertyTest::AddNumericOptionVariants(const std::vector<std::string>& base) {
  const Outcome help = [&] {
    std::vector<std::string> args{base[0], "--help"};
    const std::string path = root_ + "/.help";
    const pid_t pid = ::fork();
    if (pid == 0) {
      const int fd = ::open(path.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
      ::dup2(fd, 1);
      ::execl(FULLSLAM_CLI, FULLSLAM_CLI, base[0].c_str(), "--help", nullptr);
      ::_exit(127);
    }
    int status = 0;
    ::waitpid(pid, &status, 0);
    Outcome o;
    o.err = ReadAll(path);
    std::remove(path.c_str());
    return o;
  }();
  static const std::regex option(R"(\s(--[a-z0-9-]+) (FLOAT|INT)\b)");
  for (auto it = std::sregex_iterator(help.err.begin(), help.err.end(), option);
       it != std::sregex_iterator();
       ++it) {
    const std::string name = (*it)[1], type = (*it)[2];
    std::vector<std::string> refused{"abc", "nan", "inf", "-inf", "1e999", ""};
    if (type == "INT") {
      refused.push_back("1.5");
      refused.push_back("99999999999999999999999");
    }
    // Under the sanitizers only the values that are accepted: a refused one
    // never leaves the option parser, which the sanitized CLI options
    // fuzzer (tests/fuzz) covers; they are two thirds of the numeric
    // cases. The Release suite runs every one.
    for (const std::string& value : kSanitized ? std::vector<std::string>{} : refused) {
      std::vector<std::string> args = base;
      args.push_back(name);
      args.push_back(value);
      Add(args, Expect::kRefused, name);
    }
    for (const char* value : {"-1", "0", "1e300"}) {
      std::vector<std::string> args = base;
      args.push_back(name);
      args.push_back(value);
      Add(args, Expect::kEither);
    }
  }
}

void CliPropertyTest::SetUpTestSuite() {
  // One folder per process: ctest runs each test in its own process, and
  // in parallel.
  root_ = ::testing::TempDir() + "/cli_property_" + std::to_string(::getpid());
  in_ = root_ + "/in";
  out_ = root_ + "/out";
  ASSERT_EQ(std::system(
                ("rm -rf '" + root_ + "' && mkdir -p '" + in_ + "/folder' '" + out_ + "'").c_str()),
            0);
  const std::string data = FULLSLAM_TEST_DATA_DIR;
  for (const char* name : {"loop2d.g2o", "laser_scan.log", "corrected_small.carmen"}) {
    WriteAll(in_ + "/" + name, ReadAll(data + "/" + name));
  }
  // A simulated log, its EKF trajectory and truth, and a run folder to plot.
  ASSERT_EQ(RunCli({"simulate", "--steps", "30", "-o", "in/sim.log", "-q"}, root_).exit_code, 0);
  ASSERT_EQ(RunCli({"ekf", "in/sim.log", "-o", "out/ekf", "-q"}, root_).exit_code, 0);
  WriteAll(in_ + "/est.tum", ReadAll(out_ + "/ekf/trajectory.tum"));
  WriteAll(in_ + "/gt.tum", ReadAll(out_ + "/ekf/truth.tum"));
  ASSERT_EQ(RunCli({"run", "in/sim.log", "-o", "in/run", "-q"}, root_).exit_code, 0);
  // Raw laser scans and a run on their landmarks: plot --laser-log maps them.
  ASSERT_EQ(
      RunCli({"simulate", "--steps", "30", "--scans", "-o", "in/scans.log", "-q"}, root_).exit_code,
      0);
  ASSERT_EQ(RunCli({"extract", "in/scans.log", "-o", "in/scan_obs.log", "-q"}, root_).exit_code, 0);
  ASSERT_EQ(RunCli({"run", "in/scan_obs.log", "-o", "in/scan_run", "-q"}, root_).exit_code, 0);
  RemoveOutputs();
  // Hostile inputs.
  for (const char* name : {"loop2d.g2o", "sim.log", "corrected_small.carmen", "est.tum"}) {
    WriteAll(in_ + "/bom_" + name, "\xEF\xBB\xBF" + ReadAll(in_ + "/" + name));
    ASSERT_EQ(::symlink(name, (in_ + "/link_" + name).c_str()), 0);
    ASSERT_EQ(::link((in_ + "/" + name).c_str(), (in_ + "/hard_" + name).c_str()), 0);
  }
  ASSERT_EQ(::mkdir((in_ + "/col").c_str(), 0755), 0);
  WriteAll(in_ + "/col/summary.json", ReadAll(in_ + "/sim.log"));
  WriteAll(in_ + "/empty.txt", "");
  // The reported cases: one scan of 5000 observations (memory), odometry of
  // 1e308 (non-finite state), a non-PSD odometry covariance, a stationary
  // trajectory (sim3 scale), a CARMEN line with the wrong beam count, an
  // offset id beyond 32 bits.
  std::string scan =
      "FULLSLAM_LOG 1\nSTART 0 0 0 0\nODOM 0.5 0.5 0 0 0.0004 0 0 0.0004 0 0.000025\n";
  scan += "SCAN 0.5 5000 0.01 0.0001\n";
  for (int i = 0; i < 5000; ++i) {
    scan += "OBS " + std::to_string(1.0 + (i * 37 % 1400) / 100.0) + " " +
            std::to_string(-3.1 + (i * 61 % 620) / 100.0) + " -\n";
  }
  WriteAll(in_ + "/big_scan.log", scan);
  WriteAll(in_ + "/inf_odom.log",
           "FULLSLAM_LOG 1\nSTART 0 0 0 0\nODOM 0.5 1e308 0 0 0.0004 0 0 0.0004 0 0.000025\n"
           "SCAN 0.5 1 0.01 0.0001\nOBS 2 0.1 -\nODOM 1 1e308 0 0 0.0004 0 0 0.0004 0 0.000025\n");
  WriteAll(in_ + "/non_psd.log",
           "FULLSLAM_LOG 1\nSTART 0 0 0 0\nODOM 0.5 0.5 0 0 1 2 0 1 0 1\n"
           "SCAN 0.5 1 0.01 0.0001\nOBS 2 0.1 -\n");
  std::string stationary;
  for (int i = 0; i < 10; ++i) stationary += std::to_string(i) + " 1 2 0 0 0 0 1\n";
  WriteAll(in_ + "/stationary.tum", stationary);
  WriteAll(in_ + "/beam_count.carmen", ReadAll(data + "/beam_count_mismatch.carmen"));
  WriteAll(in_ + "/offset_id.g2o",
           "VERTEX_SE3:QUAT 0 0 0 0 0 0 0 1\nVERTEX_TRACKXYZ 1 1 0 0\n"
           "PARAMS_SE3OFFSET 4294967296 0 0 0 0 0 0 1\n"
           "EDGE_SE3_TRACKXYZ 0 1 4294967296 1 0 0 1 0 0 1 0 1\n");
  std::string garbage(4096, '\0');
  for (std::size_t i = 0; i < garbage.size(); ++i) garbage[i] = static_cast<char>((i * 7919) % 251);
  WriteAll(in_ + "/garbage.bin", garbage);
  WriteAll(in_ + "/long_token.txt", "VERTEX_SE2 " + std::string(1 << 20, '7') + " 0 0\n");
  ASSERT_EQ(::mkfifo((in_ + "/fifo").c_str(), 0644), 0);
  WriteAll(in_ + "/spec.json",
           R"({"worlds": ["uniform"], "steps": 10, "estimators": ["ekf", "graph"], "runs": 2,
               "seed": 3})");
  WriteAll(
      in_ + "/sweep.json",
      R"({"datasets": ["loop2d.g2o"], "optimizers": [{"name": "gn"}, {"name": "lm", "solver": "lm"}]})");
  WriteAll(in_ + "/sweep_missing.json",
           R"({"datasets": ["nope.g2o"], "optimizers": [{"name": "gn"}]})");

  using V = std::vector<std::string>;
  // Every subcommand: a base invocation, its input and output variants,
  // its numeric options, and the cases the issue tracker reported.
  const V optimize{"optimize", "in/loop2d.g2o", "-o", "out/o.g2o"};
  AddInputVariants({"optimize"}, {"-o", "out/o.g2o"}, "loop2d.g2o", true);
  AddOutputVariants(optimize, 3, "loop2d.g2o", false);
  for (const char* flag : {"--json", "--plot", "--classification"}) {
    V args = optimize;
    args.insert(args.end(), {flag, "in/loop2d.g2o"});
    Add(args, Expect::kRefused, flag);
    args.back() = "out/o.g2o";  // The same path as -o.
    Add(args, Expect::kRefused, flag);
  }
  AddNumericOptionVariants(optimize);

  const V simulate{"simulate", "--steps", "20", "-o", "out/s.log", "--g2o", "out/s.g2o"};
  AddOutputVariants(simulate, 4, "", false);
  Add({"simulate", "-o", "out/x", "--g2o", "out/x"}, Expect::kRefused, "--g2o");
  Add({"simulate", "--steps", "5", "--speed", "1e308", "-o", "out/s.log"}, Expect::kEither);
  AddNumericOptionVariants(simulate);

  const V import{"import", "carmen", "in/corrected_small.carmen", "-o", "out/c.log"};
  AddInputVariants({"import", "carmen"}, {"-o", "out/c.log"}, "corrected_small.carmen", true);
  AddOutputVariants(import, 4, "corrected_small.carmen", false);
  AddNumericOptionVariants(import);

  const V extract{"extract", "in/laser_scan.log", "-o", "out/e.log"};
  AddInputVariants({"extract"}, {"-o", "out/e.log"}, "laser_scan.log", false);
  AddOutputVariants(extract, 3, "", false);
  Add({"extract", "in/laser_scan.log", "-o", "in/laser_scan.log"}, Expect::kRefused, "-o");
  AddNumericOptionVariants(extract);

  for (const char* command : {"ekf", "run"}) {
    const V base{command, "in/sim.log", "-o", "out/r"};
    AddInputVariants({command}, {"-o", "out/r"}, "sim.log", true);
    AddOutputVariants(base, 3, "sim.log", true);
    AddNumericOptionVariants(base);
    // The output folder holds the input under the name of an output.
    Add({command, "in/col/summary.json", "-o", "in/col"}, Expect::kRefused, "summary.json");
  }

  const V consistency{"consistency", "--runs", "1", "--steps", "10", "-o", "out/c"};
  AddOutputVariants(consistency, 6, "", true);
  AddNumericOptionVariants(consistency);

  const V campaign{"campaign", "in/spec.json", "-o", "out/cp", "--jobs", "2"};
  AddOutputVariants(campaign, 3, "", true);
  AddNumericOptionVariants(campaign);
  for (const char* spec :
       {"in/garbage.bin", "in/empty.txt", "in/fifo", "in/folder", "in/nope.json", "in/sim.log"}) {
    Add({"campaign", spec, "-o", "out/cp"}, Expect::kRefused, spec);
  }
  Add({"campaign", "in/spec.json", "-o", "out/cp", "--partition", "debug"},
      Expect::kRefused,
      "--slurm");
  Add({"campaign", "in/spec.json"}, Expect::kRefused, "-o");
  Add({"campaign", "in/sweep.json", "-o", "out/cp", "-q"}, Expect::kAccepted);
  Add({"campaign", "in/spec.json", "-o", "out/cp", "--slurm", "--partition", "debug\ntouch x"},
      Expect::kRefused,
      "--partition");
  Add({"campaign", "in/spec.json", "-o", "out/cp", "--slurm", "--mem", "1G --x"},
      Expect::kRefused,
      "--mem");
  Add({"campaign", "in/sweep_missing.json", "-o", "out/cp"}, Expect::kRefused, "nope.g2o");
  Add({"campaign", "merge", "in/folder"}, Expect::kRefused, "in/folder");
  Add({"campaign", "shard", "in/folder", "0"}, Expect::kRefused, "in/folder");

  const V corrupt{"corrupt", "in/loop2d.g2o", "-o", "out/c.g2o", "--labels", "out/l.txt"};
  AddInputVariants({"corrupt"}, {"-o", "out/c.g2o"}, "loop2d.g2o", true);
  AddOutputVariants(corrupt, 3, "loop2d.g2o", false);
  Add({"corrupt", "in/loop2d.g2o", "-o", "out/x", "--labels", "out/x"},
      Expect::kRefused,
      "--labels");
  Add({"corrupt", "in/loop2d.g2o", "-o", "out/c.g2o", "--labels", "in/loop2d.g2o"},
      Expect::kRefused,
      "--labels");
  AddNumericOptionVariants(corrupt);

  const V eval{"eval", "in/est.tum", "in/gt.tum", "--json", "out/e.json"};
  AddInputVariants({"eval"}, {"in/gt.tum"}, "est.tum", true);
  AddOutputVariants(eval, 4, "est.tum", false);
  Add({"eval", "in/est.tum", "in/gt.tum", "--json", "in/gt.tum"}, Expect::kRefused, "--json");
  AddNumericOptionVariants(eval);

  for (const char* command : {"ekf", "run"}) {
    Add({command, "in/big_scan.log", "-o", "out/r", "-q"}, Expect::kAccepted);
    Add({command, "in/inf_odom.log", "-o", "out/r"}, Expect::kRefused, "not finite");
    Add({command, "in/non_psd.log", "-o", "out/r"}, Expect::kRefused, "positive semi-definite");
  }
  Add({"eval", "in/stationary.tum", "in/stationary.tum", "--align", "sim3"},
      Expect::kRefused,
      "do not spread");
  Add({"import", "carmen", "in/beam_count.carmen", "-o", "out/c.log"},
      Expect::kRefused,
      "beam_count.carmen");
  Add({"optimize", "in/offset_id.g2o", "-o", "out/o.g2o"}, Expect::kRefused, "4294967296");
  // A campaign with a rank-deficient run records it and goes on.
  Add({"consistency",
       "--world",
       "manhattan",
       "--runs",
       "2",
       "--seed",
       "25",
       "--association",
       "jcbb",
       "-o",
       "out/c",
       "-q"},
      Expect::kAccepted);
  Add({"plot", "in/missing"}, Expect::kRefused, "in/missing");
  Add({"plot", "in/garbage.bin"}, Expect::kRefused, "in/garbage.bin");
  Add({"plot", "in/folder"}, Expect::kRefused, "in/folder");
  // plot --laser-log: refusals leave the folder as it was.
  for (const char* log : {"in/missing.file", "in/folder", "in/garbage.bin", "in/empty.txt"}) {
    Add({"plot", "in/scan_run", "--laser-log", log}, Expect::kRefused, log);
  }
  Add({"plot", "in/run", "--laser-log", "in/sim.log"}, Expect::kRefused, "has no LASER records");
  Add({"plot", "in/scan_run", "--map-resolution", "0.1"}, Expect::kRefused, "requires --laser-log");
  Add({"plot", "in/scan_run", "--laser-log", "in/scans.log", "--map-resolution", "1e-7"},
      Expect::kRefused,
      "more than the limit");
  for (const char* flag : {"--map-resolution", "--map-max-range", "--map-free-range"}) {
    for (const char* value : {"-1", "nan", "inf", "1e999", "x"}) {
      Add({"plot", "in/scan_run", "--laser-log", "in/scans.log", flag, value},
          Expect::kRefused,
          flag);
    }
  }
}

// The corpus in two halves (every other case), so that a parallel ctest
// runs them side by side: under the sanitizers each half takes minutes.
TEST_F(CliPropertyTest, OddCasesKeepThePromises) {
  for (std::size_t k = 1; k < cases_.size(); k += 2) Check(cases_[k]);
}

TEST_F(CliPropertyTest, EvenCasesKeepThePromises) {
  for (std::size_t k = 0; k < cases_.size(); k += 2) Check(cases_[k]);
  std::string counts;
  for (const auto& [command, n] : cases_per_command_)
    counts += command + " " + std::to_string(n) + ", ";
  std::printf("cli property corpus: %zu cases (%s)\n", cases_.size(), counts.c_str());
  for (const char* command : fullslam::testing::kCliCommands) {
    EXPECT_GT(cases_per_command_[command], 0) << command;
  }
}

// The plot command writes into its input folder: its inputs must survive.
TEST_F(CliPropertyTest, PlotKeepsItsFolderAndWritesReadableFiles) {
  ASSERT_EQ(std::system(("cp -r '" + in_ + "/run' '" + out_ + "/p'").c_str()), 0);
  const auto before = Snapshot(out_ + "/p");
  const Outcome o = RunCli({"plot", "out/p", "-q"}, root_);
  EXPECT_EQ(o.exit_code, 0) << o.err;
  const auto after = Snapshot(out_ + "/p");
  for (const auto& [name, what] : before) EXPECT_EQ(after.at(name), what) << name;
  for (const std::string& name : Tree(out_ + "/p")) EXPECT_FALSE(IsTemporary(name)) << name;
  RemoveOutputs();
}

// plot --laser-log writes the maps beside the plots, and the report shows them.
TEST_F(CliPropertyTest, PlotWithALaserLogWritesTheMapsAndShowsThem) {
  ASSERT_EQ(std::system(("cp -r '" + in_ + "/scan_run' '" + out_ + "/m'").c_str()), 0);
  const Outcome o = RunCli({"plot", "out/m", "--laser-log", "in/scans.log"}, root_);
  EXPECT_EQ(o.exit_code, 0) << o.err;
  EXPECT_THAT(o.err, HasSubstr("from 31 of 31 LASER scans at the poses of graph_trajectory.tum"));
  for (const char* name :
       {"map.pgm", "map.yaml", "map.png", "map_truth.pgm", "map_truth.yaml", "map_truth.png"}) {
    EXPECT_EQ(ReadAll(out_ + "/m/" + name).empty(), false) << name;
  }
  EXPECT_THAT(ReadAll(out_ + "/m/map.yaml"), HasSubstr("image: map.pgm\n"));
  EXPECT_THAT(ReadAll(out_ + "/m/report.html"), HasSubstr("src=\"data:image/png;base64,"));
  for (const std::string& name : Tree(out_ + "/m")) EXPECT_FALSE(IsTemporary(name)) << name;
  RemoveOutputs();
}

// A signal while a subcommand works: exit 128 + signal, no output, no
// temporary file, inputs untouched. The signal goes out as soon as the
// command has opened its outputs (a temporary file exists), so it lands
// while the command reads or computes.
class CliSignalTest : public CliPropertyTest {
 protected:
  static void SetUpTestSuite() {
    CliPropertyTest::SetUpTestSuite();
    ASSERT_EQ(
        RunCli({"simulate", "--steps", "20000", "-o", "in/long.log", "--g2o", "in/long.g2o", "-q"},
               root_)
            .exit_code,
        0);
    ASSERT_EQ(RunCli({"simulate", "--scans", "--steps", "3000", "-o", "in/scans.log", "-q"}, root_)
                  .exit_code,
              0);
    std::string tum;
    for (int i = 0; i < 100000; ++i) {
      tum += std::to_string(i) + " " + std::to_string(std::cos(i * 1e-3)) + " " +
             std::to_string(std::sin(i * 1e-3)) + " 0 0 0 0 1\n";
    }
    WriteAll(in_ + "/long.tum", tum);
  }

  void ExpectCleanStop(const std::vector<std::string>& args, int signal, bool twice = false) {
    SCOPED_TRACE("fullslam " + args[0] + " with signal " + std::to_string(signal));
    const auto inputs_before = Snapshot(in_);
    int sent = 0;
    const Outcome o = RunCli(args, root_, [&](pid_t pid) {
      if (sent == (twice ? 2 : 1)) return;
      bool started = false;
      for (const std::string& name : Tree(out_)) started = started || IsTemporary(name);
      if (!started) return;
      ::kill(pid, signal);
      ++sent;
      if (twice) std::this_thread::sleep_for(std::chrono::milliseconds(20));
    });
    EXPECT_GT(sent, 0) << "finished (exit " << o.exit_code << ") before the signal: " << o.err;
    EXPECT_EQ(o.exit_code, 128 + signal) << o.err;
    for (const std::string& name : Tree(out_)) {
      struct stat st {};
      ::lstat((out_ + "/" + name).c_str(), &st);
      EXPECT_TRUE(S_ISDIR(st.st_mode)) << "left behind: " << name;
    }
    EXPECT_TRUE(Snapshot(in_) == inputs_before) << "an input changed";
    RemoveOutputs();
  }
};

TEST_F(CliSignalTest, EveryLongRunningCommandStopsCleanly) {
  ExpectCleanStop({"simulate", "--steps", "5000000", "-o", "out/s.log", "--g2o", "out/s.g2o"},
                  SIGINT);
  ExpectCleanStop({"simulate", "--steps", "5000000", "-o", "out/s.log"}, SIGTERM);
  ExpectCleanStop({"ekf", "in/long.log", "-o", "out/r"}, SIGINT);
  ExpectCleanStop({"ekf", "in/long.log", "-o", "out/r"}, SIGTERM);
  ExpectCleanStop({"run", "in/long.log", "-o", "out/r"}, SIGINT);
  ExpectCleanStop({"run", "in/long.log", "-o", "out/r"}, SIGINT, /*twice=*/true);
  ExpectCleanStop({"consistency", "--runs", "100", "--steps", "300", "-o", "out/c"}, SIGTERM);
  ExpectCleanStop({"optimize", "in/long.g2o", "-o", "out/o.g2o", "--json", "out/o.json"}, SIGINT);
  ExpectCleanStop({"optimize", "in/long.g2o", "-o", "out/o.g2o", "--json", "out/o.json"},
                  SIGINT,
                  /*twice=*/true);
  ExpectCleanStop({"corrupt", "in/long.g2o", "-o", "out/c.g2o", "--labels", "out/l.txt"}, SIGINT);
  ExpectCleanStop({"extract", "in/scans.log", "-o", "out/e.log"}, SIGTERM);
  ExpectCleanStop({"eval", "in/long.tum", "in/long.tum", "--json", "out/e.json"}, SIGINT);
}

}  // namespace
