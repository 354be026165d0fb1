// fullslam/graph/graph.h
//
// The factor graph: plain data. Variables (Pose2, Pose3, Point2, Point3)
// keyed by integer id, each with a value, a fixed flag and whether it has an
// estimate yet; factors (prior, between SE2/SE3, pose–point 2D/3D,
// range–bearing 2D, and user-defined ones: custom_factor.h), each with its
// measurement, information matrix and role (what it is: odometry, loop
// closure, landmark sighting, prior — outlier methods act on loop closures
// only, by role, never by id arithmetic).
// Solvers read a Graph and write estimates back; nothing here knows about
// Ceres. Validate() names everything wrong with a graph before a solver sees it.
// Thread-safety: plain data; concurrent const access is safe, any mutation
// needs exclusive access.
#ifndef FULLSLAM_GRAPH_GRAPH_H_
#define FULLSLAM_GRAPH_GRAPH_H_

#include <array>
#include <cstdint>
#include <map>
#include <memory>
#include <string>
#include <unordered_map>
#include <vector>

#include <Eigen/Core>

#include "fullslam/common/status.h"
#include "fullslam/geometry/pose2.h"
#include "fullslam/geometry/pose3.h"

namespace fullslam {

using Key = std::int64_t;

enum class VariableType { kPose2, kPose3, kPoint2, kPoint3 };
const char* ToString(VariableType type);
// Number of doubles stored (Pose3: tx ty tz qx qy qz qw) and tangent size.
int AmbientSize(VariableType type);
int TangentSize(VariableType type);
inline bool IsPose(VariableType type) {
  return type == VariableType::kPose2 || type == VariableType::kPose3;
}

struct Variable {
  Key id = 0;
  VariableType type = VariableType::kPose2;
  // Pose2: x y θ; Pose3: tx ty tz qx qy qz qw; Point2: x y; Point3: x y z.
  std::array<double, 7> value{};
  bool fixed = false;         // Held constant by the solver.
  bool has_estimate = false;  // False until a file or an initialiser gives one.

  static Variable FromPose2(Key id, const Pose2& pose);
  static Variable FromPose3(Key id, const Pose3& pose);
  static Variable FromPoint2(Key id, const Eigen::Vector2d& point);
  static Variable FromPoint3(Key id, const Eigen::Vector3d& point);
  // Placeholder of the given type with no estimate yet (edges-only files).
  static Variable Uninitialized(Key id, VariableType type);

  Pose2 AsPose2() const { return Pose2(value[0], value[1], value[2]); }
  Pose3 AsPose3() const;
  Eigen::Vector2d AsPoint2() const { return {value[0], value[1]}; }
  Eigen::Vector3d AsPoint3() const { return {value[0], value[1], value[2]}; }
  void SetPose2(const Pose2& pose);
  void SetPose3(const Pose3& pose);
  void SetPoint2(const Eigen::Vector2d& point);
  void SetPoint3(const Eigen::Vector3d& point);
};

enum class FactorType {
  kPrior,          // On one variable of any type: e = z⁻¹ ⊕ x (poses), x − z (points).
  kBetweenPose2,   // EDGE_SE2: e = toVector(z⁻¹ (xᵢ⁻¹ xⱼ)).
  kBetweenPose3,   // EDGE_SE3:QUAT: e = (t, q.vec) of z⁻¹ (xᵢ⁻¹ xⱼ), w ≥ 0.
  kPosePoint2,     // EDGE_SE2_XY: e = xᵢ⁻¹ ⊕ l − z.
  kPosePoint3,     // EDGE_SE3_TRACKXYZ: e = (xᵢ ⊕ offset)⁻¹ ⊕ l − z.
  kRangeBearing2,  // z = (r, φ): e = (‖l − t‖ − r, wrap(atan2(l − t) − θ − φ)).
  kBetweenPoint2,  // EDGE_XY_XY: e = (pⱼ − pᵢ) − z; linear (GTSAM's BetweenFactor<Point2>).
  kCustom,         // User-defined (custom_factor.h): its own whitened residual.
};
const char* ToString(FactorType type);

// What a factor is, as the code that made it knows: the readers (graph_io.h
// states the rule for files that do not say), Mapper's AddOdometry /
// AddLoopClosure / AddRangeBearing, the factory functions below. Outlier
// methods (optimizer.h) act on kLoopClosure factors only.
enum class FactorRole {
  kOdometry,     // "odometry": the chain of motion between successive poses.
  kLoopClosure,  // "loop_closure": a pose–pose constraint that may be false.
  kLandmark,     // "landmark": a pose–landmark sighting.
  kPrior,        // "prior": an absolute constraint on one variable.
  kOther,        // "other": anything else (point–point, custom factors).
};
const char* ToString(FactorRole role);
Result<FactorRole> FactorRoleFromString(const std::string& name);

class CustomFactor;

// The robust kernels Ceres provides (loss_function.h), by their Ceres names:
// huber, cauchy, soft_l1, arctan, tukey.
enum class RobustKernel { kNone, kHuber, kCauchy, kSoftLOne, kArctan, kTukey };
const char* ToString(RobustKernel kernel);
Result<RobustKernel> RobustKernelFromString(const std::string& name);

struct RobustLoss {
  RobustKernel kernel = RobustKernel::kNone;
  double scale = 1.0;  // In whitened units (√χ²).
};
// "KERNEL" or "KERNEL:SCALE" (e.g. "cauchy:1"); the scale must be a positive
// finite number.
Result<RobustLoss> RobustLossFromString(const std::string& spec);

struct Factor {
  FactorType type = FactorType::kBetweenPose2;
  std::array<Key, 2> keys{};  // keys[1] unused by a prior.
  // Layout as Variable::value for the measured type; range–bearing: r, φ.
  std::array<double, 7> measurement{};
  // Information Ω (dim × dim, top-left block); residual = U e with UᵀU = Ω.
  Eigen::Matrix<double, 6, 6> information = Eigen::Matrix<double, 6, 6>::Zero();
  int offset_id = -1;  // kPosePoint3: the PARAMS_SE3OFFSET id.
  RobustLoss robust;
  bool enabled = true;  // Disabled factors stay in the graph, unused.
  FactorRole role = FactorRole::kOdometry;
  // kCustom: the user's residual; its keys() are the factor's (keys above
  // then hold the first two of them, for code that only reads those).
  std::shared_ptr<const CustomFactor> custom;

