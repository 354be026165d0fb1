// Ceres cost functions for every factor type: r = U e with UᵀU = Ω, e and
// its Jacobians from fullslam/graph/factor_errors.h. Pose3 Jacobians are
// lifted from the tangent to the 7 ambient parameters (manifolds.h).
#ifndef FULLSLAM_SRC_BACKEND_COST_FUNCTIONS_H_
#define FULLSLAM_SRC_BACKEND_COST_FUNCTIONS_H_

#include <memory>

#include <ceres/cost_function.h>

#include "fullslam/graph/graph.h"

namespace fullslam::internal {

// The square-root information U (upper triangular, UᵀU = Ω) of `factor`.
Eigen::MatrixXd SqrtInformation(const Factor& factor);

// A cost function for `factor`; `graph` supplies the SE3 offset of
// pose–point 3D factors.
std::unique_ptr<ceres::CostFunction> MakeCostFunction(const Factor& factor, const Graph& graph);

}  // namespace fullslam::internal

#endif  // FULLSLAM_SRC_BACKEND_COST_FUNCTIONS_H_
