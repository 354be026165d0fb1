#include "fullslam/backend/mapper.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <functional>
#include <map>
#include <string>
#include <unordered_map>
#include <unordered_set>

#include <boost/math/distributions/chi_squared.hpp>

#include "backend/landmark_merge.h"
#include "backend/problem.h"
#include "fullslam/geometry/range_bearing.h"
#include "fullslam/graph/custom_factor.h"
#include "fullslam/graph/factor_errors.h"

namespace fullslam {

Status Mapper::MergeOptions::Validate() const {
  if (!(significance > 0.0 && significance < 1.0)) {
    return Status::InvalidArgument("merge.significance = " + std::to_string(significance) +
                                   " must be in (0, 1)");
  }
  if (!(gating_radius > 0.0 && std::isfinite(gating_radius))) {
    return Status::InvalidArgument("merge.gating_radius = " + std::to_string(gating_radius) +
                                   " must be finite and > 0");
  }
  if (!(descriptor_tolerance > 0.0 && std::isfinite(descriptor_tolerance))) {
    return Status::InvalidArgument(
        "merge.descriptor_tolerance = " + std::to_string(descriptor_tolerance) +
        " must be finite and > 0");
  }
  return Status::Ok();
}

Status Mapper::IncrementalOptions::Validate() const {
  if (window_poses < 1) {
    return Status::InvalidArgument("incremental.window_poses = " + std::to_string(window_poses) +
                                   " must be >= 1");
  }
  if (!(full_solve_probability > 0.0 && full_solve_probability < 1.0)) {
    return Status::InvalidArgument("incremental.full_solve_probability = " +
                                   std::to_string(full_solve_probability) + " must be in (0, 1)");
  }
  if (full_every_poses < 0) {
    return Status::InvalidArgument(
        "incremental.full_every_poses = " + std::to_string(full_every_poses) + " must be >= 0");
  }
  return Status::Ok();
}

Status Mapper::Options::Validate() const {
  if (Status s = incremental.Validate(); !s.ok()) return s;
  if (solve_every < 0) {
    return Status::InvalidArgument("solve_every = " + std::to_string(solve_every) +
                                   " must be >= 0");
  }
  if (Status s = merge.Validate(); !s.ok()) return s;
  return solver.Validate();
}

namespace {

// Per factor, beyond Factor::enabled: what may still change it.
enum FactorState : char {
  kLive = 0,     // SetFactorEnabled may switch it.
  kRemoved = 1,  // RemoveFactor (or an undone merge's copy): disabled for good.
  kMoved = 2,    // A sighting a merge moved: disabled until UndoMerge.
};

// A pair that passed the correspondence test.
struct Passed {
  double d2;
  Key a, b;
  Eigen::Vector2d fused;
};

}  // namespace

struct Mapper::Impl {
  explicit Impl(Options o) : options(std::move(o)), status(options.Validate()) {}

  Options options;
  Status status;  // Of the options, checked once.
  Graph graph;
  std::vector<char> removed;  // Per factor: a FactorState.
  // The engine on `graph` (problem.h), kept between solves (keep_problem).
  std::unique_ptr<internal::SolveEngine> engine;
  int poses_since_solve = 0;
  std::vector<Optimizer::Summary> solves;
  bool scheduled = false;
  // Landmark merging: descriptor samples (sum, count) per landmark, the
  // merges and passes, and the merge not undone that took each landmark.
  std::unordered_map<Key, std::pair<double, int>> descriptors;
  std::vector<MergeRecord> merges;
  std::vector<MergeSummary> passes;
  std::unordered_map<Key, std::size_t> merged_away;
  // Incremental solving: what the last update (local or full) had seen,
  // the poses in the order added, and why the next update must be full.
  std::size_t factors_at_update = 0;
  std::size_t variables_at_update = 0;
  std::vector<Key> poses;
  bool full_solved = false;  // A full solve has succeeded.
  bool disturbed = false;    // The graph changed where a window cannot see it.
  int poses_since_full = 0;
  // Per landmark (any variable but a pose): the index in `poses` of the
  // newest pose when it was added.
  std::unordered_map<Key, std::size_t> made_at_pose;
  mutable std::map<std::pair<int, double>, double> quantiles;  // Chi2Quantile's.

