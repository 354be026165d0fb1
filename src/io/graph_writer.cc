// Writer for g2o files (graph_io.h).
#include <algorithm>
#include <charconv>
#include <cmath>
#include <ostream>

#include "fullslam/common/check.h"
#include "fullslam/io/atomic_file.h"
#include "fullslam/io/graph_io.h"
#include "io/graph_rules.h"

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

// The checks below are the reader's rules (graph_rules.h) applied to what
// is about to be written: a graph the reader would refuse is refused here,
// before the first line, naming the record and the field.
const char* VariableTag(VariableType type) {
  switch (type) {
    case VariableType::kPose2:
      return "VERTEX_SE2";
    case VariableType::kPose3:
      return "VERTEX_SE3:QUAT";
    case VariableType::kPoint2:
      return "VERTEX_XY";
    case VariableType::kPoint3:
      return "VERTEX_TRACKXYZ";
  }
  return "VERTEX";
}

bool AllFinite(const double* values, int n) {
  for (int i = 0; i < n; ++i) {
    if (!std::isfinite(values[i])) return false;
  }
  return true;
}

Status ValidateVariable(const Variable& v) {
  const std::string what = std::string(VariableTag(v.type)) + " " + std::to_string(v.id) + ": ";
  if (!AllFinite(v.value.data(), AmbientSize(v.type))) {
    return Status::InvalidArgument(what + "the value is not finite");
  }
  if (v.type == VariableType::kPose3 &&
      !internal::IsUsableQuaternionNorm(
          Eigen::Vector4d(v.value[3], v.value[4], v.value[5], v.value[6]).norm())) {
    return Status::InvalidArgument(what + "the quaternion has no usable norm");
  }
  return Status::Ok();
}

Status ValidateFactor(const Graph& graph, std::size_t index, const Factor& f) {
  const std::string what = "factor " + std::to_string(index) + " (" + std::to_string(f.keys[0]) +
                           (f.num_keys() > 1 ? " -> " + std::to_string(f.keys[1]) : "") + "): ";
  if (f.type == FactorType::kCustom) {
    return Status::InvalidArgument(what + "a custom factor: the g2o format has no line for it");
  }
  if (!AllFinite(f.measurement.data(), static_cast<int>(f.measurement.size()))) {
    return Status::InvalidArgument(what + "the measurement is not finite");
  }
  if (!internal::IsPositiveDefinite(f.Information())) {
    return Status::InvalidArgument(
        what + "the information matrix is not finite and symmetric positive definite");
  }
  if (internal::IsSelfEdge(f)) {
    return Status::InvalidArgument(what + "an edge from a vertex to itself");
  }
  if (f.type == FactorType::kPosePoint3 &&
      (!internal::IsValidSe3OffsetId(f.offset_id) || graph.se3_offsets().count(f.offset_id) == 0)) {
    return Status::InvalidArgument(what + "offset id " + std::to_string(f.offset_id) +
                                   " is not a PARAMS_SE3OFFSET id of the graph");
  }
  return Status::Ok();
}

Status ValidateParams(int id, const Pose3& p) {
  const std::string what = "PARAMS_SE3OFFSET " + std::to_string(id) + ": ";
  if (!internal::IsValidSe3OffsetId(id)) {
    return Status::InvalidArgument(what + "the id is outside [0, " +
                                   std::to_string(internal::kMaxSe3OffsetId) + "]");
  }
  const Eigen::Vector4d q = p.rotation().coeffs();
  if (!p.translation().allFinite() || !internal::IsUsableQuaternionNorm(q.norm())) {
    return Status::InvalidArgument(what + "the offset is not finite");
  }
  return Status::Ok();
}

// A verbatim line is a comment or blank line the reader kept: anything else
// (or a line break inside it) would read back as something else.
Status ValidateVerbatim(std::size_t index, const std::string& text) {
  const std::size_t first = text.find_first_not_of(" \t\r\v\f");
  const bool comment_or_blank = first == std::string::npos || text[first] == '#';
  if (!comment_or_blank || text.find('\n') != std::string::npos) {
    return Status::InvalidArgument("verbatim line " + std::to_string(index) +
                                   ": neither a comment nor a blank line");
  }
  return Status::Ok();
}

// Every variable is written (those without a line first); factors, FIX and
// PARAMS lines only where the document has a line for them.
Status ValidateDocument(const GraphDocument& doc) {
  const Graph& graph = doc.graph;
  for (const auto& v : graph.variables()) {
    if (Status s = ValidateVariable(v); !s.ok()) return s;
  }
  for (const auto& line : doc.lines) {
    Status s;
    switch (line.kind) {
      case GraphDocument::LineKind::kVariable:
        break;
      case GraphDocument::LineKind::kFactor:
        s = ValidateFactor(graph, line.index, graph.factors()[line.index]);
        break;
      case GraphDocument::LineKind::kParams: {
        const int id = static_cast<int>(line.index);
        const auto it = graph.se3_offsets().find(id);
        s = it == graph.se3_offsets().end()
                ? Status::InvalidArgument("PARAMS_SE3OFFSET " + std::to_string(line.index) +
                                          ": not an offset of the graph")
                : ValidateParams(id, it->second);
        break;
      }
      case GraphDocument::LineKind::kVerbatim:
        s = ValidateVerbatim(line.index, doc.verbatim[line.index]);
        break;
      case GraphDocument::LineKind::kFix:
        for (Key id : doc.fix_lines[line.index]) {
          if (!graph.HasVariable(id)) {
            s = Status::InvalidArgument("FIX " + std::to_string(id) + ": no such vertex");
          }
        }
        break;
    }
    if (!s.ok()) return s;
  }
  return Status::Ok();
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
  if (Status s = ValidateDocument(doc); !s.ok()) return s;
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
  // Validated before the temporary file exists, so a refused graph leaves nothing behind.
  if (Status s = ValidateDocument(document); !s.ok()) {
    return Status::InvalidArgument("writing '" + path + "': " + s.message());
  }
  AtomicFile file;
  Status s = file.Open(path);
  if (!s.ok()) return s;
  s = WriteG2o(document, file.stream());
  if (!s.ok()) return Status::IoError("writing '" + path + "': " + s.message());
  return file.Commit();
}

}  // namespace fullslam
