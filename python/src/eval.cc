// python/src/eval.cc: evaluation against ground truth (eval/metrics.h,
// eval/trajectory_eval.h) on numpy trajectories, and NEES.
// A trajectory is an (N, k) array of rows: k = 3 (t, x, y) positions,
// k = 4 (t, x, y, θ) planar poses, k = 8 (t, tx, ty, tz, qx, qy, qz, qw) TUM
// poses. Pairing by time, alignment and the figures are the library's.
// Association decisions are scored as eval/association_score.h defines it.
#include <cmath>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include <pybind11/eigen.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>
#include <Eigen/Cholesky>

#include "common.h"
#include "fullslam/eval/association_score.h"
#include "fullslam/eval/metrics.h"
#include "fullslam/eval/trajectory_eval.h"
#include "fullslam/geometry/pose2.h"
#include "options.h"

namespace fullslam::python {
namespace {

using Rows = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;

std::vector<TimedPose> PosesFrom(const Rows& rows, const std::string& what, bool need_rotation) {
  const auto k = rows.cols();
  if (k != 4 && k != 8 && (need_rotation || k != 3)) {
    ThrowInvalid(what + ": expected rows of " +
                 (need_rotation ? std::string("") : std::string("(t, x, y), ")) +
                 "(t, x, y, theta) or (t, tx, ty, tz, qx, qy, qz, qw); got " + std::to_string(k) +
                 " columns");
  }
  std::vector<TimedPose> poses;
  poses.reserve(static_cast<std::size_t>(rows.rows()));
  for (Eigen::Index i = 0; i < rows.rows(); ++i) {
    if (k == 4) {
      poses.push_back(TimedPose2d(rows(i, 0), rows(i, 1), rows(i, 2), rows(i, 3)));
      continue;
    }
    TimedPose p;
    p.time_s = rows(i, 0);
    p.translation = Eigen::Vector3d(rows(i, 1), rows(i, 2), k == 8 ? rows(i, 3) : 0.0);
    if (k == 8) {
      const Eigen::Quaterniond q(rows(i, 7), rows(i, 4), rows(i, 5), rows(i, 6));
      if (!(q.norm() > 1e-12))
        ThrowInvalid(what + ": row " + std::to_string(i) + ": zero quaternion");
      p.rotation = q.normalized();
    }
    poses.push_back(p);
  }
  return poses;
}

std::vector<TimedPosition> PositionsFrom(const Rows& rows, const std::string& what) {
  std::vector<TimedPosition> positions;
  for (const TimedPose& p : PosesFrom(rows, what, false)) {
    positions.push_back({p.time_s, p.translation});
  }
  return positions;
}

PairingOptions Pairing(double max_dt_s, double max_gap_s) {
  PairingOptions pairing;
  pairing.max_dt_s = max_dt_s;
  pairing.max_gap_s = max_gap_s;
  ThrowIfError(pairing.Validate());
  return pairing;
}

std::vector<Eigen::Vector3d> Points(const Rows& rows, const std::string& what) {
  if (rows.cols() != 2 && rows.cols() != 3)
    ThrowInvalid(what + ": expected (N, 2) or (N, 3) points");
  std::vector<Eigen::Vector3d> points;
  for (Eigen::Index i = 0; i < rows.rows(); ++i) {
    points.emplace_back(rows(i, 0), rows(i, 1), rows.cols() == 3 ? rows(i, 2) : 0.0);
  }
  return points;
}

double Nees(const Eigen::VectorXd& e, const Eigen::MatrixXd& covariance) {
  if (covariance.rows() != e.size() || covariance.cols() != e.size()) {
    ThrowInvalid("nees: the covariance must be " + std::to_string(e.size()) + "x" +
                 std::to_string(e.size()));
  }
  const Eigen::LLT<Eigen::MatrixXd> llt(covariance);
  if (!e.allFinite() || llt.info() != Eigen::Success) {
    ThrowInvalid("nees: the error must be finite and the covariance positive definite");
  }
  return e.dot(llt.solve(e));
}

void BindStats(py::module_& m) {
  py::class_<ErrorStats>(m, "ErrorStats", "count, rmse, mean, median, p90 (type 7), max.")
      .def_readonly("count", &ErrorStats::count)
      .def_readonly("rmse", &ErrorStats::rmse)
      .def_readonly("mean", &ErrorStats::mean)
      .def_readonly("median", &ErrorStats::median)
      .def_readonly("p90", &ErrorStats::p90)
      .def_readonly("max", &ErrorStats::max)
      .def("to_json", &ErrorStats::ToJson)
      .def("__repr__", &ErrorStats::ToJson);
  py::class_<RobustAte>(m, "RobustAte", "ATE with the reference's blunders rejected.")
      .def_readonly("kept", &RobustAte::kept)
      .def_readonly("rejected", &RobustAte::rejected)
      .def_readonly("threshold", &RobustAte::threshold)
      .def_readonly("converged", &RobustAte::converged)
      .def_readonly("rule", &RobustAte::rule);
  py::class_<AteStats, ErrorStats>(m, "AteStats", "An ATE: the error figures after the fit.")
      .def_readonly("unpaired", &AteStats::unpaired)
      .def_readonly("robust", &AteStats::robust)
      .def("to_json", &AteStats::ToJson);
  py::class_<RpeStats>(m, "RpeStats")
      .def_readonly("translation", &RpeStats::translation, "[m] per `delta` frames.")
      .def_readonly("rotation", &RpeStats::rotation, "[rad].");
  py::class_<Alignment>(m, "Alignment", "x_gt ≈ scale · R x_est + t.")
      .def_readonly("rotation", &Alignment::rotation)
      .def_readonly("translation", &Alignment::translation)
      .def_readonly("scale", &Alignment::scale)
      .def("apply", &Alignment::Apply, py::arg("p"));
  py::class_<MonteCarloSummary>(m, "MonteCarloSummary", "Per step average NEES/NIS over runs.")
      .def_readonly("average", &MonteCarloSummary::average)
      .def_readonly("runs", &MonteCarloSummary::runs)
      .def_readonly("lower", &MonteCarloSummary::lower)
      .def_readonly("upper", &MonteCarloSummary::upper)
      .def_readonly("fraction_inside", &MonteCarloSummary::fraction_inside)
      .def_readonly("overall_average", &MonteCarloSummary::overall_average);
  py::class_<TrajectoryEvaluation>(m, "TrajectoryEvaluation", "What `fullslam eval` reports.")
      .def_property_readonly("align",
                             [](const TrajectoryEvaluation& e) { return ToString(e.align); })
      .def_readonly("scale", &TrajectoryEvaluation::scale)
      .def_readonly("ate", &TrajectoryEvaluation::ate)
      .def_readonly("rpe", &TrajectoryEvaluation::rpe)
      .def_readonly("rpe_unavailable", &TrajectoryEvaluation::rpe_unavailable)
      .def("to_json", &TrajectoryEvaluation::ToJson);
}

void BindTrajectoryMetrics(py::module_& m) {
  m.def(
      "align",
      [](const Rows& estimate, const Rows& truth, const std::string& mode) {
        return Unwrap(Align(Points(estimate, "estimate"),
                            Points(truth, "truth"),
                            Unwrap(AlignModeFromString(mode))));
      },
      py::arg("estimate"),
      py::arg("truth"),
      py::arg("mode") = "se2",
      "Umeyama alignment of paired points: \"none\", \"se2\", \"se3\" or \"sim3\".");
  m.def(
      "absolute_trajectory_error",
      [](const Rows& estimate,
         const Rows& reference,
         const std::string& align,
         double max_dt_s,
         double max_gap_s,
         const std::optional<double>& reject_k) {
        AteOptions options;
        options.align = Unwrap(AlignModeFromString(align));
        options.pairing = Pairing(max_dt_s, max_gap_s);
        if (reject_k) {
          options.rejection = RejectionOptions();
          options.rejection->k = *reject_k;
          ThrowIfError(options.rejection->Validate());
        }
        return Unwrap(AbsoluteTrajectoryError(
            PositionsFrom(estimate, "estimate"), PositionsFrom(reference, "reference"), options));
      },
      py::arg("estimate"),
      py::arg("reference"),
      py::arg("align") = "se2",
      py::arg("max_dt_s") = PairingOptions().max_dt_s,
      py::arg("max_gap_s") = PairingOptions().max_gap_s,
      py::arg("reject_k") = py::none(),
      "ATE of the positions paired by time (nearest within max_dt_s, else interpolated\n"
      "across gaps up to max_gap_s) after the alignment; reject_k: blunder rejection.");
  m.def(
      "relative_pose_error",
      [](const Rows& estimate, const Rows& truth, int delta, double max_dt_s, double max_gap_s) {
        if (delta < 1) ThrowInvalid("relative_pose_error: delta must be >= 1");
        return Unwrap(RelativePoseError(PosesFrom(estimate, "estimate", true),
                                        PosesFrom(truth, "truth", true),
                                        delta,
                                        Pairing(max_dt_s, max_gap_s)));
      },
      py::arg("estimate"),
      py::arg("truth"),
      py::arg("delta") = 1,
      py::arg("max_dt_s") = PairingOptions().max_dt_s,
      py::arg("max_gap_s") = PairingOptions().max_gap_s,
      "RPE over `delta` frames (needs no alignment).");
  m.def(
      "evaluate_trajectory",
      [](const Rows& estimate,
         const Rows& truth,
         const std::optional<std::string>& align,
         int rpe_delta) {
        TrajectoryEvalOptions options;
        if (align) options.align = Unwrap(AlignModeFromString(*align));
        options.rpe_delta = rpe_delta;
        return Unwrap(EvaluateTrajectory(
            PosesFrom(estimate, "estimate", false), PosesFrom(truth, "truth", false), options));
      },
      py::arg("estimate"),
      py::arg("truth"),
      py::arg("align") = py::none(),
      py::arg("rpe_delta") = 1,
      "ATE and RPE as `fullslam eval` reports them (align None: SE3 off the plane, else SE2).");
  m.def(
      "read_trajectory",
      [](const std::string& path) {
        const std::vector<TimedPose> poses = Unwrap(ReadTrajectoryFile(path));
        Rows rows(static_cast<Eigen::Index>(poses.size()), 8);
        for (std::size_t i = 0; i < poses.size(); ++i) {
          const TimedPose& p = poses[i];
          rows.row(static_cast<Eigen::Index>(i)) << p.time_s, p.translation.x(), p.translation.y(),
              p.translation.z(), p.rotation.x(), p.rotation.y(), p.rotation.z(), p.rotation.w();
        }
        return rows;
      },
      py::arg("path"),
      "A TUM file (or a .g2o's poses, time = id) as rows (t, tx .. qw).");
}

void BindConsistency(py::module_& m) {
  m.def("nees",
        &Nees,
        py::arg("error"),
        py::arg("covariance"),
        "eᵀ Σ⁻¹ e (normalised estimation error squared).");
  m.def(
      "pose2_nees",
      [](const Pose2& estimate, const Pose2& truth, const Eigen::Matrix3d& cov) {
        return Nees(estimate.Minus(truth), cov);
      },
      py::arg("estimate"),
      py::arg("truth"),
      py::arg("covariance"),
      "NEES of a Pose2 estimate: e = estimate ⊟ truth (as `fullslam consistency`).");
  m.def(
      "chi_square_bounds",
      [](int dof, int runs, double probability) {
        if (dof < 1 || runs < 1 || !(probability > 0.0 && probability < 1.0)) {
          ThrowInvalid("chi_square_bounds: dof, runs >= 1 and 0 < probability < 1");
        }
        return ChiSquareBounds(dof, runs, probability);
      },
      py::arg("dof"),
      py::arg("runs"),
      py::arg("probability") = 0.95,
      "Two-sided bounds of the average of `runs` χ²(dof) values.");
  m.def(
      "summarize_monte_carlo",
      [](const std::vector<std::vector<double>>& series, int dof, double probability) {
        if (dof < 1 || series.empty() || !(probability > 0.0 && probability < 1.0)) {
          ThrowInvalid("summarize_monte_carlo: at least one run, dof >= 1, 0 < probability < 1");
        }
        return SummarizeMonteCarlo(series, dof, probability);
      },
      py::arg("series"),
      py::arg("dof"),
      py::arg("probability") = 0.95,
      "series[r][k]: run r, step k; per-step averages against their χ² bounds.");
  m.def("summarize", &Summarize, py::arg("errors"), "ErrorStats of a list of errors.");
}

void BindAssociationScore(py::module_& m) {
  using S = AssociationScore;
  py::class_<S>(m, "AssociationScore", "eval/association_score.h: decisions against true ids.")
      .def_readonly("precision", &S::precision)
      .def_readonly("recall", &S::recall)
      .def_readonly("observations", &S::observations)
      .def_readonly("assigned", &S::assigned)
      .def_readonly("correct", &S::correct)
      .def_readonly("of_true", &S::of_true)
      .def_readonly("recalled", &S::recalled)
      .def_readonly("landmarks", &S::landmarks)
      .def_readonly("true_landmarks", &S::true_landmarks)
      .def("__repr__", [](const S& s) { return s.ToJson(); });
  m.def(
      "score_association",
      [](const std::vector<std::pair<int, std::optional<long long>>>& observations) {
        std::vector<AssignedObservation> in;
        in.reserve(observations.size());
        for (const auto& [true_id, landmark] : observations) in.push_back({true_id, landmark});
        return ScoreAssociation(in);
      },
      py::arg("observations"),
      "Precision and recall of (true_id, landmark or None) pairs, one per\n"
      "observation (true_id -1: a false detection; -2: unknown, not scored);\n"
      "None when no observation has a true id.");
}

}  // namespace

void BindEval(py::module_& m) {
  BindStats(m);
  BindTrajectoryMetrics(m);
  BindConsistency(m);
  BindAssociationScore(m);
}

}  // namespace fullslam::python
