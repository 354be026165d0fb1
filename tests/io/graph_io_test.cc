#include "fullslam/io/graph_io.h"

#include <cmath>
#include <cstdio>
#include <fstream>
#include <functional>
#include <sstream>
#include <thread>

#include <sys/stat.h>
#include <unistd.h>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

namespace fullslam {
namespace {

using ::testing::HasSubstr;

std::string Fixture(const std::string& name) {
  return std::string(FULLSLAM_TEST_DATA_DIR) + "/" + name;
}

Result<GraphDocument> ReadText(const std::string& text, const GraphReadOptions& options = {}) {
  std::istringstream in(text);
  return ReadGraph(in, "test.g2o", options);
}

std::string WriteText(const GraphDocument& doc) {
  std::ostringstream out;
  EXPECT_TRUE(WriteG2o(doc, out).ok());
  return out.str();
}

// Same variables (id, type, fixed, bit-identical values) and factors.
void ExpectSameGraph(const Graph& a, const Graph& b) {
  ASSERT_EQ(a.variables().size(), b.variables().size());
  for (std::size_t i = 0; i < a.variables().size(); ++i) {
    const Variable& va = a.variables()[i];
    const Variable* vb = b.FindVariable(va.id);
    ASSERT_NE(vb, nullptr) << va.id;
    EXPECT_EQ(va.type, vb->type);
    EXPECT_EQ(va.fixed, vb->fixed);
    EXPECT_EQ(va.has_estimate, vb->has_estimate);
    EXPECT_EQ(va.value, vb->value) << "variable " << va.id;
  }
  ASSERT_EQ(a.factors().size(), b.factors().size());
  for (std::size_t i = 0; i < a.factors().size(); ++i) {
    const Factor& fa = a.factors()[i];
    const Factor& fb = b.factors()[i];
    EXPECT_EQ(fa.type, fb.type);
    EXPECT_EQ(fa.keys[0], fb.keys[0]);
    if (fa.num_keys() == 2) {
      EXPECT_EQ(fa.keys[1], fb.keys[1]);
    }
    EXPECT_EQ(fa.measurement, fb.measurement) << "factor " << i;
    EXPECT_TRUE(fa.information == fb.information) << "factor " << i;
    EXPECT_EQ(fa.offset_id, fb.offset_id);
  }
}

void ExpectRoundTrip(const std::string& path) {
  auto first = ReadGraphFile(path);
  ASSERT_TRUE(first.ok()) << first.status().ToString();
  const std::string text = WriteText(*first);
  auto second = ReadText(text);
  ASSERT_TRUE(second.ok()) << second.status().ToString() << "\n" << text;
  ExpectSameGraph(first->graph, second->graph);
  // Writing again gives the same text.
  EXPECT_EQ(WriteText(*second), text);
}

TEST(GraphIo, RoundTrip2dKeepsEveryDouble) { ExpectRoundTrip(Fixture("loop2d.g2o")); }
TEST(GraphIo, RoundTrip3dKeepsEveryDouble) { ExpectRoundTrip(Fixture("loop3d.g2o")); }

TEST(GraphIo, PointToPointEdgesRoundTrip) {
  const std::string text =
      "VERTEX_XY 1 0 0\nVERTEX_XY 2 1.5 -0.25\nEDGE_XY_XY 1 2 1.5 -0.25 4 0.5 2\n";
  auto doc = ReadText(text);
  ASSERT_TRUE(doc.ok()) << doc.status().ToString();
  ASSERT_EQ(doc->graph.factors().size(), 1U);
  EXPECT_EQ(doc->graph.factors()[0].type, FactorType::kBetweenPoint2);
  EXPECT_EQ(doc->graph.factors()[0].information(0, 1), 0.5);
  EXPECT_EQ(WriteText(*doc), text);
  EXPECT_THAT(ReadText("VERTEX_SE2 1 0 0 0\nVERTEX_XY 2 0 0\nEDGE_XY_XY 1 2 1 1 1 0 1\n")
                  .status()
                  .message(),
              HasSubstr("refers to vertex 1"));
}

TEST(GraphIo, WriteKeepsCommentsFixAndOrder) {
  auto doc = ReadGraphFile(Fixture("loop2d.g2o"));
  ASSERT_TRUE(doc.ok());
  const std::string text = WriteText(*doc);
  EXPECT_EQ(text.rfind("# A square loop", 0), 0u) << text;
  EXPECT_THAT(text, HasSubstr("\nFIX 0\n"));
  EXPECT_LT(text.find("VERTEX_XY 10"), text.find("EDGE_SE2 0 1"));
  EXPECT_TRUE(doc->graph.variable(0).fixed);
}

TEST(GraphIo, ShortestRoundTripNumbers) {
  EXPECT_EQ(FormatDouble(0.1), "0.1");
  EXPECT_EQ(FormatDouble(44.72136), "44.72136");
  EXPECT_EQ(FormatDouble(1e-300), "1e-300");
  const double tricky = 0.1 + 0.2;
  EXPECT_EQ(std::stod(FormatDouble(tricky)), tricky);
}

TEST(GraphIo, ReadsAllTagsIn2d) {
  auto doc = ReadGraphFile(Fixture("loop2d.g2o"));
  ASSERT_TRUE(doc.ok()) << doc.status().ToString();
  EXPECT_EQ(doc->graph.NumPoses(), 4u);
  EXPECT_EQ(doc->graph.NumLandmarks(), 1u);
  EXPECT_EQ(doc->graph.factors().size(), 8u);
  EXPECT_EQ(doc->graph.factors()[6].type, FactorType::kRangeBearing2);
  EXPECT_EQ(doc->graph.factors()[7].type, FactorType::kPrior);
  EXPECT_TRUE(doc->graph.Validate().ok());
}

TEST(GraphIo, ToroOrderMatchesG2oOrder) {
  // The same CSAIL edge in both files (PROVENANCE.md).
  auto toro = ReadText("EDGE2 0 1 1 0 0 123.488 -2144.81 58242.6 6065.36 0 0\n");
  auto g2o = ReadText("EDGE_SE2 0 1 1 0 0 123.488 -2144.81 0.0 58242.6 0.0 6065.36\n");
  ASSERT_TRUE(toro.ok()) << toro.status().ToString();
  ASSERT_TRUE(g2o.ok()) << g2o.status().ToString();
  EXPECT_TRUE(toro->graph.factors()[0].information == g2o->graph.factors()[0].information);
  EXPECT_TRUE(toro->notes.size() == g2o->notes.size());
}

TEST(GraphIo, Edge2InG2oOrderIsDetectedAndSaid) {
  // w20000.txt: "3.16228 0 0 3.16228 0 5" is only positive definite in g2o order.
  auto doc = ReadText(
      "EDGE2 0 1 1 0 0 3.16228 0 0 3.16228 0 5\nEDGE2 1 2 1 0 0 3.16228 0 0 3.16228 0 5\n");
  ASSERT_TRUE(doc.ok()) << doc.status().ToString();
  EXPECT_DOUBLE_EQ(doc->graph.factors()[1].information(2, 2), 5.0);
  EXPECT_DOUBLE_EQ(doc->graph.factors()[1].information(1, 1), 3.16228);
  EXPECT_THAT(doc->notes[0], HasSubstr("g2o's order"));
}

TEST(GraphIo, EdgesOnlyFileCreatesVariablesWithoutEstimate) {
  auto doc = ReadText("EDGE_SE2 0 1 1 0 0 1 0 0 1 0 1\nEDGE_SE2 1 2 1 0 0 1 0 0 1 0 1\n");
  ASSERT_TRUE(doc.ok());
  EXPECT_EQ(doc->graph.variables().size(), 3u);
  EXPECT_EQ(doc->variables_without_estimate, 3u);
  EXPECT_FALSE(doc->graph.variable(2).has_estimate);
  // Written back, the vertices come first.
  EXPECT_EQ(WriteText(*doc).rfind("VERTEX_SE2 0", 0), 0u);
}

TEST(GraphIo, IsamOdometryAndLandmarkAreCovariances) {
  auto doc = ReadText("ODOMETRY 0 1 1 0 0 0.0001 0 0 4e-06 0 4e-06\nLANDMARK 1 5 3 1 0.4 0 0.4\n");
  ASSERT_TRUE(doc.ok()) << doc.status().ToString();
  EXPECT_NEAR(doc->graph.factors()[0].information(0, 0), 1e4, 1e-8);
  EXPECT_NEAR(doc->graph.factors()[0].information(2, 2), 2.5e5, 1e-6);
  EXPECT_NEAR(doc->graph.factors()[1].information(1, 1), 2.5, 1e-12);
  EXPECT_EQ(doc->graph.variable(5).type, VariableType::kPoint2);
}

TEST(GraphIo, BearingRangeLine) {
  auto doc = ReadText("VERTEX2 0 0 0 0\nBR 0 144 0.185 9.13 0.0349 0.1\n");
  ASSERT_TRUE(doc.ok()) << doc.status().ToString();
  const Factor& f = doc->graph.factors()[0];
  EXPECT_EQ(f.type, FactorType::kRangeBearing2);
  EXPECT_DOUBLE_EQ(f.measurement[0], 9.13);
  EXPECT_DOUBLE_EQ(f.measurement[1], 0.185);
  EXPECT_NEAR(f.information(0, 0), 100.0, 1e-9);
  EXPECT_NEAR(f.information(1, 1), 1 / (0.0349 * 0.0349), 1e-9);
}

TEST(GraphIo, Landmark2IdsThatCollideGetTheirOwnSpace) {
  auto doc = ReadText(
      "EDGE_SE2 0 1 1 0 0 1 0 0 1 0 1\nLANDMARK2 1 0 2 1 10 0 10\nLANDMARK2 0 1 3 1 10 0 10\n");
  ASSERT_TRUE(doc.ok()) << doc.status().ToString();
  EXPECT_EQ(doc->landmark_id_shift, 10);
  EXPECT_EQ(doc->graph.variable(10).type, VariableType::kPoint2);
  EXPECT_EQ(doc->graph.variable(11).type, VariableType::kPoint2);
  EXPECT_EQ(doc->graph.variable(1).type, VariableType::kPose2);
  EXPECT_EQ(doc->graph.factors()[1].keys[1], 10);
  EXPECT_THAT(doc->notes.back(),
              ::testing::AnyOf(HasSubstr("own id space"), HasSubstr("vertex line")));
}

TEST(GraphIo, Landmark2WithoutCollisionKeepsIds) {
  auto doc = ReadText("EDGE_SE2 0 1 1 0 0 1 0 0 1 0 1\nLANDMARK2 1 5 2 1 10 0 10\n");
  ASSERT_TRUE(doc.ok());
  EXPECT_EQ(doc->landmark_id_shift, 0);
  EXPECT_EQ(doc->graph.variable(5).type, VariableType::kPoint2);
}

TEST(GraphIo, Edge3InformationIsConvertedToQuaternionError) {
  auto doc =
      ReadText("EDGE3 0 1 1 0 0 0 0 0.1 10 0 0 0 0 0 10 0 0 0 0 10 0 0 0 100 0 0 100 0 25\n");
  ASSERT_TRUE(doc.ok()) << doc.status().ToString();
  const Factor& f = doc->graph.factors()[0];
  EXPECT_EQ(f.type, FactorType::kBetweenPose3);
  EXPECT_DOUBLE_EQ(f.information(3, 3), 400);
  EXPECT_DOUBLE_EQ(f.information(5, 5), 100);
  EXPECT_DOUBLE_EQ(f.information(0, 0), 10);
  EXPECT_NEAR(f.measurement[5], std::sin(0.05), 1e-12);  // qz of a 0.1 rad yaw.
}

TEST(GraphIo, CrlfTrailingSpacesAndCommentsAreAccepted) {
  auto doc = ReadGraphFile(Fixture("crlf.g2o"));
  ASSERT_TRUE(doc.ok()) << doc.status().ToString();
  EXPECT_EQ(doc->graph.variables().size(), 2u);
  EXPECT_DOUBLE_EQ(doc->graph.variable(1).value[0], 1.1);
  EXPECT_EQ(doc->verbatim[0], "# a comment");
}

TEST(GraphIo, SkipUnknownCountsSkippedLines) {
  GraphReadOptions options;
  options.skip_unknown = true;
  auto doc = ReadGraphFile(Fixture("unknown_tag.g2o"), options);
  ASSERT_TRUE(doc.ok()) << doc.status().ToString();
  EXPECT_EQ(doc->skipped_unknown, 1u);
  EXPECT_EQ(doc->graph.factors().size(), 1u);
}

TEST(GraphIo, PointIdsCollidingWithPoseVerticesGetTheirOwnSpace) {
  // GTSAM's example_with_vertices.g2o: VERTEX_SE3:QUAT 0 and VERTEX_TRACKXYZ 0.
  auto doc = ReadText("VERTEX_SE3:QUAT 0 0 0 0 0 0 0 1\nVERTEX_TRACKXYZ 0 1 2 3\n");
  ASSERT_TRUE(doc.ok()) << doc.status().ToString();
  EXPECT_EQ(doc->graph.variable(10).type, VariableType::kPoint3);
}

struct BadInput {
  std::string fixture;
  std::string line;     // "file:line" suffix expected in the message ("" if none).
  std::string message;  // Expected substring.
};

class GraphIoBadInput : public ::testing::TestWithParam<BadInput> {};

TEST_P(GraphIoBadInput, IsAClearErrorWithFileAndLine) {
  const BadInput& c = GetParam();
  auto doc = ReadGraphFile(Fixture(c.fixture));
  ASSERT_FALSE(doc.ok());
  EXPECT_EQ(doc.status().code(), StatusCode::kParseError) << doc.status().ToString();
  EXPECT_THAT(doc.status().message(), HasSubstr(c.fixture + c.line));
  EXPECT_THAT(doc.status().message(), HasSubstr(c.message));
}

INSTANTIATE_TEST_SUITE_P(
    Table,
    GraphIoBadInput,
    ::testing::Values(BadInput{"empty.g2o", ": ", "file is empty"},
                      BadInput{"truncated.g2o", ":3:", "EDGE_SE2 needs 11 values, found 10"},
                      BadInput{"non_numeric.g2o", ":3:", "token 5 'zero': expected a number"},
                      BadInput{"nan.g2o", ":2:", "token 3 'nan': expected a finite number"},
                      BadInput{"missing_vertex.g2o", ":4:", "refers to vertex 7"},
                      BadInput{"duplicate_vertex.g2o", ":3:", "duplicate vertex id 1"},
                      BadInput{"not_positive_definite.g2o", ":3:", "not positive definite"},
                      BadInput{"unknown_tag.g2o", ":3:", "unknown tag 'EDGE_SE2X'"}),
    [](const ::testing::TestParamInfo<BadInput>& info) {
      std::string name = info.param.fixture.substr(0, info.param.fixture.find('.'));
      return name;
    });

TEST(GraphIo, MissingFileIsAnIoError) {
  auto doc = ReadGraphFile("/nonexistent/file.g2o");
  ASSERT_FALSE(doc.ok());
  EXPECT_EQ(doc.status().code(), StatusCode::kIoError);
}

TEST(GraphIo, WriteFileIsAtomicAndFailsOnBadDirectory) {
  auto doc = ReadGraphFile(Fixture("loop2d.g2o"));
  ASSERT_TRUE(doc.ok());
  const Status bad = WriteG2oFile(*doc, "/nonexistent-dir/out.g2o");
  EXPECT_FALSE(bad.ok());
  EXPECT_THAT(bad.message(), HasSubstr("cannot write"));
  const std::string path = ::testing::TempDir() + "/graph_io_atomic.g2o";
  ASSERT_TRUE(WriteG2oFile(*doc, path).ok());
  auto back = ReadGraphFile(path);
  ASSERT_TRUE(back.ok());
  ExpectSameGraph(doc->graph, back->graph);
  std::remove(path.c_str());
}

// Issue "Reliability II": a directory given as a graph file once threw
// std::bad_alloc (its tellg() probe returned INT64_MAX and was reserved).
TEST(GraphIo, DirectoryIsAnErrorThatSaysSo) {
  auto doc = ReadGraphFile(::testing::TempDir());
  ASSERT_FALSE(doc.ok());
  EXPECT_EQ(doc.status().code(), StatusCode::kIoError);
  EXPECT_THAT(doc.status().message(), HasSubstr(": is a directory"));
}

// A FIFO has no size to probe: it is read as a stream.
TEST(GraphIo, FifoIsReadAsAStream) {
  const std::string path = ::testing::TempDir() + "/graph_io_fifo.g2o";
  std::remove(path.c_str());
  ASSERT_EQ(::mkfifo(path.c_str(), 0600), 0);
  std::thread writer([&] {
    std::ofstream out(path);
    out << "VERTEX_SE2 0 0 0 0\nVERTEX_SE2 1 1 0 0\nEDGE_SE2 0 1 1 0 0 1 0 0 1 0 1\n";
  });
  auto doc = ReadGraphFile(path);
  writer.join();
  std::remove(path.c_str());
  ASSERT_TRUE(doc.ok()) << doc.status().ToString();
  EXPECT_EQ(doc->graph.factors().size(), 1u);
}

TEST(GraphIo, Utf8ByteOrderMarkIsSkipped) {
  auto doc = ReadText("\xEF\xBB\xBFVERTEX_SE2 0 0 0 0\nVERTEX_SE2 1 1 0 0\n");
  ASSERT_TRUE(doc.ok()) << doc.status().ToString();
  EXPECT_EQ(doc->graph.variables().size(), 2u);
}

// EDGE_SE3_TRACKXYZ's offset 4294967296 was narrowed to int and became 0.
TEST(GraphIo, OffsetIdsOutsideTheirRangeAreErrors) {
  const std::string params = "PARAMS_SE3OFFSET 0 0 0 0 0 0 0 1\n";
  auto doc = ReadText(params + "EDGE_SE3_TRACKXYZ 0 1 4294967296 1 2 3 1 0 0 1 0 1\n");
  ASSERT_FALSE(doc.ok());
  EXPECT_THAT(doc.status().message(),
              HasSubstr("test.g2o:2: token 4 '4294967296': expected a parameter id in [0, "
                        "1000000]"));
  doc = ReadText("PARAMS_SE3OFFSET 4294967296 0 0 0 0 0 0 1\n");
  ASSERT_FALSE(doc.ok());
  EXPECT_THAT(doc.status().message(), HasSubstr("expected a parameter id in [0, 1000000]"));
}

TEST(GraphIo, IdsBeyond64BitsAreErrors) {
  auto doc = ReadText("VERTEX_SE2 9223372036854775808 0 0 0\n");
  ASSERT_FALSE(doc.ok());
  EXPECT_THAT(doc.status().message(), HasSubstr("expected an integer id in the 64-bit"));
}

// The ids at both ends of Key's range (their difference overflows).
TEST(GraphIo, ExtremeIdsAreRead) {
  auto doc = ReadText("EDGE_SE2 -9223372036854775808 9223372036854775807 1 0 0 1 0 0 1 0 1\n");
  ASSERT_TRUE(doc.ok()) << doc.status().ToString();
  EXPECT_EQ(doc->graph.factors()[0].role, FactorRole::kLoopClosure);
}

TEST(GraphIo, EchoedTokensAreCapped) {
  const std::string huge(1000000, '7');
  auto doc = ReadText("VERTEX_SE2 0 " + huge + "x 0 0\n");
  ASSERT_FALSE(doc.ok());
  EXPECT_LT(doc.status().message().size(), 400u);
  EXPECT_THAT(doc.status().message(), HasSubstr("'" + huge.substr(0, 64) + "'…(1000001 bytes)"));
  doc = ReadText(huge + "\n");
  ASSERT_FALSE(doc.ok());
  EXPECT_LT(doc.status().message().size(), 1000u);
}

// The writer refuses, before writing a byte, what its reader would refuse.
TEST(GraphIo, WriterRefusesWhatTheReaderWouldRefuse) {
  auto valid = ReadText("VERTEX_SE2 0 0 0 0\nVERTEX_SE2 1 1 0 0\nEDGE_SE2 0 1 1 0 0 1 0 0 1 0 1\n");
  ASSERT_TRUE(valid.ok());
  struct Case {
    const char* name;
    std::function<void(GraphDocument*)> damage;
    const char* message;
  };
  const std::vector<Case> cases = {
      {"nan vertex",
       [](GraphDocument* d) { d->graph.FindMutableVariable(1)->value[0] = NAN; },
       "VERTEX_SE2 1: the value is not finite"},
      {"inf measurement",
       [](GraphDocument* d) { d->graph.mutable_factors()[0].measurement[0] = INFINITY; },
       "factor 0 (0 -> 1): the measurement is not finite"},
      {"singular information",
       [](GraphDocument* d) { d->graph.mutable_factors()[0].information(2, 2) = 0; },
       "factor 0 (0 -> 1): the information matrix is not finite and symmetric positive"},
      {"self edge",
       [](GraphDocument* d) { d->graph.mutable_factors()[0].keys[1] = 0; },
       "an edge from a vertex to itself"},
      {"code in a comment line",
       [](GraphDocument* d) {
         d->lines.push_back({GraphDocument::LineKind::kVerbatim, d->verbatim.size()});
         d->verbatim.push_back("VERTEX_SE2 7 0 0 0");
       },
       "neither a comment nor a blank line"},
  };
  for (const auto& c : cases) {
    GraphDocument doc = *valid;
    c.damage(&doc);
    std::ostringstream out;
    const Status s = WriteG2o(doc, out);
    ASSERT_FALSE(s.ok()) << c.name;
    EXPECT_THAT(s.message(), HasSubstr(c.message)) << c.name;
    EXPECT_TRUE(out.str().empty()) << c.name;
    const std::string path = ::testing::TempDir() + "/graph_io_refused.g2o";
    std::remove(path.c_str());
    EXPECT_FALSE(WriteG2oFile(doc, path).ok()) << c.name;
    struct stat info {};
    EXPECT_NE(::stat(path.c_str(), &info), 0) << c.name << ": a file was written";
  }
}

}  // namespace
}  // namespace fullslam
