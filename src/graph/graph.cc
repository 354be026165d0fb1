#include "fullslam/graph/graph.h"

#include <cmath>
#include <cstdlib>
#include <numeric>
#include <sstream>

#include <Eigen/Cholesky>

#include "fullslam/common/check.h"
#include "fullslam/graph/custom_factor.h"

namespace fullslam {

const char* ToString(VariableType type) {
  switch (type) {
    case VariableType::kPose2:
      return "Pose2";
    case VariableType::kPose3:
      return "Pose3";
    case VariableType::kPoint2:
      return "Point2";
    case VariableType::kPoint3:
      return "Point3";
  }
  return "unknown";
}

int AmbientSize(VariableType type) {
  switch (type) {
    case VariableType::kPose2:
      return 3;
    case VariableType::kPose3:
      return 7;
    case VariableType::kPoint2:
      return 2;
    case VariableType::kPoint3:
      return 3;
  }
  return 0;
}

int TangentSize(VariableType type) { return type == VariableType::kPose3 ? 6 : AmbientSize(type); }

const char* ToString(FactorType type) {
  switch (type) {
    case FactorType::kPrior:
      return "prior";
    case FactorType::kBetweenPose2:
      return "between SE2";
    case FactorType::kBetweenPose3:
      return "between SE3";
    case FactorType::kPosePoint2:
      return "pose-point 2D";
    case FactorType::kPosePoint3:
      return "pose-point 3D";
    case FactorType::kRangeBearing2:
      return "range-bearing 2D";
    case FactorType::kBetweenPoint2:
      return "between XY";
    case FactorType::kCustom:
      return "custom";
  }
  return "unknown";
}

const char* ToString(FactorRole role) {
  switch (role) {
    case FactorRole::kOdometry:
      return "odometry";
    case FactorRole::kLoopClosure:
      return "loop_closure";
    case FactorRole::kLandmark:
      return "landmark";
    case FactorRole::kPrior:
      return "prior";
    case FactorRole::kOther:
      return "other";
  }
  return "unknown";
}

Result<FactorRole> FactorRoleFromString(const std::string& name) {
  for (FactorRole role : {FactorRole::kOdometry,
                          FactorRole::kLoopClosure,
                          FactorRole::kLandmark,
                          FactorRole::kPrior,
                          FactorRole::kOther}) {
    if (name == ToString(role)) return role;
  }
  return Status::InvalidArgument("unknown factor role '" + name +
                                 "'; expected one of odometry, loop_closure, landmark, prior, "
                                 "other");
}

const char* ToString(RobustKernel kernel) {
  switch (kernel) {
    case RobustKernel::kNone:
      return "none";
    case RobustKernel::kHuber:
      return "huber";
    case RobustKernel::kCauchy:
      return "cauchy";
    case RobustKernel::kSoftLOne:
      return "soft_l1";
    case RobustKernel::kArctan:
      return "arctan";
    case RobustKernel::kTukey:
      return "tukey";
  }
  return "unknown";
}

Result<RobustKernel> RobustKernelFromString(const std::string& name) {
  if (name == "none") return RobustKernel::kNone;
  if (name == "huber") return RobustKernel::kHuber;
  if (name == "cauchy") return RobustKernel::kCauchy;
  if (name == "soft_l1") return RobustKernel::kSoftLOne;
  if (name == "arctan") return RobustKernel::kArctan;
  if (name == "tukey") return RobustKernel::kTukey;
  return Status::InvalidArgument("unknown robust kernel '" + name +
                                 "'; expected one of none, huber, cauchy, soft_l1, arctan, tukey");
}

Result<RobustLoss> RobustLossFromString(const std::string& spec) {
  const std::size_t colon = spec.find(':');
  auto kernel = RobustKernelFromString(spec.substr(0, colon));
  if (!kernel.ok()) return kernel.status();
  RobustLoss robust;
  robust.kernel = *kernel;
  if (colon != std::string::npos) {
    const std::string text = spec.substr(colon + 1);
    char* end = nullptr;
    robust.scale = std::strtod(text.c_str(), &end);
    if (text.empty() || *end != '\0' || !(robust.scale > 0.0) || !std::isfinite(robust.scale)) {
      return Status::InvalidArgument("scale '" + text + "' is not a positive number");
    }
  }
  return robust;
}

// ---------------------------------------------------------------- Variable

Variable Variable::FromPose2(Key id, const Pose2& pose) {
  Variable v;
  v.id = id;
  v.type = VariableType::kPose2;
  v.SetPose2(pose);
  return v;
}

Variable Variable::FromPose3(Key id, const Pose3& pose) {
  Variable v;
  v.id = id;
  v.type = VariableType::kPose3;
  v.SetPose3(pose);
  return v;
}

Variable Variable::FromPoint2(Key id, const Eigen::Vector2d& point) {
  Variable v;
  v.id = id;
  v.type = VariableType::kPoint2;
  v.SetPoint2(point);
  return v;
}

Variable Variable::FromPoint3(Key id, const Eigen::Vector3d& point) {
  Variable v;
  v.id = id;
  v.type = VariableType::kPoint3;
  v.SetPoint3(point);
  return v;
}

Variable Variable::Uninitialized(Key id, VariableType type) {
  Variable v;
  v.id = id;
  v.type = type;
  if (type == VariableType::kPose3) v.value[6] = 1.0;  // Identity rotation.
  v.has_estimate = false;
  return v;
}

Pose3 Variable::AsPose3() const {
  return Pose3(Eigen::Quaterniond(value[6], value[3], value[4], value[5]),
               Eigen::Vector3d(value[0], value[1], value[2]));
}

void Variable::SetPose2(const Pose2& pose) {
  value[0] = pose.x();
  value[1] = pose.y();
  value[2] = pose.theta();
  has_estimate = true;
}

void Variable::SetPose3(const Pose3& pose) {
  const auto& t = pose.translation();
  const auto& q = pose.rotation();
  value = {t.x(), t.y(), t.z(), q.x(), q.y(), q.z(), q.w()};
  has_estimate = true;
}

void Variable::SetPoint2(const Eigen::Vector2d& point) {
  value[0] = point.x();
  value[1] = point.y();
  has_estimate = true;
}

void Variable::SetPoint3(const Eigen::Vector3d& point) {
  value[0] = point.x();
  value[1] = point.y();
  value[2] = point.z();
  has_estimate = true;
}

// ------------------------------------------------------------------ Factor

int Factor::num_keys() const {
  // A custom factor without its CustomFactor (a caller bug Validate names) has none.
  if (type == FactorType::kCustom) return custom ? static_cast<int>(custom->keys().size()) : 0;
  return type == FactorType::kPrior ? 1 : 2;
}

Key Factor::key(int slot) const {
  FULLSLAM_CHECK(slot >= 0 && slot < num_keys()) << "slot " << slot << " of " << num_keys();
  if (type == FactorType::kCustom) return custom->keys()[static_cast<std::size_t>(slot)];
  return keys[static_cast<std::size_t>(slot)];
}

Eigen::MatrixXd Factor::Information() const {
  if (type == FactorType::kCustom) return Eigen::MatrixXd::Identity(dim, dim);
  return information.topLeftCorner(dim, dim);
}

namespace {
// The role a factory gives each type; between factors take theirs as an argument.
FactorRole DefaultRole(FactorType type) {
  switch (type) {
    case FactorType::kPrior:
      return FactorRole::kPrior;
    case FactorType::kPosePoint2:
    case FactorType::kPosePoint3:
    case FactorType::kRangeBearing2:
      return FactorRole::kLandmark;
    case FactorType::kBetweenPose2:
    case FactorType::kBetweenPose3:
      return FactorRole::kOdometry;
    case FactorType::kBetweenPoint2:
    case FactorType::kCustom:
      return FactorRole::kOther;
  }
  return FactorRole::kOther;
}

template <int N>
Factor MakeFactor(FactorType type, Key a, Key b, const Eigen::Matrix<double, N, N>& information) {
  Factor f;
  f.type = type;
  f.role = DefaultRole(type);
  f.keys = {a, b};
  f.dim = N;
  f.information.topLeftCorner<N, N>() = information;
  return f;
}

void StorePose3(const Pose3& z, std::array<double, 7>* out) {
  const auto& t = z.translation();
  const auto& q = z.rotation();
  *out = {t.x(), t.y(), t.z(), q.x(), q.y(), q.z(), q.w()};
}
}  // namespace

Factor Factor::BetweenPose2(
    Key from, Key to, const Pose2& z, const Eigen::Matrix3d& information, FactorRole role) {
  Factor f = MakeFactor<3>(FactorType::kBetweenPose2, from, to, information);
  f.role = role;
  f.measurement[0] = z.x();
  f.measurement[1] = z.y();
  f.measurement[2] = z.theta();
  return f;
}

Factor Factor::BetweenPose3(
    Key from, Key to, const Pose3& z, const Matrix6d& information, FactorRole role) {
  Factor f = MakeFactor<6>(FactorType::kBetweenPose3, from, to, information);
  f.role = role;
  StorePose3(z, &f.measurement);
  return f;
}

Factor Factor::Custom(std::shared_ptr<const CustomFactor> custom, FactorRole role) {
  FULLSLAM_CHECK(custom != nullptr) << "Factor::Custom needs a factor";
  Factor f;
  f.type = FactorType::kCustom;
  f.role = role;
  f.dim = custom->residual_dim();
  const auto& keys = custom->keys();
  f.keys = {keys[0], keys.size() > 1 ? keys[1] : keys[0]};
  f.custom = std::move(custom);
  return f;
}

Factor Factor::PosePoint2(Key pose,
                          Key point,
                          const Eigen::Vector2d& z,
                          const Eigen::Matrix2d& information) {
  Factor f = MakeFactor<2>(FactorType::kPosePoint2, pose, point, information);
  f.measurement[0] = z.x();
  f.measurement[1] = z.y();
  return f;
}

Factor Factor::BetweenPoint2(Key from,
                             Key to,
                             const Eigen::Vector2d& z,
                             const Eigen::Matrix2d& information) {
  Factor f = MakeFactor<2>(FactorType::kBetweenPoint2, from, to, information);
  f.measurement[0] = z.x();
  f.measurement[1] = z.y();
  return f;
}

Factor Factor::PosePoint3(Key pose,
                          Key point,
                          const Eigen::Vector3d& z,
                          const Eigen::Matrix3d& information,
                          int offset_id) {
  Factor f = MakeFactor<3>(FactorType::kPosePoint3, pose, point, information);
  f.measurement[0] = z.x();
  f.measurement[1] = z.y();
  f.measurement[2] = z.z();
  f.offset_id = offset_id;
  return f;
}

Factor Factor::RangeBearing2(
    Key pose, Key point, double range, double bearing_rad, const Eigen::Matrix2d& information) {
  Factor f = MakeFactor<2>(FactorType::kRangeBearing2, pose, point, information);
  f.measurement[0] = range;
  f.measurement[1] = bearing_rad;
  return f;
}

Factor Factor::PriorPose2(Key key, const Pose2& z, const Eigen::Matrix3d& information) {
  Factor f = MakeFactor<3>(FactorType::kPrior, key, key, information);
  f.prior_type = VariableType::kPose2;
  f.measurement[0] = z.x();
  f.measurement[1] = z.y();
  f.measurement[2] = z.theta();
  return f;
}

Factor Factor::PriorPose3(Key key, const Pose3& z, const Matrix6d& information) {
  Factor f = MakeFactor<6>(FactorType::kPrior, key, key, information);
  f.prior_type = VariableType::kPose3;
  StorePose3(z, &f.measurement);
  return f;
}

Factor Factor::PriorPoint2(Key key, const Eigen::Vector2d& z, const Eigen::Matrix2d& information) {
  Factor f = MakeFactor<2>(FactorType::kPrior, key, key, information);
  f.prior_type = VariableType::kPoint2;
  f.measurement[0] = z.x();
  f.measurement[1] = z.y();
  return f;
}

Factor Factor::PriorPoint3(Key key, const Eigen::Vector3d& z, const Eigen::Matrix3d& information) {
  Factor f = MakeFactor<3>(FactorType::kPrior, key, key, information);
  f.prior_type = VariableType::kPoint3;
  f.measurement[0] = z.x();
  f.measurement[1] = z.y();
  f.measurement[2] = z.z();
  return f;
}

// ------------------------------------------------------------------- Graph

std::string ValidationReport::ToString(std::size_t max_lines) const {
  std::ostringstream out;
  std::size_t shown = 0;
  auto emit = [&](const std::vector<std::string>& list, const char* prefix) {
    for (const auto& line : list) {
      if (shown == max_lines) break;
      out << prefix << line << "\n";
      ++shown;
    }
  };
  emit(errors, "error: ");
  emit(warnings, "warning: ");
  const std::size_t total = errors.size() + warnings.size();
  if (total > shown) out << "... and " << (total - shown) << " more\n";
  return out.str();
}

Status Graph::AddVariable(const Variable& variable) {
  if (index_.count(variable.id) != 0) {
    return Status::InvalidGraph("duplicate variable id " + std::to_string(variable.id));
  }
  index_.emplace(variable.id, variables_.size());
  variables_.push_back(variable);
  return Status::Ok();
}

std::size_t Graph::AddFactor(const Factor& factor) {
  factors_.push_back(factor);
  return factors_.size() - 1;
}

const Variable* Graph::FindVariable(Key id) const {
  auto it = index_.find(id);
  return it == index_.end() ? nullptr : &variables_[it->second];
}

Variable* Graph::FindMutableVariable(Key id) {
  auto it = index_.find(id);
  return it == index_.end() ? nullptr : &variables_[it->second];
}

const Variable& Graph::variable(Key id) const {
  const Variable* v = FindVariable(id);
  FULLSLAM_CHECK(v != nullptr) << "no variable with id " << id;
  return *v;
}

std::size_t Graph::NumPoses() const {
  std::size_t n = 0;
  for (const auto& v : variables_) n += IsPose(v.type) ? 1 : 0;
  return n;
}

std::size_t Graph::NumLandmarks() const { return variables_.size() - NumPoses(); }

std::vector<int> Graph::ConnectedComponents(int* num_components) const {
  const std::size_t n = variables_.size();
  std::vector<std::size_t> parent(n);
  std::iota(parent.begin(), parent.end(), 0);
  auto find = [&](std::size_t a) {
    while (parent[a] != a) {
      parent[a] = parent[parent[a]];
      a = parent[a];
    }
    return a;
  };
  for (const auto& f : factors_) {
    if (!f.enabled) continue;
    if (f.num_keys() == 0) continue;
    auto a = index_.find(f.key(0));
    if (a == index_.end()) continue;
    for (int slot = 1; slot < f.num_keys(); ++slot) {
      auto b = index_.find(f.key(slot));
      if (b == index_.end()) continue;
      const std::size_t ra = find(a->second), rb = find(b->second);
      if (ra != rb) parent[std::max(ra, rb)] = std::min(ra, rb);
    }
  }
  std::vector<int> component(n, -1);
  std::vector<int> root_label(n, -1);
  int count = 0;
  for (std::size_t i = 0; i < n; ++i) {
    const std::size_t r = find(i);
    if (root_label[r] < 0) root_label[r] = count++;
    component[i] = root_label[r];
  }
  if (num_components != nullptr) *num_components = count;
  return component;
}

namespace {

bool AllFinite(const double* values, int n) {
  for (int i = 0; i < n; ++i) {
    if (!std::isfinite(values[i])) return false;
  }
  return true;
}

// Empty when Ω is symmetric positive definite, else what is wrong.
std::string CheckInformation(const Eigen::MatrixXd& information) {
  if (!information.allFinite()) return "information matrix has a non-finite entry";
  const double scale = information.cwiseAbs().maxCoeff();
  if ((information - information.transpose()).cwiseAbs().maxCoeff() > 1e-9 * scale) {
    return "information matrix is not symmetric";
  }
  Eigen::LLT<Eigen::MatrixXd> llt(information);
  if (scale <= 0.0 || llt.info() != Eigen::Success) {
    return "information matrix is not positive definite";
  }
  return "";
}

bool TypeMatches(const Factor& f, int slot, VariableType type) {
  switch (f.type) {
    case FactorType::kPrior:
      return type == f.prior_type;
    case FactorType::kBetweenPose2:
      return type == VariableType::kPose2;
    case FactorType::kBetweenPose3:
      return type == VariableType::kPose3;
    case FactorType::kPosePoint2:
    case FactorType::kRangeBearing2:
      return type == (slot == 0 ? VariableType::kPose2 : VariableType::kPoint2);
    case FactorType::kPosePoint3:
      return type == (slot == 0 ? VariableType::kPose3 : VariableType::kPoint3);
    case FactorType::kBetweenPoint2:
      return type == VariableType::kPoint2;
    case FactorType::kCustom:
      return type == f.custom->types()[static_cast<std::size_t>(slot)];
  }
  return false;
}

}  // namespace

void Graph::CheckFactor(const Factor& f,
                        const std::string& label,
                        std::vector<std::string>* errors) const {
  if (f.type == FactorType::kCustom && f.custom == nullptr) {
    errors->push_back(label + " (custom) has no CustomFactor");
    return;
  }
  std::string name = label + " (" + ToString(f.type);
  for (int slot = 0; slot < f.num_keys(); ++slot) name += " " + std::to_string(f.key(slot));
  name += ")";
  for (int slot = 0; slot < f.num_keys(); ++slot) {
    auto it = index_.find(f.key(slot));
    if (it == index_.end()) {
      errors->push_back(name + " refers to missing variable " + std::to_string(f.key(slot)));
      continue;
    }
    if (!TypeMatches(f, slot, variables_[it->second].type)) {
      errors->push_back(name + " expects another type than variable " +
                        std::to_string(variables_[it->second].id) + " (" +
                        ToString(variables_[it->second].type) + ")");
    }
  }
  for (int a = 0; a < f.num_keys(); ++a) {
    for (int b = a + 1; b < f.num_keys(); ++b) {
      if (f.key(a) == f.key(b)) errors->push_back(name + " connects a variable to itself");
    }
  }
  if (f.type != FactorType::kCustom) {
    if (!AllFinite(f.measurement.data(), 7))
      errors->push_back(name + " has a non-finite measurement");
    const std::string info_problem = CheckInformation(f.Information());
    if (!info_problem.empty()) errors->push_back(name + ": " + info_problem);
  }
  if (f.type == FactorType::kPosePoint3 && se3_offsets_.count(f.offset_id) == 0) {
    errors->push_back(name + " uses undefined PARAMS_SE3OFFSET " + std::to_string(f.offset_id));
  }
  if (f.robust.kernel != RobustKernel::kNone && !(f.robust.scale > 0.0)) {
    errors->push_back(name + " has a robust kernel scale that is not positive");
  }
}

ValidationReport Graph::Validate() const {
  ValidationReport report;
  std::vector<char> touched(variables_.size(), 0);
  for (const auto& v : variables_) {
    if (v.has_estimate && !AllFinite(v.value.data(), AmbientSize(v.type))) {
      report.errors.push_back("variable " + std::to_string(v.id) + " has a non-finite value");
    } else if (v.has_estimate && v.type == VariableType::kPose3) {
      const double norm = Eigen::Vector4d(v.value[3], v.value[4], v.value[5], v.value[6]).norm();
      if (std::abs(norm - 1.0) > 1e-6) {
        report.errors.push_back("variable " + std::to_string(v.id) + " has a quaternion of norm " +
                                std::to_string(norm));
      }
    }
  }
  for (std::size_t i = 0; i < factors_.size(); ++i) {
    const Factor& f = factors_[i];
    for (int slot = 0; slot < f.num_keys(); ++slot) {
      auto it = index_.find(f.key(slot));
      if (it != index_.end()) touched[it->second] = 1;
    }
    CheckFactor(f, "factor " + std::to_string(i), &report.errors);
  }
  for (std::size_t i = 0; i < variables_.size(); ++i) {
    if (!touched[i]) {
      report.warnings.push_back("variable " + std::to_string(variables_[i].id) +
                                " is not touched by any factor");
    }
  }
  return report;
}

}  // namespace fullslam
