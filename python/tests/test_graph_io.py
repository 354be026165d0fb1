"""Graph, Variable, Factor, RobustLoss, ValidationReport, GraphDocument and the
readers/writers of every format the library reads (told apart by their tags)."""

import numpy as np
import pytest

import fullslam

SE2_INFO_TORO = "1 0 1 1 0 0"  # Ixx Ixy Iyy Itt Ixt Iyt
INFO21 = "1 0 0 0 0 0 1 0 0 0 0 1 0 0 0 1 0 0 1 0 1"

FORMATS = {
    "g2o 2D": ("VERTEX_SE2 0 0 0 0\nVERTEX_SE2 1 1 0 0\nVERTEX_XY 5 1 1\n"
               "EDGE_SE2 0 1 1 0 0 1 0 0 1 0 1\nEDGE_SE2_XY 1 5 0 1 1 0 1\n",
               {"between SE2": 1, "pose-point 2D": 1}),
    "g2o 3D": ("VERTEX_SE3:QUAT 0 0 0 0 0 0 0 1\nVERTEX_SE3:QUAT 1 1 0 0 0 0 0 1\n"
               "EDGE_SE3:QUAT 0 1 1 0 0 0 0 0 1 " + INFO21 + "\n", {"between SE3": 1}),
    "TORO": ("VERTEX2 0 0 0 0\nVERTEX2 1 1 0 0\nEDGE2 0 1 1 0 0 " + SE2_INFO_TORO + "\n",
             {"between SE2": 1}),
    "TORO 3D": ("VERTEX3 0 0 0 0 0 0 0\nVERTEX3 1 1 0 0 0 0 0\nEDGE3 0 1 1 0 0 0 0 0 " + INFO21 +
                "\n", {"between SE3": 1}),
    "iSAM": ("ODOMETRY 0 1 1 0 0 0.01 0 0 0.01 0 0.001\nLANDMARK 1 7 1 1 0.1 0 0.1\n",
             {"between SE2": 1, "pose-point 2D": 1}),
    "GTSAM BR": ("VERTEX_SE2 0 0 0 0\nBR 0 7 0.5 1.2 0.01 0.1\n", {"range-bearing 2D": 1}),
    "CPL-SLAM": ("VERTEX_SE2 0 0 0 0\nLANDMARK2 0 1 1 1 1 0 1\n", {"pose-point 2D": 1}),
    "fullslam": ("VERTEX_SE2 0 0 0 0\nVERTEX_XY 3 1 1\nEDGE_PRIOR_SE2 0 0 0 0 1 0 0 1 0 1\n"
                 "EDGE_RANGE_BEARING_SE2_XY 0 3 1.4 0.78 1 0 1\nEDGE_PRIOR_XY 3 1 1 1 0 1\n",
                 {"prior": 2, "range-bearing 2D": 1}),
}


def small_graph():
    g = fullslam.Graph()
    g.add_pose(0, fullslam.Pose2(0, 0, 0))
    g.add_pose(1, fullslam.Pose2(1.1, 0.1, 0.05))
    g.add_point2(5, [1.0, 1.0])
    info = np.diag([100.0, 100.0, 400.0])
    g.add_factor(fullslam.Factor.between_pose2(0, 1, fullslam.Pose2(1, 0, 0), info))
    g.add_factor(fullslam.Factor.pose_point2(1, 5, [0.0, 1.0], np.eye(2) * 50))
    return g


@pytest.mark.parametrize("name", sorted(FORMATS))
def test_every_format_reads(name):
    text, expected = FORMATS[name]
    g = fullslam.read_graph_string(text, name=name)
    counts = {}
    for f in g.factors:
        counts[f.type] = counts.get(f.type, 0) + 1
    assert counts == expected
    fullslam.initialize(g)
    assert all(v.has_estimate for v in g.variables)
    # Written as g2o and read back: the same factors.
    again = fullslam.read_graph_string(fullslam.write_graph_string(g))
    assert [f.type for f in again.factors] == [f.type for f in g.factors]


def test_write_read_roundtrip_is_exact(tmp_path):
    g = small_graph()
    g.set_value(1, [1.0 / 3.0, 2.0 / 7.0, 0.1])
    path = str(tmp_path / "g.g2o")
    fullslam.write_graph(g, path)
    again = fullslam.read_graph(path)
    np.testing.assert_array_equal(again.array("Pose2"), g.array("Pose2"))
    np.testing.assert_array_equal(again.factor(0).information, g.factor(0).information)
    assert again.keys() == [0, 1, 5]


