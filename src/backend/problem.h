// The one solve engine behind Optimizer and Mapper: a Ceres problem kept in
// step with a Graph. It owns
//  - the parameter storage (one block per variable, parallel to
//    graph.variables(); a failed solve leaves the graph's values as they were),
//  - the Ceres problem with one residual block per enabled factor (and per
//    switch prior), grown and shrunk as the graph changes (Sync),
//  - the gauge (ChooseGauge), the Schur grouping, the finiteness check and
//    the rollback,
//  - the outlier methods on loop closures (none / switchable / DCS / GNC
//    with its verification), their state kept between solves (GNC weights,
//    switch values),
//  - the one marginal-covariance path: JᵀJ at the current values inverted
//    on its pattern (selected_inverse.h), off-pattern entries by solves.
// The graph may gain variables and factors and have factors enabled or
// disabled between calls; variables are never removed, factors never
// change otherwise.
// Thread-safety: none; one engine, one thread (Ceres may use more inside).
#ifndef FULLSLAM_SRC_BACKEND_PROBLEM_H_
#define FULLSLAM_SRC_BACKEND_PROBLEM_H_

#include <array>
#include <chrono>
#include <cstddef>
#include <deque>
#include <functional>
#include <memory>
#include <unordered_map>
#include <vector>

#include <ceres/ceres.h>
#include <Eigen/Core>

#include "backend/manifolds.h"
#include "backend/outliers.h"
#include "fullslam/backend/optimizer.h"
#include "fullslam/graph/graph.h"

namespace fullslam::internal {

class SelectedInverse;

class SolveEngine {
 public:
  // `graph` must outlive the engine. `fast_removal`: Ceres's
  // enable_fast_removal (memory for quick removals: for Mapper, whose
  // factors come and go; Optimizer builds once).
  SolveEngine(Graph* graph, const Optimizer::Options& options, bool fast_removal);
  ~SolveEngine();
  SolveEngine(const SolveEngine&) = delete;
  SolveEngine& operator=(const SolveEngine&) = delete;

  // Solves the enabled factors from the graph's current values and writes
  // the estimates back when the summary is ok(). The graph must be valid
  // and every variable have an estimate. `start`: when the caller's clock
  // started (IterationReport::time_s, Summary::time_s count from it).
  Optimizer::Summary Solve(std::chrono::steady_clock::time_point start, int start_index = 0);

  // A local solve: the variables `window` move, every other one is held at
  // its current value. The problem is made of the residual blocks on the
  // window's variables only (the kept problem's cost functions, losses and
  // manifolds, shared, not copied), so its cost does not grow with the
  // graph. Variables the gauge or the options hold stay held; a window
  // variable in no enabled factor is skipped. The graph must have been
  // solved in full once (the gauge is the last full solve's), and no factor
  // enabled or disabled since the last full solve. The summary's
  // `local` is set; its χ² and counts are the window's factors'. A
  // solution whose χ² is beyond χ²⁻¹(consistency_probability) of the
  // window's degrees of freedom (residuals − free tangent dimensions) is a
  // failure: the window cannot explain its data (a loop closure after
  // drift, a re-sighting off the map). The window's estimates are written
  // back only when the summary is ok(). No outlier method runs: loop
  // closures keep their weights (GNC) and switches.
  Optimizer::Summary SolveLocal(const std::vector<Key>& window,
                                double consistency_probability,
                                std::chrono::steady_clock::time_point start);

  // Covariances at the graph's current values: joint (the full matrix,
  // blocks in the order of `ids`) or the diagonal blocks side by side
  // (rows: the largest tangent size). See Optimizer::Marginals.
  Result<Eigen::MatrixXd> Covariance(const std::vector<Key>& ids, bool joint);
  // The joint covariance of each group of variables (blocks in the group's
  // order), all from one factorisation: for many small groups (landmark
  // pairs) at the cost of one selected inverse plus a solve per column of
  // an off-pattern block. An error (nothing computed) when a variable is
  // unknown or in no enabled factor, or JᵀJ is singular.
  // `need_cross` (optional) sees each group's block-diagonal part first
  // (its marginals, on the pattern: cheap) and may answer false to skip the
  // cross blocks (the expensive solves); that group's matrix then has them
  // zero.
  using NeedCross = std::function<bool(std::size_t group, const Eigen::MatrixXd& block_diagonal)>;
  Result<std::vector<Eigen::MatrixXd>> JointCovariances(const std::vector<std::vector<Key>>& groups,
                                                        const NeedCross& need_cross = {});

  // Sets each loop closure's GNC weight or switch from the inlier test at
  // the graph's values (a fresh engine asked for covariances after a solve
  // by another one).
  void ClassifyLoopsAtCurrentValues();

 private:
  struct Slot;  // Per factor: residual, loss, outlier state.
  class MarginalTable;

