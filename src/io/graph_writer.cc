// Writer for g2o files (graph_io.h).
#include <algorithm>
#include <charconv>
#include <ostream>

#include "fullslam/common/check.h"
#include "fullslam/io/atomic_file.h"
#include "fullslam/io/graph_io.h"

namespace fullslam {

std::string FormatDouble(double value) {
  char buffer[32];
  const auto [end, ec] = std::to_chars(buffer, buffer + sizeof(buffer), value);
  FULLSLAM_CHECK(ec == std::errc()) << "to_chars failed";
  return std::string(buffer, end);
}

namespace {

class LineWriter {
 public:
  explicit LineWriter(std::ostream& out) : out_(out) {}
  LineWriter& Tag(const char* tag) {
    out_ << tag;
    return *this;
  }
  LineWriter& Id(Key id) {
    out_ << ' ' << id;
    return *this;
  }
  LineWriter& Numbers(const double* values, int n) {
    for (int i = 0; i < n; ++i) {
      const auto [end, ec] = std::to_chars(buffer_, buffer_ + sizeof(buffer_), values[i]);
      (void)ec;
      out_ << ' ';
      out_.write(buffer_, end - buffer_);
    }
    return *this;
  }
  LineWriter& UpperTriangle(const Eigen::Matrix<double, 6, 6>& m, int n) {
    for (int r = 0; r < n; ++r) {
      for (int c = r; c < n; ++c) Numbers(&m(r, c), 1);
    }
    return *this;
  }
  void End() { out_ << '\n'; }