  internal::SolveEngine& Engine() {
    if (!engine || !options.keep_problem) {
      engine = std::make_unique<internal::SolveEngine>(&graph, options.solver, true);
    }
    return *engine;
  }
  // For covariances: a new engine has no outlier state of its own, so it
  // takes the loop closures' verdicts from the inlier test at the estimates.
  internal::SolveEngine& CovarianceEngine() {
    const bool fresh = !engine || !options.keep_problem;
    internal::SolveEngine& e = Engine();
    if (fresh) e.ClassifyLoopsAtCurrentValues();
    return e;
  }

  Optimizer::Summary Solve();
  Optimizer::Summary Update();
  std::string FullSolveReason() const;
  double Chi2Quantile(int dim, double probability) const;
  bool LinksPoses(const Factor& f) const;
  bool PlacesAPose(const Factor& f, std::unordered_set<Key>* unplaced) const;
  std::vector<Key> Window() const;
  void MarkUpdated();
  Status AddVariable(const Variable& v);
  Result<FactorId> AddFactor(const Factor& f);
  Status CheckKnown(Key id, VariableType type) const;
  Status MaybeScheduledSolve(Key new_pose);
  Result<FactorId> AddIntroducing(const Factor& f,
                                  Key known,
                                  Key fresh,
                                  VariableType type,
                                  const std::function<Variable()>& place);
  Result<MergeSummary> MergePass();
  std::vector<std::pair<Key, Key>> SelectPairs(const std::map<Key, internal::Sightings>& sightings,
                                               MergeSummary* summary) const;
  bool DescriptorsAgree(Key a, Key b) const;
  void Merge(const Passed& pair, const std::map<Key, internal::Sightings>& sightings);
  Status UndoMerge(std::size_t index);
};

Optimizer::Summary Mapper::Impl::Solve() {
  const auto start = std::chrono::steady_clock::now();
  Optimizer::Summary summary;
  summary.minimizer = ToString(options.solver.minimizer);
  if (!status.ok()) {
    summary.termination = Termination::kInvalidOptions;
    summary.message = status.message();
    return summary;
  }
  for (Key id : options.solver.fixed) {
    if (!graph.HasVariable(id)) {
      summary.termination = Termination::kInvalidGraph;
      summary.message = "fixed variable " + std::to_string(id) + " is not in the graph";
      solves.push_back(summary);
      return summary;
    }
  }
  summary = Engine().Solve(start);
  solves.push_back(summary);
  poses_since_solve = 0;
  if (summary.ok()) {
    full_solved = true;
    disturbed = false;
    poses_since_full = 0;
    MarkUpdated();
  }
  if (summary.ok() && options.merge.enabled) {
    // A failed pass changes nothing; its summary says why.
    if (Result<MergeSummary> pass = MergePass(); !pass.ok()) {
      MergeSummary failed;
      failed.message = pass.status().message();
      passes.push_back(failed);
    }
  }
  return summary;
}

void Mapper::Impl::MarkUpdated() {
  factors_at_update = graph.factors().size();
  variables_at_update = graph.variables().size();
}

// χ²⁻¹_dim(probability), each computed once (an inverse incomplete gamma;
// an update tests its new factors).
double Mapper::Impl::Chi2Quantile(int dim, double probability) const {
  const auto key = std::make_pair(dim, probability);
  auto it = quantiles.find(key);
  if (it == quantiles.end()) {
    it = quantiles.emplace(key, boost::math::quantile(boost::math::chi_squared(dim), probability))
             .first;
  }
  return it->second;
}

// Whether f is the first link of a pose in `unplaced` to a pose that is
// not (the factor that placed it); that pose is then placed.
bool Mapper::Impl::PlacesAPose(const Factor& f, std::unordered_set<Key>* unplaced) const {
  if (f.num_keys() != 2) return false;
  const bool a = unplaced->count(f.key(0)) != 0, b = unplaced->count(f.key(1)) != 0;
  if (a == b) return false;
  unplaced->erase(a ? f.key(0) : f.key(1));
  return true;
}

// Whether factor f links two poses: a loop closure, or odometry between
// poses already there (what reveals drift before any window is solved).
bool Mapper::Impl::LinksPoses(const Factor& f) const {
  int poses_seen = 0;
  for (int slot = 0; slot < f.num_keys(); ++slot) {
    poses_seen += IsPose(graph.variable(f.key(slot)).type) ? 1 : 0;
  }
  return poses_seen >= 2;
}

// Why the next update must be a full solve before any window is tried
// (IncrementalOptions), or empty. The new factors that link poses are
// tested at the current estimate, jointly (their χ² summed against χ²⁻¹ of
// the summed dimensions) and each alone against the Bonferroni bound for
// their number: a window would bend to meet a loop closure after drift
// (spread over its odometry, the χ² left is small). Sightings are left to
// the window's own test (SolveLocal): before the window has placed the new
// pose, the odometry step's error inflates their χ² (tested here, a
// quarter of a simulated run's updates went full on true associations).
std::string Mapper::Impl::FullSolveReason() const {
  if (!full_solved) return "no full solve yet";
  if (!options.keep_problem) return "the problem is not kept";
  if (disturbed) return "the graph changed outside the window";
  const int every = options.incremental.full_every_poses;
  if (every > 0 && poses_since_full >= every) return "full_every_poses";
  const auto& factors = graph.factors();
  // A new pose's first link to the poses before it placed it (χ² 0): it
  // carries no evidence, and counted it would loosen both bounds.
  std::unordered_set<Key> unplaced;
  const auto& variables = graph.variables();
  for (std::size_t i = variables_at_update; i < variables.size(); ++i) {
    if (IsPose(variables[i].type)) unplaced.insert(variables[i].id);
  }
  std::vector<std::pair<double, int>> tested;  // (χ², dimension) per new pose link.
  for (std::size_t k = factors_at_update; k < factors.size(); ++k) {
    const Factor& f = factors[k];
    if (!f.enabled || !LinksPoses(f)) continue;
    if (PlacesAPose(f, &unplaced)) continue;
    const int dim = f.type == FactorType::kCustom ? f.custom->residual_dim() : f.dim;
    tested.emplace_back(FactorChi2(f, graph), dim);
  }
  if (tested.empty()) return "";
  const double p = options.incremental.full_solve_probability;
  const double single = 1.0 - (1.0 - p) / static_cast<double>(tested.size());
  double sum = 0.0;
  int dims = 0;
  for (const auto& [chi2, dim] : tested) {
    if (!(chi2 <= Chi2Quantile(dim, single))) {
      return "a new factor between poses disagrees with the estimate (chi2 " +
             std::to_string(chi2) + ")";
    }
    sum += chi2;
    dims += dim;
  }
  if (!(sum <= Chi2Quantile(dims, p))) {
    return "the new factors between poses disagree with the estimate (chi2 " + std::to_string(sum) +
           " over " + std::to_string(dims) + " dimensions)";
  }
  return "";
}

// The variables a local update moves: those added since the last update,
// the newest window_poses poses, and the landmarks (any non-pose variable)
// the new factors touch that were made while one of those poses was the
// newest. Older landmarks are held (the map the window is localised in).
std::vector<Key> Mapper::Impl::Window() const {
  std::vector<Key> window;
  const auto& variables = graph.variables();
  for (std::size_t i = variables_at_update; i < variables.size(); ++i) {
    window.push_back(variables[i].id);
  }
  const auto newest = static_cast<std::size_t>(options.incremental.window_poses);
  const std::size_t first = poses.size() > newest ? poses.size() - newest : 0;
  for (std::size_t p = first; p < poses.size(); ++p) window.push_back(poses[p]);
  const auto& factors = graph.factors();
  for (std::size_t k = factors_at_update; k < factors.size(); ++k) {
    for (int slot = 0; slot < factors[k].num_keys(); ++slot) {
      const auto made = made_at_pose.find(factors[k].key(slot));
      if (made != made_at_pose.end() && made->second >= first) window.push_back(made->first);
    }
  }
  std::sort(window.begin(), window.end());
  window.erase(std::unique(window.begin(), window.end()), window.end());
  return window;
}

Optimizer::Summary Mapper::Impl::Update() {
  if (!status.ok()) return Solve();
  if (const std::string why = FullSolveReason(); !why.empty()) {
    Optimizer::Summary full = Solve();
    full.notes.push_back("update solved in full: " + why);
    if (!solves.empty()) solves.back() = full;
    return full;
  }
  const auto start = std::chrono::steady_clock::now();
  Optimizer::Summary summary =
      Engine().SolveLocal(Window(), options.incremental.full_solve_probability, start);
  if (!summary.ok()) {
    // The window could not take it (or explain its data): the whole graph can.
    Optimizer::Summary full = Solve();
    full.notes.push_back("update solved in full: " + summary.message);
    solves.back() = full;
    return full;
  }
  solves.push_back(summary);
  poses_since_solve = 0;
  MarkUpdated();
  return summary;
}

Status Mapper::Impl::AddVariable(const Variable& v) {
  if (!v.has_estimate) {
    return Status::InvalidArgument("variable " + std::to_string(v.id) + " has no estimate");
  }
  for (int d = 0; d < AmbientSize(v.type); ++d) {
    if (!std::isfinite(v.value[static_cast<std::size_t>(d)])) {
      return Status::InvalidArgument("variable " + std::to_string(v.id) +
                                     " has a non-finite value");
    }
  }
  if (v.type == VariableType::kPose3) {
    const double norm = Eigen::Vector4d(v.value[3], v.value[4], v.value[5], v.value[6]).norm();
    if (std::abs(norm - 1.0) > 1e-6) {
      return Status::InvalidArgument("variable " + std::to_string(v.id) +
                                     " has a quaternion of norm " + std::to_string(norm));
    }
  }
  if (Status s = graph.AddVariable(v); !s.ok()) return s;
  if (IsPose(v.type)) {
    poses.push_back(v.id);
    ++poses_since_full;
  } else {
    made_at_pose[v.id] = poses.size() > 0 ? poses.size() - 1 : 0;
  }
  return Status::Ok();
}

Result<FactorId> Mapper::Impl::AddFactor(const Factor& f) {
  std::vector<std::string> errors;
  graph.CheckFactor(f, "factor " + std::to_string(graph.factors().size()), &errors);
  if (!errors.empty()) return Status::InvalidArgument(errors.front());
  const FactorId k = graph.AddFactor(f);
  removed.push_back(0);
  return k;
}

Status Mapper::Impl::CheckKnown(Key id, VariableType type) const {
  const Variable* v = graph.FindVariable(id);
  if (v == nullptr)
    return Status::InvalidArgument("variable " + std::to_string(id) + " is unknown");
  if (v->type != type) {
    return Status::InvalidArgument("variable " + std::to_string(id) + " is a " + ToString(v->type) +
                                   ", not a " + ToString(type));
  }
  return Status::Ok();
}

// Solves when solve_every poses have been added since the last solve,
// before the next pose goes in, so every pose's observations are included.
Status Mapper::Impl::MaybeScheduledSolve(Key new_pose) {
  scheduled = false;
  if (graph.HasVariable(new_pose)) {
    return Status::InvalidArgument("duplicate variable id " + std::to_string(new_pose));
  }
  if (options.solve_every > 0 && poses_since_solve >= options.solve_every) {
    if (options.incremental.enabled) {
      Update();
    } else {
      Solve();
    }
    scheduled = true;
  }
  return Status::Ok();
}

// Adds `f`, which may introduce variable `fresh` (of `type`, placed by
// `place` from the known one): the factor is checked against a placeholder
// first, so an error changes nothing; a new pose first runs a due solve, so
// it is placed from optimised estimates.
Result<FactorId> Mapper::Impl::AddIntroducing(const Factor& f,
                                              Key known,
                                              Key fresh,
                                              VariableType type,
                                              const std::function<Variable()>& place) {
  if (!graph.HasVariable(fresh)) {
    std::vector<std::string> errors;
    Graph probe;
    // Two distinct ids into an empty graph: these cannot fail.
    (void)probe.AddVariable(graph.variable(known));
    (void)probe.AddVariable(Variable::Uninitialized(fresh, type));
    probe.CheckFactor(f, "factor", &errors);
    if (!errors.empty()) return Status::InvalidArgument(errors.front());
    if (IsPose(type)) {
      if (Status s = MaybeScheduledSolve(fresh); !s.ok()) return s;
    }
    if (Status s = AddVariable(place()); !s.ok()) return s;
    if (IsPose(type)) ++poses_since_solve;
  }
  return AddFactor(f);
}

// ---- Landmark merging.

bool Mapper::Impl::DescriptorsAgree(Key a, Key b) const {
  const auto da = descriptors.find(a), db = descriptors.find(b);
  if (da == descriptors.end() || db == descriptors.end()) return true;  // Nothing to compare.
  const double ma = da->second.first / da->second.second;
  const double mb = db->second.first / db->second.second;
  return std::abs(ma - mb) <= options.merge.descriptor_tolerance;
}

// The candidate pairs near each other that pass the cheap tests (mutual
// exclusion, descriptors), counting the refusals in `summary`.
std::vector<std::pair<Key, Key>> Mapper::Impl::SelectPairs(
    const std::map<Key, internal::Sightings>& sightings, MergeSummary* summary) const {
  std::vector<Key> keys;
  std::vector<Eigen::Vector2d> points;
  for (const auto& [id, s] : sightings) {
    keys.push_back(id);
    points.push_back(graph.variable(id).AsPoint2());
  }
  summary->landmarks = keys.size();
  const auto near = internal::NearPairs(points, options.merge.gating_radius);
  summary->candidates = near.size();
  std::vector<std::pair<Key, Key>> out;
  for (const auto& [i, j] : near) {
    const Key a = keys[i], b = keys[j];
    if (internal::SightedTogether(sightings.at(a), sightings.at(b))) {
      ++summary->refused_covisible;
    } else if (!DescriptorsAgree(a, b)) {
      ++summary->refused_descriptor;
    } else {
      out.emplace_back(a, b);
    }
  }
  return out;
}

// Moves the sightings of the landmark with fewer of them onto the other
// (ties: onto the smaller id, usually the older one), at the fused estimate.
void Mapper::Impl::Merge(const Passed& pair, const std::map<Key, internal::Sightings>& sightings) {
  const std::size_t na = sightings.at(pair.a).factors.size();
  const std::size_t nb = sightings.at(pair.b).factors.size();
  const bool keep_a = na > nb || (na == nb && pair.a < pair.b);
  MergeRecord r;
  r.kept = keep_a ? pair.a : pair.b;
  r.removed = keep_a ? pair.b : pair.a;
  r.d2 = pair.d2;
  for (std::size_t k : sightings.at(r.removed).factors) {
    Factor copy = graph.factors()[k];  // A copy: AddFactor may reallocate.
    copy.keys[1] = r.kept;
    // A copy of a valid factor onto a Point2 that exists: cannot fail.
    const FactorId id = AddFactor(copy).value();
    graph.mutable_factors()[k].enabled = false;
    removed[k] = kMoved;
    r.moved.push_back(k);
    r.copies.push_back(id);
  }
  Variable& kept = *graph.FindMutableVariable(r.kept);
  r.kept_shift = pair.fused - kept.AsPoint2();
  kept.SetPoint2(pair.fused);
  if (auto d = descriptors.find(r.removed); d != descriptors.end()) {
    r.descriptor_sum = d->second.first;
    r.descriptor_count = d->second.second;
    auto& k = descriptors[r.kept];
    k.first += r.descriptor_sum;
    k.second += r.descriptor_count;
  }
  merged_away[r.removed] = merges.size();
  merges.push_back(std::move(r));
  disturbed = true;
}

Result<Mapper::MergeSummary> Mapper::Impl::MergePass() {
  const auto start = std::chrono::steady_clock::now();
  if (!status.ok()) return status;
  MergeSummary summary;
  std::map<Key, internal::Sightings> sightings = internal::CollectSightings(graph);
  for (const auto& [id, index] : merged_away) sightings.erase(id);
  const std::vector<std::pair<Key, Key>> pairs = SelectPairs(sightings, &summary);
  std::vector<std::vector<Key>> groups;
  groups.reserve(pairs.size());
  for (const auto& [a, b] : pairs) groups.push_back({a, b});
  const auto covariance_start = std::chrono::steady_clock::now();
  const double bound = internal::Chi2Bound2(options.merge.significance);
  // Pairs whose d² provably fails from their marginals alone skip the cross
  // covariance (the solves that dominate a pass).
  std::vector<char> bounded(pairs.size(), 0);
  const auto need_cross = [&](std::size_t p, const Eigen::MatrixXd& diagonal) {
    const double lower = internal::D2LowerBound(graph.variable(pairs[p].first).AsPoint2(),
                                                graph.variable(pairs[p].second).AsPoint2(),
                                                diagonal);
    bounded[p] = lower > bound ? 1 : 0;
    return bounded[p] == 0;
  };
  Result<std::vector<Eigen::MatrixXd>> joint =
      CovarianceEngine().JointCovariances(groups, need_cross);
  if (!joint.ok()) return joint.status();
  summary.covariance_time_s =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - covariance_start).count();
  std::vector<Passed> passed;
  for (std::size_t p = 0; p < pairs.size(); ++p) {
    const auto [a, b] = pairs[p];
    ++summary.tested;
    if (bounded[p]) {
      ++summary.refused_chi2;
      ++summary.refused_by_bound;
      continue;
    }
    const internal::PairTest t =
        internal::TestPair(graph.variable(a).AsPoint2(), graph.variable(b).AsPoint2(), (*joint)[p]);
    if (!t.valid || t.d2 > bound) {
      ++summary.refused_chi2;
      if (t.valid) summary.min_refused_d2 = std::min(summary.min_refused_d2, t.d2);
      continue;
    }
    passed.push_back({t.d2, a, b, t.fused});
  }
  // The most certain first; a landmark merged already waits for the next
  // pass (its marginal, and its sightings, have changed).
  std::sort(passed.begin(), passed.end(), [](const Passed& x, const Passed& y) {
    return x.d2 < y.d2 || (x.d2 == y.d2 && std::make_pair(x.a, x.b) < std::make_pair(y.a, y.b));
  });
  std::unordered_map<Key, char> touched;
  for (const Passed& pair : passed) {
    if (touched.count(pair.a) != 0 || touched.count(pair.b) != 0) {
      ++summary.deferred;
      continue;
    }
    Merge(pair, sightings);
    touched[pair.a] = touched[pair.b] = 1;
    ++summary.merged;
  }
  summary.time_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  passes.push_back(summary);
  return summary;
}

