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
#include "fullslam/cli.h"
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

double Seconds(std::chrono::steady_clock::time_point since) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - since).count();
}

// One `fullslam optimize` run, in its steps: configure (usage errors), open
// the outputs, read, prepare and initialise the graph, solve, write. Each
// step returns kExitOk to go on, else the exit code.
class OptimizeRun {
 public:
  explicit OptimizeRun(const OptimizeArgs& args) : args_(args), console_("optimize", args.quiet) {}

  int Run() {
    // A first Ctrl-C stops the solve at its next iteration, writing nothing
    // (a second one exits at once, its temporary files removed).
    EnableGracefulStop();
    for (int (OptimizeRun::*step)() : {&OptimizeRun::Configure,
                                       &OptimizeRun::OpenOutputs,
                                       &OptimizeRun::ReadInput,
                                       &OptimizeRun::PrepareGraph,
                                       &OptimizeRun::Initialise,
                                       &OptimizeRun::Solve,
                                       &OptimizeRun::WriteGraph,
                                       &OptimizeRun::WritePlot,
                                       &OptimizeRun::Report}) {
      if (const int code = (this->*step)(); code != kExitOk) return code;
    }
    return kExitOk;
  }

 private:
  // The flags as solver options; a bad value is a usage error.
  int Configure() {
    options_.max_iterations = args_.max_iterations;
    options_.num_threads = args_.threads;
    auto minimizer = MinimizerTypeFromString(args_.solver);
    if (!minimizer.ok()) return console_.UsageError(minimizer.status());
    options_.minimizer = *minimizer;
    auto linear = LinearSolverChoiceFromString(args_.linear_solver);
    if (!linear.ok()) return console_.UsageError(linear.status());
    options_.linear_solver = *linear;
    auto init = InitMethodFromString(args_.init);
    if (!init.ok()) return console_.UsageError(init.status());
    init_method_ = *init;
    auto outlier_method = OutlierMethodFromString(args_.outliers);
    if (!outlier_method.ok()) return console_.UsageError(outlier_method.status());
    options_.outliers = *outlier_method;
    options_.gnc_verify_rounds = args_.gnc_verify_rounds;
    options_.gnc_starts = args_.gnc_starts;
    if (!args_.robust.empty()) {
      auto parsed = RobustLossFromString(args_.robust);
      if (!parsed.ok()) return console_.UsageError("--robust: " + parsed.status().message());
      robust_ = *parsed;
    }
    if (Status s = options_.Validate(); !s.ok()) return console_.UsageError(s);
    return kExitOk;
  }

  // Outputs are checked against the inputs and each other and opened (as
  // temporary files) before any work, so a bad destination fails at once;
  // they appear only on success.
  int OpenOutputs() {
    const Status s =
        tools::OpenOutputs({{args_.input, "the input"}, {args_.true_outliers, "--true-outliers"}},
                           {{&output_, args_.output, "-o"},
                            {&json_file_, args_.json_path, "--json"},
                            {&plot_file_, args_.plot, "--plot"},
                            {&classification_file_, args_.classification, "--classification"}});
    return s.ok() ? kExitOk : console_.ErrorOrUsage(s);
  }

  int ReadInput() {
    if (!args_.true_outliers.empty()) {
      auto read = ReadTrueOutliers(args_.true_outliers);
      if (!read.ok()) return console_.Error(read.status());
      true_outliers_ = std::move(read).value();
    }
    GraphReadOptions read_options;
    read_options.skip_unknown = args_.skip_unknown;
    read_options.skip_self_edges = args_.skip_self_edges;
    auto document = ReadGraphFile(args_.input, read_options);
    if (!document.ok()) return console_.Error(document.status());
    doc_ = std::move(document).value();
    read_s_ = Seconds(start_);
    if (Interrupted()) return console_.Error("interrupted; no output written");
    for (const auto& note : doc_.notes) console_.Note(note);
    if (doc_.skipped_unknown > 0) {
      console_.Note("skipped " + std::to_string(doc_.skipped_unknown) + " lines with unknown tags");
    }
    if (doc_.skipped_self_edges > 0) {
      console_.Note("skipped " + std::to_string(doc_.skipped_self_edges) +
                    " edges from a vertex to itself");
    }
    return kExitOk;
  }

