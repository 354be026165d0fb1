// python/src/estimators.cc: the online estimators — EkfSlam (the filter of
// ekf/ekf_slam.h), EkfFrontEnd (frontend/ekf_frontend.h: predict, associate,
// correct, record by record) and OnlineSlam (slam/online_slam.h: the front
// end plus a graph solved every solve_every poses). The library takes
// landmark indices and noise matrices on trust; they are checked here.
#include <optional>
#include <string>
#include <tuple>
#include <utility>
#include <vector>

#include <pybind11/eigen.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include "common.h"
#include "fullslam/ekf/ekf_slam.h"
#include "fullslam/estimators/estimator_factory.h"
#include "fullslam/eval/association_score.h"
#include "fullslam/frontend/ekf_frontend.h"
#include "fullslam/slam/graph_association.h"
#include "fullslam/slam/online_slam.h"
#include "graph_convert.h"
#include "options.h"

namespace fullslam::python {
namespace {

int CheckLandmark(const EkfSlam& ekf, int i) {
  if (i < 0 || i >= ekf.num_landmarks()) {
    throw py::index_error("landmark index " + std::to_string(i) + " out of range (" +
                          std::to_string(ekf.num_landmarks()) + " landmarks)");
  }
  return i;
}

void CheckNoise(const Eigen::MatrixXd& covariance, bool definite, const std::string& what) {
  ThrowIfError(CheckNoiseCovariance(covariance, definite, what));
}

// (t, x, y, θ) rows of 2D poses given as TimedPose (rotation about z).
Eigen::MatrixXd PoseRows(const std::vector<TimedPose>& poses) {
  Eigen::MatrixXd rows(static_cast<Eigen::Index>(poses.size()), 4);
  for (std::size_t i = 0; i < poses.size(); ++i) {
    const TimedPose& p = poses[i];
    const Eigen::Vector3d x = p.rotation.toRotationMatrix().col(0);
    rows.row(static_cast<Eigen::Index>(i)) << p.time_s, p.translation.x(), p.translation.y(),
        std::atan2(x.y(), x.x());
  }
  return rows;
}

void BindEkfSlam(py::module_& m) {
  using Innovation = EkfSlam::Innovation;
  py::class_<Innovation>(m, "Innovation", "ν = z − h(x̂) (bearing wrapped), S, νᵀS⁻¹ν.")
      .def_readonly("nu", &Innovation::nu)
      .def_readonly("S", &Innovation::S)
      .def_readonly("mahalanobis2", &Innovation::mahalanobis2);
  py::class_<EkfSlam>(m,
                      "EkfSlam",
                      "EKF-SLAM: state [x, y, θ, L1 ... Ln], covariance P; First-Estimates\n"
                      "Jacobians (fej) on by default. Observations z = (range, bearing).")
      .def(py::init([](const Pose2& start, const Eigen::Matrix3d& covariance, bool fej) {
             CheckNoise(covariance, false, "start covariance");
             EkfSlam::Options options;
             options.fej = fej;
             return EkfSlam(start, covariance, options);
           }),
           py::arg("start") = Pose2(),
           py::arg("start_covariance") = Eigen::Matrix3d::Zero().eval(),
           py::arg("fej") = true)
      .def(
          "predict_odometry",
          [](EkfSlam& e, const Pose2& u, const Eigen::Matrix3d& Q) {
            CheckNoise(Q, false, "Q");
            e.PredictOdometry(u, Q);
          },
          py::arg("increment"),
          py::arg("Q"),
          "x_R ← x_R ⊕ u, u in the robot frame.")
      .def(
          "predict_velocity",
          [](EkfSlam& e, double v, double w, double dt, double vv, double vw) {
            CheckNoise(
                Eigen::Vector2d(vv, vw).asDiagonal().toDenseMatrix(), false, "velocity variances");
            e.PredictVelocity(v, w, dt, vv, vw);
          },
          py::arg("v"),
          py::arg("omega"),
          py::arg("dt"),
          py::arg("var_v"),
          py::arg("var_omega"))
      .def("begin_scan", &EkfSlam::BeginScan, "Marks a scan's start (FEJ linearises there).")
      .def(
          "compute_innovation",
          [](const EkfSlam& e, int i, const Eigen::Vector2d& z, const Eigen::Matrix2d& R) {
            CheckNoise(R, true, "R");
            return e.ComputeInnovation(CheckLandmark(e, i), z, R);
          },
          py::arg("landmark"),
          py::arg("z"),
          py::arg("R"))
      .def(
          "update",
          [](EkfSlam& e, int i, const Eigen::Vector2d& z, const Eigen::Matrix2d& R) {
            CheckNoise(R, true, "R");
            return e.Update(CheckLandmark(e, i), z, R);
          },
          py::arg("landmark"),
          py::arg("z"),
          py::arg("R"),
          "One correction; returns its innovation.")
      .def(
          "add_landmark",
          [](EkfSlam& e, const Eigen::Vector2d& z, const Eigen::Matrix2d& R) {
            CheckNoise(R, true, "R");
            return e.AddLandmark(z, R);
          },
          py::arg("z"),
          py::arg("R"),
          "Appends a landmark from z; returns its index.")
      .def(
          "remove_landmark",
          [](EkfSlam& e, int i) { e.RemoveLandmark(CheckLandmark(e, i)); },
          py::arg("index"))
      .def_property_readonly("pose", &EkfSlam::pose)
      .def_property_readonly("pose_covariance", &EkfSlam::pose_covariance)
      .def_property_readonly("num_landmarks", &EkfSlam::num_landmarks)
      .def(
          "landmark",
          [](const EkfSlam& e, int i) { return e.landmark(CheckLandmark(e, i)); },
          py::arg("index"))
      .def(
          "landmark_covariance",
          [](const EkfSlam& e, int i) { return e.landmark_covariance(CheckLandmark(e, i)); },
          py::arg("index"))
      .def_property_readonly("state", &EkfSlam::state)
      .def_property_readonly("covariance", &EkfSlam::covariance)
      .def("is_finite", &EkfSlam::IsFinite);
}

void BindFrontEndOptions(py::module_& m) {
  py::class_<AssociationOptions>(m, "AssociationOptions", "Association gates (association.h).")
      .def(py::init([](const py::kwargs& kw) { return NewFromKwargs<AssociationOptions>(kw); }))
      .def_readwrite("gate_probability", &AssociationOptions::gate_probability)
      .def_readwrite("new_landmark_probability", &AssociationOptions::new_landmark_probability)
      .def_readwrite("jcbb_node_budget", &AssociationOptions::jcbb_node_budget)
      .def_readwrite("unmapped_density", &AssociationOptions::unmapped_density)
      .def_readwrite("support_ratio", &AssociationOptions::support_ratio)
      .def_readwrite("max_joint_observations", &AssociationOptions::max_joint_observations)
      .def_readwrite("mutual_exclusion", &AssociationOptions::mutual_exclusion)
      .def("__repr__", &OptionsRepr);
  using O = EkfFrontEnd::Options;
  py::class_<O>(m, "EkfFrontEndOptions", "EkfFrontEnd::Options: the same names and defaults.")
      .def(py::init([](const py::kwargs& kw) { return NewFromKwargs<O>(kw); }))
      .def_property(
          "association",
          [](const O& o) { return std::string(ToString(o.association)); },
          [](O& o, const std::string& name) {
            o.association = Unwrap(AssociationMethodFromString(name));
          },
          "\"known\" (the log's true ids), \"nn\" or \"jcbb\".")
      .def_readwrite("gates", &O::gates)
      .def_property(
          "fej",
          [](const O& o) { return o.estimator.ekf.fej; },
          [](O& o, bool fej) { o.estimator.ekf.fej = fej; },
          "First-Estimates Jacobians (of the EKF).")
      .def_property(
          "estimator",
          [](const O& o) { return std::string(ToString(o.estimator.kind)); },
          [](O& o, const std::string& name) {
            o.estimator.kind = Unwrap(EstimatorKindFromString(name));
          },
          "Which filter drives the front end: \"ekf\", \"ukf\", \"eif\", \"seif\" or "
          "\"fastslam2\" (each with its library defaults).")
      .def_readwrite("confirm_sightings", &O::confirm_sightings)
      .def_readwrite("confirm_window_scans", &O::confirm_window_scans)
      .def_readwrite("batch_update", &O::batch_update)
      .def_readwrite("max_new_landmarks_per_scan", &O::max_new_landmarks_per_scan)
      .def_readwrite("start_covariance", &O::start_covariance)
      .def("__repr__", &OptionsRepr);
}

void BindFrontEnd(py::module_& m) {
  using F = EkfFrontEnd;
  py::class_<F::PoseEstimate>(m, "PoseEstimate")
      .def_readonly("time_s", &F::PoseEstimate::time_s)
      .def_readonly("pose", &F::PoseEstimate::pose)
      .def_readonly("covariance", &F::PoseEstimate::covariance);
  py::class_<F::Landmark>(m, "FrontEndLandmark")
      .def_readonly("id", &F::Landmark::id)
      .def_readonly("true_id", &F::Landmark::true_id)
      .def_readonly("confirmed", &F::Landmark::confirmed)
      .def_readonly("sightings", &F::Landmark::sightings);
  py::class_<F>(m, "EkfFrontEnd", "The incremental EKF-SLAM front end over a sensor log.")
      .def(py::init([](const SensorLog& log, const py::object& options, const py::kwargs& kw) {
             F::Options o = options.is_none() ? F::Options() : options.cast<F::Options>();
             ApplyKwargs(py::cast(&o, py::return_value_policy::reference), kw, "EkfFrontEnd");
             return F(log, o);
           }),
           py::arg("log"),
           py::arg("options") = py::none())
      .def(
          "process",
          [](F& f, const LogRecord& r) { ThrowIfError(f.Process(r)); },
          py::arg("record"),
          "One record, in log order; an error names the step or scan.")
      .def(
          "run",
          [](F& f, const SensorLog& log) { ThrowIfError(WithoutGil([&] { return f.Run(log); })); },
          py::arg("log"))
      .def_property_readonly(
          "ekf",
          [](const F& f) {
            const auto* ekf = dynamic_cast<const EkfSlam*>(&f.estimator());
            if (ekf == nullptr) {
              throw py::value_error("the front end runs another estimator than the EKF");
            }
            return *ekf;
          },
          "A copy of the filter (the front end's estimator must be the EKF).")
      .def_property_readonly("landmarks", &F::landmarks)
      .def_property_readonly("trajectory", &F::trajectory)
      .def(
          "trajectory_array",
          [](const F& f) {
            Eigen::MatrixXd a(static_cast<Eigen::Index>(f.trajectory().size()), 4);
            for (std::size_t i = 0; i < f.trajectory().size(); ++i) {
              const auto& p = f.trajectory()[i];
              a.row(static_cast<Eigen::Index>(i)) << p.time_s, p.pose.x(), p.pose.y(),
                  p.pose.theta();
            }
            return a;
          },
          "Rows (t, x, y, θ).")
      .def(
          "final_assignments",
          [](const F& f) {
            std::vector<std::pair<int, std::optional<long long>>> out;
            for (const auto& a : FrontEndAssignments(f)) out.emplace_back(a.true_id, a.landmark);
            return out;
          },
          "(true_id, landmark id or None) per observation in log order: where each\n"
          "ended in the filter's map (a confirmed landmark); for score_association.")
      .def_property_readonly("num_confirmed", &F::num_confirmed)
      .def_property_readonly("notes", &F::notes);
}

// SightingReassociation::Options (slam/graph_association.h): the same
// names and defaults; the nested tests as their own classes.
void BindReassociationOptions(py::module_& m) {
  using R = SightingReassociation::Options;
  py::class_<R::Visibility>(m, "ReassociationVisibility", "Negative information (visibility).")
      .def(py::init([](const py::kwargs& kw) { return NewFromKwargs<R::Visibility>(kw); }))
      .def_readwrite("enabled", &R::Visibility::enabled)
      .def_readwrite("max_range", &R::Visibility::max_range)
      .def_readwrite("field_of_view", &R::Visibility::field_of_view, "Full width [rad].")
      .def_readwrite("detection_probability", &R::Visibility::detection_probability)
      .def_readwrite("significance", &R::Visibility::significance)
      .def_readwrite("window", &R::Visibility::window)
      .def("__repr__", &OptionsRepr);
  py::class_<R::Islands>(m, "ReassociationIslands", "The island test (a stretch after a gap).")
      .def(py::init([](const py::kwargs& kw) { return NewFromKwargs<R::Islands>(kw); }))
      .def_readwrite("enabled", &R::Islands::enabled)
      .def_readwrite("gap_heading_sigma", &R::Islands::gap_heading_sigma)
      .def_readwrite("min_objects", &R::Islands::min_objects)
      .def_readwrite("max_objects", &R::Islands::max_objects)
      .def_readwrite("min_sightings", &R::Islands::min_sightings)
      .def_readwrite("floor_sigma", &R::Islands::floor_sigma)
      .def_readwrite("max_candidates", &R::Islands::max_candidates)
      .def("__repr__", &OptionsRepr);
  py::class_<R::Split>(m, "ReassociationSplit", "The split test (a landmark blending two objects).")
      .def(py::init([](const py::kwargs& kw) { return NewFromKwargs<R::Split>(kw); }))
      .def_readwrite("enabled", &R::Split::enabled)
      .def_readwrite("min_pairs", &R::Split::min_pairs)
      .def_readwrite("separation_probability", &R::Split::separation_probability)
      .def_readwrite("min_separation_sigma", &R::Split::min_separation_sigma)
      .def_readwrite("fit_fraction", &R::Split::fit_fraction)
      .def_readwrite("floor_sigma", &R::Split::floor_sigma)
      .def("__repr__", &OptionsRepr);
  py::class_<R>(m, "ReassociationOptions", "Back-end sighting re-association after each solve.")
      .def(py::init([](const py::kwargs& kw) { return NewFromKwargs<R>(kw); }))
      .def_readwrite("enabled", &R::enabled)
      .def_readwrite("residual_significance", &R::residual_significance)
      .def_readwrite("gates", &R::gates)
      .def_readwrite("gating_radius", &R::gating_radius)
      .def_readwrite("visibility", &R::visibility)
      .def_readwrite("islands", &R::islands)
      .def_readwrite("split", &R::split)
      .def("__repr__", &OptionsRepr);
}

void BindOnlineSlam(py::module_& m) {
  BindReassociationOptions(m);
  using O = OnlineSlam::Options;
  py::class_<O>(m, "OnlineSlamOptions", "OnlineSlam::Options: the same names and defaults.")
      .def(py::init([](const py::kwargs& kw) { return NewFromKwargs<O>(kw); }))
      .def_readwrite("frontend", &O::frontend)
      .def_readwrite("solve_every", &O::solve_every)
      .def_readwrite("pose_per_motion", &O::pose_per_motion)
      .def_readwrite("poses_from_filter",
                     &O::poses_from_filter,
                     "New poses start at the newest estimate composed with the filter's motion.")
      .def_readwrite("keep_problem", &O::keep_problem)
      .def_readwrite(
          "pipeline", &O::pipeline, "run() runs the front end on a second thread (same results).")
      .def_readwrite("marginals", &O::marginals, "Newest pose's marginal at every solve.")
      .def_property(
          "landmark_robust",
          [](const O& o) { return o.landmark_robust; },
          [](O& o, const py::object& r) { o.landmark_robust = RobustLossFromObject(r); })
      .def_readwrite("merge", &O::merge)
      .def_readwrite("reassociation", &O::reassociation)
      .def_readwrite("association_every", &O::association_every)
      .def_readwrite("final_merge_rounds", &O::final_merge_rounds)
      .def("__repr__", &OptionsRepr);
  using R = OnlineSlam::SolveRecord;
  py::class_<R>(m, "SolveRecord", "One periodic (or the final) solve of OnlineSlam.")
      .def_readonly("step", &R::step)
      .def_readonly("log_time_s", &R::log_time_s)
      .def_readonly("poses", &R::poses)
      .def_readonly("landmarks", &R::landmarks)
      .def_readonly("summary", &R::summary)
      .def_readonly("newest_pose", &R::newest_pose)
      .def_readonly("newest_estimate", &R::newest_estimate)
      .def_readonly("newest_covariance", &R::newest_covariance);
  py::class_<OnlineSlam>(m,
                         "OnlineSlam",
                         "The EKF front end plus a pose–landmark graph solved every solve_every\n"
                         "poses. OnlineSlam(log, options=None, solver=None, **kwargs).")
      .def(py::init([](const SensorLog& log,
                       const py::object& options,
                       const py::object& solver,
                       const py::kwargs& kw) {
             O o = options.is_none() ? O() : options.cast<O>();
             ApplyKwargs(py::cast(&o, py::return_value_policy::reference), kw, "OnlineSlam");
             o.solver = Solving(solver.is_none() ? SolverOptions() : solver.cast<SolverOptions>());
             ThrowIfError(o.Validate());
             return std::make_unique<OnlineSlam>(log, o);
           }),
           py::arg("log"),
           py::arg("options") = py::none(),
           py::arg("solver") = py::none())
      .def(
          "process",
          [](OnlineSlam& s, const LogRecord& r) {
            ThrowIfError(WithoutGil([&] { return s.Process(r); }));
          },
          py::arg("record"))
      .def("finish", [](OnlineSlam& s) { ThrowIfError(WithoutGil([&] { return s.Finish(); })); })
      .def(
          "run",
          [](OnlineSlam& s, const SensorLog& log) {
            ThrowIfError(WithoutGil([&] { return s.Run(log); }));
          },
          py::arg("log"),
          "Every record, then finish() (the front end on a second thread with\n"
          "options.pipeline).")
      .def_property_readonly(
          "frontend_trajectory",
          [](const OnlineSlam& s) {
            std::vector<TimedPose> poses;
            for (const auto& p : s.frontend().trajectory()) {
              poses.push_back(TimedPose2d(p.time_s, p.pose.x(), p.pose.y(), p.pose.theta()));
            }
            return PoseRows(poses);
          },
          "The EKF's trajectory, rows (t, x, y, θ).")
      .def_property_readonly("graph", [](const OnlineSlam& s) { return Graph(s.mapper().graph()); })
      .def_property_readonly("solves", &OnlineSlam::solves)
      .def(
          "graph_trajectory",
          [](const OnlineSlam& s) { return PoseRows(s.GraphTrajectory()); },
          "The graph's trajectory, rows (t, x, y, θ).")
      .def("dead_reckoning", [](const OnlineSlam& s) { return PoseRows(s.DeadReckoning()); })
      .def("graph_landmarks", &OnlineSlam::GraphLandmarks)
      .def(
          "graph_assignments",
          [](const OnlineSlam& s) {
            std::vector<std::tuple<int, int, int, std::optional<int>>> out;
            for (const auto& a : s.GraphAssignments()) {
              out.emplace_back(a.scan, a.observation, a.true_id, a.landmark);
            }
            return out;
          },
          "(scan, observation, true_id, landmark id or None) per observation in log\n"
          "order: where each ended in the graph, after merges and re-association.")
      .def(
          "marginal",
          [](OnlineSlam& s, Key id) {
            return Unwrap(WithoutGil([&] { return s.mutable_mapper().Marginal(id); }));
          },
          py::arg("id"),
          "The graph's marginal covariance of a variable.")
      .def_property_readonly("landmark_id_offset", &OnlineSlam::landmark_id_offset);
}

}  // namespace

void BindEstimators(py::module_& m) {
  BindEkfSlam(m);
  BindFrontEndOptions(m);
  BindFrontEnd(m);
  BindOnlineSlam(m);
}

}  // namespace fullslam::python