Status Mapper::Impl::UndoMerge(std::size_t index) {
  if (index >= merges.size()) {
    return Status::InvalidArgument("merge " + std::to_string(index) + " does not exist");
  }
  MergeRecord& r = merges[index];
  if (r.undone) return Status::InvalidArgument("merge " + std::to_string(index) + " is undone");
  for (std::size_t later = index + 1; later < merges.size(); ++later) {
    const MergeRecord& l = merges[later];
    if (l.undone) continue;
    if (l.kept == r.kept || l.kept == r.removed || l.removed == r.kept || l.removed == r.removed) {
      return Status::InvalidArgument("merge " + std::to_string(later) + " involves landmark " +
                                     std::to_string(r.kept) + " or " + std::to_string(r.removed) +
                                     ": undo it first");
    }
  }
  auto& factors = graph.mutable_factors();
  for (FactorId k : r.copies) {
    factors[k].enabled = false;
    removed[k] = kRemoved;
  }
  for (FactorId k : r.moved) {
    factors[k].enabled = true;
    removed[k] = kLive;
  }
  Variable& kept = *graph.FindMutableVariable(r.kept);
  kept.SetPoint2(kept.AsPoint2() - r.kept_shift);
  if (r.descriptor_count > 0) {
    auto& d = descriptors[r.kept];
    d.first -= r.descriptor_sum;
    d.second -= r.descriptor_count;
    if (d.second <= 0) descriptors.erase(r.kept);
  }
  merged_away.erase(r.removed);
  r.undone = true;
  disturbed = true;
  return Status::Ok();
}