  // Checks the graph and --fix, puts the kernel on its factors.
  int PrepareGraph() {
    Graph& graph = doc_.graph;
    for (Key id : args_.fix) {
      if (!graph.HasVariable(id)) {
        return console_.UsageError("--fix " + std::to_string(id) + ": no such vertex");
      }
    }
    options_.fixed = args_.fix;
    const ValidationReport report = graph.Validate();
    if (!report.ok())
      return console_.Error(args_.input + ": invalid graph:\n" + report.ToString(10));
    std::size_t untouched = 0;
    for (const auto& w : report.warnings) untouched += w.find("not touched") != std::string::npos;
    if (untouched > 0) {
      console_.Note(std::to_string(untouched) +
                    " vertices are not touched by any edge; they keep their values");
    }
    ApplyRobustKernel(&graph, robust_, args_.robust_on == "all");
    return kExitOk;
  }

  int Initialise() {
    Graph& graph = doc_.graph;
    int num_components = 0;
    graph.ConnectedComponents(&num_components);
    auto init_report =
        InitializeForOptimizer(&graph,
                               init_method_,
                               robust_.kernel != RobustKernel::kNone && args_.robust_on == "loops",
                               &options_);
    if (!init_report.ok()) return console_.Error(init_report.status());
    init_report_ = *init_report;
    console_.Progress("read %s: %zu poses, %zu landmarks, %zu edges in %.3f s; %s",
                      args_.input.c_str(),
                      graph.NumPoses(),
                      graph.NumLandmarks(),
                      graph.factors().size(),
                      read_s_,
                      init_report_.BriefReport().c_str());
    if (num_components > 1) {
      console_.Note("the graph has " + std::to_string(num_components) +
                    " disconnected parts; each has its own gauge");
    }
    if (!args_.plot.empty()) Positions(graph, &poses_before_, &landmarks_before_);
    if (Interrupted()) return console_.Error("interrupted; no output written");
    return kExitOk;
  }

  int Solve() {
    int reported_start = 0;
    options_.callback = [&](const Optimizer::IterationReport& it) {
      if (it.start != reported_start) {
        console_.Progress("gnc, second start:");
        reported_start = it.start;
      }
      console_.Progress("iteration %3d  chi2 %-16.10g step %-11.4g radius %-9.3g %s %.3f s",
                        it.iteration,
                        it.chi2,
                        it.step_norm,
                        it.trust_region_radius,
                        it.step_accepted ? "accepted" : "rejected",
                        it.time_s);
      return !Interrupted();
    };
    const Optimizer optimizer(options_);
    if (!optimizer.status().ok()) return console_.UsageError(optimizer.status());
    summary_ = optimizer.Optimize(&doc_.graph);
    for (const std::string& note : summary_.notes) console_.Note(note);
    if (Interrupted()) return console_.Error("interrupted; no output written");
    if (!summary_.ok()) {
      return console_.Error(std::string("optimisation failed (") + ToString(summary_.termination) +
                            "): " + summary_.message + "; no output written");
    }
    return kExitOk;
  }

  // The optimised graph (without the rejected loops with --drop-outliers)
  // and the loop-closure classification.
  int WriteGraph() {
    std::set<std::size_t> rejected;
    const std::vector<LoopClosureVerdict> verdicts =
        Verdicts(doc_.graph,
                 summary_,
                 args_.classification.empty() ? nullptr : &classification_file_.stream(),
                 args_.outliers,
                 &rejected);
    outlier_eval_ = EvaluateOutliers(verdicts, true_outliers_);
    if (args_.drop_outliers && !rejected.empty()) {
      std::vector<GraphDocument::Line> kept;
      for (const auto& line : doc_.lines) {
        if (line.kind == GraphDocument::LineKind::kFactor && rejected.count(line.index) != 0) {
          continue;
        }
        kept.push_back(line);
      }
      doc_.lines = std::move(kept);
    }
    if (Status s = WriteG2o(doc_, output_.stream()); !s.ok()) return console_.Error(s);
    if (Status s = output_.Commit(); !s.ok()) return console_.Error(s);
    if (!args_.classification.empty()) {
      if (Status s = classification_file_.Commit(); !s.ok()) return console_.Error(s);
    }
    return kExitOk;
  }

