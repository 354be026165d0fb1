// A benchmark sweep's solve: one graph file, one optimizer configuration,
// the steps of `fullslam optimize` (read, validate, kernel, initialise,
// solve) without its outputs.
#include <nlohmann/json.hpp>

#include "fullslam/backend/initialization.h"
#include "fullslam/campaign/campaign.h"
#include "fullslam/io/graph_io.h"

namespace fullslam {

Result<SweepResult> RunSweepSolve(const std::string& path, const SweepOptimizer& optimizer) {
  auto options = SweepOptimizerOptions(optimizer);
  if (!options.ok()) return options.status();
  auto document = ReadGraphFile(path);
  if (!document.ok()) return document.status();
  Graph& graph = document->graph;
  const ValidationReport report = graph.Validate();
  if (!report.ok()) return Status::InvalidGraph(path + ": invalid graph:\n" + report.ToString(10));
  RobustLoss robust;
  if (!optimizer.robust.empty()) robust = *RobustLossFromString(optimizer.robust);
  ApplyRobustKernel(&graph, robust, optimizer.robust_on == "all");
  auto init =
      InitializeForOptimizer(&graph,
                             *InitMethodFromString(optimizer.init),
                             robust.kernel != RobustKernel::kNone && optimizer.robust_on == "loops",
                             &*options);
  if (!init.ok()) return init.status();
  const Optimizer solver(*options);
  const Optimizer::Summary summary = solver.Optimize(&graph);
  if (!summary.ok()) {
    return Status::SolverFailure(path + ": optimisation failed (" +
                                 std::string(ToString(summary.termination)) +
                                 "): " + summary.message);
  }
  SweepResult r;
  r.poses = graph.NumPoses();
  r.landmarks = graph.NumLandmarks();
  r.factors = graph.factors().size();
  r.init = ToString(init->chosen);
  r.initial_chi2 = summary.initial_chi2;
  r.final_chi2 = summary.final_chi2;
  r.iterations = summary.iterations;
  r.termination = ToString(summary.termination);
  r.outliers = summary.num_outliers;
  return r;
}

std::string SweepResult::ToJson() const {
  // Finite by construction (a solve that ends in a non-finite cost fails).
  const nlohmann::json j = {{"poses", poses},
                            {"landmarks", landmarks},
                            {"factors", factors},
                            {"init", init},
                            {"initial_chi2", initial_chi2},
                            {"final_chi2", final_chi2},
                            {"iterations", iterations},
                            {"termination", termination},
                            {"outliers", outliers}};
  return j.dump();
}

Result<SweepResult> SweepResult::FromJson(const std::string& text) {
  const nlohmann::json j = nlohmann::json::parse(text, nullptr, /*allow_exceptions=*/false);
  if (j.is_discarded() || !j.is_object())
    return Status::ParseError("a sweep result: not a JSON object");
  for (const char* key : {"poses", "landmarks", "factors", "iterations", "outliers"}) {
    if (!j.contains(key) || !j[key].is_number_integer()) {
      return Status::ParseError(std::string("a sweep result: missing integer '") + key + "'");
    }
  }
  for (const char* key : {"initial_chi2", "final_chi2"}) {
    if (!j.contains(key) || !j[key].is_number()) {
      return Status::ParseError(std::string("a sweep result: missing number '") + key + "'");
    }
  }
  for (const char* key : {"init", "termination"}) {
    if (!j.contains(key) || !j[key].is_string()) {
      return Status::ParseError(std::string("a sweep result: missing string '") + key + "'");
    }
  }
  SweepResult r;
  r.poses = j["poses"].get<std::size_t>();
  r.landmarks = j["landmarks"].get<std::size_t>();
  r.factors = j["factors"].get<std::size_t>();
  r.iterations = j["iterations"].get<int>();
  r.outliers = j["outliers"].get<std::size_t>();
  r.initial_chi2 = j["initial_chi2"].get<double>();
  r.final_chi2 = j["final_chi2"].get<double>();
  r.init = j["init"].get<std::string>();
  r.termination = j["termination"].get<std::string>();
  return r;
}

}  // namespace fullslam
