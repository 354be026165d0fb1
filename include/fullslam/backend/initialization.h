// fullslam/backend/initialization.h
//
// Initial guesses for a graph before it is solved.
//  - kFile: the values the file gave (fails if some variable has none).
//  - kSpanningTree: breadth-first over the between factors from each gauge
//    variable (in factor order, as g2o's -guess), composing measurements
//    (x_j = x_i ⊕ z forwards, x_i = x_j ⊕ z⁻¹ backwards); each landmark from
//    its first observation by a reached pose (inverse sensor model); a
//    variable with a prior and no estimate starts at the prior.
//  - kOdometry: the poses chained along the odometry (between factors whose
//    role is odometry), loop closures only for what odometry cannot reach.
//  - kChordal: InitializeChordal below.
//  - kAuto: the first guess that is already close — χ² no more than the
//    number of residual components, the χ² expected near the optimum — of
//    the file's values (when complete) and the spanning tree; when neither
//    is, the lowest χ² of those and chordal. A close guess converges in a
//    few Gauss–Newton steps, and chordal's rotations are not always nearer
//    in steps (parking garage: tree χ² 47.6 then 2 iterations, chordal 1.41
//    then 12); a far one (χ² in the millions on sphere2500's file) gains
//    from chordal.
// Thread-safety: stateless functions; concurrent calls on different graphs
// are safe.
#ifndef FULLSLAM_BACKEND_INITIALIZATION_H_
#define FULLSLAM_BACKEND_INITIALIZATION_H_

#include <string>
#include <vector>

#include "fullslam/backend/optimizer.h"
#include "fullslam/common/status.h"
#include "fullslam/graph/graph.h"

namespace fullslam {

enum class InitMethod { kAuto, kFile, kSpanningTree, kOdometry, kChordal };
const char* ToString(InitMethod method);
Result<InitMethod> InitMethodFromString(const std::string& name);

struct InitReport {
  InitMethod chosen = InitMethod::kFile;
  double file_chi2 = -1.0;           // −1 when the file lacked values.
  double spanning_tree_chi2 = -1.0;  // −1 when not computed.
  double chordal_chi2 = -1.0;        // −1 when not computed.
  std::size_t unreached = 0;         // Variables the tree did not reach.
  std::string BriefReport() const;
};

// Sets every variable's estimate by `method`; `gauge` roots the tree
// (ChooseGauge in optimizer.h). `robust_chordal`, `schedule`: see
// InitializeChordal.
Result<InitReport> Initialize(Graph* graph,
                              InitMethod method,
                              const std::vector<Key>& gauge,
                              bool robust_chordal = false,
                              const GncSchedule& schedule = GncSchedule());

// What `fullslam optimize` does before it solves a graph read from a file,
// for every program that solves such graphs the same way (the campaigns'
// benchmark sweeps): the gauge from options->fixed (ChooseGauge); with an
// outlier method, or `kernel_on_loops`, the chordal guess weighs the loop
// closures by GNC, and a robust chordal guess chosen is trusted by GNC
// (sets options->gnc_trust_initial_guess).
Result<InitReport> InitializeForOptimizer(Graph* graph,
                                          InitMethod method,
                                          bool kernel_on_loops,
                                          Optimizer::Options* options);
// `robust` on every loop closure, or (all_factors) on every factor.
void ApplyRobustKernel(Graph* graph, const RobustLoss& robust, bool all_factors);

// The spanning-tree guess alone, overwriting estimates of all non-root
// variables it reaches. Returns the number of variables it could not reach.
// With `odometry_first` the tree grows over odometry (between factors that
// are not loop closures) before loop closures; `all_roots` gets every pose the
// tree grew from (the given roots and those of parts they do not reach).
std::size_t InitializeSpanningTree(Graph* graph,
                                   const std::vector<Key>& roots,
                                   bool odometry_first = false,
                                   std::vector<Key>* all_roots = nullptr);

// Chordal initialisation of the poses (landmarks then from their first
// observation): the rotations first, by linear least squares — 2D: the
// headings, with each measured relative heading unwrapped against the
// odometry tree (LAGO, Carlone et al. 2014); 3D: the chordal relaxation
// R_j ≈ R_i Z_ij over the 9 entries of every rotation, each then projected
// onto SO(3) — then the translations by linear least squares given them.
// Rotations are weighted by the information's rotation block, translations
// by its translation block. `roots` are held at their values. With
// `robust`, each of the linear problems weighs the loop closures by
// graduated non-convexity with the truncated least-squares cost (bound: the
// 99% chi-square quantile) on `schedule` — the solver's schedule type, one
// GNC loop for both (outliers.h) — so false loop closures do not bend the
// guess. Loop closures are the factors whose role says so (graph.h).
Status InitializeChordal(Graph* graph,
                         const std::vector<Key>& roots,
                         bool robust = false,
                         const GncSchedule& schedule = GncSchedule());

}  // namespace fullslam

#endif  // FULLSLAM_BACKEND_INITIALIZATION_H_