// ---- Mapper.

Mapper::Mapper() : Mapper(Options()) {}
Mapper::Mapper(Options options) : impl_(std::make_unique<Impl>(std::move(options))) {}

Result<Mapper> Mapper::Create(Options options) {
  if (Status s = options.Validate(); !s.ok()) return s;
  return Mapper(std::move(options));
}

const Status& Mapper::status() const { return impl_->status; }
Mapper::~Mapper() = default;
Mapper::Mapper(Mapper&&) noexcept = default;
Mapper& Mapper::operator=(Mapper&&) noexcept = default;

Result<Mapper> Mapper::FromGraph(const Graph& graph, Options options) {
  if (Status s = options.Validate(); !s.ok()) return s;
  const ValidationReport report = graph.Validate();
  if (!report.ok()) return Status::InvalidGraph(report.ToString(5));
  Mapper mapper(std::move(options));
  for (const auto& v : graph.variables()) {
    if (Status s = mapper.AddVariable(v); !s.ok()) return s;
  }
  for (const auto& [id, offset] : graph.se3_offsets()) {
    mapper.impl_->graph.SetSe3Offset(id, offset);
  }
  for (const auto& f : graph.factors()) {
    if (Result<FactorId> r = mapper.AddFactor(f); !r.ok()) return r.status();
  }
  return mapper;
}

