// Reader for g2o files and the dialects listed in graph_io.h.
#include <algorithm>
#include <charconv>
#include <cmath>
#include <fstream>
#include <istream>
#include <limits>
#include <set>
#include <string_view>
#include <tuple>
#include <unordered_map>
#include <unordered_set>

#include <Eigen/Cholesky>
#include <Eigen/LU>

#include "fullslam/io/graph_io.h"

#include "fullslam/graph/custom_factor.h"
#include "io/graph_rules.h"
#include "io/input_file.h"
#include "io/text_parsing.h"

namespace fullslam {
namespace {

constexpr const char* kKnownTags =
    "VERTEX_SE2, VERTEX_XY, VERTEX_SE3:QUAT, VERTEX_TRACKXYZ, EDGE_SE2, EDGE_SE2_XY, "
    "EDGE_SE3:QUAT, EDGE_SE3_TRACKXYZ, PARAMS_SE3OFFSET, FIX, VERTEX2, EDGE2, EQUIV, VERTEX3, "
    "EDGE3, ODOMETRY, LANDMARK, LANDMARK2, BR, EDGE_RANGE_BEARING_SE2_XY, EDGE_PRIOR_SE2, "
    "EDGE_PRIOR_XY, EDGE_PRIOR_SE3:QUAT, EDGE_PRIOR_XYZ, EDGE_XY_XY";

// Information of EQUIV's zero-motion constraint (graph_io.h).
constexpr double kEquivInformation = 1e6;

VariableType ExpectedType(const Factor& f, int slot) {
  switch (f.type) {
    case FactorType::kPrior:
      return f.prior_type;
    case FactorType::kBetweenPose2:
      return VariableType::kPose2;
    case FactorType::kBetweenPose3:
      return VariableType::kPose3;
    case FactorType::kPosePoint2:
    case FactorType::kRangeBearing2:
      return slot == 0 ? VariableType::kPose2 : VariableType::kPoint2;
    case FactorType::kPosePoint3:
      return slot == 0 ? VariableType::kPose3 : VariableType::kPoint3;
    case FactorType::kBetweenPoint2:
      return VariableType::kPoint2;
    case FactorType::kCustom:  // The readers make none.
      return f.custom->types()[static_cast<std::size_t>(slot)];
  }
  return VariableType::kPose2;
}

// Where a variable id was first mentioned and as what, for implicit variables.
struct Mention {
  VariableType type;
  std::size_t line;
};

class Parser {
 public:
  Parser(std::string name, const GraphReadOptions& options)
      : name_(std::move(name)), options_(options) {}

  Status ParseLine(std::string_view raw, std::size_t line_number);
  void Reserve(std::size_t lines) {
    doc_.lines.reserve(lines);
    factor_lines_.reserve(lines);
    doc_.graph.mutable_factors().reserve(lines);
  }
  Result<GraphDocument> Finish();

