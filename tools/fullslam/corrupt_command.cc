// fullslam corrupt IN -o OUT --false-loops N --seed S [--labels FILE]: a copy of
// a pose graph with N random false loop closures added (the "random"
// outliers of Sünderhauf & Protzel's Vertigo benchmarks): each joins two
// distinct non-consecutive poses drawn uniformly, with a measurement drawn
// uniformly (translation in ±`--extent` m per axis, any heading / any
// rotation) and the information of the file's first odometry edge. The
// labels file lists the added edges ("i j" per line) for
// `fullslam optimize --true-outliers`.
#include <cmath>
#include <cstdio>
#include <memory>
#include <random>
#include <string>

#include <CLI/CLI.hpp>

#include "fullslam/cli.h"
#include "fullslam/commands.h"
#include "fullslam/io/atomic_file.h"
#include "fullslam/io/graph_io.h"

namespace fullslam::tools {
namespace {

struct CorruptArgs {
  std::string input;
  std::string output;
  std::string labels;
  int false_loops = 100;
  std::uint64_t seed = 1;
  double extent = 10.0;
  bool quiet = false;
};

int RunCorrupt(const CorruptArgs& args) {
  const Console console("corrupt", args.quiet);
  AtomicFile output, labels;
  if (Status s = OpenOutputs({{args.input, "the input"}},
                             {{&output, args.output, "-o"}, {&labels, args.labels, "--labels"}});
      !s.ok()) {
    return console.ErrorOrUsage(s);
  }
  auto document = ReadGraphFile(args.input);
  if (!document.ok()) return console.Error(document.status());
  GraphDocument& doc = *document;
  Graph& graph = doc.graph;
  std::vector<Key> poses;
  for (const auto& v : graph.variables()) {
    if (IsPose(v.type)) poses.push_back(v.id);
  }
  if (poses.size() < 3) return console.Error(args.input + ": needs at least 3 poses");
  const Factor* odometry = nullptr;
  for (const auto& f : graph.factors()) {
    if ((f.type == FactorType::kBetweenPose2 || f.type == FactorType::kBetweenPose3) &&
        !f.IsLoopClosure()) {
      odometry = &f;
      break;
    }
  }
  if (odometry == nullptr)
    return console.Error(args.input + ": no odometry edge to copy information from");
  const Factor reference = *odometry;
  const bool is_3d = reference.type == FactorType::kBetweenPose3;
  std::mt19937_64 rng(args.seed);
  std::uniform_int_distribution<std::size_t> pick(0, poses.size() - 1);
  std::uniform_real_distribution<double> unit(-1.0, 1.0);
  std::normal_distribution<double> gauss(0.0, 1.0);
  if (!args.labels.empty()) labels.stream() << "# false loop closures added by fullslam corrupt\n";
  for (int n = 0; n < args.false_loops; ++n) {
    Key a = 0, b = 0;
    do {
      a = poses[pick(rng)];
      b = poses[pick(rng)];
    } while (a == b || a - b == 1 || b - a == 1);
    const Eigen::Vector3d t(
        args.extent * unit(rng), args.extent * unit(rng), args.extent * unit(rng));
    Factor f;
    if (is_3d) {
      Eigen::Quaterniond q(gauss(rng), gauss(rng), gauss(rng), gauss(rng));  // Uniform on SO(3).
      q.normalize();
      f = Factor::BetweenPose3(a, b, Pose3(q, t), reference.information, FactorRole::kLoopClosure);
    } else {
      f = Factor::BetweenPose2(a,
                               b,
                               Pose2(t.x(), t.y(), M_PI * unit(rng)),
                               reference.information.topLeftCorner<3, 3>(),
                               FactorRole::kLoopClosure);
    }
    const std::size_t index = graph.AddFactor(f);
    doc.lines.push_back({GraphDocument::LineKind::kFactor, index});
    if (!args.labels.empty()) labels.stream() << a << ' ' << b << '\n';
  }
  if (Status s = WriteG2o(doc, output.stream()); !s.ok()) return console.Error(s);
  if (Status s = output.Commit(); !s.ok()) return console.Error(s);
  if (!args.labels.empty()) {
    if (Status s = labels.Commit(); !s.ok()) return console.Error(s);
  }
  console.Result("added %d false loop closures to %s -> %s",
                 args.false_loops,
                 args.input.c_str(),
                 args.output.c_str());
  return kExitOk;
}

}  // namespace

void AddCorruptCommand(CLI::App* app, std::function<int()>* run) {
  auto args = std::make_shared<CorruptArgs>();
  CLI::App* cmd =
      app->add_subcommand("corrupt", "Add random false loop closures to a pose graph (seeded)");
  cmd->add_option("input", args->input, "Input graph file")->required();
  cmd->add_option("-o,--output", args->output, "Output g2o file")->required();
  cmd->add_option("--false-loops", args->false_loops, "How many false loop closures to add")
      ->check(Integer(0, 1e8))
      ->capture_default_str();
  cmd->add_option("--seed", args->seed, "Seed")
      ->check(Integer(0, 18446744073709551615.0L))
      ->capture_default_str();
  cmd->add_option("--extent", args->extent, "Translation range of the false measurements [m]")
      ->check(Above(0))
      ->capture_default_str();
  cmd->add_option("--labels", args->labels, "Write the added edges ('i j' per line) here");
  AddQuietFlag(cmd, &args->quiet);
  cmd->callback([run, args] { *run = [args] { return RunCorrupt(*args); }; });
}

}  // namespace fullslam::tools