Status Mapper::AddPose(Key id, const Pose2& initial) {
  if (Status s = impl_->MaybeScheduledSolve(id); !s.ok()) return s;
  if (Status s = impl_->AddVariable(Variable::FromPose2(id, initial)); !s.ok()) return s;
  ++impl_->poses_since_solve;
  return Status::Ok();
}

Status Mapper::AddPose(Key id, const Pose3& initial) {
  if (Status s = impl_->MaybeScheduledSolve(id); !s.ok()) return s;
  if (Status s = impl_->AddVariable(Variable::FromPose3(id, initial)); !s.ok()) return s;
  ++impl_->poses_since_solve;
  return Status::Ok();
}

Status Mapper::AddPoint2(Key id, const Eigen::Vector2d& initial) {
  return impl_->AddVariable(Variable::FromPoint2(id, initial));
}

Status Mapper::AddPoint3(Key id, const Eigen::Vector3d& initial) {
  return impl_->AddVariable(Variable::FromPoint3(id, initial));
}

Status Mapper::AddVariable(const Variable& variable) {
  if (IsPose(variable.type)) {
    if (Status s = impl_->MaybeScheduledSolve(variable.id); !s.ok()) return s;
  }
  if (Status s = impl_->AddVariable(variable); !s.ok()) return s;
  if (IsPose(variable.type)) ++impl_->poses_since_solve;
  return Status::Ok();
}

