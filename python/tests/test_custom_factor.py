"""CustomFactor / CustomFactorBase: residuals (and Jacobians) written in
Python, solved by the Optimizer and the Mapper; their errors as exceptions."""

import numpy as np
import pytest

import fullslam


def range_factor(pose, beacon, measured, sigma, analytic):
    """A range to a known beacon from a Pose2, whitened by sigma."""
    beacon = np.asarray(beacon, dtype=float)

    def residual(values):
        d = values[0][:2] - beacon
        return [(np.linalg.norm(d) - measured) / sigma]

    def jacobian(values):
        d = values[0][:2] - beacon
        return [np.array([[d[0], d[1], 0.0]]) / (np.linalg.norm(d) * sigma)]

    return fullslam.CustomFactor([pose], ["Pose2"], 1, residual, jacobian if analytic else None)


def beacon_graph(analytic):
    """Pose 1 located by three ranges alone (pose 0 fixed, no odometry to it)."""
    g = fullslam.Graph()
    g.add_pose(0, fullslam.Pose2())
    g.set_fixed(0)
    g.add_pose(1, fullslam.Pose2(3.0, 1.0, 0.2))
    truth = np.array([2.0, 2.0])
    for beacon in ([0.0, 0.0], [5.0, 0.0], [0.0, 5.0]):
        g.add_factor(fullslam.Factor.custom(
            range_factor(1, beacon, np.linalg.norm(truth - beacon), 0.01, analytic)))
    # The heading only through a prior (the ranges do not see it).
    g.add_factor(fullslam.Factor.prior_pose2(1, fullslam.Pose2(2, 2, 0.3), np.eye(3)))
    return g, truth


@pytest.mark.parametrize("analytic", [True, False], ids=["jacobian", "central-differences"])
def test_python_factor_is_solved(analytic):
    g, truth = beacon_graph(analytic)
    assert g.total_chi2() > 1e3
    s = fullslam.Optimizer().optimize(g)
    assert s.ok and s.final_chi2 < 1e-6
    np.testing.assert_allclose(g.pose2(1).translation, truth, atol=1e-6)
    f = g.factor(0)
    assert f.type == "custom" and f.custom_factor.keys == [1] and f.custom_factor.types == ["Pose2"]


def test_python_factor_in_the_mapper():
    m = fullslam.Mapper()
    m.add_pose(0, fullslam.Pose2())
    m.add_odometry(0, 1, fullslam.Pose2(1, 0, 0), np.eye(3) * 100)
    # A GPS-like fix of pose 1's position, with a Jacobian.
    fix = np.array([1.5, 0.0])
    factor = fullslam.CustomFactor(
        [1], ["Pose2"], 2,
        residual=lambda v: (v[0][:2] - fix) / 0.1,
        jacobian=lambda v: [np.array([[10.0, 0, 0], [0, 10.0, 0]])])
    m.add_custom_factor(factor, role="other")
    m.solve()
    # Odometry says 1 (σ 0.1), the fix 1.5 (σ 0.1): the solution splits the difference.
    assert m.pose2(1).x == pytest.approx(1.25, abs=1e-9)
    assert m.marginal(1)[0, 0] == pytest.approx(0.005, rel=1e-6)


def test_python_factor_errors():
    with pytest.raises(fullslam.InvalidArgumentError, match="distinct"):
        fullslam.CustomFactor([1, 1], ["Pose2", "Pose2"], 1, lambda v: [0])
    with pytest.raises(fullslam.InvalidArgumentError, match="keys but"):
        fullslam.CustomFactor([1], ["Pose2", "Pose2"], 1, lambda v: [0])
    with pytest.raises(fullslam.InvalidArgumentError, match="callable"):
        fullslam.CustomFactor([1], ["Pose2"], 1, 42)
    with pytest.raises(fullslam.InvalidArgumentError, match="residual_dim"):
        fullslam.CustomFactor([1], ["Pose2"], 0, lambda v: [])

    def graph_with(factor):
        g = fullslam.Graph()
        g.add_pose(1, fullslam.Pose2(1, 0, 0))
        g.add_factor(fullslam.Factor.custom(factor))
        g.add_factor(fullslam.Factor.prior_pose2(1, fullslam.Pose2(), np.eye(3)))
        return g

    def raising(values):
        raise ZeroDivisionError("inside the residual")

    g = graph_with(fullslam.CustomFactor([1], ["Pose2"], 1, raising))
    with pytest.raises(ZeroDivisionError, match="inside the residual"):
        fullslam.Optimizer().optimize(g)
    with pytest.raises(ZeroDivisionError):
        g.total_chi2()
    wrong = graph_with(fullslam.CustomFactor([1], ["Pose2"], 2, lambda v: [1.0]))
    with pytest.raises(ValueError, match="2 numbers"):
        fullslam.Optimizer().optimize(wrong)
    bad_jacobian = graph_with(fullslam.CustomFactor([1], ["Pose2"], 1, lambda v: [v[0][0]],
                                                    lambda v: [np.zeros((2, 3))]))
    with pytest.raises(ValueError, match="must be 1x3"):
        fullslam.Optimizer().optimize(bad_jacobian)