def test_document_keeps_layout(test_data, tmp_path):
    doc = fullslam.read_document(str(test_data / "loop2d.g2o"))
    assert doc.tag_counts["EDGE_SE2"] == 4
    doc.graph.set_value(1, [1.0, 0.0, 1.5])  # Changes through .graph are written.
    out = tmp_path / "out.g2o"
    fullslam.write_graph(doc, str(out))
    text = out.read_text()
    assert text.startswith("# A square loop")
    assert "FIX 0" in text and "VERTEX_SE2 1 1 0 1.5" in text


def test_read_errors_carry_the_library_message(test_data, tmp_path):
    with pytest.raises(fullslam.ParseError) as error:
        fullslam.read_graph(str(test_data / "non_numeric.g2o"))
    assert "non_numeric.g2o:" in str(error.value) and error.value.code == "parse error"
    assert isinstance(error.value, ValueError) and isinstance(error.value, fullslam.Error)
    with pytest.raises(fullslam.IoError):
        fullslam.read_graph(str(tmp_path / "missing.g2o"))
    with pytest.raises(fullslam.ParseError, match="unknown"):
        fullslam.read_graph_string("VERTEX_FOO 1 2 3\n")
    skipped = fullslam.read_graph_string("VERTEX_FOO 1 2 3\nVERTEX_SE2 0 0 0 0\n", skip_unknown=True)
    assert skipped.keys() == [0]


def test_graph_accessors_and_checks():
    g = small_graph()
    assert g.num_poses == 2 and g.num_landmarks == 1 and g.num_factors == 2
    assert g.keys("Point2") == [5]
    assert g.array("Pose2").shape == (2, 3)
    np.testing.assert_allclose(g.point2(5), [1, 1])
    assert g.pose2(1).x == 1.1
    with pytest.raises(KeyError):
        g.variable(42)
    with pytest.raises(fullslam.InvalidArgumentError, match="is a Point2"):
        g.pose2(5)
    with pytest.raises(fullslam.InvalidGraphError, match="duplicate variable id 0"):
        g.add_pose(0, fullslam.Pose2())
    with pytest.raises(IndexError):
        g.factor(7)
    with pytest.raises(fullslam.InvalidArgumentError, match="3 numbers"):
        g.set_value(0, [1.0, 2.0])
    components, n = g.connected_components()
    assert n == 1 and components == [0, 0, 0]
    copy = g.copy()
    copy.set_value(0, [5, 5, 0])
    assert g.pose2(0).x == 0.0


def test_chi2_matches_hand_computation():
    g = small_graph()
    e = g.factor_error(0)
    np.testing.assert_allclose(e, fullslam.Pose2(1, 0, 0).between(g.pose2(0).between(g.pose2(1)))
                               .to_vector(), atol=1e-15)
    assert g.factor_chi2(0) == pytest.approx(e @ np.diag([100.0, 100.0, 400.0]) @ e)
    assert g.total_chi2() == pytest.approx(g.factor_chi2(0) + g.factor_chi2(1))
    g.set_factor_enabled(1, False)
    assert g.total_chi2() == pytest.approx(g.factor_chi2(0))


def test_variable_factor_and_robust_objects():
    v = fullslam.Variable(3, "Pose3")
    assert not v.has_estimate and v.type == "Pose3"
    v.value = [1, 2, 3, 0, 0, 0, 1]
    assert v.has_estimate
    with pytest.raises(fullslam.InvalidArgumentError, match="variable type"):
        fullslam.Variable(1, "Pose4")
    f = fullslam.Factor.between_pose2(0, 1, fullslam.Pose2(), np.eye(3), role="loop_closure")
    assert f.is_loop_closure() and f.keys == [0, 1] and f.dim == 3
    f.robust = "cauchy:2"
    assert f.robust.kernel == "cauchy" and f.robust.scale == 2.0
    f.robust = fullslam.RobustLoss("huber", 1.5)
    assert f.robust.kernel == "huber"
    with pytest.raises(fullslam.InvalidArgumentError):
        f.robust = "nonsense"
    with pytest.raises(fullslam.InvalidArgumentError, match="factor role"):
        f.role = "bogus"
    with pytest.raises(fullslam.InvalidArgumentError, match="3x3"):
        f.information = np.eye(2)
    assert fullslam.RobustLoss.parse("tukey:4").scale == 4.0


def test_validate_names_problems():
    g = small_graph()
    g.add_factor(fullslam.Factor.between_pose2(1, 99, fullslam.Pose2(), np.eye(3)))
    report = g.validate()
    assert not report.ok and any("99" in e for e in report.errors)
    with pytest.raises(fullslam.InvalidGraphError, match="99"):
        g.total_chi2()