Status Mapper::SetFixed(Key id, bool fixed) {
  Variable* v = impl_->graph.FindMutableVariable(id);
  if (v == nullptr)
    return Status::InvalidArgument("variable " + std::to_string(id) + " is unknown");
  if (v->fixed != fixed) impl_->disturbed = true;
  v->fixed = fixed;
  return Status::Ok();
}

Result<FactorId> Mapper::AddFactor(const Factor& factor) { return impl_->AddFactor(factor); }

Result<FactorId> Mapper::AddOdometry(Key from,
                                     Key to,
                                     const Pose2& z,
                                     const Eigen::Matrix3d& information) {
  if (Status s = impl_->CheckKnown(from, VariableType::kPose2); !s.ok()) return s;
  return AddOdometry(from, to, z, information, impl_->graph.variable(from).AsPose2() * z);
}

Result<FactorId> Mapper::AddOdometry(
    Key from, Key to, const Pose2& z, const Eigen::Matrix3d& information, const Pose2& initial) {
  if (Status s = impl_->CheckKnown(from, VariableType::kPose2); !s.ok()) return s;
  return impl_->AddIntroducing(
      Factor::BetweenPose2(from, to, z, information), from, to, VariableType::kPose2, [&] {
        return Variable::FromPose2(to, initial);
      });
}

