// python/src/simulation.cc: sensor logs (io/sensor_log.h) — their records
// as typed objects, read and written — and the Simulator (sim/simulator.h),
// whose options are keyword arguments of the C++ names.
#include <string>
#include <utility>
#include <vector>

#include <pybind11/eigen.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include "common.h"
#include "fullslam/io/sensor_log.h"
#include "fullslam/sim/simulator.h"
#include "options.h"

namespace fullslam::python {
namespace {

template <typename Record>
py::class_<Record> RecordClass(py::module_& m, const char* name, const char* doc) {
  py::class_<Record> c(m, name, doc);
  c.def(py::init([](const py::kwargs& kwargs) { return NewFromKwargs<Record>(kwargs); }))
      .def_readwrite("time_s", &Record::time_s)
      .def("__repr__", &OptionsRepr);
  return c;
}

void BindRecords(py::module_& m) {
  RecordClass<OdometryRecord>(m, "OdometryRecord", "ODOM: motion since the previous one.")
      .def_readwrite("increment", &OdometryRecord::increment, "In the robot frame at the start.")
      .def_readwrite("covariance", &OdometryRecord::covariance);
  RecordClass<VelocityRecord>(m, "VelocityRecord", "VEL: a unicycle command over (t − dt, t].")
      .def_readwrite("v", &VelocityRecord::v)
      .def_readwrite("omega", &VelocityRecord::omega)
      .def_readwrite("dt_s", &VelocityRecord::dt_s)
      .def_readwrite("var_v", &VelocityRecord::var_v)
      .def_readwrite("var_omega", &VelocityRecord::var_omega);
  py::class_<Observation>(m, "Observation", "One range–bearing detection of a scan.")
      .def(py::init([](const py::kwargs& kwargs) { return NewFromKwargs<Observation>(kwargs); }))
      .def_readwrite("range", &Observation::range)
      .def_readwrite("bearing_rad", &Observation::bearing_rad, "0 ahead, counter-clockwise.")
      .def_readwrite("true_id", &Observation::true_id, "−1 a false detection, −2 unknown.")
      .def_readwrite("descriptor", &Observation::descriptor)
      .def_readwrite("covariance", &Observation::covariance, "Own (range, bearing) covariance.")
      .def("__repr__", &OptionsRepr);
  RecordClass<ScanRecord>(m, "ScanRecord", "SCAN: range–bearing observations at one time.")
      .def_readwrite("var_range", &ScanRecord::var_range)
      .def_readwrite("var_bearing", &ScanRecord::var_bearing)
      .def_readwrite("observations", &ScanRecord::observations)
      .def(
          "covariance",
          [](const ScanRecord& s, std::size_t i) {
            if (i >= s.observations.size())
              throw py::index_error("no observation " + std::to_string(i));
            return s.Covariance(i);
          },
          py::arg("i"));
  RecordClass<TruthRecord>(m, "TruthRecord", "TRUTH: the true pose at time_s.")
      .def_readwrite("pose", &TruthRecord::pose);
  RecordClass<PositionRecord>(m, "PositionRecord", "POSITION: a reference position (e.g. GPS).")
      .def_readwrite("position", &PositionRecord::position);
  RecordClass<LaserScanRecord>(m, "LaserScanRecord", "LASER: a raw range scan.")
      .def_readwrite("angle_min_rad", &LaserScanRecord::angle_min_rad)
      .def_readwrite("angle_increment_rad", &LaserScanRecord::angle_increment_rad)
      .def_readwrite("max_range", &LaserScanRecord::max_range)
      .def_readwrite("var_range", &LaserScanRecord::var_range)
      .def_readwrite("ranges", &LaserScanRecord::ranges, "+inf where a beam had no return.");
}

void BindSensorLog(py::module_& m) {
  py::class_<SensorLog>(m, "SensorLog", "A sensor log: odometry, scans and, where known, truth.")
      .def(py::init<>())
      .def_readwrite("name", &SensorLog::name)
      .def_readwrite("start", &SensorLog::start)
      .def_readwrite("start_time_s", &SensorLog::start_time_s)
      .def_readwrite("landmarks", &SensorLog::landmarks, "True landmark positions by id.")
      .def_readwrite("records", &SensorLog::records, "A copy of the records, in time order.")
      .def_property_readonly("num_scans", &SensorLog::NumScans)
      .def_property_readonly("num_observations", &SensorLog::NumObservations)
      .def_property_readonly("num_motions", &SensorLog::NumMotions)
      .def(
          "truth_array",
          [](const SensorLog& log) {
            std::vector<Eigen::Vector4d> rows;
            for (const LogRecord& r : log.records) {
              if (const auto* t = std::get_if<TruthRecord>(&r)) {
                rows.emplace_back(t->time_s, t->pose.x(), t->pose.y(), t->pose.theta());
              }
            }
            Eigen::MatrixXd a(static_cast<Eigen::Index>(rows.size()), 4);
            for (std::size_t i = 0; i < rows.size(); ++i) {
              a.row(static_cast<Eigen::Index>(i)) = rows[i].transpose();
            }
            return a;
          },
          "The TRUTH records as rows (t, x, y, θ).")
      .def("validate", [](const SensorLog& log) { ThrowIfError(ValidateSensorLog(log)); });
  m.def(
      "read_sensor_log",
      [](const std::string& path) { return Unwrap(ReadSensorLogFile(path)); },
      py::arg("path"),
      "Reads a FULLSLAM_LOG file; errors name the file, line and field.");
  m.def(
      "write_sensor_log",
      [](const SensorLog& log, const std::string& path) {
        ThrowIfError(WriteSensorLogFile(log, path));
      },
      py::arg("log"),
      py::arg("path"),
      "Writes atomically; refuses a log that does not validate.");
}

template <typename Enum>
void EnumProperty(py::class_<Simulator::Options>& c,
                  const char* name,
                  Enum Simulator::Options::*member,
                  std::initializer_list<Enum> values,
                  const char* doc) {
  c.def_property(
      name,
      [member](const Simulator::Options& o) { return std::string(ToString(o.*member)); },
      [member, names = std::vector<Enum>(values), name](Simulator::Options& o,
                                                        const std::string& value) {
        o.*member = EnumFromName(value, names, name);
      },
      doc);
}

void BindSimulator(py::module_& m) {
  using O = Simulator::Options;
  py::class_<O> c(m, "SimulatorOptions", "Simulator::Options: the same names and defaults.");
  c.def(py::init([](const py::kwargs& kwargs) { return NewFromKwargs<O>(kwargs); }));
  EnumProperty(c,
               "world",
               &O::world,
               {WorldType::kUniform, WorldType::kManhattan, WorldType::kVictoria},
               "\"uniform\", \"manhattan\" or \"victoria\".");
  EnumProperty(
      c,
      "route",
      &O::route,
      {RouteType::kDefault, RouteType::kLoop, RouteType::kFigureEight, RouteType::kGridWalk},
      "\"default\", \"loop\", \"figure8\" or \"grid\".");
  c.def_readwrite("steps", &O::steps)
      .def_readwrite("seed", &O::seed, "Fixes the world, the route and all noise.")
      .def_readwrite("dt_s", &O::dt_s)
      .def_readwrite("speed", &O::speed)
      .def_readwrite("world_size", &O::world_size)
      .def_readwrite("num_landmarks", &O::num_landmarks, "0: the world's default.")
      .def_readwrite("odom_sigma_xy", &O::odom_sigma_xy)
      .def_readwrite("odom_sigma_theta", &O::odom_sigma_theta)
      .def_readwrite("range_sigma", &O::range_sigma)
      .def_readwrite("bearing_sigma", &O::bearing_sigma)
      .def_readwrite("max_range", &O::max_range)
      .def_readwrite("field_of_view", &O::field_of_view)
      .def_readwrite("detection_probability", &O::detection_probability)
      .def_readwrite("clutter_rate", &O::clutter_rate)
      .def_readwrite("ambiguous_pairs", &O::ambiguous_pairs)
      .def_readwrite("ambiguous_separation", &O::ambiguous_separation)
      .def_readwrite("scans", &O::scans, "Raw laser scans instead of observations.")
      .def_readwrite("laser_resolution", &O::laser_resolution)
      .def_readwrite("laser_range_sigma", &O::laser_range_sigma)
      .def("validate", [](const O& o) { ThrowIfError(o.Validate()); })
      .def("__repr__", &OptionsRepr);

  py::class_<Simulator>(m,
                        "Simulator",
                        "Simulated 2D worlds with ground truth; every run is fixed by its seed.\n"
                        "Simulator(options=None, **kwargs) with SimulatorOptions' names.")
      .def(py::init([](const py::object& options, const py::kwargs& kwargs) {
             O o = options.is_none() ? O() : options.cast<O>();
             ApplyKwargs(py::cast(&o, py::return_value_policy::reference), kwargs, "Simulator");
             ThrowIfError(o.Validate());
             return Simulator(o);
           }),
           py::arg("options") = py::none())
      .def(
          "run",
          [](const Simulator& s) { return Unwrap(WithoutGil([&] { return s.Run(); })); },
          "The world, the route and the log of one run.");
}

}  // namespace

void BindSimulation(py::module_& m) {
  BindRecords(m);
  BindSensorLog(m);
  BindSimulator(m);
}

}  // namespace fullslam::python
