// What Optimizer and Mapper share about running Ceres: the loss for a
// factor's robust kernel, the solver options from Optimizer::Options, the
// linear-solver choice and one call of ceres::Solve with its outcome written
// into an Optimizer::Summary.
#ifndef FULLSLAM_SRC_BACKEND_SOLVE_H_
#define FULLSLAM_SRC_BACKEND_SOLVE_H_

#include <chrono>
#include <cstddef>
#include <vector>

#include <ceres/ceres.h>

#include "fullslam/backend/optimizer.h"

namespace fullslam::internal {

// The Ceres loss of `robust`, or nullptr for none (the caller's problem
// takes ownership).
ceres::LossFunction* MakeLoss(const RobustLoss& robust);

// Whether to use sparse Schur (landmarks eliminated first) for `choice`.
// kAuto: only when landmarks outnumber poses — measured on Victoria Park
// (151 landmarks, 6969 poses): Schur 12.9 s, plain CHOLMOD 0.67 s.
bool UseSchur(LinearSolverChoice choice, std::size_t num_poses, std::size_t num_landmarks);

// Solver options from `options`, with the linear solver given by `schur`:
// SPARSE_SCHUR with `landmarks` in the first elimination group and `poses`
// in the second, else SPARSE_NORMAL_CHOLESKY; both with SuiteSparse.
// Writes the linear solver's name into `summary`.
ceres::Solver::Options MakeSolverOptions(const Optimizer::Options& options,
                                         bool schur,
                                         const std::vector<double*>& landmarks,
                                         const std::vector<double*>& poses,
                                         Optimizer::Summary* summary);

// The common scale of the graph's information: the geometric mean over the
// enabled factors of trace(Ω)/dim (custom factors, which whiten their own
// residuals, left out); 1 when no factor has one. Homogeneous: multiplying
// every Ω by s multiplies it by s.
double InformationScale(const Graph& graph);

// Runs ceres::Solve with `solver` (plus a callback that forwards to
// options.callback and aborts on a non-finite cost) and fills termination,
// message, iterations, solve_time_s and solver_report. `cost_scale`: the
// factor by which `problem`'s cost is the user's χ²/2 (SolveEngine divides
// by InformationScale); the callback's χ² is reported in the user's units.
// `full_report`: fill solver_report with Ceres's FullReport() (a window
// solve after every pose skips it: formatting it cost more than the solve).
void RunCeres(const Optimizer::Options& options,
              ceres::Solver::Options solver,
              ceres::Problem* problem,
              double cost_scale,
              std::chrono::steady_clock::time_point start,
              Optimizer::Summary* summary,
              bool full_report = true);

}  // namespace fullslam::internal

#endif  // FULLSLAM_SRC_BACKEND_SOLVE_H_
