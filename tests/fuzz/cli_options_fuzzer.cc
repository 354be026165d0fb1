// Fuzz target for the command-line option parser: every subcommand's flags
// and validators, exactly as `fullslam` registers them (AddAllCommands). The
// input is an argument list, one argument per line. Properties: parsing
// never crashes and throws nothing but CLI11's ParseError; its message, as
// main() prints it, stays short whatever the arguments; a parse that
// succeeds selects a command. Nothing is run.
#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <functional>
#include <string>
#include <vector>

#include <CLI/CLI.hpp>

#include "fullslam/cli.h"
#include "fullslam/commands.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  std::vector<std::string> args{"fullslam"};
  std::string current;
  for (std::size_t i = 0; i < size; ++i) {
    const char c = static_cast<char>(data[i]);
    if (c == '\n') {
      args.push_back(current);
      current.clear();
    } else {
      current += c;
    }
  }
  if (!current.empty()) args.push_back(current);
  if (args.size() > 64) return 0;  // Keeps each input fast; length is not the point.
  std::vector<char*> argv;
  for (std::string& a : args) argv.push_back(a.data());

  // Built once (ten subcommands take milliseconds to register) and cleared
  // before each parse, as CLI11 allows.
  static std::function<int()> run;
  static CLI::App& app = []() -> CLI::App& {
    static CLI::App built{"fullslam"};
    built.require_subcommand(1);
    built.set_version_flag("--version", "fullslam");
    fullslam::tools::AddAllCommands(&built, &run);
    return built;
  }();
  app.clear();
  run = nullptr;
  try {
    app.parse(static_cast<int>(argv.size()), argv.data());
  } catch (const CLI::ParseError& e) {
    const std::string shown = fullslam::tools::ShortenLongWords(e.what());
    // Each word at most 256 characters, or cut: the message is bounded by
    // the number of words, not by the size of any one argument.
    std::size_t word = 0;
    for (const char ch : shown) {
      word = (ch == ' ' || ch == '\n' || ch == '\t') ? 0 : word + 1;
      if (word > 300) {
        std::fprintf(stderr, "an unshortened word in: %.300s\n", shown.c_str());
        std::abort();
      }
    }
    return 0;
  }
  if (!run) std::abort();  // A successful parse always picks a subcommand.
  return 0;
}