 private:
  Status Error(const std::string& what) const {
    return Status::ParseError(name_ + ":" + std::to_string(line_) + ": " + what);
  }
  Status TokenError(std::size_t index, const std::string& expected) const {
    return Error("token " + std::to_string(index + 1) + " " + internal::Quote(tokens_[index]) +
                 ": expected " + expected + " (" + std::string(tokens_[0]) + ")");
  }
  Status ExpectCount(std::size_t count, const char* layout) const {
    if (tokens_.size() == count) return Status::Ok();
    if (tokens_.size() < count) {
      return Error(std::string(tokens_[0]) + " needs " + std::to_string(count - 1) +
                   " values, found " + std::to_string(tokens_.size() - 1) + "; expected '" +
                   layout + "'");
    }
    return Error("unexpected extra token " + std::to_string(count + 1) + " " +
                 internal::Quote(tokens_[count]) + " after " + layout);
  }
  // Ids are read into Key itself: an id Key cannot hold is an error, never
  // wrapped (from_chars range-checks).
  Status ParseId(std::size_t index, Key* out) const {
    switch (internal::ParseIntegerToken(tokens_[index], out)) {
      case internal::NumberError::kNone:
        return Status::Ok();
      case internal::NumberError::kOutOfRange:
        return TokenError(index, "an integer id in the 64-bit signed range");
      default:
        return TokenError(index, "an integer id");
    }
  }
  // PARAMS_SE3OFFSET ids, defined and referred to: Factor::offset_id and
  // Graph's offsets are int, so the range is checked before any narrowing
  // (EDGE_SE3_TRACKXYZ's offset 4294967296 once became 0).
  Status ParseOffsetId(std::size_t index, int* out) const {
    Key id = 0;
    if (Status s = ParseId(index, &id); !s.ok()) return s;
    if (!internal::IsValidSe3OffsetId(id)) {
      return TokenError(index,
                        "a parameter id in [0, " + std::to_string(internal::kMaxSe3OffsetId) + "]");
    }
    *out = static_cast<int>(id);
    return Status::Ok();
  }
  Status ParseNumber(std::size_t index, double* out) const {
    const internal::NumberError error = internal::ParseDouble(tokens_[index], out);
    if (error != internal::NumberError::kNone) return TokenError(index, internal::Describe(error));
    return Status::Ok();
  }
  // Parses tokens [first, first + n) as numbers.
  Status ParseNumbers(std::size_t first, int n, double* out) const {
    for (int k = 0; k < n; ++k) {
      Status s = ParseNumber(first + static_cast<std::size_t>(k), out + k);
      if (!s.ok()) return s;
    }
    return Status::Ok();
  }
  // Reads an n×n symmetric matrix given as its upper triangle, row by row.
  template <int N>
  Status ParseUpperTriangle(std::size_t first, Eigen::Matrix<double, N, N>* m) const {
    std::size_t index = first;
    for (int r = 0; r < N; ++r) {
      for (int c = r; c < N; ++c) {
        double v = 0;
        Status s = ParseNumber(index++, &v);
        if (!s.ok()) return s;
        (*m)(r, c) = v;
        (*m)(c, r) = v;
      }
    }
    return Status::Ok();
  }
  template <int N>
  Status CheckPositiveDefinite(const Eigen::Matrix<double, N, N>& m, const char* what) const {
    if (!internal::IsPositiveDefinite(m))
      return Error(std::string(what) + " is not positive definite");
    return Status::Ok();
  }
  template <int N>
  Status CovarianceToInformation(const Eigen::Matrix<double, N, N>& covariance,
                                 Eigen::Matrix<double, N, N>* information) const {
    Status s = CheckPositiveDefinite<N>(covariance, "covariance");
    if (!s.ok()) return s;
    *information = covariance.inverse();
    *information = 0.5 * (*information + information->transpose()).eval();
    return Status::Ok();
  }
  Status ParseQuaternion(std::size_t first, Eigen::Quaterniond* q) const {
    double c[4];
    Status s = ParseNumbers(first, 4, c);
    if (!s.ok()) return s;
    const double norm = std::sqrt(c[0] * c[0] + c[1] * c[1] + c[2] * c[2] + c[3] * c[3]);
    if (!internal::IsUsableQuaternionNorm(norm)) {
      return TokenError(first, "a quaternion qx qy qz qw of non-zero norm");
    }
    // Normalise, but leave a quaternion that is unit to rounding as it is,
    // so that read → write → read keeps every double.
    const double scale =
        std::abs(norm - 1.0) <= 8 * std::numeric_limits<double>::epsilon() ? 1.0 : norm;
    *q = Eigen::Quaterniond(c[3] / scale, c[0] / scale, c[1] / scale, c[2] / scale);
    return Status::Ok();
  }

  // Poses and points keep separate duplicate checks: some files give points
  // their own id space (Finish() separates them when ids collide).
  Status AddVariable(const Variable& v) {
    auto& lines = IsPose(v.type) ? pose_vertex_lines_ : point_vertex_lines_;
    auto [it, inserted] = lines.try_emplace(v.id, line_);
    if (!inserted) {
      return Error("duplicate vertex id " + std::to_string(v.id) + " (first defined on line " +
                   std::to_string(it->second) + ")");
    }
    doc_.lines.push_back({GraphDocument::LineKind::kVariable, pending_.size()});
    pending_.push_back(v);
    return Status::Ok();
  }
  // Records that the factor about to be added uses `id` as `type` in `slot`.
  void Mentions(Key id, VariableType type, int slot = 0) {
    (IsPose(type) ? pose_mentions_ : point_mentions_).try_emplace(id, Mention{type, line_});
    if (!IsPose(type)) point_slots_.emplace_back(doc_.graph.factors().size(), slot);
  }
  // Adds `f` after checking its information matrix (read from the line's
  // tokens starting at `info_token`) is symmetric positive definite.
  Status AddFactor(const Factor& f, std::size_t info_token) {
    if (internal::IsSelfEdge(f)) {
      if (options_.skip_self_edges) {
        ++doc_.skipped_self_edges;
        return Status::Ok();
      }
      return Error("an edge from vertex " + std::to_string(f.keys[0]) +
                   " to itself; expected two different vertices (or pass --skip-self-edges)");
    }
    if (!internal::IsPositiveDefinite(f.Information())) {
      return Error("information matrix (from token " + std::to_string(info_token + 1) +
                   ") is not positive definite; expected a symmetric positive definite " +
                   std::to_string(f.dim) + "x" + std::to_string(f.dim) + " upper triangle (" +
                   std::string(tokens_[0]) + ")");
    }
    doc_.lines.push_back({GraphDocument::LineKind::kFactor, doc_.graph.factors().size()});
    factor_lines_.push_back(line_);
    const std::size_t k = doc_.graph.AddFactor(f);
    // The files do not say what an edge is: a pose–pose edge between
    // consecutive ids is odometry, any other a loop closure (graph_io.h).
    if (f.type == FactorType::kBetweenPose2 || f.type == FactorType::kBetweenPose3) {
      // (Compared without subtracting: ids at the ends of Key's range would overflow.)
      const Key a = f.keys[0], b = f.keys[1];
      const bool consecutive = (a < b && b - 1 == a) || (b < a && a - 1 == b);
      doc_.graph.mutable_factors()[k].role =
          consecutive ? FactorRole::kOdometry : FactorRole::kLoopClosure;
    }
    return Status::Ok();
  }

