// python/src/mapper.cc: Mapper (backend/mapper.h), the back end for
// loop-closing pipelines: incremental add / solve, enable / disable,
// outlier methods, marginals and joint marginals as numpy arrays, landmark
// merging. Calls that may solve (solve(), and add_odometry / add_pose with
// solve_every) run without the GIL, as Optimizer.optimize does.
#include <memory>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include <pybind11/eigen.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include "common.h"
#include "fullslam/backend/mapper.h"
#include "fullslam/graph/custom_factor.h"
#include "graph_convert.h"
#include "options.h"

namespace fullslam::python {
namespace {

struct MapperOptions {
  SolverOptions solver;
  int solve_every = Mapper::Options().solve_every;
  bool keep_problem = Mapper::Options().keep_problem;
  Mapper::MergeOptions merge;
  Mapper::IncrementalOptions incremental;

  Mapper::Options ToLibrary() const {
    Mapper::Options o;
    o.solver = Solving(solver);
    o.solve_every = solve_every;
    o.keep_problem = keep_problem;
    o.merge = merge;
    o.incremental = incremental;
    return o;
  }
};

// Mapper(options=None, **kwargs): MapperOptions' names, and Optimizer's
// names for its `solver`.
MapperOptions MapperOptionsFrom(const py::object& options, const py::kwargs& kwargs) {
  if (!options.is_none() && !py::isinstance<MapperOptions>(options)) {
    throw py::type_error("Mapper: options must be a MapperOptions or None");
  }
  MapperOptions result = options.is_none() ? MapperOptions() : options.cast<MapperOptions>();
  py::kwargs own, solver;
  const py::object mapper_type = py::type::of<MapperOptions>();
  for (const auto& item : kwargs) {
    const std::string name = py::str(item.first);
    (py::hasattr(mapper_type, name.c_str()) ? own : solver)[item.first] = item.second;
  }
  ApplyKwargs(py::cast(&result, py::return_value_policy::reference), own, "Mapper");
  ApplyKwargs(py::cast(&result.solver, py::return_value_policy::reference), solver, "Mapper");
  ThrowIfError(result.ToLibrary().Validate());
  return result;
}

void BindMergeTypes(py::module_& m) {
  using Merge = Mapper::MergeOptions;
  py::class_<Merge>(m, "MergeOptions", "Landmark merging: the GraphSLAM correspondence test.")
      .def(py::init([](const py::kwargs& kwargs) { return NewFromKwargs<Merge>(kwargs); }))
      .def_readwrite("enabled", &Merge::enabled, "A merge pass after every successful solve.")
      .def_readwrite("significance", &Merge::significance, "α of the χ²(2) test.")
      .def_readwrite("gating_radius", &Merge::gating_radius, "[m] between estimates to test.")
      .def_readwrite("descriptor_tolerance", &Merge::descriptor_tolerance)
      .def("__repr__", &OptionsRepr);

  using Pass = Mapper::MergeSummary;
  py::class_<Pass>(m, "MergeSummary", "What one merge pass did.")
      .def_readonly("landmarks", &Pass::landmarks)
      .def_readonly("candidates", &Pass::candidates)
      .def_readonly("refused_covisible", &Pass::refused_covisible)
      .def_readonly("refused_descriptor", &Pass::refused_descriptor)
      .def_readonly("tested", &Pass::tested)
      .def_readonly("refused_chi2", &Pass::refused_chi2)
      .def_readonly("refused_by_bound", &Pass::refused_by_bound)
      .def_readonly("deferred", &Pass::deferred)
      .def_readonly("merged", &Pass::merged)
      .def_readonly("min_refused_d2", &Pass::min_refused_d2)
      .def_readonly("covariance_time_s", &Pass::covariance_time_s)
      .def_readonly("time_s", &Pass::time_s)
      .def_readonly("message", &Pass::message);

  using Record = Mapper::MergeRecord;
  py::class_<Record>(m, "MergeRecord", "One merge: `removed`'s sightings moved onto `kept`.")
      .def_readonly("kept", &Record::kept)
      .def_readonly("removed", &Record::removed)
      .def_readonly("d2", &Record::d2)
      .def_readonly("moved", &Record::moved)
      .def_readonly("copies", &Record::copies)
      .def_readonly("kept_shift", &Record::kept_shift)
      .def_readonly("undone", &Record::undone);

  using Incremental = Mapper::IncrementalOptions;
  py::class_<Incremental>(
      m,
      "IncrementalOptions",
      "Mapper.update(): a window solve (the new variables, the newest window_poses poses and\n"
      "the landmarks first seen from them), in full when new loop closures disagree with the\n"
      "estimate or the window's solution fails its χ² test (full_solve_probability), the graph\n"
      "changed, or full_every_poses poses were added (Mapper::IncrementalOptions).")
      .def(py::init([](const py::kwargs& kwargs) { return NewFromKwargs<Incremental>(kwargs); }))
      .def_readwrite(
          "enabled", &Incremental::enabled, "solve_every's scheduled solves are updates.")
      .def_readwrite("window_poses", &Incremental::window_poses, "The newest poses a window moves.")
      .def_readwrite("full_solve_probability", &Incremental::full_solve_probability)
      .def_readwrite("full_every_poses",
                     &Incremental::full_every_poses,
                     "A full solve after this many poses (0: only the rule).")
      .def("__repr__", &OptionsRepr);

  py::class_<MapperOptions>(m, "MapperOptions", "Mapper::Options: solver, solve_every, ...")
      .def(py::init([](const py::kwargs& kwargs) { return NewFromKwargs<MapperOptions>(kwargs); }))
      .def_readwrite("solver", &MapperOptions::solver, "OptimizerOptions of every solve.")
      .def_readwrite("solve_every",
                     &MapperOptions::solve_every,
                     "Solve by itself every this many new poses (0: only on solve()).")
      .def_readwrite("keep_problem",
                     &MapperOptions::keep_problem,
                     "Keep the Ceres problem between solves (False: rebuild each solve).")
      .def_readwrite("merge", &MapperOptions::merge, "Landmark merging (off by default).")
      .def_readwrite("incremental", &MapperOptions::incremental, "Incremental solving (update()).")
      .def("__repr__", &OptionsRepr);
}

Mapper MakeMapper(const py::object& options, const py::kwargs& kwargs) {
  Mapper mapper(MapperOptionsFrom(options, kwargs).ToLibrary());
  ThrowIfError(mapper.status());
  return mapper;
}

void BindMapperAdd(py::class_<Mapper>& c) {
  c.def(
       "add_pose",
       [](Mapper& m, Key id, const Pose2& p) {
         ThrowIfError(WithoutGil([&] { return m.AddPose(id, p); }));
       },
       py::arg("id"),
       py::arg("initial"),
       "Fails on a duplicate id or a non-finite value.")
      .def(
          "add_pose",
          [](Mapper& m, Key id, const Pose3& p) {
            ThrowIfError(WithoutGil([&] { return m.AddPose(id, p); }));
          },
          py::arg("id"),
          py::arg("initial"))
      .def(
          "add_point2",
          [](Mapper& m, Key id, const Eigen::Vector2d& p) { ThrowIfError(m.AddPoint2(id, p)); },
          py::arg("id"),
          py::arg("initial"))
      .def(
          "add_point3",
          [](Mapper& m, Key id, const Eigen::Vector3d& p) { ThrowIfError(m.AddPoint3(id, p)); },
          py::arg("id"),
          py::arg("initial"))
      .def(
          "add_variable",
          [](Mapper& m, const Variable& v) { ThrowIfError(m.AddVariable(v)); },
          py::arg("variable"))
      .def(
          "set_fixed",
          [](Mapper& m, Key id, bool fixed) { ThrowIfError(m.SetFixed(id, fixed)); },
          py::arg("id"),
          py::arg("fixed") = true,
          "Holds a variable constant or frees it.")
      .def(
          "add_factor",
          [](Mapper& m, const Factor& f) { return Unwrap(m.AddFactor(f)); },
          py::arg("factor"),
          "Any factor on variables already added; returns its id.")
      .def(
          "add_odometry",
          [](Mapper& m,
             Key a,
             Key b,
             const Pose2& z,
             const Eigen::Matrix3d& info,
             const std::optional<Pose2>& initial) {
            return Unwrap(WithoutGil([&] {
              return initial ? m.AddOdometry(a, b, z, info, *initial)
                             : m.AddOdometry(a, b, z, info);
            }));
          },
          py::arg("from_"),
          py::arg("to"),
          py::arg("z"),
          py::arg("information"),
          py::arg("initial") = py::none(),
          "Odometry from → to; a new `to` starts at `initial` if given (e.g. a front end's "
          "estimate), else at estimate(from) ⊕ z. Returns the factor id.")
      .def(
          "add_odometry",
          [](Mapper& m, Key a, Key b, const Pose3& z, const Matrix6d& info) {
            return Unwrap(WithoutGil([&] { return m.AddOdometry(a, b, z, info); }));
          },
          py::arg("from_"),
          py::arg("to"),
          py::arg("z"),
          py::arg("information"))
      .def(
          "add_loop_closure",
          [](Mapper& m,
             Key a,
             Key b,
             const Pose2& z,
             const Eigen::Matrix3d& info,
             const py::object& robust) {
            return Unwrap(m.AddLoopClosure(a, b, z, info, RobustLossFromObject(robust)));
          },
          py::arg("from_"),
          py::arg("to"),
          py::arg("z"),
          py::arg("information"),
          py::arg("robust") = py::none(),
          "A loop closure between two poses already added (the outlier method may reject it).")
      .def(
          "add_loop_closure",
          [](Mapper& m,
             Key a,
             Key b,
             const Pose3& z,
             const Matrix6d& info,
             const py::object& robust) {
            return Unwrap(m.AddLoopClosure(a, b, z, info, RobustLossFromObject(robust)));
          },
          py::arg("from_"),
          py::arg("to"),
          py::arg("z"),
          py::arg("information"),
          py::arg("robust") = py::none())
      .def(
          "add_range_bearing",
          [](Mapper& m,
             Key pose,
             Key point,
             double range,
             double bearing,
             const Eigen::Matrix2d& info,
             const py::object& robust) {
            return Unwrap(
                m.AddRangeBearing(pose, point, range, bearing, info, RobustLossFromObject(robust)));
          },
          py::arg("pose"),
          py::arg("point"),
          py::arg("range"),
          py::arg("bearing"),
          py::arg("information"),
          py::arg("robust") = py::none(),
          "A range–bearing sighting; a new `point` starts where the sighting puts it.")
      .def(
          "add_custom_factor",
          [](Mapper& m,
             std::shared_ptr<CustomFactor> f,
             const std::string& role,
             const py::object& robust) {
            if (!f) ThrowInvalid("add_custom_factor needs a CustomFactor");
            return Unwrap(m.AddCustomFactor(
                std::move(f), FactorRoleFromName(role), RobustLossFromObject(robust)));
          },
          py::arg("factor"),
          py::arg("role") = "other",
          py::arg("robust") = py::none());
}

void BindMapperState(py::class_<Mapper>& c) {
  c.def(
       "set_factor_enabled",
       [](Mapper& m, FactorId id, bool enabled) { ThrowIfError(m.SetFactorEnabled(id, enabled)); },
       py::arg("id"),
       py::arg("enabled"),
       "Puts a factor in the solve or takes it out.")
      .def(
          "enable_factor",
          [](Mapper& m, FactorId id) { ThrowIfError(m.SetFactorEnabled(id, true)); },
          py::arg("id"))
      .def(
          "disable_factor",
          [](Mapper& m, FactorId id) { ThrowIfError(m.SetFactorEnabled(id, false)); },
          py::arg("id"))
      .def(
          "remove_factor",
          [](Mapper& m, FactorId id) { ThrowIfError(m.RemoveFactor(id)); },
          py::arg("id"),
          "Disables the factor for good.")
      .def(
          "solve",
          [](Mapper& m) { return CheckSummary(WithoutGil([&] { return m.Solve(); })); },
          "Solves from the last estimates. Raises as Optimizer.optimize does.")
      .def(
          "update",
          [](Mapper& m) { return CheckSummary(WithoutGil([&] { return m.Update(); })); },
          "An incremental solve (IncrementalOptions): a window, or in full when the rule asks\n"
          "(Summary.local says which). solve() at the end gives the batch optimum.")
      .def_property_readonly("solves", &Mapper::solves, "Every solve's Summary, in order.")
      .def_property_readonly(
          "last_scheduled_solve",
          [](const Mapper& m) -> py::object {
            const Optimizer::Summary* s = m.last_scheduled_solve();
            return s == nullptr ? py::none() : py::cast(*s);
          },
          "The scheduled solve the last add call triggered, or None.")
      .def_property_readonly(
          "graph", [](const Mapper& m) { return Graph(m.graph()); }, "A copy of the graph.")
      .def(
          "pose2",
          [](const Mapper& m, Key id) { return Unwrap(m.Pose2Estimate(id)); },
          py::arg("id"))
      .def(
          "pose3",
          [](const Mapper& m, Key id) { return Unwrap(m.Pose3Estimate(id)); },
          py::arg("id"))
      .def(
          "point2",
          [](const Mapper& m, Key id) { return Unwrap(m.Point2Estimate(id)); },
          py::arg("id"))
      .def(
          "point3",
          [](const Mapper& m, Key id) { return Unwrap(m.Point3Estimate(id)); },
          py::arg("id"))
      .def(
          "marginal",
          [](Mapper& m, Key id) { return Unwrap(WithoutGil([&] { return m.Marginal(id); })); },
          py::arg("id"),
          "Marginal covariance (tangent size square) at the current estimate.")
      .def(
          "marginals",
          [](Mapper& m, const std::vector<Key>& ids) {
            return Unwrap(WithoutGil([&] { return m.Marginals(ids); }));
          },
          py::arg("ids"),
          "Marginals of many variables from one factorisation.")
      .def(
          "joint_marginal",
          [](Mapper& m, const std::vector<Key>& ids) {
            return Unwrap(WithoutGil([&] { return m.JointMarginal(ids); }));
          },
          py::arg("ids"),
          "Joint covariance, blocks in the order given.")
      .def(
          "joint_marginals",
          [](Mapper& m, const std::vector<std::vector<Key>>& groups) {
            return Unwrap(WithoutGil([&] { return m.JointMarginals(groups); }));
          },
          py::arg("groups"),
          "The joint covariance of each group, from one factorisation.");
}

void BindMapperMerging(py::class_<Mapper>& c) {
  c.def(
       "add_landmark_descriptor",
       [](Mapper& m, Key id, double value) { ThrowIfError(m.AddLandmarkDescriptor(id, value)); },
       py::arg("landmark"),
       py::arg("value"))
      .def(
          "merge_landmarks",
          [](Mapper& m) { return Unwrap(WithoutGil([&] { return m.MergeLandmarks(); })); },
          "One merge pass at the current estimates (call after a solve).")
      .def(
          "undo_merge",
          [](Mapper& m, std::size_t i) { ThrowIfError(m.UndoMerge(i)); },
          py::arg("index"))
      .def_property_readonly("merges", &Mapper::merges)
      .def_property_readonly("merge_passes", &Mapper::merge_passes)
      .def("merged_into", &Mapper::MergedInto, py::arg("id"));
}

}  // namespace

void BindMapper(py::module_& m) {
  BindMergeTypes(m);
  py::class_<Mapper> c(
      m,
      "Mapper",
      "The back end for loop-closing pipelines: add poses, odometry, loop closures and\n"
      "sightings one at a time, solve when you like (or every solve_every poses), read any\n"
      "estimate with its marginal covariance. The Ceres problem is kept between solves.\n"
      "Mapper(options=None, **kwargs): MapperOptions' names (solve_every, keep_problem,\n"
      "merge, solver) and OptimizerOptions' (max_iterations, outliers, ...) for the solver.");
  c.def(py::init(&MakeMapper), py::arg("options") = py::none());
  c.def_static(
      "from_graph",
      [](const Graph& graph, const py::object& options, const py::kwargs& kwargs) {
        return Unwrap(Mapper::FromGraph(graph, MapperOptionsFrom(options, kwargs).ToLibrary()));
      },
      py::arg("graph"),
      py::arg("options") = py::none(),
      "Starts from an existing graph (every variable must have an estimate).");
  BindMapperAdd(c);
  BindMapperState(c);
  BindMapperMerging(c);
}

}  // namespace fullslam::python
