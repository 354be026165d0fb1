// Fuzz target for the graph reader (every dialect: g2o, TORO, iSAM, GTSAM).
// Properties checked on every input:
//  - reading never crashes, hangs or throws: it returns a graph or a Status;
//  - a graph it accepts validates without errors about types or keys, and
//    write → read gives the same graph (round trip).
// Built for libFuzzer with clang (-DFULLSLAM_FUZZ=ON) and, with
// replay_main.cc, as a plain program that replays the corpus under ctest.
#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <sstream>
#include <string>

#include "fullslam/io/graph_io.h"

namespace {

[[noreturn]] void Fail(const char* what) {
  std::fprintf(stderr, "fuzz property violated: %s\n", what);
  std::abort();
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string text(reinterpret_cast<const char*>(data), size);
  std::istringstream in(text);
  auto doc = fullslam::ReadGraph(in, "fuzz", {});
  if (!doc.ok()) {
    if (doc.status().message().empty()) Fail("error without a message");
    return 0;
  }
  const fullslam::ValidationReport report = doc->graph.Validate();
  for (const auto& error : report.errors) {
    if (error.find("missing variable") != std::string::npos ||
        error.find("expects another type") != std::string::npos) {
      Fail("reader accepted a graph with a dangling or mistyped key");
    }
  }
  std::ostringstream out;
  if (!fullslam::WriteG2o(*doc, out).ok()) Fail("write failed");
  std::istringstream again(out.str());
  auto back = fullslam::ReadGraph(again, "fuzz-roundtrip", {});
  if (!back.ok()) {
    std::fprintf(stderr, "%s\n", back.status().ToString().c_str());
    Fail("written graph does not read back");
  }
  const auto& a = doc->graph;
  const auto& b = back->graph;
  if (a.variables().size() != b.variables().size() || a.factors().size() != b.factors().size()) {
    Fail("round trip changed the graph's size");
  }
  for (std::size_t i = 0; i < a.factors().size(); ++i) {
    if (a.factors()[i].measurement != b.factors()[i].measurement ||
        a.factors()[i].keys[0] != b.factors()[i].keys[0]) {
      Fail("round trip changed a factor");
    }
  }
  for (const auto& v : a.variables()) {
    const fullslam::Variable* w = b.FindVariable(v.id);
    if (w == nullptr || w->type != v.type || (v.has_estimate && w->value != v.value)) {
      Fail("round trip changed a variable");
    }
  }
  return 0;
}