  // Brings the problem in step with the graph: every factor's residual in
  // or out as enabled; `only_new`: only the factors added since the last
  // Sync (the others unchanged since, the caller's promise).
  void Sync(bool only_new = false);
  std::size_t IndexOf(Key id) const;
  void AddParameter(std::size_t i);
  void AddResidual(std::size_t k);
  void RemoveResidual(std::size_t k);
  std::vector<Key> UpdateGauge();
  void CopyGraphToValues();
  bool ValuesFinite() const;
  double Chi2AtValues(std::size_t k) const;
  double InlierBound(std::size_t k) const;
  std::vector<double*> Blocks(std::size_t k);
  std::size_t VariableOfBlock(const double* block) const;
  bool HeldInLocalSolve(std::size_t i) const;
  ceres::Manifold* LocalManifold(std::size_t i);

  ceres::Solver::Options SolverOptions(Optimizer::Summary* summary);
  void RunGnc(const ceres::Solver::Options& solver,
              std::chrono::steady_clock::time_point start,
              Optimizer::Summary* summary);
  void VerifyGnc(const ceres::Solver::Options& solver,
                 std::chrono::steady_clock::time_point start,
                 Optimizer::Summary* summary);
  void SetGncWeight(std::size_t k, double weight);
  void ClassifyLoops(Optimizer::Summary* summary);
  void WriteBack(Optimizer::Summary* summary);
  // JᵀJ at the current values, factorised; `select`: with its selected
  // inverse (else every entry by a solve per column).
  std::unique_ptr<MarginalTable> Marginals(bool select = true);
  Status LookUpBlocks(const std::vector<Key>& ids,
                      std::vector<double*>* blocks,
                      std::vector<int>* dims);
  Result<Eigen::MatrixXd> Assemble(const MarginalTable& table,
                                   const std::vector<Key>& ids,
                                   const std::vector<double*>& blocks,
                                   const std::vector<int>& dims,
                                   bool joint) const;
  double DeletionChi2(std::size_t k, const MarginalTable& marginals);

  Graph* graph_;
  Optimizer::Options options_;
  std::function<bool(const Optimizer::IterationReport&)> user_callback_;
  Pose2Manifold pose2_manifold_;
  Pose3Manifold pose3_manifold_;
  // Every parameter block (the variables' and the switches') in one
  // buffer, in the order they were made. Ceres orders the blocks of an
  // elimination group by address (a std::set<double*>): in one buffer that
  // is this order, the same in every process, so a solve gives the same
  // bits wherever it runs (with blocks scattered over the heap it depended
  // on the process's allocation history). When the buffer is full, a
  // bigger one is made and the problem rebuilt on it (Reserve).
  std::vector<std::array<double, 7>> blocks_;
  std::vector<std::size_t> value_block_;  // Per variable: its block.
  // Per block: its variable, or kNoVariable for a switch.
  static constexpr std::size_t kNoVariable = static_cast<std::size_t>(-1);
  std::vector<std::size_t> block_variable_;
  std::array<double, 7>& value(std::size_t i) { return blocks_[value_block_[i]]; }
  const std::array<double, 7>& value(std::size_t i) const { return blocks_[value_block_[i]]; }
  void Reserve(std::size_t blocks);
  bool fast_removal_ = false;
  std::vector<int> active_;     // Per variable: residual blocks in the problem on it.
  std::vector<char> constant_;  // Per variable: held constant.
  std::vector<Slot> slots_;     // Per factor.
  // The factor of each residual block in the problem (a switch prior's not).
  std::unordered_map<ceres::ResidualBlockId, std::size_t> residual_factor_;
  // The problem is Ceres's with every residual block's cost multiplied by
  // cost_scale_ = 1 / InformationScale (solve.h), fixed when the first
  // block is added: Ceres's gradient tolerance, LM diagonal clamps and
  // Jacobian scaling (1 / (1 + ‖column‖)) are absolute, and would otherwise
  // make the iterations depend on a common scale of the information (at
  // 1e-12 a solve stopped at the initial guess). 0: not fixed yet.
  double cost_scale_ = 0.0;
  // InlierBound per factor dimension (0: not computed yet).
  mutable std::array<double, 8> inlier_bounds_{};
  std::unique_ptr<ceres::LossFunction> unit_loss_;  // No kernel, scaled.
  std::unique_ptr<ceres::Problem> problem_;
};

// The diagonal blocks side by side (SolveEngine::Covariance, joint =
// false) as one matrix per variable.
std::vector<Eigen::MatrixXd> SplitDiagonalBlocks(const Graph& graph,
                                                 const std::vector<Key>& ids,
                                                 const Eigen::MatrixXd& side_by_side);

}  // namespace fullslam::internal

#endif  // FULLSLAM_SRC_BACKEND_PROBLEM_H_