  int WritePlot() {
    if (args_.plot.empty()) return kExitOk;
    std::vector<Eigen::Vector2d> poses_after, landmarks_after;
    Positions(doc_.graph, &poses_after, &landmarks_after);
    SvgPlot::Options o;
    char title[160];
    std::snprintf(title,
                  sizeof(title),
                  "Before and after optimisation (chi2 %.6g -> %.6g)",
                  summary_.initial_chi2,
                  summary_.final_chi2);
    o.title = title;
    o.x_label = "x [m]";
    o.y_label = "y [m]";
    o.equal_aspect = true;
    SvgPlot plot(o);
    plot.AddLine("initial guess", poses_before_, "#999999", 1.0, true);
    plot.AddLine("optimised", poses_after, "#1f77b4", 1.5);
    if (!landmarks_after.empty()) {
      plot.AddPoints("optimised landmarks", landmarks_after, "#d62728", 2.0);
    }
    plot_file_.stream() << plot.ToSvg();
    if (Status s = plot_file_.Commit(); !s.ok()) return console_.Error(s);
    return kExitOk;
  }

  // The result lines on stdout and the JSON summary.
  int Report() {
    const double total_s = Seconds(start_);
    if (args_.solver_report) console_.Result("%s", summary_.solver_report.c_str());
    console_.Result("%s", summary_.BriefReport().c_str());
    std::optional<double> precision, recall;
    if (!args_.true_outliers.empty()) {
      precision = outlier_eval_.precision;
      recall = outlier_eval_.recall;
    }
    if (!summary_.loop_closures.empty()) {
      std::string against;
      if (!args_.true_outliers.empty()) {
        against = "; against " + std::to_string(outlier_eval_.known_false) +
                  " known false ones: precision " +
                  (precision ? std::to_string(*precision) : "n/a") + ", recall " +
                  (recall ? std::to_string(*recall) : "n/a");
      }
      console_.Result("loop closures (%s): %zu, %zu rejected as outliers; chi2 without them %.9g%s",
                      args_.outliers.c_str(),
                      summary_.loop_closures.size(),
                      summary_.num_outliers,
                      summary_.final_inlier_chi2,
                      against.c_str());
    }
    console_.Result("wrote %s (total %.3f s)", args_.output.c_str(), total_s);
    if (args_.json_path.empty()) return kExitOk;
    WriteJson(JsonSummary(total_s, precision, recall), json_file_.stream());
    if (Status s = json_file_.Commit(); !s.ok()) return console_.Error(s);
    return kExitOk;
  }

  nlohmann::json JsonSummary(double total_s,
                             const std::optional<double>& precision,
                             const std::optional<double>& recall) const {
    const Graph& graph = doc_.graph;
    nlohmann::json j = nlohmann::json::parse(summary_.ToJson());
    j["input"] = args_.input;
    j["output"] = args_.output;
    j["num_poses"] = graph.NumPoses();
    j["num_landmarks"] = graph.NumLandmarks();
    j["num_edges"] = graph.factors().size();
    j["init"] = ToString(init_report_.chosen);
    j["init_file_chi2"] = init_report_.file_chi2;
    j["init_spanning_tree_chi2"] = init_report_.spanning_tree_chi2;
    j["read_time_s"] = read_s_;
    j["total_time_s"] = total_s;
    // The reader's notes, then the solver's (Summary::notes).
    std::vector<std::string> notes = doc_.notes;
    notes.insert(notes.end(), summary_.notes.begin(), summary_.notes.end());
    j["notes"] = notes;
    j["robust"] = args_.robust.empty() ? "none" : args_.robust;
    j["robust_on"] = args_.robust_on;
    if (!args_.true_outliers.empty()) {
      j["true_outliers"] = outlier_eval_.known_false;
      j["outlier_precision"] = precision ? nlohmann::json(*precision) : nlohmann::json();
      j["outlier_recall"] = recall ? nlohmann::json(*recall) : nlohmann::json();
    }
    return j;
  }