 private:
  std::ostream& out_;
  char buffer_[32];
};

void WriteVariable(const Variable& v, LineWriter* w) {
  switch (v.type) {
    case VariableType::kPose2:
      w->Tag("VERTEX_SE2").Id(v.id).Numbers(v.value.data(), 3).End();
      break;
    case VariableType::kPose3:
      w->Tag("VERTEX_SE3:QUAT").Id(v.id).Numbers(v.value.data(), 7).End();
      break;
    case VariableType::kPoint2:
      w->Tag("VERTEX_XY").Id(v.id).Numbers(v.value.data(), 2).End();
      break;
    case VariableType::kPoint3:
      w->Tag("VERTEX_TRACKXYZ").Id(v.id).Numbers(v.value.data(), 3).End();
      break;
  }
}

void WriteFactor(const Factor& f, LineWriter* w) {
  const double* z = f.measurement.data();
  switch (f.type) {
    case FactorType::kCustom:  // Refused by WriteG2o before any line.
      break;
    case FactorType::kBetweenPose2:
      w->Tag("EDGE_SE2").Id(f.keys[0]).Id(f.keys[1]).Numbers(z, 3).UpperTriangle(f.information, 3);
      break;
    case FactorType::kBetweenPose3:
      w->Tag("EDGE_SE3:QUAT")
          .Id(f.keys[0])
          .Id(f.keys[1])
          .Numbers(z, 7)
          .UpperTriangle(f.information, 6);
      break;
    case FactorType::kPosePoint2:
      w->Tag("EDGE_SE2_XY")
          .Id(f.keys[0])
          .Id(f.keys[1])
          .Numbers(z, 2)
          .UpperTriangle(f.information, 2);
      break;
    case FactorType::kBetweenPoint2:
      w->Tag("EDGE_XY_XY")
          .Id(f.keys[0])
          .Id(f.keys[1])
          .Numbers(z, 2)
          .UpperTriangle(f.information, 2);
      break;
    case FactorType::kPosePoint3:
      w->Tag("EDGE_SE3_TRACKXYZ")
          .Id(f.keys[0])
          .Id(f.keys[1])
          .Id(f.offset_id)
          .Numbers(z, 3)
          .UpperTriangle(f.information, 3);
      break;
    case FactorType::kRangeBearing2:
      w->Tag("EDGE_RANGE_BEARING_SE2_XY")
          .Id(f.keys[0])
          .Id(f.keys[1])
          .Numbers(z, 2)
          .UpperTriangle(f.information, 2);
      break;
    case FactorType::kPrior:
      switch (f.prior_type) {
        case VariableType::kPose2:
          w->Tag("EDGE_PRIOR_SE2").Id(f.keys[0]).Numbers(z, 3).UpperTriangle(f.information, 3);
          break;
        case VariableType::kPose3:
          w->Tag("EDGE_PRIOR_SE3:QUAT").Id(f.keys[0]).Numbers(z, 7).UpperTriangle(f.information, 6);
          break;
        case VariableType::kPoint2:
          w->Tag("EDGE_PRIOR_XY").Id(f.keys[0]).Numbers(z, 2).UpperTriangle(f.information, 2);
          break;
        case VariableType::kPoint3:
          w->Tag("EDGE_PRIOR_XYZ").Id(f.keys[0]).Numbers(z, 3).UpperTriangle(f.information, 3);
          break;
      }
      break;
  }
  w->End();
}

}  // namespace

GraphDocument DocumentFromGraph(Graph graph) {
  GraphDocument doc;
  for (const auto& [id, offset] : graph.se3_offsets()) {
    doc.lines.push_back({GraphDocument::LineKind::kParams, static_cast<std::size_t>(id)});
  }
  std::vector<std::size_t> order(graph.variables().size());
  for (std::size_t i = 0; i < order.size(); ++i) order[i] = i;
  std::sort(order.begin(), order.end(), [&](std::size_t a, std::size_t b) {
    return graph.variables()[a].id < graph.variables()[b].id;
  });
  std::vector<Key> fixed;
  for (std::size_t i : order) {
    doc.lines.push_back({GraphDocument::LineKind::kVariable, i});
    if (graph.variables()[i].fixed) fixed.push_back(graph.variables()[i].id);
  }
  if (!fixed.empty()) {
    doc.lines.push_back({GraphDocument::LineKind::kFix, 0});
    doc.fix_lines.push_back(fixed);
  }
  for (std::size_t i = 0; i < graph.factors().size(); ++i) {
    doc.lines.push_back({GraphDocument::LineKind::kFactor, i});
  }
  doc.graph = std::move(graph);
  return doc;
}

Status WriteG2o(const GraphDocument& doc, std::ostream& out) {
  const Graph& graph = doc.graph;
  // Checked before the first line, so a refused graph writes nothing.
  for (const auto& line : doc.lines) {
    if (line.kind == GraphDocument::LineKind::kFactor &&
        graph.factors()[line.index].type == FactorType::kCustom) {
      return Status::InvalidArgument("factor " + std::to_string(line.index) +
                                     " is a custom factor: the g2o format has no line for it");
    }
  }
  LineWriter w(out);
  std::vector<char> has_line(graph.variables().size(), 0);
  for (const auto& line : doc.lines) {
    if (line.kind == GraphDocument::LineKind::kVariable) has_line[line.index] = 1;
  }
  // Variables the source had no vertex line for come first, as g2o expects.
  for (std::size_t i = 0; i < graph.variables().size(); ++i) {
    if (!has_line[i]) WriteVariable(graph.variables()[i], &w);
  }
  for (const auto& line : doc.lines) {
    switch (line.kind) {
      case GraphDocument::LineKind::kVariable:
        WriteVariable(graph.variables()[line.index], &w);
        break;
      case GraphDocument::LineKind::kFactor:
        WriteFactor(graph.factors()[line.index], &w);
        break;
      case GraphDocument::LineKind::kFix:
        w.Tag("FIX");
        for (Key id : doc.fix_lines[line.index]) w.Id(id);
        w.End();
        break;
      case GraphDocument::LineKind::kParams: {
        const Pose3& p = graph.se3_offsets().at(static_cast<int>(line.index));
        const double v[7] = {p.translation().x(),
                             p.translation().y(),
                             p.translation().z(),
                             p.rotation().x(),
                             p.rotation().y(),
                             p.rotation().z(),
                             p.rotation().w()};
        w.Tag("PARAMS_SE3OFFSET").Id(static_cast<Key>(line.index)).Numbers(v, 7).End();
        break;
      }
      case GraphDocument::LineKind::kVerbatim:
        out << doc.verbatim[line.index] << '\n';
        break;
    }
  }
  if (!out) return Status::IoError("write failed");
  return Status::Ok();
}

Status WriteG2oFile(const GraphDocument& document, const std::string& path) {
  AtomicFile file;
  Status s = file.Open(path);
  if (!s.ok()) return s;
  s = WriteG2o(document, file.stream());
  if (!s.ok()) return Status::IoError("writing '" + path + "': " + s.message());
  return file.Commit();
}

}  // namespace fullslam
