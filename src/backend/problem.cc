#include "backend/problem.h"

#include <algorithm>
#include <cmath>
#include <string>
#include <unordered_map>
#include <unordered_set>
#include <utility>

#include <Eigen/Eigenvalues>
#include <Eigen/SparseCore>
#include <boost/math/distributions/chi_squared.hpp>

#include "backend/cost_functions.h"
#include "backend/selected_inverse.h"
#include "backend/solve.h"
#include "fullslam/common/check.h"
#include "fullslam/graph/factor_errors.h"

namespace fullslam::internal {

struct SolveEngine::Slot {
  ceres::ResidualBlockId residual = nullptr;
  ceres::ResidualBlockId switch_prior = nullptr;
  // Owned here (the problem does not take losses), so that a GNC weight
  // outlives its residual block when the loop leaves the problem.
  std::unique_ptr<ceres::LossFunction> loss;
  std::unique_ptr<ceres::LossFunction> scaled;  // `loss` times the cost scale.
  WeightLoss* gnc = nullptr;                    // GNC: the weight, inside `loss`.
  double* switch_value = nullptr;               // Switchable constraints …
  std::size_t switch_block = 0;                 // … in blocks_[switch_block].
  bool gnc_out = false;                         // GNC: out of the problem at weight 0.
};

// Σ(a, b) of two parameter blocks in their tangent spaces, from one
// selected inverse of JᵀJ; zero for a constant block.
class SolveEngine::MarginalTable {
 public:
  std::unordered_map<const double*, std::pair<int, int>> column;  // Block → (first, size).
  SelectedInverse inverse;
  // Columns of the inverse solved so far (a block in many groups is solved
  // once), up to max_cached of them (each is a dense vector of the size of
  // the problem).
  mutable std::unordered_map<int, Eigen::VectorXd> cache;
  std::size_t max_cached = 0;

  const Eigen::VectorXd& Column(int c) const {
    auto it = cache.find(c);
    if (it != cache.end()) return it->second;
    if (cache.size() >= max_cached) {
      scratch_ = inverse.Column(c);
      return scratch_;
    }
    return cache.emplace(c, inverse.Column(c)).first->second;
  }

  // Writes the na × nb block (row-major) into `out`; false when a block is
  // not in the problem with these sizes.
  bool Get(const double* a, const double* b, int na, int nb, double* out) const {
    const auto ia = column.find(a), ib = column.find(b);
    if (ia == column.end() || ib == column.end()) {  // A constant block.
      std::fill(out, out + na * nb, 0.0);
      return true;
    }
    if (ia->second.second != na || ib->second.second != nb) return false;
    const int ca = ia->second.first, cb = ib->second.first;
    for (int v = 0; v < nb; ++v) {
      bool on_pattern = true;
      for (int u = 0; u < na && on_pattern; ++u) {
        const auto z = inverse.Get(ca + u, cb + v);
        on_pattern = z.has_value();
        if (z) out[u * nb + v] = *z;
      }
      if (on_pattern) continue;
      const Eigen::VectorXd& x = Column(cb + v);  // Far apart: one solve.
      for (int u = 0; u < na; ++u) out[u * nb + v] = x[ca + u];
    }
    return true;
  }

