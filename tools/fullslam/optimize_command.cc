// fullslam optimize IN -o OUT: read a graph file, optimise it, write it back.
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <limits>
#include <memory>
#include <optional>
#include <set>
#include <sstream>
#include <string>
#include <utility>
#include <vector>

#include <CLI/CLI.hpp>
#include <nlohmann/json.hpp>

#include "fullslam/backend/initialization.h"
#include "fullslam/backend/optimizer.h"
#include "fullslam/commands.h"
#include "fullslam/eval/outlier_eval.h"
#include "fullslam/interrupt.h"
#include "fullslam/io/atomic_file.h"
#include "fullslam/io/graph_io.h"
#include "fullslam/report/svg_plot.h"

namespace fullslam::tools {
namespace {

struct OptimizeArgs {
  std::string input;
  std::string output;
  std::string json_path;
  int max_iterations = 100;
  std::string solver = "gn";
  std::string linear_solver = "auto";
  std::string init = "auto";
  std::vector<Key> fix;
  bool skip_unknown = false;
  bool skip_self_edges = false;
  int threads = 1;
  bool quiet = false;
  bool solver_report = false;
  std::string plot;
  std::string robust;  // KERNEL[:SCALE]
  std::string robust_on = "loops";
  std::string outliers = "none";
  int gnc_verify_rounds = Optimizer::Options().gnc_verify_rounds;
  int gnc_starts = 2;
  std::string classification;  // One loop closure per line.
  bool drop_outliers = false;
  std::string true_outliers;  // "i j" per false loop closure, for precision/recall.
};

// Pose positions in file order and landmark positions (x–y; 3D projected).
void Positions(const Graph& graph,
               std::vector<Eigen::Vector2d>* poses,
               std::vector<Eigen::Vector2d>* landmarks) {
  poses->clear();
  landmarks->clear();
  for (const auto& v : graph.variables()) {
    if (!v.has_estimate) continue;
    (IsPose(v.type) ? poses : landmarks)->emplace_back(v.value[0], v.value[1]);
  }
}

int Fail(const std::string& message) {
  std::fprintf(stderr, "fullslam optimize: error: %s\n", message.c_str());
  return 1;
}

// Each loop closure's keys and verdict (plain data for eval/outlier_eval.h);
// the rejected factors' indices into `rejected`, and a line per loop closure
// into `classification` when given.
std::vector<LoopClosureVerdict> Verdicts(const Graph& graph,
                                         const Optimizer::Summary& summary,
                                         std::ostream* classification,
                                         const std::string& method,
                                         std::set<std::size_t>* rejected) {
  if (classification != nullptr) {
    *classification << "# factor_index from to chi2 weight inlier|outlier (" << method << ")\n";
  }
  std::vector<LoopClosureVerdict> verdicts;
  verdicts.reserve(summary.loop_closures.size());
  for (const auto& c : summary.loop_closures) {
    const Factor& f = graph.factors()[c.factor];
    if (!c.inlier) rejected->insert(c.factor);
    verdicts.push_back({f.keys[0], f.keys[1], c.inlier});
    if (classification != nullptr) {
      *classification << c.factor << ' ' << f.keys[0] << ' ' << f.keys[1] << ' '
                      << FormatDouble(c.chi2) << ' ' << FormatDouble(c.weight) << ' '
                      << (c.inlier ? "inlier" : "outlier") << '\n';
    }
  }
  return verdicts;
}

int RunOptimize(const OptimizeArgs& args) {
  // First of all: a Ctrl-C at any point must leave no partial output.
  InstallInterruptHandler();
  const auto start = std::chrono::steady_clock::now();
  auto since_start = [&] {
    return std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  };
  Optimizer::Options options;
  options.max_iterations = args.max_iterations;
  options.num_threads = args.threads;
  auto minimizer = MinimizerTypeFromString(args.solver);
  if (!minimizer.ok()) return Fail(minimizer.status().message());
  options.minimizer = *minimizer;
  auto linear = LinearSolverChoiceFromString(args.linear_solver);
  if (!linear.ok()) return Fail(linear.status().message());
  options.linear_solver = *linear;
  auto init = InitMethodFromString(args.init);
  if (!init.ok()) return Fail(init.status().message());
  auto outlier_method = OutlierMethodFromString(args.outliers);
  if (!outlier_method.ok()) return Fail(outlier_method.status().message());
  options.outliers = *outlier_method;
  options.gnc_verify_rounds = args.gnc_verify_rounds;
  RobustLoss robust;
  if (!args.robust.empty()) {
    auto parsed = RobustLossFromString(args.robust);
    if (!parsed.ok()) return Fail("--robust: " + parsed.status().message());
    robust = *parsed;
  }
  if (args.robust_on != "loops" && args.robust_on != "all") {
    return Fail("--robust-on: expected loops or all, not '" + args.robust_on + "'");
  }
  std::vector<std::pair<Key, Key>> true_outliers;
  if (!args.true_outliers.empty()) {
    auto read = ReadTrueOutliers(args.true_outliers);
    if (!read.ok()) return Fail(read.status().message());
    true_outliers = std::move(read).value();
  }
  if (Status s = options.Validate(); !s.ok()) return Fail(s.message());
  if (args.output == args.input) return Fail("the output must not overwrite the input");

  // Outputs are opened (as temporary files) before any work, so an
  // unwritable destination fails at once; they appear only on success.
  AtomicFile output;
  if (Status s = output.Open(args.output); !s.ok()) return Fail(s.message());
  AtomicFile json_file;
  if (!args.json_path.empty()) {
    if (Status s = json_file.Open(args.json_path); !s.ok()) return Fail(s.message());
  }
  AtomicFile plot_file;
  if (!args.plot.empty()) {
    if (Status s = plot_file.Open(args.plot); !s.ok()) return Fail(s.message());
  }
  AtomicFile classification_file;
  if (!args.classification.empty()) {
    if (Status s = classification_file.Open(args.classification); !s.ok()) return Fail(s.message());
  }

  GraphReadOptions read_options;
  read_options.skip_unknown = args.skip_unknown;
  read_options.skip_self_edges = args.skip_self_edges;
  auto document = ReadGraphFile(args.input, read_options);
  if (!document.ok()) return Fail(document.status().message());
  GraphDocument& doc = *document;
  const double read_s = since_start();
  if (Interrupted()) return Fail("interrupted; no output written");
  for (const auto& note : doc.notes) std::printf("note: %s\n", note.c_str());
  if (doc.skipped_unknown > 0) {
    std::printf("note: skipped %zu lines with unknown tags\n", doc.skipped_unknown);
  }
  if (doc.skipped_self_edges > 0) {
    std::printf("note: skipped %zu edges from a vertex to itself\n", doc.skipped_self_edges);
  }
  Graph& graph = doc.graph;
  for (Key id : args.fix) {
    if (!graph.HasVariable(id)) return Fail("--fix " + std::to_string(id) + ": no such vertex");
  }
  options.fixed = args.fix;
  const ValidationReport report = graph.Validate();
  if (!report.ok()) return Fail(args.input + ": invalid graph:\n" + report.ToString(10));
  std::size_t untouched = 0;
  for (const auto& w : report.warnings) untouched += w.find("not touched") != std::string::npos;
  if (untouched > 0) {
    std::printf("note: %zu vertices are not touched by any edge; they keep their values\n",
                untouched);
  }
  if (robust.kernel != RobustKernel::kNone) {
    for (Factor& f : graph.mutable_factors()) {
      if (args.robust_on == "all" || f.IsLoopClosure()) f.robust = robust;
    }
  }
  const std::vector<Key> gauge = ChooseGauge(graph, options.fixed);
  int num_components = 0;
  graph.ConnectedComponents(&num_components);
  // With an outlier method or a kernel on the loops, the chordal guess
  // weighs loop closures by GNC too.
  const bool robust_guess = options.outliers != OutlierMethod::kNone ||
                            (robust.kernel != RobustKernel::kNone && args.robust_on == "loops");
  auto init_report = Initialize(&graph, *init, gauge, robust_guess);
  if (!init_report.ok()) return Fail(init_report.status().message());
  // A robust chordal guess is trusted by GNC (optimizer.h); with GNC the
  // library also solves from the odometry chain and keeps the lower final
  // TLS cost (Options::gnc_starts).
  if (init_report->chosen == InitMethod::kChordal && robust_guess) {
    options.gnc_trust_initial_guess = true;
  }
  options.gnc_starts = args.gnc_starts;
  std::printf("read %s: %zu poses, %zu landmarks, %zu edges in %.3f s; %s\n",
              args.input.c_str(),
              graph.NumPoses(),
              graph.NumLandmarks(),
              graph.factors().size(),
              read_s,
              init_report->BriefReport().c_str());
  if (num_components > 1) {
    std::printf("note: the graph has %d disconnected parts; each has its own gauge\n",
                num_components);
  }

  std::vector<Eigen::Vector2d> poses_before, landmarks_before;
  if (!args.plot.empty()) Positions(graph, &poses_before, &landmarks_before);
  if (Interrupted()) return Fail("interrupted; no output written");
  int reported_start = 0;
  options.callback = [&](const Optimizer::IterationReport& it) {
    if (!args.quiet) {
      if (it.start != reported_start) {
        std::printf("gnc, second start:\n");
        reported_start = it.start;
      }
      std::printf("iteration %3d  chi2 %-16.10g step %-11.4g radius %-9.3g %s %.3f s\n",
                  it.iteration,
                  it.chi2,
                  it.step_norm,
                  it.trust_region_radius,
                  it.step_accepted ? "accepted" : "rejected",
                  it.time_s);
      std::fflush(stdout);
    }
    return !Interrupted();
  };
  const Optimizer optimizer(options);
  if (!optimizer.status().ok()) return Fail(optimizer.status().message());
  Optimizer::Summary summary = optimizer.Optimize(&graph);
  for (const std::string& note : summary.notes) std::printf("note: %s\n", note.c_str());
  if (Interrupted()) return Fail("interrupted; no output written");
  if (!summary.ok()) {
    return Fail(std::string("optimisation failed (") + ToString(summary.termination) +
                "): " + summary.message + "; no output written");
  }
  // Loop-closure classification, against the known false ones if given.
  std::set<std::size_t> rejected;
  const std::vector<LoopClosureVerdict> verdicts =
      Verdicts(graph,
               summary,
               args.classification.empty() ? nullptr : &classification_file.stream(),
               args.outliers,
               &rejected);
  const OutlierEvaluation outlier_eval = EvaluateOutliers(verdicts, true_outliers);
  if (args.drop_outliers && !rejected.empty()) {
    std::vector<GraphDocument::Line> kept;
    for (const auto& line : doc.lines) {
      if (line.kind == GraphDocument::LineKind::kFactor && rejected.count(line.index) != 0) {
        continue;
      }
      kept.push_back(line);
    }
    doc.lines = std::move(kept);
  }
  if (Status s = WriteG2o(doc, output.stream()); !s.ok()) return Fail(s.message());
  if (Status s = output.Commit(); !s.ok()) return Fail(s.message());
  if (!args.classification.empty()) {
    if (Status s = classification_file.Commit(); !s.ok()) return Fail(s.message());
  }

  if (!args.plot.empty()) {
    std::vector<Eigen::Vector2d> poses_after, landmarks_after;
    Positions(graph, &poses_after, &landmarks_after);
    SvgPlot::Options o;
    char title[160];
    std::snprintf(title,
                  sizeof(title),
                  "Before and after optimisation (chi2 %.6g -> %.6g)",
                  summary.initial_chi2,
                  summary.final_chi2);
    o.title = title;
    o.x_label = "x [m]";
    o.y_label = "y [m]";
    o.equal_aspect = true;
    SvgPlot plot(o);
    plot.AddLine("initial guess", poses_before, "#999999", 1.0, true);
    plot.AddLine("optimised", poses_after, "#1f77b4", 1.5);
    if (!landmarks_after.empty())
      plot.AddPoints("optimised landmarks", landmarks_after, "#d62728", 2.0);
    plot_file.stream() << plot.ToSvg();
    if (Status s = plot_file.Commit(); !s.ok()) return Fail(s.message());
  }
  const double total_s = since_start();
  if (args.solver_report) std::printf("%s\n", summary.solver_report.c_str());
  std::printf("%s\n", summary.BriefReport().c_str());
  std::optional<double> precision, recall;
  if (!summary.loop_closures.empty()) {
    std::printf("loop closures (%s): %zu, %zu rejected as outliers; chi2 without them %.9g",
                args.outliers.c_str(),
                summary.loop_closures.size(),
                summary.num_outliers,
                summary.final_inlier_chi2);
    if (!args.true_outliers.empty()) {
      precision = outlier_eval.precision;
      recall = outlier_eval.recall;
      std::printf("; against %zu known false ones: precision %s, recall %s",
                  outlier_eval.known_false,
                  precision ? std::to_string(*precision).c_str() : "n/a",
                  recall ? std::to_string(*recall).c_str() : "n/a");
    }
    std::printf("\n");
  }
  std::printf("wrote %s (total %.3f s)\n", args.output.c_str(), total_s);
  if (!args.json_path.empty()) {
    nlohmann::json j = nlohmann::json::parse(summary.ToJson());
    j["input"] = args.input;
    j["output"] = args.output;
    j["num_poses"] = graph.NumPoses();
    j["num_landmarks"] = graph.NumLandmarks();
    j["num_edges"] = graph.factors().size();
    j["init"] = ToString(init_report->chosen);
    j["init_file_chi2"] = init_report->file_chi2;
    j["init_spanning_tree_chi2"] = init_report->spanning_tree_chi2;
    j["read_time_s"] = read_s;
    j["total_time_s"] = total_s;
    j["notes"] = doc.notes;
    j["robust"] = args.robust.empty() ? "none" : args.robust;
    j["robust_on"] = args.robust_on;
    if (!args.true_outliers.empty()) {
      j["true_outliers"] = outlier_eval.known_false;
      j["outlier_precision"] = precision ? nlohmann::json(*precision) : nlohmann::json();
      j["outlier_recall"] = recall ? nlohmann::json(*recall) : nlohmann::json();
    }
    json_file.stream() << j.dump(2) << "\n";
    if (Status s = json_file.Commit(); !s.ok()) return Fail(s.message());
  }
  return 0;
}

}  // namespace

void AddOptimizeCommand(CLI::App* app, std::function<int()>* run) {
  auto args = std::make_shared<OptimizeArgs>();
  CLI::App* cmd = app->add_subcommand("optimize", "Optimise a g2o/TORO/iSAM graph file");
  cmd->add_option("input", args->input, "Input graph file (g2o, TORO, iSAM, GTSAM dialects)")
      ->required();
  cmd->add_option("-o,--output", args->output, "Output g2o file (written atomically)")->required();
  cmd->add_option("--max-iterations", args->max_iterations, "Most solver iterations")
      ->check(CLI::NonNegativeNumber);
  cmd->add_option("--solver", args->solver, "Minimiser: gn (default), lm or dogleg");
  cmd->add_option(
      "--linear-solver", args->linear_solver, "Linear solver: auto (default), cholmod or schur");
  cmd->add_option("--init", args->init, "Initial guess: auto (default), file or spanning-tree");
  cmd->add_option("--fix", args->fix, "Hold this vertex constant (repeatable)");
  cmd->add_option("--json", args->json_path, "Write a JSON summary here");
  cmd->add_flag("--skip-unknown", args->skip_unknown, "Skip lines with unknown tags");
  cmd->add_flag("--skip-self-edges",
                args->skip_self_edges,
                "Skip edges from a vertex to itself (else they are an error)");
  cmd->add_option("--threads", args->threads, "Threads for Ceres")->check(CLI::PositiveNumber);
  cmd->add_flag("--quiet", args->quiet, "No per-iteration lines");
  cmd->add_option("--plot", args->plot, "Draw the graph before and after as SVG here");
  cmd->add_option("--robust",
                  args->robust,
                  "Robust kernel KERNEL[:SCALE]: huber, cauchy, soft_l1, arctan, tukey (scale in "
                  "whitened units, default 1)");
  cmd->add_option("--robust-on", args->robust_on, "Where the kernel goes: loops (default) or all");
  cmd->add_option(
      "--outliers", args->outliers, "False loop closures: none (default), switchable, dcs or gnc");
  cmd->add_option(
         "--gnc-starts",
         args->gnc_starts,
         "GNC from a chordal guess: 2 (default) solves from it and from the odometry chain "
         "and keeps the lower TLS cost; 1 only from the chordal guess (faster)")
      ->check(CLI::Range(1, 2));
  cmd->add_option("--gnc-verify-rounds",
                  args->gnc_verify_rounds,
                  "gnc: loops the verification may reject after GNC, one per re-solve "
                  "(deletion chi2 from the poses' joint marginal; 0: none)")
      ->check(CLI::NonNegativeNumber);
  cmd->add_option("--classification",
                  args->classification,
                  "Write each loop closure's inlier/outlier verdict here");
  cmd->add_flag(
      "--drop-outliers", args->drop_outliers, "Leave rejected loop closures out of the output");
  cmd->add_option(
      "--true-outliers",
      args->true_outliers,
      "File of known false loop closures ('i j' per line): report precision and recall");
  cmd->add_flag("--solver-report",
                args->solver_report,
                "Print Ceres's full report (time per phase) after the solve");
  cmd->callback([run, args] { *run = [args] { return RunOptimize(*args); }; });
}

}  // namespace fullslam::tools
