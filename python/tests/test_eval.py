"""ATE / RPE / NEES functions and their result types (ErrorStats, AteStats,
RobustAte, RpeStats, Alignment, MonteCarloSummary, TrajectoryEvaluation)."""

import math

import numpy as np
import pytest

import fullslam


def circle(n=50, offset=(0.0, 0.0, 0.0)):
    t = np.arange(n, dtype=float)
    a = t / n * 2 * math.pi
    return np.column_stack([t, 10 * np.cos(a) + offset[0], 10 * np.sin(a) + offset[1],
                            a + math.pi / 2 + offset[2]])


def test_ate_is_zero_after_alignment_and_sees_noise():
    truth = circle()
    moved = truth.copy()
    c, s = math.cos(0.3), math.sin(0.3)
    moved[:, 1], moved[:, 2] = c * truth[:, 1] - s * truth[:, 2] + 4, s * truth[:, 1] + c * truth[:, 2]
    moved[:, 3] += 0.3
    ate = fullslam.absolute_trajectory_error(moved, truth, align="se2")
    assert isinstance(ate, fullslam.AteStats) and ate.count == 50 and ate.rmse < 1e-9
    assert fullslam.absolute_trajectory_error(moved, truth, align="none").rmse > 1
    noisy = truth.copy()
    noisy[:, 1] += np.random.default_rng(1).normal(0, 0.1, 50)
    assert 0.05 < fullslam.absolute_trajectory_error(noisy, truth).rmse < 0.2
    robust = fullslam.absolute_trajectory_error(noisy, truth, reject_k=5.0).robust
    assert isinstance(robust, fullslam.RobustAte) and robust.kept.count >= 25
    with pytest.raises(fullslam.InvalidArgumentError, match="columns"):
        fullslam.absolute_trajectory_error(truth[:, :2], truth)
    with pytest.raises(fullslam.InvalidArgumentError):
        fullslam.absolute_trajectory_error(truth, truth, align="sim4")


def test_rpe_alignment_and_evaluation():
    truth = circle()
    rpe = fullslam.relative_pose_error(truth, truth, delta=2)
    assert isinstance(rpe, fullslam.RpeStats) and rpe.translation.max < 1e-12
    drifted = circle(offset=(0.0, 0.0, 0.0))
    drifted[25:, 3] += 0.1
    assert fullslam.relative_pose_error(drifted, truth).rotation.max == pytest.approx(0.1)
    with pytest.raises(fullslam.InvalidArgumentError):
        fullslam.relative_pose_error(truth[:, :3], truth)
    a = fullslam.align(truth[:, 1:3] + [1.0, 2.0], truth[:, 1:3], "se2")
    assert isinstance(a, fullslam.Alignment)
    np.testing.assert_allclose(a.translation[:2], [-1, -2], atol=1e-9)
    evaluation = fullslam.evaluate_trajectory(truth, truth)
    assert evaluation.align == "se2" and evaluation.ate.rmse < 1e-12 and evaluation.rpe is not None
    assert '"ate_rmse"' in evaluation.to_json()


def test_nees_and_consistency_bounds():
    assert fullslam.nees([1.0, 2.0], np.diag([1.0, 4.0])) == pytest.approx(2.0)
    e = fullslam.Pose2(1, 1, 0.1).minus(fullslam.Pose2(1, 0, 0))
    assert fullslam.pose2_nees(fullslam.Pose2(1, 1, 0.1), fullslam.Pose2(1, 0, 0),
                               np.eye(3)) == pytest.approx(e @ e)
    with pytest.raises(fullslam.InvalidArgumentError, match="positive definite"):
        fullslam.nees([1.0, 0.0], np.diag([1.0, -1.0]))
    lo, hi = fullslam.chi_square_bounds(3, 50, 0.95)
    assert lo < 3 < hi
    rng = np.random.default_rng(2)
    series = [list(np.sum(rng.normal(size=(30, 3)) ** 2, axis=1)) for _ in range(50)]
    summary = fullslam.summarize_monte_carlo(series, 3)
    assert isinstance(summary, fullslam.MonteCarloSummary)
    assert summary.fraction_inside > 0.8 and abs(summary.overall_average - 3) < 0.3
    stats = fullslam.summarize([3.0, 4.0])
    assert isinstance(stats, fullslam.ErrorStats) and stats.rmse == pytest.approx(math.sqrt(12.5))