Result<FactorId> Mapper::AddOdometry(Key from,
                                     Key to,
                                     const Pose3& z,
                                     const Matrix6d& information) {
  if (Status s = impl_->CheckKnown(from, VariableType::kPose3); !s.ok()) return s;
  return impl_->AddIntroducing(
      Factor::BetweenPose3(from, to, z, information), from, to, VariableType::kPose3, [&] {
        return Variable::FromPose3(to, impl_->graph.variable(from).AsPose3() * z);
      });
}

Result<FactorId> Mapper::AddLoopClosure(
    Key from, Key to, const Pose2& z, const Eigen::Matrix3d& information, RobustLoss robust) {
  Factor f = Factor::BetweenPose2(from, to, z, information, FactorRole::kLoopClosure);
  f.robust = robust;
  return impl_->AddFactor(f);
}

Result<FactorId> Mapper::AddLoopClosure(
    Key from, Key to, const Pose3& z, const Matrix6d& information, RobustLoss robust) {
  Factor f = Factor::BetweenPose3(from, to, z, information, FactorRole::kLoopClosure);
  f.robust = robust;
  return impl_->AddFactor(f);
}

Result<FactorId> Mapper::AddRangeBearing(Key pose,
                                         Key point,
                                         double range,
                                         double bearing_rad,
                                         const Eigen::Matrix2d& information,
                                         RobustLoss robust) {
  if (Status s = impl_->CheckKnown(pose, VariableType::kPose2); !s.ok()) return s;
  Factor f = Factor::RangeBearing2(pose, point, range, bearing_rad, information);
  f.robust = robust;
  return impl_->AddIntroducing(f, pose, point, VariableType::kPoint2, [&] {
    return Variable::FromPoint2(point,
                                InverseRangeBearing(impl_->graph.variable(pose).AsPose2(),
                                                    Eigen::Vector2d(range, bearing_rad)));
  });
}

Result<FactorId> Mapper::AddCustomFactor(std::shared_ptr<const CustomFactor> factor,
                                         FactorRole role,
                                         RobustLoss robust) {
  if (factor == nullptr) return Status::InvalidArgument("AddCustomFactor: no factor given");
  Factor f = Factor::Custom(std::move(factor), role);
  f.robust = robust;
  return impl_->AddFactor(f);
}