  Status ParseVertexSe2(bool toro);
  Status ParseVertexSe3Quat();
  Status ParseVertex3();
  Status ParsePoint(int dim);
  Status ParseEdgeSe2(bool toro);
  Status ParseEquiv();
  Status ParseOdometry();
  Status ParseEdgeSe3Quat();
  Status ParseEdge3();
  Status ParseEdgePoint2(const char* tag);
  Status ParseEdgeTrackXyz();
  Status ParseBearingRange();
  Status ParseRangeBearing();
  Status ParsePrior(VariableType type);
  Status ParseFix();
  Status ParseParams();

  // The steps of Finish(), in order.
  Status SeparatePointIdSpace();
  Status AddVertexVariables();
  Status AddEdgeOnlyVariables();
  Status ApplyFixes();
  Status CheckVariableTypes() const;

  std::string name_;
  GraphReadOptions options_;
  std::size_t line_ = 0;
  std::vector<std::string_view> tokens_;
  GraphDocument doc_;
  std::vector<Variable> pending_;  // Vertex lines, in file order.
  std::unordered_map<Key, std::size_t> pose_vertex_lines_, point_vertex_lines_;
  std::unordered_map<Key, Mention> pose_mentions_, point_mentions_;
  std::vector<std::pair<std::size_t, int>> point_slots_;  // (factor, slot) holding a point.
  std::vector<std::size_t> factor_lines_;
  std::vector<std::pair<Key, std::size_t>> fixes_;  // id, line
  std::set<int> offsets_defined_;
  int edge2_order_ = 0;  // 0 undecided, 1 TORO, 2 g2o.
  std::size_t edge2_decided_line_ = 0;
};

Status Parser::ParseVertexSe2(bool toro) {
  Status s = ExpectCount(5, toro ? "VERTEX2 id x y theta" : "VERTEX_SE2 id x y theta");
  Key id = 0;
  double v[3];
  if (s.ok()) s = ParseId(1, &id);
  if (s.ok()) s = ParseNumbers(2, 3, v);
  if (s.ok()) s = AddVariable(Variable::FromPose2(id, Pose2(v[0], v[1], v[2])));
  return s;
}

Status Parser::ParseVertexSe3Quat() {
  Status s = ExpectCount(9, "VERTEX_SE3:QUAT id x y z qx qy qz qw");
  Key id = 0;
  double t[3];
  Eigen::Quaterniond q;
  if (s.ok()) s = ParseId(1, &id);
  if (s.ok()) s = ParseNumbers(2, 3, t);
  if (s.ok()) s = ParseQuaternion(5, &q);
  if (s.ok()) s = AddVariable(Variable::FromPose3(id, Pose3(q, Eigen::Vector3d(t[0], t[1], t[2]))));
  return s;
}

Status Parser::ParseVertex3() {
  Status s = ExpectCount(8, "VERTEX3 id x y z roll pitch yaw");
  Key id = 0;
  double v[6];
  if (s.ok()) s = ParseId(1, &id);
  if (s.ok()) s = ParseNumbers(2, 6, v);
  if (s.ok()) {
    s = AddVariable(Variable::FromPose3(
        id, Pose3::FromRollPitchYaw(Eigen::Vector3d(v[0], v[1], v[2]), v[3], v[4], v[5])));
  }
  return s;
}

Status Parser::ParsePoint(int dim) {
  Status s = ExpectCount(static_cast<std::size_t>(dim) + 2,
                         dim == 2 ? "VERTEX_XY id x y" : "VERTEX_TRACKXYZ id x y z");
  Key id = 0;
  double v[3];
  if (s.ok()) s = ParseId(1, &id);
  if (s.ok()) s = ParseNumbers(2, dim, v);
  if (!s.ok()) return s;
  return AddVariable(dim == 2 ? Variable::FromPoint2(id, Eigen::Vector2d(v[0], v[1]))
                              : Variable::FromPoint3(id, Eigen::Vector3d(v[0], v[1], v[2])));
}

Status Parser::ParseEdgeSe2(bool toro) {
  Status s = ExpectCount(12,
                         toro ? "EDGE2 i j dx dy dtheta Ixx Ixy Iyy Itt Ixt Iyt"
                              : "EDGE_SE2 i j dx dy dtheta I11 I12 I13 I22 I23 I33");
  Key i = 0, j = 0;
  double z[3], w[6];
  if (s.ok()) s = ParseId(1, &i);
  if (s.ok()) s = ParseId(2, &j);
  if (s.ok()) s = ParseNumbers(3, 3, z);
  if (s.ok()) s = ParseNumbers(6, 6, w);
  if (!s.ok()) return s;
  auto g2o_order = [&] {
    Eigen::Matrix3d m;
    m << w[0], w[1], w[2], w[1], w[3], w[4], w[2], w[4], w[5];
    return m;
  };
  auto toro_order = [&] {
    Eigen::Matrix3d m;
    m << w[0], w[1], w[4], w[1], w[2], w[5], w[4], w[5], w[3];
    return m;
  };
  Eigen::Matrix3d information = g2o_order();
  if (toro) {
    if (edge2_order_ == 0) {
      const Eigen::Matrix3d t = toro_order();
      const bool toro_pd =
          Eigen::LLT<Eigen::Matrix3d>(t).info() == Eigen::Success && t.diagonal().minCoeff() > 0;
      const Eigen::Matrix3d g = g2o_order();
      const bool g2o_pd =
          Eigen::LLT<Eigen::Matrix3d>(g).info() == Eigen::Success && g.diagonal().minCoeff() > 0;
      edge2_order_ = (!toro_pd && g2o_pd) ? 2 : 1;
      edge2_decided_line_ = line_;
      if (edge2_order_ == 2) {
        doc_.notes.push_back(
            "EDGE2 information read in g2o's order (I11 I12 I13 I22 I23 I33): "
            "in TORO's order the first EDGE2 (line " +
            std::to_string(line_) + ") is not positive definite");
      }
    }
    information = edge2_order_ == 1 ? toro_order() : g2o_order();
  }
  Mentions(i, VariableType::kPose2);
  Mentions(j, VariableType::kPose2);
  return AddFactor(Factor::BetweenPose2(i, j, Pose2(z[0], z[1], z[2]), information), 5);
}

Status Parser::ParseEquiv() {
  Status s = ExpectCount(3, "EQUIV i j");
  Key i = 0, j = 0;
  if (s.ok()) s = ParseId(1, &i);
  if (s.ok()) s = ParseId(2, &j);
  if (!s.ok()) return s;
  Mentions(i, VariableType::kPose2);
  Mentions(j, VariableType::kPose2);
  return AddFactor(
      Factor::BetweenPose2(i, j, Pose2(), kEquivInformation * Eigen::Matrix3d::Identity()), 1);
}

Status Parser::ParseOdometry() {
  Status s = ExpectCount(12, "ODOMETRY i j dx dy dtheta S11 S12 S13 S22 S23 S33 (covariance)");
  Key i = 0, j = 0;
  double z[3];
  Eigen::Matrix3d covariance, information;
  if (s.ok()) s = ParseId(1, &i);
  if (s.ok()) s = ParseId(2, &j);
  if (s.ok()) s = ParseNumbers(3, 3, z);
  if (s.ok()) s = ParseUpperTriangle<3>(6, &covariance);
  if (s.ok()) s = CovarianceToInformation<3>(covariance, &information);
  if (!s.ok()) return s;
  Mentions(i, VariableType::kPose2);
  Mentions(j, VariableType::kPose2);
  return AddFactor(Factor::BetweenPose2(i, j, Pose2(z[0], z[1], z[2]), information), 5);
}

Status Parser::ParseEdgeSe3Quat() {
  Status s = ExpectCount(31, "EDGE_SE3:QUAT i j x y z qx qy qz qw + 21 information entries");
  Key i = 0, j = 0;
  double t[3];
  Eigen::Quaterniond q;
  Matrix6d information;
  if (s.ok()) s = ParseId(1, &i);
  if (s.ok()) s = ParseId(2, &j);
  if (s.ok()) s = ParseNumbers(3, 3, t);
  if (s.ok()) s = ParseQuaternion(6, &q);
  if (s.ok()) s = ParseUpperTriangle<6>(10, &information);
  if (!s.ok()) return s;
  Mentions(i, VariableType::kPose3);
  Mentions(j, VariableType::kPose3);
  return AddFactor(
      Factor::BetweenPose3(i, j, Pose3(q, Eigen::Vector3d(t[0], t[1], t[2])), information), 9);
}

Status Parser::ParseEdge3() {
  Status s = ExpectCount(30, "EDGE3 i j x y z roll pitch yaw + 21 information entries");
  Key i = 0, j = 0;
  double v[6];
  Matrix6d information;
  if (s.ok()) s = ParseId(1, &i);
  if (s.ok()) s = ParseId(2, &j);
  if (s.ok()) s = ParseNumbers(3, 6, v);
  if (s.ok()) s = ParseUpperTriangle<6>(9, &information);
  if (!s.ok()) return s;
  // e_rpy ≈ 2 e_qvec near the optimum, so Ω_qvec = T Ω_rpy T, T = diag(1,1,1,2,2,2).
  Vector6d scale;
  scale << 1, 1, 1, 2, 2, 2;
  information = scale.asDiagonal() * information * scale.asDiagonal();
  Mentions(i, VariableType::kPose3);
  Mentions(j, VariableType::kPose3);
  return AddFactor(Factor::BetweenPose3(
                       i,
                       j,
                       Pose3::FromRollPitchYaw(Eigen::Vector3d(v[0], v[1], v[2]), v[3], v[4], v[5]),
                       information),
                   8);
}

Status Parser::ParseEdgePoint2(const char* tag) {
  const std::string t(tag);
  const bool covariance = t == "LANDMARK";
  Status s = ExpectCount(8,
                         covariance ? "LANDMARK i l x y S11 S12 S22 (covariance)"
                                    : (t + " i l x y I11 I12 I22").c_str());
  Key i = 0, l = 0;
  double z[2];
  Eigen::Matrix2d m, information;
  if (s.ok()) s = ParseId(1, &i);
  if (s.ok()) s = ParseId(2, &l);
  if (s.ok()) s = ParseNumbers(3, 2, z);
  if (s.ok()) s = ParseUpperTriangle<2>(5, &m);
  if (s.ok() && covariance) s = CovarianceToInformation<2>(m, &information);
  if (!s.ok()) return s;
  if (!covariance) information = m;
  if (t == "EDGE_XY_XY") {
    Mentions(i, VariableType::kPoint2);
    Mentions(l, VariableType::kPoint2, 1);
    return AddFactor(Factor::BetweenPoint2(i, l, Eigen::Vector2d(z[0], z[1]), information), 4);
  }
  Mentions(i, VariableType::kPose2);
  Mentions(l, VariableType::kPoint2, 1);
  return AddFactor(Factor::PosePoint2(i, l, Eigen::Vector2d(z[0], z[1]), information), 4);
}

Status Parser::ParseEdgeTrackXyz() {
  Status s = ExpectCount(13, "EDGE_SE3_TRACKXYZ i l offset_id x y z + 6 information entries");
  Key i = 0, l = 0;
  int offset = 0;
  double z[3];
  Eigen::Matrix3d information;
  if (s.ok()) s = ParseId(1, &i);
  if (s.ok()) s = ParseId(2, &l);
  if (s.ok()) s = ParseOffsetId(3, &offset);
  if (s.ok()) s = ParseNumbers(4, 3, z);
  if (s.ok()) s = ParseUpperTriangle<3>(7, &information);
  if (!s.ok()) return s;
  if (offsets_defined_.count(offset) == 0) {
    return TokenError(3, "the id of a PARAMS_SE3OFFSET defined above");
  }
  Mentions(i, VariableType::kPose3);
  Mentions(l, VariableType::kPoint3, 1);
  return AddFactor(Factor::PosePoint3(i, l, Eigen::Vector3d(z[0], z[1], z[2]), information, offset),
                   6);
}

Status Parser::ParseBearingRange() {
  Status s = ExpectCount(7, "BR i l bearing range sigma_bearing sigma_range");
  Key i = 0, l = 0;
  double v[4];
  if (s.ok()) s = ParseId(1, &i);
  if (s.ok()) s = ParseId(2, &l);
  if (s.ok()) s = ParseNumbers(3, 4, v);
  if (!s.ok()) return s;
  if (!(v[2] > 0.0)) return TokenError(5, "a positive standard deviation");
  if (!(v[3] > 0.0)) return TokenError(6, "a positive standard deviation");
  Mentions(i, VariableType::kPose2);
  Mentions(l, VariableType::kPoint2, 1);
  const Eigen::Matrix2d information =
      Eigen::Vector2d(1.0 / (v[3] * v[3]), 1.0 / (v[2] * v[2])).asDiagonal();
  return AddFactor(Factor::RangeBearing2(i, l, v[1], v[0], information), 4);
}

Status Parser::ParseRangeBearing() {
  Status s = ExpectCount(8, "EDGE_RANGE_BEARING_SE2_XY i l range bearing I11 I12 I22");
  Key i = 0, l = 0;
  double z[2];
  Eigen::Matrix2d information;
  if (s.ok()) s = ParseId(1, &i);
  if (s.ok()) s = ParseId(2, &l);
  if (s.ok()) s = ParseNumbers(3, 2, z);
  if (s.ok()) s = ParseUpperTriangle<2>(5, &information);
  if (!s.ok()) return s;
  Mentions(i, VariableType::kPose2);
  Mentions(l, VariableType::kPoint2, 1);
  return AddFactor(Factor::RangeBearing2(i, l, z[0], z[1], information), 4);
}

Status Parser::ParsePrior(VariableType type) {
  Key id = 0;
  Status s;
  switch (type) {
    case VariableType::kPose2: {
      s = ExpectCount(11, "EDGE_PRIOR_SE2 id x y theta + 6 information entries");
      double z[3];
      Eigen::Matrix3d information;
      if (s.ok()) s = ParseId(1, &id);
      if (s.ok()) s = ParseNumbers(2, 3, z);
      if (s.ok()) s = ParseUpperTriangle<3>(5, &information);
      if (s.ok()) s = AddFactor(Factor::PriorPose2(id, Pose2(z[0], z[1], z[2]), information), 4);
      break;
    }
    case VariableType::kPoint2: {
      s = ExpectCount(7, "EDGE_PRIOR_XY id x y I11 I12 I22");
      double z[2];
      Eigen::Matrix2d information;
      if (s.ok()) s = ParseId(1, &id);
      if (s.ok()) s = ParseNumbers(2, 2, z);
      if (s.ok()) s = ParseUpperTriangle<2>(4, &information);
      if (s.ok())
        s = AddFactor(Factor::PriorPoint2(id, Eigen::Vector2d(z[0], z[1]), information), 3);
      break;
    }
    case VariableType::kPose3: {
      s = ExpectCount(30, "EDGE_PRIOR_SE3:QUAT id x y z qx qy qz qw + 21 information entries");
      double t[3];
      Eigen::Quaterniond q;
      Matrix6d information;
      if (s.ok()) s = ParseId(1, &id);
      if (s.ok()) s = ParseNumbers(2, 3, t);
      if (s.ok()) s = ParseQuaternion(5, &q);
      if (s.ok()) s = ParseUpperTriangle<6>(9, &information);
      if (s.ok()) {
        s = AddFactor(
            Factor::PriorPose3(id, Pose3(q, Eigen::Vector3d(t[0], t[1], t[2])), information), 8);
      }
      break;
    }
    case VariableType::kPoint3: {
      s = ExpectCount(11, "EDGE_PRIOR_XYZ id x y z + 6 information entries");
      double z[3];
      Eigen::Matrix3d information;
      if (s.ok()) s = ParseId(1, &id);
      if (s.ok()) s = ParseNumbers(2, 3, z);
      if (s.ok()) s = ParseUpperTriangle<3>(5, &information);
      if (s.ok()) {
        s = AddFactor(Factor::PriorPoint3(id, Eigen::Vector3d(z[0], z[1], z[2]), information), 4);
      }
      break;
    }
  }
  if (s.ok()) {  // The factor is already added: record it by hand.
    (IsPose(type) ? pose_mentions_ : point_mentions_).try_emplace(id, Mention{type, line_});
    if (!IsPose(type)) point_slots_.emplace_back(doc_.graph.factors().size() - 1, 0);
  }
  return s;
}

Status Parser::ParseFix() {
  if (tokens_.size() < 2) return Error("FIX needs at least one vertex id");
  std::vector<Key> ids;
  for (std::size_t k = 1; k < tokens_.size(); ++k) {
    Key id = 0;
    Status s = ParseId(k, &id);
    if (!s.ok()) return s;
    ids.push_back(id);
    fixes_.emplace_back(id, line_);
  }
  doc_.lines.push_back({GraphDocument::LineKind::kFix, doc_.fix_lines.size()});
  doc_.fix_lines.push_back(std::move(ids));
  return Status::Ok();
}

Status Parser::ParseParams() {
  Status s = ExpectCount(9, "PARAMS_SE3OFFSET id x y z qx qy qz qw");
  int id = 0;
  double t[3];
  Eigen::Quaterniond q;
  if (s.ok()) s = ParseOffsetId(1, &id);
  if (s.ok()) s = ParseNumbers(2, 3, t);
  if (s.ok()) s = ParseQuaternion(5, &q);
  if (!s.ok()) return s;
  if (!offsets_defined_.insert(id).second) {
    return TokenError(1, "a PARAMS_SE3OFFSET id not defined before");
  }
  doc_.graph.SetSe3Offset(id, Pose3(q, Eigen::Vector3d(t[0], t[1], t[2])));
  doc_.lines.push_back({GraphDocument::LineKind::kParams, static_cast<std::size_t>(id)});
  return Status::Ok();
}

Status Parser::ParseLine(std::string_view raw, std::size_t line_number) {
  line_ = line_number;
  internal::Tokenize(raw, &tokens_);
  if (tokens_.empty() || tokens_[0][0] == '#') {
    std::string_view kept = raw;
    while (!kept.empty() && (kept.back() == '\r' || kept.back() == ' ' || kept.back() == '\t')) {
      kept.remove_suffix(1);
    }
    doc_.lines.push_back({GraphDocument::LineKind::kVerbatim, doc_.verbatim.size()});
    doc_.verbatim.emplace_back(kept);
    return Status::Ok();
  }
  const std::string_view tag = tokens_[0];
  Status s;
  if (tag == "VERTEX_SE2")
    s = ParseVertexSe2(false);
  else if (tag == "VERTEX2")
    s = ParseVertexSe2(true);
  else if (tag == "VERTEX_XY")
    s = ParsePoint(2);
  else if (tag == "VERTEX_SE3:QUAT")
    s = ParseVertexSe3Quat();
  else if (tag == "VERTEX3")
    s = ParseVertex3();
  else if (tag == "VERTEX_TRACKXYZ")
    s = ParsePoint(3);
  else if (tag == "EDGE_SE2")
    s = ParseEdgeSe2(false);
  else if (tag == "EDGE2")
    s = ParseEdgeSe2(true);
  else if (tag == "EQUIV")
    s = ParseEquiv();
  else if (tag == "ODOMETRY")
    s = ParseOdometry();
  else if (tag == "EDGE_SE3:QUAT")
    s = ParseEdgeSe3Quat();
  else if (tag == "EDGE3")
    s = ParseEdge3();
  else if (tag == "EDGE_SE2_XY")
    s = ParseEdgePoint2("EDGE_SE2_XY");
  else if (tag == "EDGE_XY_XY")
    s = ParseEdgePoint2("EDGE_XY_XY");
  else if (tag == "LANDMARK2")
    s = ParseEdgePoint2("LANDMARK2");
  else if (tag == "LANDMARK")
    s = ParseEdgePoint2("LANDMARK");
  else if (tag == "EDGE_SE3_TRACKXYZ")
    s = ParseEdgeTrackXyz();
  else if (tag == "BR")
    s = ParseBearingRange();
  else if (tag == "EDGE_RANGE_BEARING_SE2_XY")
    s = ParseRangeBearing();
  else if (tag == "EDGE_PRIOR_SE2")
    s = ParsePrior(VariableType::kPose2);
  else if (tag == "EDGE_PRIOR_XY")
    s = ParsePrior(VariableType::kPoint2);
  else if (tag == "EDGE_PRIOR_SE3:QUAT")
    s = ParsePrior(VariableType::kPose3);
  else if (tag == "EDGE_PRIOR_XYZ")
    s = ParsePrior(VariableType::kPoint3);
  else if (tag == "FIX")
    s = ParseFix();
  else if (tag == "PARAMS_SE3OFFSET")
    s = ParseParams();
  else if (options_.skip_unknown) {
    ++doc_.skipped_unknown;
    return Status::Ok();
  } else {
    return Error("unknown tag " + internal::Quote(tag) + "; expected one of " + kKnownTags +
                 " (or pass --skip-unknown)");
  }
  if (s.ok()) ++doc_.tag_counts[std::string(tag)];
  return s;
}

// Points in their own id space (cityTrees10000's LANDMARK2, GTSAM's
// VERTEX_TRACKXYZ): when a point id is also a pose id, every point id is
// shifted by a power of ten above all ids, and the document says so.
Status Parser::SeparatePointIdSpace() {
  auto is_pose_id = [&](Key id) {
    return pose_vertex_lines_.count(id) != 0 || pose_mentions_.count(id) != 0;
  };
  bool collide = false;
  Key max_id = 0;
  for (const auto& v : pending_) max_id = std::max(max_id, v.id);
  for (const auto& [id, m] : pose_mentions_) max_id = std::max(max_id, id);
  for (const auto& [id, m] : point_mentions_) {
    max_id = std::max(max_id, id);
    collide = collide || is_pose_id(id);
  }
  for (const auto& [id, line] : point_vertex_lines_) collide = collide || is_pose_id(id);
  if (!collide) return Status::Ok();
  // The shift must stay representable: ids up to 10^17 leave room for it.
  constexpr Key kLargestShiftableId = 100000000000000000;  // 1e17
  if (max_id > kLargestShiftableId) {
    return Status::ParseError(name_ + ": point ids collide with pose ids and ids up to " +
                              std::to_string(max_id) +
                              " leave no room for a separate point id space (limit 1e17)");
  }
  Key shift = 10;
  while (shift <= max_id) shift *= 10;
  doc_.landmark_id_shift = shift;
  doc_.notes.push_back(
      "point (landmark) ids collide with pose ids, so points have their own id "
      "space here: point l is vertex " +
      std::to_string(shift) + " + l");
  for (auto& v : pending_) {
    if (!IsPose(v.type)) v.id += shift;
  }
  for (const auto& [factor, slot] : point_slots_) {
    Factor& f = doc_.graph.mutable_factors()[factor];
    f.keys[static_cast<std::size_t>(slot)] += shift;
    if (f.type == FactorType::kPrior) f.keys[1] = f.keys[0];
  }
  std::unordered_map<Key, Mention> shifted;
  for (const auto& [id, m] : point_mentions_) shifted.emplace(id + shift, m);
  point_mentions_ = std::move(shifted);
  return Status::Ok();
}

Status Parser::AddVertexVariables() {
  for (const auto& v : pending_) {
    Status s = doc_.graph.AddVariable(v);
    if (!s.ok()) return Status::ParseError(name_ + ": " + s.message());
  }
  return Status::Ok();
}

// Variables that only edges mention, in order of first mention. A file
// that has vertex lines of a kind must define every vertex of that kind
// it uses; edges-only files (and landmark-less-vertex files) get them
// created without an estimate.
Status Parser::AddEdgeOnlyVariables() {
  Graph& graph = doc_.graph;
  std::vector<std::tuple<std::size_t, Key, VariableType>> implicit;
  for (const auto* mentions : {&pose_mentions_, &point_mentions_}) {
    for (const auto& [id, mention] : *mentions) {
      if (!graph.HasVariable(id)) implicit.emplace_back(mention.line, id, mention.type);
    }
  }
  std::sort(implicit.begin(), implicit.end());
  for (const auto& [line, id, type] : implicit) {
    const bool declares_kind =
        IsPose(type) ? !pose_vertex_lines_.empty() : !point_vertex_lines_.empty();
    if (declares_kind) {
      return Status::ParseError(name_ + ":" + std::to_string(line) + ": edge refers to vertex " +
                                std::to_string(id - (IsPose(type) ? 0 : doc_.landmark_id_shift)) +
                                ", which no vertex line defines (the file defines other " +
                                (IsPose(type) ? "poses" : "points") + ")");
    }
  }
  for (const auto& [line, id, type] : implicit) {
    if (graph.HasVariable(id)) continue;  // Used as both kinds: the type check reports it.
    Status s = graph.AddVariable(Variable::Uninitialized(id, type));
    if (!s.ok()) return Status::ParseError(name_ + ": " + s.message());
  }
  doc_.variables_without_estimate = implicit.size();
  if (!implicit.empty()) {
    doc_.notes.push_back(std::to_string(implicit.size()) +
                         " variables have no vertex line; they need an initial guess");
  }
  return Status::Ok();
}

Status Parser::ApplyFixes() {
  for (const auto& [id, line] : fixes_) {
    Variable* v = doc_.graph.FindMutableVariable(id);
    if (v == nullptr) {
      return Status::ParseError(name_ + ":" + std::to_string(line) + ": FIX refers to vertex " +
                                std::to_string(id) + ", which no line defines");
    }
    v->fixed = true;
  }
  return Status::Ok();
}

// Type clashes: an id used as a pose by one line and as a point by another.
Status Parser::CheckVariableTypes() const {
  const Graph& graph = doc_.graph;
  for (std::size_t i = 0; i < graph.factors().size(); ++i) {
    const Factor& f = graph.factors()[i];
    for (int slot = 0; slot < f.num_keys(); ++slot) {
      const Key id = f.keys[static_cast<std::size_t>(slot)];
      const VariableType needed = ExpectedType(f, slot);
      const VariableType actual = graph.variable(id).type;
      if (needed != actual) {
        return Status::ParseError(name_ + ":" + std::to_string(factor_lines_[i]) + ": vertex " +
                                  std::to_string(id) + " is a " + ToString(actual) +
                                  ", expected a " + ToString(needed) + " here");
      }
    }
  }
  return Status::Ok();
}

// The whole file is read: ids are settled (points moved to their own space
// if they collide with poses) before any variable enters the graph, and the
// graph is checked only once every variable is in it.
Result<GraphDocument> Parser::Finish() {
  Status s = SeparatePointIdSpace();
  if (s.ok()) s = AddVertexVariables();
  if (s.ok()) s = AddEdgeOnlyVariables();
  if (s.ok()) s = ApplyFixes();
  if (s.ok()) s = CheckVariableTypes();
  if (!s.ok()) return s;
  if (doc_.graph.variables().empty() && doc_.graph.factors().empty()) {
    return Status::ParseError(name_ + ": no vertices or edges in the file");
  }
  return std::move(doc_);
}

}  // namespace

Result<GraphDocument> ReadGraph(std::istream& in,
                                const std::string& name,
                                const GraphReadOptions& options,
                                std::size_t expected_lines) {
  Parser parser(name, options);
  parser.Reserve(expected_lines);
  std::string line;
  std::size_t line_number = 0;
  while (std::getline(in, line)) {
    if (++line_number == 1) internal::SkipByteOrderMark(&line);
    Status s = parser.ParseLine(line, line_number);
    if (!s.ok()) return s;
  }
  if (in.bad())
    return Status::IoError(name + ": read failed after line " + std::to_string(line_number));
  if (line_number == 0) return Status::ParseError(name + ": file is empty");
  return parser.Finish();
}

Result<GraphDocument> ReadGraphFile(const std::string& path, const GraphReadOptions& options) {
  std::ifstream in;
  std::uintmax_t size = 0;
  if (Status s = internal::OpenInput(path, &in, &size); !s.ok()) return s;
  // A regular file's size lets the reader reserve once instead of growing
  // (and copying) its arrays; unused capacity is never touched. Other
  // inputs (a FIFO) have no size: they grow as they are read.
  return ReadGraph(in, path, options, static_cast<std::size_t>(size / 40 + 16));
}

}  // namespace fullslam
