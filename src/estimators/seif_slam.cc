#include "fullslam/estimators/seif_slam.h"

#include <algorithm>
#include <limits>
#include <numeric>
#include <utility>

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <Eigen/LU>

namespace fullslam {
namespace {

// Erases entries [2i + 3, 2i + 5) of v.
void EraseLandmarkRows(Eigen::VectorXd* v, int index) {
  const auto at = 3 + 2 * static_cast<Eigen::Index>(index);
  const auto tail = v->size() - at - 2;
  v->segment(at, tail) = v->tail(tail).eval();
  v->conservativeResize(v->size() - 2);
}

// The rows/columns of `picked` positions of a block list within its dense gather.
std::vector<int> Positions(const std::vector<int>& sizes, const std::vector<int>& picked) {
  std::vector<int> offsets(sizes.size() + 1, 0);
  for (std::size_t b = 0; b < sizes.size(); ++b) offsets[b + 1] = offsets[b] + sizes[b];
  std::vector<int> rows;
  for (int b : picked) {
    for (int r = offsets[static_cast<std::size_t>(b)]; r < offsets[static_cast<std::size_t>(b) + 1];
         ++r) {
      rows.push_back(r);
    }
  }
  return rows;
}

// D[:, s] (D[s, s])⁻¹ D[s, :]: what marginalising the rows s out removes.
Eigen::MatrixXd SchurTerm(const Eigen::MatrixXd& D, const std::vector<int>& s) {
  const auto k = static_cast<Eigen::Index>(s.size());
  Eigen::MatrixXd cols(D.rows(), k), inner(k, k);
  for (Eigen::Index a = 0; a < k; ++a) {
    cols.col(a) = D.col(s[static_cast<std::size_t>(a)]);
    for (Eigen::Index b = 0; b < k; ++b) {
      inner(a, b) = D(s[static_cast<std::size_t>(a)], s[static_cast<std::size_t>(b)]);
    }
  }
  return cols * inner.ldlt().solve(cols.transpose());
}

}  // namespace

SeifSlam::SeifSlam(const Pose2& start, const Eigen::Matrix3d& start_covariance, Options options)
    : options_(std::move(options)),
      rr_(start_covariance.inverse()),
      xi_(rr_ * start.ToVector()),
      mu_(start.ToVector()),
      exact_(start.ToVector(), start_covariance) {
  if (options_.model == nullptr) options_.model = RangeBearingModel();
}

Eigen::MatrixXd SeifSlam::Gather(const Blocks& blocks) const {
  // Each block's first row in D, and the landmarks' positions in `blocks`
  // sorted by landmark, so that a landmark's links are placed by walking its
  // own link list once: O(|B|·links), not O(|B|²·links).
  std::vector<int> start(blocks.size());
  std::vector<std::pair<int, int>> position;  // (landmark, index in blocks)
  int n = 0;
  for (std::size_t i = 0; i < blocks.size(); ++i) {
    start[i] = n;
    n += BlockSize(blocks[i]);
    if (blocks[i] >= 0) position.emplace_back(blocks[i], static_cast<int>(i));
  }
  std::sort(position.begin(), position.end());
  Eigen::MatrixXd D = Eigen::MatrixXd::Zero(n, n);
  int robot_row = -1;
  for (std::size_t i = 0; i < blocks.size(); ++i) {
    if (blocks[i] < 0) robot_row = start[i];
  }
  if (robot_row >= 0) D.block<3, 3>(robot_row, robot_row) = rr_;
  for (const auto& [a, i] : position) {
    const int ra = start[static_cast<std::size_t>(i)];
    D.block<2, 2>(ra, ra) = ll_[static_cast<std::size_t>(a)];
    if (robot_row >= 0) {
      D.block<3, 2>(robot_row, ra) = rl_[static_cast<std::size_t>(a)];
      D.block<2, 3>(ra, robot_row) = rl_[static_cast<std::size_t>(a)].transpose();
    }
    for (const auto& [other, link] : links_[static_cast<std::size_t>(a)]) {
      const auto it = std::lower_bound(
          position.begin(), position.end(), std::make_pair(other, std::numeric_limits<int>::min()));
      if (it == position.end() || it->first != other) continue;
      D.block<2, 2>(ra, start[static_cast<std::size_t>(it->second)]) = link;
    }
  }
  return D;
}

void SeifSlam::ScatterAdd(const Blocks& blocks, const Eigen::MatrixXd& delta) {
  int ra = 0;
  for (std::size_t i = 0; i < blocks.size(); ++i) {
    const int a = blocks[i];
    int rb = ra;
    for (std::size_t k = i; k < blocks.size(); ++k) {
      const int b = blocks[k];
      if (a < 0 && b < 0) {
        rr_ += delta.block<3, 3>(ra, rb);
      } else if (a < 0 || b < 0) {
        const int l = a < 0 ? b : a;
        const Eigen::Matrix<double, 3, 2> block =
            a < 0 ? Eigen::Matrix<double, 3, 2>(delta.block<3, 2>(ra, rb))
                  : Eigen::Matrix<double, 3, 2>(delta.block<2, 3>(ra, rb).transpose());
        auto& rl = rl_[static_cast<std::size_t>(l)];
        rl += block;
        // A new robot link (a marginalisation's fill-in) makes the landmark active.
        if (!is_active_[static_cast<std::size_t>(l)] && !rl.isZero(0.0)) Activate(l);
      } else if (a == b) {
        ll_[static_cast<std::size_t>(a)] += delta.block<2, 2>(ra, rb);
      } else {
        AddLink(a, b, delta.block<2, 2>(ra, rb));
      }
      rb += BlockSize(b);
    }
    ra += BlockSize(a);
  }
}

Eigen::Matrix2d* SeifSlam::FindLink(int i, int j) {
  for (auto& [other, block] : links_[static_cast<std::size_t>(i)]) {
    if (other == j) return &block;
  }
  return nullptr;
}

const Eigen::Matrix2d* SeifSlam::FindLink(int i, int j) const {
  for (const auto& [other, block] : links_[static_cast<std::size_t>(i)]) {
    if (other == j) return &block;
  }
  return nullptr;
}

void SeifSlam::AddLink(int i, int j, const Eigen::Matrix2d& block) {
  if (Eigen::Matrix2d* existing = FindLink(i, j)) {
    *existing += block;
    *FindLink(j, i) += block.transpose();
    return;
  }
  if (block.isZero(0.0)) return;
  links_[static_cast<std::size_t>(i)].emplace_back(j, block);
  links_[static_cast<std::size_t>(j)].emplace_back(i, block.transpose());
}

Eigen::VectorXd SeifSlam::GatherMean(const Blocks& blocks) const {
  int n = 0;
  for (int b : blocks) n += BlockSize(b);
  Eigen::VectorXd out(n);
  int r = 0;
  for (int b : blocks) {
    out.segment(r, BlockSize(b)) = mu_.segment(Offset(b), BlockSize(b));
    r += BlockSize(b);
  }
  return out;
}

void SeifSlam::AddToXi(const Blocks& blocks, const Eigen::VectorXd& delta) {
  int r = 0;
  for (int b : blocks) {
    xi_.segment(Offset(b), BlockSize(b)) += delta.segment(r, BlockSize(b));
    r += BlockSize(b);
  }
}

void SeifSlam::SetRobotMean(const Eigen::Vector3d& robot) {
  const Eigen::Vector3d wrapped = options_.model->Normalize(robot);
  mu_.head<3>() = wrapped;
  const Eigen::Vector3d shift = wrapped - robot;
  if (shift.isZero(0.0)) return;
  // ξ = Ω μ must hold for the wrapped mean: Ω_·R is the robot and the active.
  xi_.head<3>() += rr_ * shift;
  for (int j : active_) {
    xi_.segment<2>(3 + 2 * j) += rl_[static_cast<std::size_t>(j)].transpose() * shift;
  }
}

Eigen::MatrixXd SeifSlam::information_matrix() const {
  Blocks all{-1};
  for (int j = 0; j < num_landmarks(); ++j) all.push_back(j);
  return Gather(all);
}

void SeifSlam::PredictOdometry(const Pose2& increment, const Eigen::Matrix3d& Q) {
  Eigen::Matrix3d F, G;
  const Eigen::Vector3d robot = mu_.head<3>();
  const Eigen::Vector3d predicted = options_.model->Move(robot, increment, &F, &G);
  const Eigen::Matrix3d Q_state = G * Q * G.transpose();
  // The EIF's prediction (eif_slam.h) on [R, active], the only blocks with
  // robot links: Ψ = A⁻ᵀ Ω A⁻¹, Ω' = Ψ − Ψ_R M Ψ_Rᵀ.
  Blocks B{-1};
  B.insert(B.end(), active_.begin(), active_.end());
  const Eigen::MatrixXd D = Gather(B);
  const Eigen::Matrix3d F_inv_t = F.inverse().transpose();
  Eigen::MatrixXd psi = D;
  psi.topRows<3>() = F_inv_t * D.topRows<3>();
  psi.leftCols<3>() = psi.topRows<3>().transpose();
  psi.topLeftCorner<3, 3>() = F_inv_t * D.topLeftCorner<3, 3>() * F_inv_t.transpose();
  const Eigen::Matrix3d psi_rr = psi.topLeftCorner<3, 3>();
  Eigen::Matrix3d M = Q_state * (Eigen::Matrix3d::Identity() + psi_rr * Q_state).inverse();
  M = 0.5 * (M + M.transpose());
  const Eigen::MatrixXd D_new = psi - psi.leftCols<3>() * M * psi.topRows<3>();
  const Eigen::MatrixXd delta = D_new - D;
  // ξ' = ξ + (Ω' − Ω) μ + Ω' (μ' − μ): rows [R, active] only.
  const Eigen::Vector3d step = options_.model->StateDifference(predicted, robot);
  AddToXi(B, delta * GatherMean(B) + D_new.leftCols<3>() * step);
  ScatterAdd(B, delta);
  SetRobotMean(robot + step);
  if (options_.exact_recovery) {
    const Eigen::Matrix3d P_RR = exact_.P().topLeftCorner<3, 3>();
    exact_.TransformRobot(F, F * P_RR * F.transpose() + Q_state);
  }
}

void SeifSlam::Activate(int landmark) {
  if (is_active_[static_cast<std::size_t>(landmark)]) return;
  is_active_[static_cast<std::size_t>(landmark)] = 1;
  active_.push_back(landmark);
}

void SeifSlam::AddObservationInformation(int landmark,
                                         const Eigen::Vector2d& nu,
                                         const Eigen::Matrix2d& R,
                                         const Eigen::Matrix<double, 2, 3>& H_R,
                                         const Eigen::Matrix2d& H_L) {
  const auto j = static_cast<std::size_t>(landmark);
  const int l = 3 + 2 * landmark;
  Activate(landmark);
  last_seen_[j] = scan_;
  const Eigen::Matrix2d R_inv = R.inverse();
  rr_ += H_R.transpose() * R_inv * H_R;
  rl_[j] += H_R.transpose() * R_inv * H_L;
  ll_[j] += H_L.transpose() * R_inv * H_L;
  const Eigen::Vector2d target = nu + H_R * mu_.head<3>() + H_L * mu_.segment<2>(l);
  xi_.head<3>() += H_R.transpose() * R_inv * target;
  xi_.segment<2>(l) += H_L.transpose() * R_inv * target;
}

void SeifSlam::UpdateBatch(const std::vector<int>& landmarks,
                           const std::vector<Eigen::Vector2d>& z,
                           const std::vector<Eigen::Matrix2d>& R) {
  if (landmarks.empty()) return;
  const SlamModel& model = *options_.model;
  for (std::size_t a = 0; a < landmarks.size(); ++a) {
    Eigen::Matrix<double, 2, 3> H_R;
    Eigen::Matrix2d H_L;
    const Eigen::Vector2d h =
        model.Observe(mu_.head<3>(), mu_.segment<2>(3 + 2 * landmarks[a]), &H_R, &H_L);
    AddObservationInformation(landmarks[a], model.MeasurementDifference(z[a], h), R[a], H_R, H_L);
  }
  Sparsify();
  if (options_.exact_recovery) {
    RecoverExactly();
  } else {
    RelaxAfterUpdate();
  }
}

int SeifSlam::AddLandmark(const Eigen::Vector2d& z, const Eigen::Matrix2d& R) {
  const SlamModel& model = *options_.model;
  Eigen::Matrix<double, 2, 3> G_R, H_R;
  Eigen::Matrix2d G_z, H_L;
  const Eigen::Vector2d l = model.Insert(mu_.head<3>(), z, &G_R, &G_z);
  model.Observe(mu_.head<3>(), l, &H_R, &H_L);
  const int index = num_landmarks();
  rl_.emplace_back(Eigen::Matrix<double, 3, 2>::Zero());
  ll_.emplace_back(Eigen::Matrix2d::Zero());
  links_.emplace_back();
  is_active_.push_back(0);
  last_seen_.push_back(scan_);
  mu_.conservativeResize(mu_.size() + 2);
  mu_.tail<2>() = l;
  xi_.conservativeResize(xi_.size() + 2);
  xi_.tail<2>().setZero();
  AddObservationInformation(index, Eigen::Vector2d::Zero(), R, H_R, H_L);
  if (options_.exact_recovery) {
    const Eigen::Matrix3d P_RR = exact_.P().topLeftCorner<3, 3>();
    exact_.Append(l, G_R, G_R * P_RR * G_R.transpose() + G_z * R * G_z.transpose());
  }
  const std::size_t before = active_.size();
  Sparsify();
  if (options_.exact_recovery && active_.size() != before) RecoverExactly();
  return index;
}

void SeifSlam::Sparsify() {
  const auto limit = static_cast<std::size_t>(options_.max_active_landmarks);
  if (options_.max_active_landmarks <= 0 || active_.size() <= limit) return;
  // The landmarks seen longest ago leave the active set (m₀); the rest stay (m⁺).
  std::vector<int> order = active_;
  std::stable_sort(order.begin(), order.end(), [this](int a, int b) {
    return last_seen_[static_cast<std::size_t>(a)] > last_seen_[static_cast<std::size_t>(b)];
  });
  const std::vector<int> kept(order.begin(), order.begin() + static_cast<std::ptrdiff_t>(limit));
  const std::vector<int> dropped(order.begin() + static_cast<std::ptrdiff_t>(limit), order.end());
  Blocks B{-1};
  B.insert(B.end(), kept.begin(), kept.end());
  B.insert(B.end(), dropped.begin(), dropped.end());
  std::vector<int> sizes;
  for (int b : B) sizes.push_back(BlockSize(b));
  std::vector<int> m0_blocks(dropped.size());
  std::iota(m0_blocks.begin(), m0_blocks.end(), static_cast<int>(1 + kept.size()));
  std::vector<int> x_m0_blocks{0};
  x_m0_blocks.insert(x_m0_blocks.end(), m0_blocks.begin(), m0_blocks.end());
  const std::vector<int> m0 = Positions(sizes, m0_blocks);
  const std::vector<int> x_m0 = Positions(sizes, x_m0_blocks);
  const std::vector<int> x{0, 1, 2};
  // Ω̃ = Ω − T(m₀) + T(x, m₀) − T(x) on [x, m⁺, m₀] (Thrun et al. 2004, eq. 35).
  const Eigen::MatrixXd D = Gather(B);
  Eigen::MatrixXd delta = -SchurTerm(D, m0) + SchurTerm(D, x_m0) - SchurTerm(D, x);
  // Ω̃ has no robot–m₀ links; the rounding left of them is dropped.
  for (int r : m0) {
    delta.block<3, 1>(0, r) = -D.block<3, 1>(0, r);
    delta.block<1, 3>(r, 0) = -D.block<1, 3>(r, 0);
  }
  AddToXi(B, delta * GatherMean(B));
  for (int j : dropped) is_active_[static_cast<std::size_t>(j)] = 0;
  active_ = kept;
  ScatterAdd(B, delta);
  for (int j : dropped) rl_[static_cast<std::size_t>(j)].setZero();
}

void SeifSlam::RelaxBlock(int block) {
  if (block < 0) {
    Eigen::Vector3d rhs = xi_.head<3>();
    for (int j : active_) rhs -= rl_[static_cast<std::size_t>(j)] * mu_.segment<2>(3 + 2 * j);
    SetRobotMean(rr_.ldlt().solve(rhs));
    return;
  }
  const auto j = static_cast<std::size_t>(block);
  Eigen::Vector2d rhs = xi_.segment<2>(3 + 2 * block);
  if (is_active_[j]) rhs -= rl_[j].transpose() * mu_.head<3>();
  for (const auto& [other, link] : links_[j]) rhs -= link * mu_.segment<2>(3 + 2 * other);
  mu_.segment<2>(3 + 2 * block) = ll_[j].ldlt().solve(rhs);
}

void SeifSlam::RelaxAfterUpdate() {
  RelaxBlock(-1);
  for (int j : active_) RelaxBlock(j);
  const int n = num_landmarks();
  for (int k = 0; k < std::min(options_.relaxation_landmarks, n); ++k) {
    relax_next_ = relax_next_ % n;
    RelaxBlock(relax_next_++);
  }
  RelaxBlock(-1);
}

void SeifSlam::Relax(int sweeps) {
  for (int s = 0; s < sweeps; ++s) {
    RelaxBlock(-1);
    for (int j = 0; j < num_landmarks(); ++j) RelaxBlock(j);
  }
}

void SeifSlam::RecoverExactly() {
  const Eigen::MatrixXd omega = information_matrix();
  const auto dim = omega.rows();
  const Eigen::LLT<Eigen::MatrixXd> llt(omega);
  const Eigen::VectorXd mu = llt.solve(xi_);
  mu_.tail(dim - 3) = mu.tail(dim - 3);
  exact_.P().topLeftCorner(dim, dim) = llt.solve(Eigen::MatrixXd::Identity(dim, dim));
  SetRobotMean(mu.head<3>());
}

SeifSlam::Blocks SeifSlam::MarkovBlanket(const Blocks& wanted) const {
  Blocks B = wanted;
  auto add = [&B](int b) {
    if (std::find(B.begin(), B.end(), b) == B.end()) B.push_back(b);
  };
  for (int w : wanted) {
    if (w < 0) {
      for (int j : active_) add(j);
      continue;
    }
    if (is_active_[static_cast<std::size_t>(w)]) add(-1);
    for (const auto& [other, link] : links_[static_cast<std::size_t>(w)]) add(other);
  }
  return B;
}

Eigen::MatrixXd SeifSlam::Covariance(const Blocks& wanted) const {
  int n = 0;
  for (int b : wanted) n += BlockSize(b);
  if (options_.exact_recovery) {
    std::vector<int> rows;
    for (int b : wanted) {
      for (int r = 0; r < BlockSize(b); ++r) rows.push_back(Offset(b) + r);
    }
    return exact_.Gather(rows);
  }
  // The wanted blocks come first in their blanket.
  const Eigen::MatrixXd D = Gather(MarkovBlanket(wanted));
  const Eigen::LLT<Eigen::MatrixXd> llt(D);
  Eigen::MatrixXd E = Eigen::MatrixXd::Zero(D.rows(), n);
  E.topRows(n).setIdentity();
  return llt.solve(E).topRows(n);
}

Eigen::Matrix3d SeifSlam::pose_covariance() const { return Covariance({-1}); }

Eigen::Matrix2d SeifSlam::landmark_covariance(int i) const { return Covariance({i}); }

Eigen::MatrixXd SeifSlam::JointLandmarkCovariance(const std::vector<int>& landmarks) const {
  return Covariance(landmarks);
}

void SeifSlam::ComputeJointInnovation(const std::vector<int>& landmarks,
                                      const std::vector<Eigen::Vector2d>& z,
                                      const std::vector<Eigen::Matrix2d>& R,
                                      Eigen::VectorXd* nu,
                                      Eigen::MatrixXd* S) const {
  const SlamModel& model = *options_.model;
  const auto m = static_cast<Eigen::Index>(landmarks.size());
  Blocks wanted{-1};
  wanted.insert(wanted.end(), landmarks.begin(), landmarks.end());
  const Eigen::MatrixXd P = Covariance(wanted);
  Eigen::MatrixXd H = Eigen::MatrixXd::Zero(2 * m, 3 + 2 * m);
  nu->resize(2 * m);
  for (Eigen::Index a = 0; a < m; ++a) {
    const auto ua = static_cast<std::size_t>(a);
    Eigen::Matrix<double, 2, 3> H_R;
    Eigen::Matrix2d H_L;
    const Eigen::Vector2d h =
        model.Observe(mu_.head<3>(), mu_.segment<2>(3 + 2 * landmarks[ua]), &H_R, &H_L);
    nu->segment<2>(2 * a) = model.MeasurementDifference(z[ua], h);
    H.block<2, 3>(2 * a, 0) = H_R;
    H.block<2, 2>(2 * a, 3 + 2 * a) = H_L;
  }
  *S = H * P * H.transpose();
  for (Eigen::Index a = 0; a < m; ++a)
    S->block<2, 2>(2 * a, 2 * a) += R[static_cast<std::size_t>(a)];
}

void SeifSlam::ComputeInnovations(int landmark,
                                  const std::vector<Eigen::Vector2d>& z,
                                  const std::vector<Eigen::Matrix2d>& R,
                                  std::vector<Innovation>* out) const {
  // ComputeJointInnovation's arithmetic for one pair, with the local
  // recovery of [robot, landmark] done once for all observations.
  out->resize(z.size());
  if (z.empty()) return;
  const SlamModel& model = *options_.model;
  const Eigen::MatrixXd P = Covariance({-1, landmark});
  Eigen::Matrix<double, 2, 3> H_R;
  Eigen::Matrix2d H_L;
  const Eigen::Vector2d h =
      model.Observe(mu_.head<3>(), mu_.segment<2>(Offset(landmark)), &H_R, &H_L);
  Eigen::MatrixXd H(2, 5);
  H << H_R, H_L;
  const Eigen::MatrixXd S_state = H * P * H.transpose();  // S without R.
  for (std::size_t i = 0; i < z.size(); ++i) {
    Innovation& innovation = (*out)[i];
    innovation.nu = model.MeasurementDifference(z[i], h);
    innovation.S = S_state + R[i];
    innovation.mahalanobis2 = innovation.nu.dot(innovation.S.ldlt().solve(innovation.nu));
  }
}

SeifSlam::Innovation SeifSlam::ComputeInnovation(int landmark,
                                                 const Eigen::Vector2d& z,
                                                 const Eigen::Matrix2d& R) const {
  Eigen::VectorXd nu;
  Eigen::MatrixXd S;
  ComputeJointInnovation({landmark}, {z}, {R}, &nu, &S);
  Innovation out;
  out.nu = nu;
  out.S = S;
  out.mahalanobis2 = out.nu.dot(out.S.ldlt().solve(out.nu));
  return out;
}

void SeifSlam::RemoveLandmark(int index) {
  // Marginalise it out over its Markov blanket (a Schur complement), then
  // renumber the later landmarks.
  const auto j = static_cast<std::size_t>(index);
  Blocks B{index};
  const Blocks blanket = MarkovBlanket({index});
  B.insert(B.end(), blanket.begin() + 1, blanket.end());
  const Eigen::MatrixXd D = Gather(B);
  const Eigen::LDLT<Eigen::Matrix2d> ldlt(D.topLeftCorner<2, 2>());
  const auto rest = D.rows() - 2;
  const Eigen::MatrixXd cross = D.bottomLeftCorner(rest, 2);
  Eigen::MatrixXd delta = Eigen::MatrixXd::Zero(D.rows(), D.cols());
  delta.bottomRightCorner(rest, rest) = -cross * ldlt.solve(cross.transpose());
  Eigen::VectorXd xi_delta = Eigen::VectorXd::Zero(D.rows());
  xi_delta.tail(rest) = -cross * ldlt.solve(xi_.segment<2>(3 + 2 * index));
  AddToXi(B, xi_delta);
  ScatterAdd(B, delta);
  for (const auto& [other, link] : links_[j]) {
    auto& list = links_[static_cast<std::size_t>(other)];
    list.erase(std::remove_if(
                   list.begin(), list.end(), [index](const auto& e) { return e.first == index; }),
               list.end());
  }
  rl_.erase(rl_.begin() + index);
  ll_.erase(ll_.begin() + index);
  links_.erase(links_.begin() + index);
  is_active_.erase(is_active_.begin() + index);
  last_seen_.erase(last_seen_.begin() + index);
  for (auto& list : links_) {
    for (auto& e : list) e.first -= e.first > index ? 1 : 0;
  }
  active_.erase(std::remove(active_.begin(), active_.end(), index), active_.end());
  for (int& a : active_) a -= a > index ? 1 : 0;
  EraseLandmarkRows(&mu_, index);
  EraseLandmarkRows(&xi_, index);
  if (options_.exact_recovery) exact_.Remove(index);
  Sparsify();
  if (options_.exact_recovery) RecoverExactly();
}

bool SeifSlam::IsFinite() const {
  return mu_.allFinite() && xi_.allFinite() && rr_.allFinite() &&
         (!options_.exact_recovery || exact_.IsFinite());
}

}  // namespace fullslam