Status Mapper::SetFactorEnabled(FactorId id, bool enabled) {
  Impl& m = *impl_;
  if (id >= m.graph.factors().size()) {
    return Status::InvalidArgument("factor " + std::to_string(id) + " does not exist");
  }
  if (m.removed[id] == kRemoved) {
    return Status::InvalidArgument("factor " + std::to_string(id) + " was removed");
  }
  if (m.removed[id] == kMoved) {
    return Status::InvalidArgument("factor " + std::to_string(id) +
                                   " was moved by a landmark merge; UndoMerge restores it");
  }
  // The engine follows at the next solve or covariance.
  if (m.graph.factors()[id].enabled != enabled) m.disturbed = true;
  m.graph.mutable_factors()[id].enabled = enabled;
  return Status::Ok();
}

Status Mapper::RemoveFactor(FactorId id) {
  if (Status s = SetFactorEnabled(id, false); !s.ok()) return s;
  impl_->removed[id] = kRemoved;
  return Status::Ok();
}

Optimizer::Summary Mapper::Solve() { return impl_->Solve(); }

Optimizer::Summary Mapper::Update() { return impl_->Update(); }

const std::vector<Optimizer::Summary>& Mapper::solves() const { return impl_->solves; }

const Optimizer::Summary* Mapper::last_scheduled_solve() const {
  return impl_->scheduled && !impl_->solves.empty() ? &impl_->solves.back() : nullptr;
}

const Graph& Mapper::graph() const { return impl_->graph; }

Result<Pose2> Mapper::Pose2Estimate(Key id) const {
  if (Status s = impl_->CheckKnown(id, VariableType::kPose2); !s.ok()) return s;
  return impl_->graph.variable(id).AsPose2();
}

Result<Pose3> Mapper::Pose3Estimate(Key id) const {
  if (Status s = impl_->CheckKnown(id, VariableType::kPose3); !s.ok()) return s;
  return impl_->graph.variable(id).AsPose3();
}

Result<Eigen::Vector2d> Mapper::Point2Estimate(Key id) const {
  if (Status s = impl_->CheckKnown(id, VariableType::kPoint2); !s.ok()) return s;
  return impl_->graph.variable(id).AsPoint2();
}

Result<Eigen::Vector3d> Mapper::Point3Estimate(Key id) const {
  if (Status s = impl_->CheckKnown(id, VariableType::kPoint3); !s.ok()) return s;
  return impl_->graph.variable(id).AsPoint3();
}

Result<Eigen::MatrixXd> Mapper::Marginal(Key id) {
  if (!impl_->status.ok()) return impl_->status;
  return impl_->CovarianceEngine().Covariance({id}, false);
}

Result<std::vector<Eigen::MatrixXd>> Mapper::Marginals(const std::vector<Key>& ids) {
  if (!impl_->status.ok()) return impl_->status;
  Result<Eigen::MatrixXd> side_by_side = impl_->CovarianceEngine().Covariance(ids, false);
  if (!side_by_side.ok()) return side_by_side.status();
  return internal::SplitDiagonalBlocks(impl_->graph, ids, *side_by_side);
}

Result<Eigen::MatrixXd> Mapper::JointMarginal(const std::vector<Key>& ids) {
  if (!impl_->status.ok()) return impl_->status;
  return impl_->CovarianceEngine().Covariance(ids, true);
}

Result<std::vector<Eigen::MatrixXd>> Mapper::JointMarginals(
    const std::vector<std::vector<Key>>& groups) {
  if (!impl_->status.ok()) return impl_->status;
  return impl_->CovarianceEngine().JointCovariances(groups);
}

Status Mapper::AddLandmarkDescriptor(Key landmark, double value) {
  if (Status s = impl_->CheckKnown(landmark, VariableType::kPoint2); !s.ok()) return s;
  if (!std::isfinite(value)) {
    return Status::InvalidArgument("descriptor of landmark " + std::to_string(landmark) +
                                   " is not finite");
  }
  auto& d = impl_->descriptors[landmark];
  d.first += value;
  d.second += 1;
  return Status::Ok();
}

Result<Mapper::MergeSummary> Mapper::MergeLandmarks() { return impl_->MergePass(); }

Status Mapper::UndoMerge(std::size_t index) { return impl_->UndoMerge(index); }

const std::vector<Mapper::MergeRecord>& Mapper::merges() const { return impl_->merges; }

const std::vector<Mapper::MergeSummary>& Mapper::merge_passes() const { return impl_->passes; }

Key Mapper::MergedInto(Key id) const {
  // Each step goes to a later merge, so this ends.
  for (auto it = impl_->merged_away.find(id); it != impl_->merged_away.end();
       it = impl_->merged_away.find(id)) {
    id = impl_->merges[it->second].kept;
  }
  return id;
}

}  // namespace fullslam