  const OptimizeArgs& args_;
  const Console console_;
  const std::chrono::steady_clock::time_point start_ = std::chrono::steady_clock::now();
  Optimizer::Options options_;
  RobustLoss robust_;
  InitMethod init_method_ = InitMethod::kAuto;
  std::vector<std::pair<Key, Key>> true_outliers_;
  AtomicFile output_, json_file_, plot_file_, classification_file_;
  GraphDocument doc_;
  double read_s_ = 0.0;
  InitReport init_report_;
  std::vector<Eigen::Vector2d> poses_before_, landmarks_before_;
  Optimizer::Summary summary_;
  OutlierEvaluation outlier_eval_;
};

}  // namespace

void AddOptimizeCommand(CLI::App* app, std::function<int()>* run) {
  auto args = std::make_shared<OptimizeArgs>();
  CLI::App* cmd = app->add_subcommand("optimize", "Optimise a g2o/TORO/iSAM graph file");
  cmd->add_option("input", args->input, "Input graph file (g2o, TORO, iSAM, GTSAM dialects)")
      ->required();
  cmd->add_option("-o,--output", args->output, "Output g2o file (written atomically)")->required();
  AddSolverFlags(
      cmd, &args->solver, &args->linear_solver, &args->max_iterations, "Most solver iterations");
  cmd->add_option("--init", args->init, "Initial guess")
      ->check(OneOf({"auto", "file", "spanning-tree", "odometry", "chordal"}))
      ->capture_default_str();
  cmd->add_option("--fix", args->fix, "Hold this vertex constant (repeatable)")
      ->check(Integer(-9.2e18, 9.2e18));
  cmd->add_option("--json", args->json_path, "Write a JSON summary here");
  cmd->add_flag("--skip-unknown", args->skip_unknown, "Skip lines with unknown tags");
  cmd->add_flag("--skip-self-edges",
                args->skip_self_edges,
                "Skip edges from a vertex to itself (else they are an error)");
  cmd->add_option("--threads", args->threads, "Threads for Ceres")
      ->check(Integer(1, 1024))
      ->capture_default_str();
  AddQuietFlag(cmd, &args->quiet);
  cmd->add_option("--plot", args->plot, "Draw the graph before and after as SVG here");
  cmd->add_option("--robust",
                  args->robust,
                  "Robust kernel huber, cauchy, soft_l1, arctan or tukey, with a scale in "
                  "whitened units (default 1); none by default")
      ->check(RobustLossSpec());
  cmd->add_option("--robust-on", args->robust_on, "Where the kernel goes")
      ->check(OneOf({"loops", "all"}))
      ->capture_default_str();
  cmd->add_option("--outliers", args->outliers, "Method for false loop closures")
      ->check(OneOf({"none", "switchable", "dcs", "gnc"}))
      ->capture_default_str();
  cmd->add_option("--gnc-starts",
                  args->gnc_starts,
                  "GNC from a chordal guess: 2 solves from it and from the odometry chain "
                  "and keeps the lower TLS cost; 1 only from the chordal guess (faster)")
      ->check(Integer(1, 2))
      ->capture_default_str();
  cmd->add_option("--gnc-verify-rounds",
                  args->gnc_verify_rounds,
                  "gnc: loops the verification may reject after GNC, one per re-solve "
                  "(deletion chi2 from the poses' joint marginal; 0: none)")
      ->check(Integer(0, 1e9))
      ->capture_default_str();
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
  cmd->callback([run, args] { *run = [args] { return OptimizeRun(*args).Run(); }; });
}

}  // namespace fullslam::tools