  // For a prior: the type of the variable it constrains.
  VariableType prior_type = VariableType::kPose2;
  // Residual dimension (3 SE2, 6 SE3, 2 or 3 points, 2 range–bearing).
  int dim = 3;

  int num_keys() const;
  // The variable in `slot` (0 ≤ slot < num_keys()).
  Key key(int slot) const;
  // What outlier methods may reject: role == kLoopClosure.
  bool IsLoopClosure() const { return role == FactorRole::kLoopClosure; }
  // Ω (dim × dim); the identity for a custom factor (its residual is whitened).
  Eigen::MatrixXd Information() const;

  // Between factors; `role` says whether it is odometry or a loop closure.
  static Factor BetweenPose2(Key from,
                             Key to,
                             const Pose2& z,
                             const Eigen::Matrix3d& information,
                             FactorRole role = FactorRole::kOdometry);
  static Factor BetweenPose3(Key from,
                             Key to,
                             const Pose3& z,
                             const Matrix6d& information,
                             FactorRole role = FactorRole::kOdometry);
  // A user-defined residual (custom_factor.h), role kOther unless set.
  static Factor Custom(std::shared_ptr<const CustomFactor> custom,
                       FactorRole role = FactorRole::kOther);
  static Factor PosePoint2(Key pose,
                           Key point,
                           const Eigen::Vector2d& z,
                           const Eigen::Matrix2d& information);
  static Factor PosePoint3(Key pose,
                           Key point,
                           const Eigen::Vector3d& z,
                           const Eigen::Matrix3d& information,
                           int offset_id);
  static Factor BetweenPoint2(Key from,
                              Key to,
                              const Eigen::Vector2d& z,
                              const Eigen::Matrix2d& information);
  static Factor RangeBearing2(
      Key pose, Key point, double range, double bearing_rad, const Eigen::Matrix2d& information);
  static Factor PriorPose2(Key key, const Pose2& z, const Eigen::Matrix3d& information);
  static Factor PriorPose3(Key key, const Pose3& z, const Matrix6d& information);
  static Factor PriorPoint2(Key key, const Eigen::Vector2d& z, const Eigen::Matrix2d& information);
  static Factor PriorPoint3(Key key, const Eigen::Vector3d& z, const Eigen::Matrix3d& information);
};

struct ValidationReport {
  std::vector<std::string> errors;    // The graph must not be solved.
  std::vector<std::string> warnings;  // Solvable; worth telling the user.
  bool ok() const { return errors.empty(); }
  // The first `max_lines` errors then warnings, one per line.
  std::string ToString(std::size_t max_lines = 10) const;
};

class Graph {
 public:
  // Fails on a duplicate id; the graph is unchanged then.
  Status AddVariable(const Variable& variable);
  // Returns the factor's index. Keys are checked by Validate(), not here, so
  // a reader can add factors before the variables they touch.
  std::size_t AddFactor(const Factor& factor);

  bool HasVariable(Key id) const { return index_.count(id) != 0; }
  const Variable* FindVariable(Key id) const;
  Variable* FindMutableVariable(Key id);
  // The variable with this id; a missing id is a caller bug.
  const Variable& variable(Key id) const;

  const std::vector<Variable>& variables() const { return variables_; }
  std::vector<Variable>& mutable_variables() { return variables_; }
  const std::vector<Factor>& factors() const { return factors_; }
  std::vector<Factor>& mutable_factors() { return factors_; }

  void SetSe3Offset(int id, const Pose3& offset) { se3_offsets_[id] = offset; }
  const std::map<int, Pose3>& se3_offsets() const { return se3_offsets_; }

  std::size_t NumPoses() const;
  std::size_t NumLandmarks() const;

  // Connected components over enabled factors: component index per variable
  // (same order as variables()), and the number of components.
  std::vector<int> ConnectedComponents(int* num_components) const;

  // Names every problem: a factor on a missing variable or of the wrong
  // type, a non-finite value or measurement, an information matrix that is
  // not symmetric positive definite, a quaternion that is not unit, a missing
  // SE3 offset; warns of a variable no factor touches and of components
  // without a fixed variable.
  ValidationReport Validate() const;
  // The factor checks of Validate() for one factor (against the variables
  // now in the graph), each error prefixed with `label` and appended.
  void CheckFactor(const Factor& factor,
                   const std::string& label,
                   std::vector<std::string>* errors) const;

 private:
  std::vector<Variable> variables_;
  std::unordered_map<Key, std::size_t> index_;
  std::vector<Factor> factors_;
  std::map<int, Pose3> se3_offsets_;
};

}  // namespace fullslam

#endif  // FULLSLAM_GRAPH_GRAPH_H_
