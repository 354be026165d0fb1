#include "fullslam/backend/initialization.h"

#include <cmath>
#include <deque>
#include <sstream>
#include <unordered_map>
#include <unordered_set>

#include "backend/propagate.h"
#include "fullslam/graph/factor_errors.h"

namespace fullslam {

const char* ToString(InitMethod method) {
  switch (method) {
    case InitMethod::kAuto:
      return "auto";
    case InitMethod::kFile:
      return "file";
    case InitMethod::kSpanningTree:
      return "spanning-tree";
    case InitMethod::kOdometry:
      return "odometry";
    case InitMethod::kChordal:
      return "chordal";
  }
  return "unknown";
}

Result<InitMethod> InitMethodFromString(const std::string& name) {
  if (name == "auto") return InitMethod::kAuto;
  if (name == "file") return InitMethod::kFile;
  if (name == "spanning-tree") return InitMethod::kSpanningTree;
  if (name == "odometry") return InitMethod::kOdometry;
  if (name == "chordal") return InitMethod::kChordal;
  return Status::InvalidArgument("unknown initialisation '" + name +
                                 "'; expected one of auto, file, spanning-tree, odometry, chordal");
}

std::string InitReport::BriefReport() const {
  std::ostringstream out;
  out << "initial guess: " << ToString(chosen);
  if (file_chi2 >= 0)
    out << " (file chi2 " << file_chi2;
  else
    out << " (file: incomplete";
  if (spanning_tree_chi2 >= 0) out << ", spanning-tree chi2 " << spanning_tree_chi2;
  if (chordal_chi2 >= 0) out << ", chordal chi2 " << chordal_chi2;
  out << ")";
  if (unreached > 0) out << "; " << unreached << " variables not reached by the tree";
  return out.str();
}

namespace {

// Components of the enabled factors' residuals: the χ² expected near the
// optimum when the stated noise is right.
std::size_t ResidualComponents(const Graph& graph) {
  std::size_t n = 0;
  for (const auto& f : graph.factors()) {
    if (f.enabled) n += static_cast<std::size_t>(f.dim);
  }
  return n;
}

Pose3 Pose3From(const std::array<double, 7>& v) {
  return Pose3(Eigen::Quaterniond(v[6], v[3], v[4], v[5]), Eigen::Vector3d(v[0], v[1], v[2]));
}

}  // namespace

namespace internal {

bool Propagate(const Factor& f, const Graph& graph, const Variable& source, Variable* target) {
  const double* z = f.measurement.data();
  const bool forward = f.keys[0] == source.id;
  switch (f.type) {
    case FactorType::kBetweenPose2: {
      const Pose2 zp(z[0], z[1], z[2]);
      target->SetPose2(forward ? source.AsPose2() * zp : source.AsPose2() * zp.Inverse());
      return true;
    }
    case FactorType::kBetweenPose3: {
      const Pose3 zp = Pose3From(f.measurement);
      target->SetPose3(forward ? source.AsPose3() * zp : source.AsPose3() * zp.Inverse());
      return true;
    }
    case FactorType::kPosePoint2:
      if (!forward) return false;
      target->SetPoint2(source.AsPose2().TransformFrom(Eigen::Vector2d(z[0], z[1])));
      return true;
    case FactorType::kRangeBearing2: {
      if (!forward) return false;
      const Pose2 x = source.AsPose2();
      const double angle = x.theta() + z[1];
      target->SetPoint2(x.translation() + z[0] * Eigen::Vector2d(std::cos(angle), std::sin(angle)));
      return true;
    }
    case FactorType::kPosePoint3: {
      if (!forward) return false;
      const Pose3 sensor = source.AsPose3() * graph.se3_offsets().at(f.offset_id);
      target->SetPoint3(sensor.TransformFrom(Eigen::Vector3d(z[0], z[1], z[2])));
      return true;
    }
    case FactorType::kBetweenPoint2: {
      const Eigen::Vector2d d(z[0], z[1]);
      target->SetPoint2(source.AsPoint2() + (forward ? d : Eigen::Vector2d(-d)));
      return true;
    }
    case FactorType::kPrior:
    case FactorType::kCustom:  // Its measurement model is the user's: nothing to invert.
      return false;
  }
  return false;
}

}  // namespace internal

using internal::Propagate;

std::size_t InitializeSpanningTree(Graph* graph,
                                   const std::vector<Key>& roots,
                                   bool odometry_first,
                                   std::vector<Key>* all_roots) {
  auto& variables = graph->mutable_variables();
  std::unordered_map<Key, std::size_t> index;
  index.reserve(variables.size());
  for (std::size_t i = 0; i < variables.size(); ++i) index.emplace(variables[i].id, i);
  // Adjacency over enabled two-variable factors, in factor order.
  std::vector<std::vector<std::size_t>> adjacent(variables.size());
  const auto& factors = graph->factors();
  for (std::size_t k = 0; k < factors.size(); ++k) {
    const Factor& f = factors[k];
    if (!f.enabled || f.num_keys() != 2) continue;
    auto a = index.find(f.keys[0]), b = index.find(f.keys[1]);
    if (a == index.end() || b == index.end()) continue;
    adjacent[a->second].push_back(k);
    adjacent[b->second].push_back(k);
  }
  std::vector<char> reached(variables.size(), 0);
  std::deque<std::size_t> queue;
  auto add_root = [&](std::size_t i) {
    if (reached[i]) return;
    reached[i] = 1;
    if (all_roots != nullptr && IsPose(variables[i].type)) all_roots->push_back(variables[i].id);
    if (!variables[i].has_estimate) {
      Variable fresh = Variable::Uninitialized(variables[i].id, variables[i].type);
      fresh.fixed = variables[i].fixed;
      variables[i] = fresh;
      variables[i].has_estimate = true;
    }
    queue.push_back(i);
  };
  for (Key root : roots) {
    auto it = index.find(root);
    if (it != index.end()) add_root(it->second);
  }
  // Variables with a prior start at the prior when they have no value.
  for (const auto& f : factors) {
    if (!f.enabled || f.type != FactorType::kPrior) continue;
    auto it = index.find(f.keys[0]);
    if (it == index.end() || reached[it->second]) continue;
    variables[it->second].value = f.measurement;
    variables[it->second].has_estimate = true;
    add_root(it->second);
  }
  auto run = [&] {
    // Poses first (between factors), breadth-first — with odometry_first,
    // over odometry only, then again over every between factor; then
    // landmarks from their first observation by a reached pose.
    for (int phase = odometry_first ? 0 : 1; phase < 2; ++phase) {
      if (phase == 1 && odometry_first) {
        for (std::size_t i = 0; i < variables.size(); ++i) {
          if (reached[i] && IsPose(variables[i].type)) queue.push_back(i);
        }
      }
      while (!queue.empty()) {
        const std::size_t i = queue.front();
        queue.pop_front();
        for (std::size_t k : adjacent[i]) {
          const Factor& f = factors[k];
          if (f.type != FactorType::kBetweenPose2 && f.type != FactorType::kBetweenPose3) continue;
          if (phase == 0 && f.IsLoopClosure()) continue;
          const Key other = f.keys[0] == variables[i].id ? f.keys[1] : f.keys[0];
          const std::size_t j = index.at(other);
          if (reached[j]) continue;
          if (Propagate(f, *graph, variables[i], &variables[j])) {
            reached[j] = 1;
            queue.push_back(j);
          }
        }
      }
    }
    for (const Factor& f : factors) {
      if (!f.enabled || f.num_keys() != 2) continue;
      if (f.type == FactorType::kBetweenPose2 || f.type == FactorType::kBetweenPose3) continue;
      const std::size_t i = index.at(f.keys[0]), j = index.at(f.keys[1]);
      if (reached[i] && !reached[j] && Propagate(f, *graph, variables[i], &variables[j])) {
        reached[j] = 1;
      }
    }
  };
  run();
  // Whatever the between factors could not reach (parts joined only through
  // landmarks, say) grows from its own smallest-id pose.
  std::size_t unreached = 0;
  for (std::size_t i = 0; i < variables.size(); ++i) {
    if (!reached[i] && IsPose(variables[i].type)) {
      ++unreached;
      add_root(i);
      run();
    }
  }
  for (std::size_t i = 0; i < variables.size(); ++i) {
    if (!reached[i]) {
      ++unreached;
      if (!variables[i].has_estimate) {
        variables[i].has_estimate = true;  // At the origin: nothing observes it.
      }
    }
  }
  return unreached;
}

Result<InitReport> Initialize(Graph* graph,
                              InitMethod method,
                              const std::vector<Key>& gauge,
                              bool robust_chordal,
                              const GncSchedule& schedule) {
  InitReport report;
  bool complete = true;
  for (const auto& v : graph->variables()) complete = complete && v.has_estimate;
  if (complete) report.file_chi2 = TotalChi2(*graph);
  if (method == InitMethod::kFile) {
    if (!complete) {
      return Status::InvalidArgument(
          "--init file: some variables have no vertex line; use spanning-tree or auto");
    }
    report.chosen = InitMethod::kFile;
    return report;
  }
  if (method == InitMethod::kOdometry || method == InitMethod::kChordal) {
    if (method == InitMethod::kOdometry) {
      report.unreached = InitializeSpanningTree(graph, gauge, true);
      report.spanning_tree_chi2 = TotalChi2(*graph);
    } else {
      if (Status s = InitializeChordal(graph, gauge, robust_chordal, schedule); !s.ok()) return s;
      report.chordal_chi2 = TotalChi2(*graph);
    }
    report.chosen = method;
    return report;
  }
  // Only the values change: keep them, not a copy of the whole graph.
  std::vector<Variable> file_values = graph->variables();
  report.unreached = InitializeSpanningTree(graph, gauge);
  report.spanning_tree_chi2 = TotalChi2(*graph);
  if (method == InitMethod::kSpanningTree) {
    report.chosen = InitMethod::kSpanningTree;
    return report;
  }
  // A guess whose χ² is within the noise (≤ the number of residual
  // components, what χ² is expected to be near the optimum) is in Gauss–
  // Newton's quadratic basin: it is kept without computing chordal, which
  // is dearer and on such graphs is no nearer in iterations (on the parking
  // garage chordal's χ² 1.41 needs 12 iterations, the tree's 47.6 two).
  const auto noise_level = static_cast<double>(ResidualComponents(*graph));
  const bool file_better = complete && report.file_chi2 <= report.spanning_tree_chi2;
  if (complete && report.file_chi2 <= noise_level) {
    graph->mutable_variables() = std::move(file_values);
    report.chosen = InitMethod::kFile;
    return report;
  }
  if (report.spanning_tree_chi2 <= noise_level) {
    report.chosen = InitMethod::kSpanningTree;
    return report;
  }
  // Neither is close: the lowest χ² of the file, the tree and chordal.
  std::vector<Variable> tree_values = graph->variables();
  Graph& g = *graph;
  if (InitializeChordal(&g, gauge, robust_chordal, schedule).ok()) {
    report.chordal_chi2 = TotalChi2(g);
    const double best_other = file_better ? report.file_chi2 : report.spanning_tree_chi2;
    if (report.chordal_chi2 < best_other) {
      report.chosen = InitMethod::kChordal;
      return report;
    }
  }
  if (file_better) {
    graph->mutable_variables() = std::move(file_values);
    report.chosen = InitMethod::kFile;
    return report;
  }
  graph->mutable_variables() = std::move(tree_values);
  report.chosen = InitMethod::kSpanningTree;
  return report;
}

}  // namespace fullslam

namespace fullslam {

Result<InitReport> InitializeForOptimizer(Graph* graph,
                                          InitMethod method,
                                          bool kernel_on_loops,
                                          Optimizer::Options* options) {
  const std::vector<Key> gauge = ChooseGauge(*graph, options->fixed);
  // With an outlier method or a kernel on the loops, the chordal guess
  // weighs loop closures by GNC too.
  const bool robust_guess = options->outliers != OutlierMethod::kNone || kernel_on_loops;
  auto report = Initialize(graph, method, gauge, robust_guess);
  if (!report.ok()) return report.status();
  // A robust chordal guess is trusted by GNC (optimizer.h); with GNC the
  // optimizer also solves from the odometry chain and keeps the lower final
  // TLS cost (Options::gnc_starts).
  if (report->chosen == InitMethod::kChordal && robust_guess) {
    options->gnc_trust_initial_guess = true;
  }
  return report;
}

void ApplyRobustKernel(Graph* graph, const RobustLoss& robust, bool all_factors) {
  if (robust.kernel == RobustKernel::kNone) return;
  for (Factor& f : graph->mutable_factors()) {
    if (all_factors || f.IsLoopClosure()) f.robust = robust;
  }
}

}  // namespace fullslam