 private:
  mutable Eigen::VectorXd scratch_;
};

SolveEngine::SolveEngine(Graph* graph, const Optimizer::Options& options, bool fast_removal)
    : graph_(graph), options_(options), user_callback_(options.callback) {
  ceres::Problem::Options problem_options;
  problem_options.manifold_ownership = ceres::DO_NOT_TAKE_OWNERSHIP;
  problem_options.loss_function_ownership = ceres::DO_NOT_TAKE_OWNERSHIP;
  problem_options.enable_fast_removal = fast_removal;
  problem_ = std::make_unique<ceres::Problem>(problem_options);
  fast_removal_ = fast_removal;
  blocks_.reserve(64);
}

// Room for `blocks` parameter blocks without moving one. A move would
// leave Ceres with stale addresses: the blocks go to a bigger buffer (in
// the same order) and the problem is built again with the residuals it had.
void SolveEngine::Reserve(std::size_t blocks) {
  if (blocks <= blocks_.capacity()) return;
  std::vector<std::array<double, 7>> bigger;
  bigger.reserve(std::max(blocks, 2 * blocks_.capacity()));
  bigger.assign(blocks_.begin(), blocks_.end());
  std::vector<std::size_t> present;
  for (std::size_t k = 0; k < slots_.size(); ++k) {
    if (slots_[k].residual != nullptr) present.push_back(k);
    slots_[k].residual = nullptr;
    slots_[k].switch_prior = nullptr;
  }
  ceres::Problem::Options problem_options;
  problem_options.manifold_ownership = ceres::DO_NOT_TAKE_OWNERSHIP;
  problem_options.loss_function_ownership = ceres::DO_NOT_TAKE_OWNERSHIP;
  problem_options.enable_fast_removal = fast_removal_;
  problem_ = std::make_unique<ceres::Problem>(problem_options);
  blocks_.swap(bigger);
  for (Slot& slot : slots_) {
    if (slot.switch_value != nullptr) slot.switch_value = blocks_[slot.switch_block].data();
  }
  std::fill(active_.begin(), active_.end(), 0);
  residual_factor_.clear();
  for (std::size_t k : present) AddResidual(k);
}

std::size_t SolveEngine::IndexOf(Key id) const {
  return static_cast<std::size_t>(graph_->FindVariable(id) - graph_->variables().data());
}

SolveEngine::~SolveEngine() {
  // The problem refers to losses and manifolds owned here: it goes first.
  problem_.reset();
}

// ---------------------------------------------------------------- problem

void SolveEngine::Sync(bool only_new) {
  const auto& variables = graph_->variables();
  const auto& factors = graph_->factors();
  // Every block this pass may make (a switch per new loop closure at most)
  // fits before any is made: no rebuild in the middle of adding residuals.
  std::size_t switches = 0;
  if (options_.outliers == OutlierMethod::kSwitchable) {
    for (std::size_t k = slots_.size(); k < factors.size(); ++k)
      switches += factors[k].IsLoopClosure();
    // Only new factors enter with only_new: an update stays O(new factors).
    if (!only_new) {
      for (const Slot& slot : slots_) switches += slot.switch_value == nullptr;
    }
  }
  Reserve(blocks_.size() + (variables.size() - value_block_.size()) + switches);
  while (value_block_.size() < variables.size()) {
    value_block_.push_back(blocks_.size());
    block_variable_.push_back(value_block_.size() - 1);
    blocks_.push_back(variables[value_block_.size() - 1].value);
    active_.push_back(0);
    constant_.push_back(0);
  }
  const std::size_t first = only_new ? slots_.size() : 0;
  slots_.resize(factors.size());
  for (std::size_t k = first; k < factors.size(); ++k) {
    const bool want = factors[k].enabled && !slots_[k].gnc_out;
    const bool have = slots_[k].residual != nullptr;
    if (want && !have) AddResidual(k);
    if (!want && have) RemoveResidual(k);
  }
}

void SolveEngine::AddParameter(std::size_t i) {
  double* block = value(i).data();
  switch (graph_->variables()[i].type) {
    case VariableType::kPose2:
      problem_->AddParameterBlock(block, 3, &pose2_manifold_);
      break;
    case VariableType::kPose3:
      problem_->AddParameterBlock(block, 7, &pose3_manifold_);
      break;
    case VariableType::kPoint2:
    case VariableType::kPoint3:
      problem_->AddParameterBlock(block, AmbientSize(graph_->variables()[i].type));
      break;
  }
  if (constant_[i]) problem_->SetParameterBlockConstant(block);
}

// The factor's parameter blocks, each added to the problem on first use.
std::vector<double*> SolveEngine::Blocks(std::size_t k) {
  const Factor& f = graph_->factors()[k];
  std::vector<double*> blocks;
  for (int slot = 0; slot < f.num_keys(); ++slot) {
    const std::size_t i = IndexOf(f.key(slot));
    if (active_[i]++ == 0) AddParameter(i);
    blocks.push_back(value(i).data());
  }
  return blocks;
}

void SolveEngine::AddResidual(std::size_t k) {
  if (cost_scale_ == 0.0) {
    // The graph's factors are all there by now (Sync adds them in one pass).
    cost_scale_ = 1.0 / InformationScale(*graph_);
    unit_loss_ =
        std::make_unique<ceres::ScaledLoss>(nullptr, cost_scale_, ceres::DO_NOT_TAKE_OWNERSHIP);
  }
  const Factor& f = graph_->factors()[k];
  Slot& slot = slots_[k];
  std::vector<double*> blocks = Blocks(k);
  std::unique_ptr<ceres::CostFunction> cost = MakeCostFunction(f, *graph_);
  const OutlierMethod method = f.IsLoopClosure() ? options_.outliers : OutlierMethod::kNone;
  switch (method) {
    case OutlierMethod::kNone:
      if (!slot.loss) slot.loss.reset(MakeLoss(f.robust));
      break;
    case OutlierMethod::kDcs:
      if (!slot.loss) slot.loss = std::make_unique<DcsLoss>(options_.dcs_phi);
      break;
    case OutlierMethod::kGnc:
      if (!slot.loss) {
        auto weight = std::make_unique<WeightLoss>();
        slot.gnc = weight.get();
        slot.loss = std::move(weight);
      }
      break;
    case OutlierMethod::kSwitchable: {
      if (slot.switch_value == nullptr) {
        FULLSLAM_CHECK(blocks_.size() < blocks_.capacity());  // Sync reserved it.
        slot.switch_block = blocks_.size();
        block_variable_.push_back(kNoVariable);
        blocks_.push_back({1.0});
        slot.switch_value = blocks_.back().data();
      }
      double* s = slot.switch_value;
      blocks.push_back(s);
      slot.residual =
          problem_->AddResidualBlock(new SwitchedCost(std::move(cost)), unit_loss_.get(), blocks);
      residual_factor_[slot.residual] = k;
      slot.switch_prior = problem_->AddResidualBlock(
          new SwitchPriorCost(options_.switch_sigma), unit_loss_.get(), s);
      problem_->SetParameterLowerBound(s, 0, 0.0);
      problem_->SetParameterUpperBound(s, 0, 1.0);
      return;
    }
  }
  // ScaledLoss multiplies the kernel's ρ(s), not s: the kernel keeps its
  // meaning in the user's whitened units.
  if (slot.loss && !slot.scaled) {
    slot.scaled = std::make_unique<ceres::ScaledLoss>(
        slot.loss.get(), cost_scale_, ceres::DO_NOT_TAKE_OWNERSHIP);
  }
  ceres::LossFunction* loss = slot.loss ? slot.scaled.get() : unit_loss_.get();
  slot.residual = problem_->AddResidualBlock(cost.release(), loss, blocks);
  residual_factor_[slot.residual] = k;
}

// Takes factor k out of the problem, and any variable it leaves without
// residuals (a block without any would make JᵀJ singular).
void SolveEngine::RemoveResidual(std::size_t k) {
  Slot& slot = slots_[k];
  problem_->RemoveResidualBlock(slot.residual);
  residual_factor_.erase(slot.residual);
  slot.residual = nullptr;
  if (slot.switch_prior != nullptr) {
    problem_->RemoveResidualBlock(slot.switch_prior);
    problem_->RemoveParameterBlock(slot.switch_value);
    slot.switch_prior = nullptr;
  }
  const Factor& f = graph_->factors()[k];
  for (int s = 0; s < f.num_keys(); ++s) {
    const std::size_t i = IndexOf(f.key(s));
    if (--active_[i] == 0) problem_->RemoveParameterBlock(value(i).data());
  }
}

// Holds the gauge (optimizer.h, ChooseGauge) constant and frees the rest.
std::vector<Key> SolveEngine::UpdateGauge() {
  std::vector<Key> gauge = ChooseGauge(*graph_, options_.fixed);
  const std::unordered_set<Key> hold(gauge.begin(), gauge.end());
  const auto& variables = graph_->variables();
  for (std::size_t i = 0; i < variables.size(); ++i) {
    const char want = hold.count(variables[i].id) != 0 ? 1 : 0;
    if (active_[i] > 0 && want != constant_[i]) {
      if (want) {
        problem_->SetParameterBlockConstant(value(i).data());
      } else {
        problem_->SetParameterBlockVariable(value(i).data());
      }
    }
    constant_[i] = want;
  }
  return gauge;
}

void SolveEngine::CopyGraphToValues() {
  const auto& variables = graph_->variables();
  for (std::size_t i = 0; i < variables.size(); ++i) value(i) = variables[i].value;
}

bool SolveEngine::ValuesFinite() const {
  const auto& variables = graph_->variables();
  for (std::size_t i = 0; i < variables.size(); ++i) {
    for (int d = 0; d < AmbientSize(variables[i].type); ++d) {
      if (!std::isfinite(value(i)[static_cast<std::size_t>(d)])) return false;
    }
  }
  return true;
}

// χ² of factor k at the engine's values, without loss, weight or switch.
double SolveEngine::Chi2AtValues(std::size_t k) const {
  const Factor& f = graph_->factors()[k];
  std::vector<const double*> blocks;
  blocks.reserve(static_cast<std::size_t>(f.num_keys()));
  for (int slot = 0; slot < f.num_keys(); ++slot) {
    blocks.push_back(value(IndexOf(f.key(slot))).data());
  }
  const auto cost = MakeCostFunction(f, *graph_);
  std::vector<double> r(static_cast<std::size_t>(cost->num_residuals()));
  if (!cost->Evaluate(blocks.data(), r.data(), nullptr)) return HUGE_VAL;
  double chi2 = 0.0;
  for (double v : r) chi2 += v * v;
  return chi2;
}

double SolveEngine::InlierBound(std::size_t k) const {
  // One quantile per dimension: the inverse incomplete gamma behind it was
  // 4% of an incremental M3500 replay when computed per loop and solve.
  const int dim = graph_->factors()[k].dim;
  const auto slot = static_cast<std::size_t>(dim);
  if (slot < inlier_bounds_.size()) {
    if (inlier_bounds_[slot] == 0.0) {
      inlier_bounds_[slot] =
          boost::math::quantile(boost::math::chi_squared(dim), options_.inlier_probability);
    }
    return inlier_bounds_[slot];
  }
  return boost::math::quantile(boost::math::chi_squared(dim), options_.inlier_probability);
}

// ------------------------------------------------------------------ solve

ceres::Solver::Options SolveEngine::SolverOptions(Optimizer::Summary* summary) {
  std::vector<double*> landmark_blocks, pose_blocks;
  std::size_t poses = 0, landmarks = 0;
  const auto& variables = graph_->variables();
  for (std::size_t i = 0; i < variables.size(); ++i) {
    if (active_[i] == 0) continue;
    const bool pose = IsPose(variables[i].type);
    (pose ? pose_blocks : landmark_blocks).push_back(value(i).data());
    if (constant_[i]) continue;
    ++summary->num_variables;
    (pose ? poses : landmarks) += 1;
  }
  for (const Slot& slot : slots_) {
    if (slot.switch_prior != nullptr) pose_blocks.push_back(slot.switch_value);
  }
  const bool schur = UseSchur(options_.linear_solver, poses, landmarks);
  if (!schur) landmark_blocks.clear();
  return MakeSolverOptions(options_, schur, landmark_blocks, pose_blocks, summary);
}

Optimizer::Summary SolveEngine::Solve(std::chrono::steady_clock::time_point start,
                                      int start_index) {
  Optimizer::Summary summary;
  summary.minimizer = ToString(options_.minimizer);
  summary.outlier_method = ToString(options_.outliers);
  // Progress reports say which GNC start they belong to.
  if (user_callback_) {
    options_.callback = [this, start_index](const Optimizer::IterationReport& report) {
      Optimizer::IterationReport tagged = report;
      tagged.start = start_index;
      return user_callback_(tagged);
    };
  }
  Sync();
  CopyGraphToValues();
  summary.gauge = UpdateGauge();
  summary.initial_chi2 = TotalChi2(*graph_);
  bool any_loop = false;
  for (const Factor& f : graph_->factors()) {
    if (!f.enabled) continue;
    ++summary.num_factors;
    any_loop = any_loop || f.IsLoopClosure();
  }
  summary.num_residuals = static_cast<std::size_t>(problem_->NumResiduals());
  const ceres::Solver::Options solver = SolverOptions(&summary);
  if (summary.num_factors > 0 && summary.num_variables > 0) {
    if (options_.outliers == OutlierMethod::kGnc && any_loop) {
      RunGnc(solver, start, &summary);
    } else {
      RunCeres(options_, solver, problem_.get(), cost_scale_, start, &summary);
    }
  } else {
    summary.termination = Termination::kConverged;
    summary.message = "nothing to optimise";
  }
  ClassifyLoops(&summary);
  WriteBack(&summary);
  summary.time_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  return summary;
}

std::size_t SolveEngine::VariableOfBlock(const double* block) const {
  // Blocks are rows of blocks_ (one buffer): the row is the block's index.
  const auto* row = reinterpret_cast<const std::array<double, 7>*>(block);
  return block_variable_[static_cast<std::size_t>(row - blocks_.data())];
}

// The manifold of variable i's block (none for points and switches).
ceres::Manifold* SolveEngine::LocalManifold(std::size_t i) {
  if (i == kNoVariable) return nullptr;
  switch (graph_->variables()[i].type) {
    case VariableType::kPose2:
      return &pose2_manifold_;
    case VariableType::kPose3:
      return &pose3_manifold_;
    case VariableType::kPoint2:
    case VariableType::kPoint3:
      break;
  }
  return nullptr;
}

// Held in a local solve: the last full solve's gauge, and what the graph
// or the options fix (a variable added since has no gauge flag yet).
bool SolveEngine::HeldInLocalSolve(std::size_t i) const {
  const Variable& v = graph_->variables()[i];
  return constant_[i] != 0 || v.fixed ||
         std::find(options_.fixed.begin(), options_.fixed.end(), v.id) != options_.fixed.end();
}

Optimizer::Summary SolveEngine::SolveLocal(const std::vector<Key>& window,
                                           double consistency_probability,
                                           std::chrono::steady_clock::time_point start) {
  Optimizer::Summary summary;
  summary.local = true;
  summary.minimizer = ToString(options_.minimizer);
  // The caller (Mapper::Update) solves in full after any factor was enabled
  // or disabled: only the new factors need adding (a pass over all of them
  // per update was 15% of an incremental Victoria Park run).
  Sync(true);
  const auto& variables = graph_->variables();
  // The window's free blocks and every residual block on them.
  std::unordered_set<const double*> free;
  std::vector<ceres::ResidualBlockId> residuals;
  std::unordered_set<ceres::ResidualBlockId> seen;
  std::vector<ceres::ResidualBlockId> on_block;
  for (Key id : window) {
    const Variable* v = graph_->FindVariable(id);
    if (v == nullptr) continue;
    const auto i = static_cast<std::size_t>(v - variables.data());
    if (active_[i] == 0 || HeldInLocalSolve(i)) continue;
    double* block = value(i).data();
    if (!free.insert(block).second) continue;
    problem_->GetResidualBlocksForParameterBlock(block, &on_block);
    for (ceres::ResidualBlockId r : on_block) {
      if (seen.insert(r).second) residuals.push_back(r);
    }
  }
  // Ceres keeps a block's residuals in a hash set of pointers: in the
  // factors' order the window's problem (and so its bits) is the same in
  // every process.
  std::sort(residuals.begin(), residuals.end(), [this](auto a, auto b) {
    return residual_factor_.at(a) < residual_factor_.at(b);
  });
  // Not owned: the kept problem owns the cost functions; the engine the
  // losses and manifolds.
  ceres::Problem::Options owner;
  owner.cost_function_ownership = ceres::DO_NOT_TAKE_OWNERSHIP;
  owner.loss_function_ownership = ceres::DO_NOT_TAKE_OWNERSHIP;
  owner.manifold_ownership = ceres::DO_NOT_TAKE_OWNERSHIP;
  ceres::Problem local(owner);
  std::vector<double*> blocks;
  int tangent = 0;
  // A held block or a unary factor (a prior, a GPS fix) in the window's
  // problem: no gauge freedom left to it.
  bool anchored = false;
  for (ceres::ResidualBlockId r : residuals) {
    problem_->GetParameterBlocksForResidualBlock(r, &blocks);
    anchored = anchored || blocks.size() == 1;
    for (double* b : blocks) {
      if (local.HasParameterBlock(b)) continue;
      const std::size_t i = VariableOfBlock(b);
      if (i != kNoVariable) value(i) = variables[i].value;
      local.AddParameterBlock(b, problem_->ParameterBlockSize(b), LocalManifold(i));
      if (free.count(b) == 0) {
        local.SetParameterBlockConstant(b);
        anchored = true;
      } else {
        tangent += problem_->ParameterBlockTangentSize(b);
      }
    }
    // Ceres hands back const pointers to what the kept problem holds; the
    // window's problem only evaluates them, and does not own them.
    local.AddResidualBlock(
        const_cast<ceres::CostFunction*>(problem_->GetCostFunctionForResidualBlock(r)),
        const_cast<ceres::LossFunction*>(problem_->GetLossFunctionForResidualBlock(r)),
        blocks);
  }
  summary.num_variables = free.size();
  summary.num_factors = residuals.size();
  summary.num_residuals = static_cast<std::size_t>(local.NumResiduals());
  if (free.empty() || !anchored) {
    summary.termination = free.empty() ? Termination::kConverged : Termination::kFailure;
    summary.message =
        free.empty() ? "nothing to optimise" : "the window is not anchored to a held variable";
    return summary;
  }
  // χ² of the window's factors in the user's units: plain (the summary's,
  // as g2o counts it), or through the losses (kernels, DCS, GNC weights:
  // what the consistency test judges, so a loop the outlier method
  // rejected does not fail every window near it). The losses carry
  // cost_scale_.
  const auto window_chi2 = [&](bool robust) {
    ceres::Problem::EvaluateOptions evaluate;
    evaluate.apply_loss_function = robust;
    double cost = 0.0;
    local.Evaluate(evaluate, &cost, nullptr, nullptr, nullptr);
    return 2.0 * cost / (robust ? cost_scale_ : 1.0);
  };

  summary.initial_chi2 = window_chi2(false);
  ceres::Solver::Options solver = MakeSolverOptions(options_, false, {}, {}, &summary);
  // A window of a few poses: dense normal equations beat CHOLMOD's
  // symbolic analysis, redone for every new problem.
  if (tangent <= 256) {
    solver.linear_solver_type = ceres::DENSE_NORMAL_CHOLESKY;
    summary.linear_solver = "DENSE_NORMAL_CHOLESKY";
  }
  RunCeres(options_, solver, &local, cost_scale_, start, &summary, false);
  bool finite = true;
  for (const double* b : free) {
    const std::size_t i = VariableOfBlock(b);
    for (int d = 0; d < AmbientSize(variables[i].type); ++d) {
      finite = finite && std::isfinite(b[d]);
    }
  }
  if (summary.ok() && !finite) {
    summary.termination = Termination::kFailure;
    summary.message = "the solution has non-finite values";
  }
  if (summary.ok()) {
    // The least-squares consistency test of the window's solution: χ² of
    // its factors against χ²⁻¹ of their degrees of freedom.
    summary.final_chi2 = window_chi2(false);
    const double judged = window_chi2(true);
    const int dof = local.NumResiduals() - tangent;
    if (dof > 0 && !(judged <= boost::math::quantile(boost::math::chi_squared(dof),
                                                     consistency_probability))) {
      summary.termination = Termination::kFailure;
      summary.message = "the window's chi2 " + std::to_string(judged) + " is beyond " +
                        "the bound for its " + std::to_string(dof) + " degrees of freedom";
    }
  }
  auto& mutable_variables = graph_->mutable_variables();
  for (const double* b : free) {
    const std::size_t i = VariableOfBlock(b);
    if (summary.ok()) {
      mutable_variables[i].value = value(i);
    } else {
      value(i) = variables[i].value;
    }
  }
  if (!summary.ok()) summary.final_chi2 = summary.initial_chi2;
  summary.time_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  return summary;
}

void SolveEngine::SetGncWeight(std::size_t k, double weight) {
  Slot& slot = slots_[k];
  slot.gnc->set_weight(weight);
  // A loop at weight 0 leaves the problem (its block would only add fill
  // to every factorisation: 1000 false loops make sphere2500's dense) and
  // comes back if a later round gives it weight again.
  if (weight == 0.0 && slot.residual != nullptr) {
    RemoveResidual(k);
    slot.gnc_out = true;
  } else if (weight > 0.0 && slot.gnc_out) {
    slot.gnc_out = false;
    if (graph_->factors()[k].enabled) AddResidual(k);
  }
}

// Graduated non-convexity from the current values (not from the least
// squares solution, which false loops distort: measured on M3500 with 100
// of them, precision 0.27 from LS, 0.39 from the odometry guess): rounds of
// weights from the convex surrogate towards TLS; then the verification.
void SolveEngine::RunGnc(const ceres::Solver::Options& solver,
                         std::chrono::steady_clock::time_point start,
                         Optimizer::Summary* summary) {
  const auto& factors = graph_->factors();
  auto max_ratio = [&] {
    double ratio = 0.0;
    for (std::size_t k = 0; k < factors.size(); ++k) {
      if (factors[k].enabled && factors[k].IsLoopClosure()) {
        ratio = std::max(ratio, Chi2AtValues(k) / InlierBound(k));
      }
    }
    return ratio;
  };
  summary->termination = Termination::kConverged;
  int iterations = 0;
  GncRound gnc(options_.gnc_schedule, max_ratio(), options_.gnc_trust_initial_guess);
  if (!gnc.Running()) {
    // Every loop is well inside its bound at the start: least squares
    // first, then GNC from that solution (its residuals may have grown).
    for (std::size_t k = 0; k < factors.size(); ++k) {
      if (slots_[k].gnc != nullptr) SetGncWeight(k, 1.0);
    }
    RunCeres(options_, solver, problem_.get(), cost_scale_, start, summary);
    iterations += summary->iterations;
    gnc = GncRound(options_.gnc_schedule, max_ratio(), false);
  }
  while (summary->ok() && gnc.Running()) {
    for (std::size_t k = 0; k < factors.size(); ++k) {
      if (!factors[k].enabled || slots_[k].gnc == nullptr) continue;
      SetGncWeight(k, gnc.Weight(slots_[k].gnc->weight(), Chi2AtValues(k) / InlierBound(k)));
    }
    ++summary->outlier_rounds;
    RunCeres(options_, solver, problem_.get(), cost_scale_, start, summary);
    iterations += summary->iterations;
    if (!summary->ok() || gnc.Settled()) break;
  }
  summary->iterations = iterations;
  VerifyGnc(solver, start, summary);
}

// GNC can end in a local minimum of the TLS cost where a false loop is
// accepted because the solution bent to fit it. One-flip search on TLS: a
// loop's deletion χ² (the χ² its removal takes off the whole cost,
// rᵀ(I − J Σ Jᵀ)⁻¹r in whitened units, Σ the poses' joint marginal) above
// the verification bound means rejecting it lowers the TLS cost: reject the
// worst such loop, re-solve, repeat. Rejected loops leave the problem
// first: their (zero-weight) blocks would only fill the factorisation.
void SolveEngine::VerifyGnc(const ceres::Solver::Options& solver,
                            std::chrono::steady_clock::time_point start,
                            Optimizer::Summary* summary) {
  const auto& factors = graph_->factors();
  for (int pass = 0; summary->ok() && pass < options_.gnc_verify_rounds; ++pass) {
    std::vector<std::size_t> accepted;
    for (std::size_t k = 0; k < factors.size(); ++k) {
      Slot& slot = slots_[k];
      if (!factors[k].enabled || slot.gnc == nullptr) continue;
      if (slot.gnc->weight() >= 0.5) {
        accepted.push_back(k);
      } else if (slot.residual != nullptr) {
        RemoveResidual(k);
        slot.gnc_out = true;
      }
    }
    if (accepted.empty()) break;
    const std::unique_ptr<MarginalTable> marginals = Marginals();
    if (!marginals) break;  // Keep GNC's answer.
    std::size_t worst = factors.size();
    double worst_excess = 0.0;
    for (std::size_t k : accepted) {
      const double bound = boost::math::quantile(boost::math::chi_squared(factors[k].dim),
                                                 options_.gnc_verify_probability);
      const double excess = DeletionChi2(k, *marginals) / bound;
      if (excess > 1.0 && excess > worst_excess) {
        worst = k;
        worst_excess = excess;
      }
    }
    if (worst == factors.size()) break;
    slots_[worst].gnc->set_weight(0.0);
    ++summary->outlier_verify_rejections;
    const int before = summary->iterations;
    RunCeres(options_, solver, problem_.get(), cost_scale_, start, summary);
    summary->iterations += before;
  }
}

void SolveEngine::ClassifyLoops(Optimizer::Summary* summary) {
  const auto& factors = graph_->factors();
  for (std::size_t k = 0; k < factors.size(); ++k) {
    if (!factors[k].enabled || !factors[k].IsLoopClosure()) continue;
    Optimizer::Summary::LoopClosure c;
    c.factor = k;
    c.chi2 = Chi2AtValues(k);
    const bool within = c.chi2 <= InlierBound(k);
    switch (options_.outliers) {
      case OutlierMethod::kNone:
        c.inlier = within;
        break;
      case OutlierMethod::kDcs:
        c.weight = DcsLoss::Weight(c.chi2, options_.dcs_phi);
        c.inlier = within;
        break;
      case OutlierMethod::kGnc:
        c.weight = slots_[k].gnc != nullptr ? slots_[k].gnc->weight() : 1.0;
        c.inlier = c.weight >= 0.5;
        break;
      case OutlierMethod::kSwitchable:
        c.weight = slots_[k].switch_value != nullptr ? *slots_[k].switch_value : 1.0;
        c.inlier = c.weight >= 0.5;
        break;
    }
    summary->num_outliers += c.inlier ? 0 : 1;
    summary->loop_closures.push_back(c);
  }
}

// The estimates go into the graph only when the solve succeeded and they
// and their χ² are finite; otherwise the graph keeps its values.
void SolveEngine::WriteBack(Optimizer::Summary* summary) {
  if (!ValuesFinite()) {
    summary->termination = Termination::kFailure;
    summary->message = "the solution has non-finite values";
  }
  auto& variables = graph_->mutable_variables();
  if (summary->ok()) {
    std::vector<std::array<double, 7>> backup;
    backup.reserve(variables.size());
    for (std::size_t i = 0; i < variables.size(); ++i) {
      backup.push_back(variables[i].value);
      variables[i].value = value(i);
    }
    summary->final_chi2 = TotalChi2(*graph_);
    if (!std::isfinite(summary->final_chi2)) {
      for (std::size_t i = 0; i < variables.size(); ++i) variables[i].value = backup[i];
      summary->termination = Termination::kFailure;
      summary->message = "the final chi2 is not finite";
    }
  }
  if (!summary->ok()) {
    CopyGraphToValues();
    summary->final_chi2 = summary->initial_chi2;
    return;
  }
  summary->final_inlier_chi2 = summary->final_chi2;
  summary->final_tls_cost = summary->final_chi2;
  for (const auto& c : summary->loop_closures) {
    if (c.inlier) continue;
    summary->final_inlier_chi2 -= c.chi2;
    summary->final_tls_cost += InlierBound(c.factor) - c.chi2;
  }
}

// -------------------------------------------------------------- marginals

// The Gauss–Newton information JᵀJ at the current values (losses applied;
// constant blocks held, their covariance zero), inverted on its pattern.
std::unique_ptr<SolveEngine::MarginalTable> SolveEngine::Marginals(bool select) {
  std::vector<double*> all;
  problem_->GetParameterBlocks(&all);
  std::vector<double*> free;
  auto table = std::make_unique<MarginalTable>();
  int columns = 0;
  for (double* block : all) {
    if (problem_->IsParameterBlockConstant(block)) continue;
    const int size = problem_->ParameterBlockTangentSize(block);
    free.push_back(block);
    table->column.emplace(block, std::make_pair(columns, size));
    columns += size;
  }
  ceres::Problem::EvaluateOptions evaluate;
  evaluate.parameter_blocks = free;
  evaluate.apply_loss_function = true;
  evaluate.num_threads = options_.num_threads;
  ceres::CRSMatrix crs;
  if (!problem_->Evaluate(evaluate, nullptr, nullptr, nullptr, &crs)) return nullptr;
  const Eigen::Map<const Eigen::SparseMatrix<double, Eigen::RowMajor>> J(
      crs.num_rows,
      crs.num_cols,
      static_cast<Eigen::Index>(crs.values.size()),
      crs.rows.data(),
      crs.cols.data(),
      crs.values.data());
  // J is of the scaled problem: JᵀJ / cost_scale_ is the user's information.
  const Eigen::SparseMatrix<double> H =
      (Eigen::SparseMatrix<double>(J.transpose()) * J) / (cost_scale_ > 0.0 ? cost_scale_ : 1.0);
  if (!table->inverse.Factorize(H)) return nullptr;
  if (select && !table->inverse.SelectAll()) return nullptr;
  // Up to ~256 MB of cached columns.
  table->max_cached = static_cast<std::size_t>(
      std::max<Eigen::Index>(8, 32'000'000 / std::max<Eigen::Index>(1, H.rows())));
  return table;
}

// The deletion χ² of loop closure k at the current values: rᵀ S⁻¹ r with
// S = I − J Σ Jᵀ (r and J whitened, J in the tangent spaces, Σ the joint
// marginal of its two poses): the χ² its removal takes off the optimum's
// cost (to first order). +0 when S is singular (a bridge: nothing else
// constrains the pair, so nothing contradicts it).
double SolveEngine::DeletionChi2(std::size_t k, const MarginalTable& marginals) {
  const Factor& f = graph_->factors()[k];
  const auto cost = MakeCostFunction(f, *graph_);
  const int m = cost->num_residuals();
  const double* x[2] = {value(IndexOf(f.keys[0])).data(), value(IndexOf(f.keys[1])).data()};
  const VariableType type = graph_->variable(f.keys[0]).type;
  const int ambient = AmbientSize(type), tangent = TangentSize(type);
  using RowMajor = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
  RowMajor ja(m, ambient), jb(m, ambient);
  double* jacobians[2] = {ja.data(), jb.data()};
  Eigen::VectorXd r(m);
  if (!cost->Evaluate(x, r.data(), jacobians)) return 0.0;
  const ceres::Manifold& manifold = type == VariableType::kPose3
                                        ? static_cast<const ceres::Manifold&>(pose3_manifold_)
                                        : pose2_manifold_;
  Eigen::MatrixXd J(m, 2 * tangent);
  for (int s = 0; s < 2; ++s) {
    RowMajor plus(ambient, tangent);
    if (!manifold.PlusJacobian(x[s], plus.data())) return 0.0;
    J.middleCols(s * tangent, tangent) = (s == 0 ? ja : jb) * plus;
  }
  Eigen::MatrixXd sigma(2 * tangent, 2 * tangent);
  RowMajor block(tangent, tangent);
  for (int a = 0; a < 2; ++a) {
    for (int b = a; b < 2; ++b) {
      if (!marginals.Get(x[a], x[b], tangent, tangent, block.data())) return 0.0;
      sigma.block(a * tangent, b * tangent, tangent, tangent) = block;
      if (a != b) sigma.block(b * tangent, a * tangent, tangent, tangent) = block.transpose();
    }
  }
  const Eigen::MatrixXd S = Eigen::MatrixXd::Identity(m, m) - J * sigma * J.transpose();
  const Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> eig(S);
  if (!(eig.eigenvalues().minCoeff() > 1e-6)) return 0.0;
  return r.dot(eig.eigenvectors() * eig.eigenvalues().cwiseInverse().asDiagonal() *
               eig.eigenvectors().transpose() * r);
}

void SolveEngine::ClassifyLoopsAtCurrentValues() {
  Sync();
  CopyGraphToValues();
  const auto& factors = graph_->factors();
  for (std::size_t k = 0; k < factors.size(); ++k) {
    if (!factors[k].enabled || !factors[k].IsLoopClosure()) continue;
    const double inlier = Chi2AtValues(k) <= InlierBound(k) ? 1.0 : 0.0;
    if (slots_[k].gnc != nullptr) SetGncWeight(k, inlier);
    if (slots_[k].switch_value != nullptr) *slots_[k].switch_value = inlier;
  }
}

// The parameter blocks and tangent sizes of `ids`; an error when one is
// unknown or in no enabled factor (its covariance is not defined).
Status SolveEngine::LookUpBlocks(const std::vector<Key>& ids,
                                 std::vector<double*>* blocks,
                                 std::vector<int>* dims) {
  if (ids.empty()) return Status::InvalidArgument("no variables given");
  for (Key id : ids) {
    const Variable* v = graph_->FindVariable(id);
    if (v == nullptr) {
      return Status::InvalidArgument("variable " + std::to_string(id) + " is unknown");
    }
    const auto i = static_cast<std::size_t>(v - graph_->variables().data());
    if (active_[i] == 0) {
      return Status::InvalidArgument("variable " + std::to_string(id) +
                                     " is in no enabled factor: its covariance is not defined");
    }
    blocks->push_back(value(i).data());
    dims->push_back(TangentSize(v->type));
  }
  return Status::Ok();
}

// The covariance of `ids` from `table`: joint (the full matrix) or the
// diagonal blocks side by side.
Result<Eigen::MatrixXd> SolveEngine::Assemble(const MarginalTable& table,
                                              const std::vector<Key>& ids,
                                              const std::vector<double*>& blocks,
                                              const std::vector<int>& dims,
                                              bool joint) const {
  std::vector<int> first(ids.size(), 0);
  for (std::size_t a = 1; a < ids.size(); ++a) first[a] = first[a - 1] + dims[a - 1];
  const int total = first.back() + dims.back();
  Eigen::MatrixXd out;
  if (joint) {
    out.setZero(total, total);
  } else {
    out.setZero(*std::max_element(dims.begin(), dims.end()), total);
  }
  using RowMajor = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
  for (std::size_t a = 0; a < ids.size(); ++a) {
    for (std::size_t b = a; b < (joint ? ids.size() : a + 1); ++b) {
      RowMajor block(dims[a], dims[b]);
      if (!table.Get(blocks[a], blocks[b], dims[a], dims[b], block.data())) {
        return Status::SolverFailure("covariance block of variables " + std::to_string(ids[a]) +
                                     " and " + std::to_string(ids[b]) + " is not available");
      }
      const int row = joint ? first[a] : 0;
      out.block(row, first[b], dims[a], dims[b]) = block;
      if (joint && a != b) out.block(first[b], first[a], dims[b], dims[a]) = block.transpose();
    }
  }
  return out;
}

namespace {
Status RankDeficient() {
  return Status::SolverFailure(
      "the covariance could not be computed: the problem is rank deficient (is every "
      "variable constrained and the gauge fixed?)");
}
}  // namespace

Result<Eigen::MatrixXd> SolveEngine::Covariance(const std::vector<Key>& ids, bool joint) {
  if (ids.empty()) return Status::InvalidArgument("no variables given");
  Sync();
  CopyGraphToValues();
  UpdateGauge();
  std::vector<double*> blocks;
  std::vector<int> dims;
  if (Status s = LookUpBlocks(ids, &blocks, &dims); !s.ok()) return s;
  const std::unique_ptr<MarginalTable> table = Marginals();
  if (!table) return RankDeficient();
  return Assemble(*table, ids, blocks, dims, joint);
}

Result<std::vector<Eigen::MatrixXd>> SolveEngine::JointCovariances(
    const std::vector<std::vector<Key>>& groups, const NeedCross& need_cross) {
  Sync();
  CopyGraphToValues();
  UpdateGauge();
  std::vector<std::vector<double*>> blocks(groups.size());
  std::vector<std::vector<int>> dims(groups.size());
  for (std::size_t g = 0; g < groups.size(); ++g) {
    if (Status s = LookUpBlocks(groups[g], &blocks[g], &dims[g]); !s.ok()) return s;
  }
  std::vector<Eigen::MatrixXd> out;
  if (groups.empty()) return out;
  // One factorisation for every group; then the selected inverse, or a
  // solve per column the groups need, whichever costs less (a few landmark
  // pairs in a long trajectory: the solves, by far).
  const std::unique_ptr<MarginalTable> table = Marginals(false);
  if (!table) return RankDeficient();
  std::unordered_set<const double*> distinct;
  double columns = 0.0;
  for (std::size_t g = 0; g < groups.size(); ++g) {
    for (std::size_t a = 0; a < blocks[g].size(); ++a) {
      if (distinct.insert(blocks[g][a]).second) columns += dims[g][a];
    }
  }
  if (table->inverse.SelectCost() < columns * table->inverse.ColumnCost()) {
    if (!table->inverse.SelectAll()) return RankDeficient();
  }
  out.reserve(groups.size());
  for (std::size_t g = 0; g < groups.size(); ++g) {
    if (need_cross) {
      Result<Eigen::MatrixXd> side = Assemble(*table, groups[g], blocks[g], dims[g], false);
      if (!side.ok()) return side.status();
      const int total = static_cast<int>(side->cols());
      Eigen::MatrixXd diagonal = Eigen::MatrixXd::Zero(total, total);
      int first = 0;
      for (int d : dims[g]) {
        diagonal.block(first, first, d, d) = side->block(0, first, d, d);
        first += d;
      }
      if (!need_cross(g, diagonal)) {
        out.push_back(std::move(diagonal));
        continue;
      }
    }
    Result<Eigen::MatrixXd> c = Assemble(*table, groups[g], blocks[g], dims[g], true);
    if (!c.ok()) return c.status();
    out.push_back(std::move(c).value());
  }
  return out;
}

std::vector<Eigen::MatrixXd> SplitDiagonalBlocks(const Graph& graph,
                                                 const std::vector<Key>& ids,
                                                 const Eigen::MatrixXd& side_by_side) {
  std::vector<Eigen::MatrixXd> out;
  int column = 0;
  for (Key id : ids) {
    const int d = TangentSize(graph.variable(id).type);
    out.emplace_back(side_by_side.block(0, column, d, d));
    column += d;
  }
  return out;
}

}  // namespace fullslam::internal
