// python/src/io.cc: graph files (io/graph_io.h: every format the library
// reads — g2o, TORO 2D/3D, iSAM, GTSAM BR, CPL-SLAM, fullslam's own tags —
// told apart by their tags; written as g2o) and sensor logs
// (io/sensor_log.h), as fullslam.read_graph / write_graph /
// read_sensor_log / write_sensor_log.
#include <sstream>
#include <string>
#include <utility>

#include <pybind11/eigen.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include "common.h"
#include "fullslam/io/graph_io.h"
#include "fullslam/io/sensor_log.h"

namespace fullslam::python {
namespace {

GraphReadOptions ReadOptions(bool skip_unknown, bool skip_self_edges) {
  GraphReadOptions options;
  options.skip_unknown = skip_unknown;
  options.skip_self_edges = skip_self_edges;
  return options;
}

std::string ToText(const GraphDocument& document) {
  std::ostringstream out;
  ThrowIfError(WriteG2o(document, out));
  return out.str();
}

void BindGraphDocument(py::module_& m) {
  py::class_<GraphDocument>(
      m,
      "GraphDocument",
      "A graph plus the layout of the file it came from (order, comments, FIX and\n"
      "PARAMS lines), so that write_graph keeps them; `graph` is the document's own\n"
      "Graph (changes to it are written).")
      .def(py::init([](const Graph& graph) { return DocumentFromGraph(graph); }),
           py::arg("graph"),
           "A document for a graph built in code: vertices in id order, then factors.")
      .def_property(
          "graph",
          [](GraphDocument& d) -> Graph& { return d.graph; },
          [](GraphDocument& d, const Graph& g) { d = DocumentFromGraph(g); },
          py::return_value_policy::reference_internal)
      .def_readonly("notes", &GraphDocument::notes, "What the reader decided, one sentence each.")
      .def_readonly("skipped_unknown", &GraphDocument::skipped_unknown)
      .def_readonly("skipped_self_edges", &GraphDocument::skipped_self_edges)
      .def_readonly("tag_counts", &GraphDocument::tag_counts)
      .def_readonly("landmark_id_shift", &GraphDocument::landmark_id_shift)
      .def_readonly("variables_without_estimate", &GraphDocument::variables_without_estimate);
}

void BindGraphFiles(py::module_& m) {
  m.def(
      "read_document",
      [](const std::string& path, bool skip_unknown, bool skip_self_edges) {
        return Unwrap(ReadGraphFile(path, ReadOptions(skip_unknown, skip_self_edges)));
      },
      py::arg("path"),
      py::arg("skip_unknown") = false,
      py::arg("skip_self_edges") = false,
      "Reads a graph file with its layout. Errors (ParseError, IoError) name the file,\n"
      "line, token and what was expected.");
  m.def(
      "read_graph",
      [](const std::string& path, bool skip_unknown, bool skip_self_edges) {
        return Unwrap(ReadGraphFile(path, ReadOptions(skip_unknown, skip_self_edges))).graph;
      },
      py::arg("path"),
      py::arg("skip_unknown") = false,
      py::arg("skip_self_edges") = false,
      "Reads a graph file: g2o (2D/3D), TORO (VERTEX2/EDGE2/EQUIV, VERTEX3/EDGE3), iSAM\n"
      "(ODOMETRY/LANDMARK), GTSAM (BR), CPL-SLAM (LANDMARK2) or fullslam's tags. Pose-pose\n"
      "edges between ids that differ by one are odometry, others loop closures.\n"
      "Variables only edges mention have no estimate (initialize() gives them one).");
  m.def(
      "read_graph_string",
      [](const std::string& text,
         const std::string& name,
         bool skip_unknown,
         bool skip_self_edges) {
        std::istringstream in(text);
        return Unwrap(ReadGraph(in, name, ReadOptions(skip_unknown, skip_self_edges))).graph;
      },
      py::arg("text"),
      py::arg("name") = "<string>",
      py::arg("skip_unknown") = false,
      py::arg("skip_self_edges") = false,
      "read_graph on the text of a file; `name` is what errors call it.");
  m.def(
      "write_graph",
      [](const Graph& graph, const std::string& path) {
        ThrowIfError(WriteG2oFile(DocumentFromGraph(graph), path));
      },
      py::arg("graph"),
      py::arg("path"),
      "Writes g2o (plus fullslam's tags for factors g2o has none for), atomically;\n"
      "numbers in shortest round-trip form, so write → read gives the same doubles.");
  m.def(
      "write_graph",
      [](const GraphDocument& document, const std::string& path) {
        ThrowIfError(WriteG2oFile(document, path));
      },
      py::arg("document"),
      py::arg("path"),
      "Writes a document, keeping its order, comments and FIX/PARAMS lines.");
  m.def(
      "write_graph_string",
      [](const Graph& graph) { return ToText(DocumentFromGraph(graph)); },
      py::arg("graph"));
  m.def("write_graph_string", &ToText, py::arg("document"));
}

}  // namespace

void BindIo(py::module_& m) {
  BindGraphDocument(m);
  BindGraphFiles(m);
}

}  // namespace fullslam::python
