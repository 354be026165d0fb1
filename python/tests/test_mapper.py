"""Mapper, MapperOptions, MergeOptions/MergeSummary/MergeRecord: incremental
add and solve, enable/disable, outlier methods, marginals as numpy arrays."""

import numpy as np
import pytest

import fullslam

INFO = np.diag([400.0, 400.0, 2500.0])


def square_run(mapper, laps=2):
    """Odometry around a 4 m square, a loop closure each time pose 0's corner comes back."""
    step = fullslam.Pose2(1.0, 0.0, np.pi / 2)
    ids = []
    mapper.add_pose(0, fullslam.Pose2())
    for i in range(1, 4 * laps + 1):
        mapper.add_odometry(i - 1, i, step, INFO)
        ids.append(i)
    return [mapper.add_loop_closure(0, 4 * k, fullslam.Pose2(), INFO) for k in range(1, laps + 1)]


def test_incremental_add_solve_and_estimates():
    m = fullslam.Mapper(max_iterations=50)
    loops = square_run(m)
    assert loops == [8, 9]
    s = m.solve()
    assert s.ok and s.final_chi2 < 1e-12 and len(m.solves) == 1
    np.testing.assert_allclose(m.pose2(2).to_vector()[:2], [1.0, 1.0], atol=1e-9)
    assert m.graph.num_factors == 10
    with pytest.raises(fullslam.InvalidArgumentError):
        m.pose2(99)
    with pytest.raises(fullslam.InvalidArgumentError):
        m.add_odometry(50, 51, fullslam.Pose2(), INFO)
    with pytest.raises(fullslam.InvalidArgumentError):
        m.add_loop_closure(0, 1, fullslam.Pose2(), -np.eye(3))
    # A new pose starts at `initial` when one is given.
    m.add_odometry(8, 20, fullslam.Pose2(1, 0, 0), INFO, initial=fullslam.Pose2(5, -2, 0.5))
    np.testing.assert_allclose(m.pose2(20).to_vector(), [5.0, -2.0, 0.5], atol=0)


def test_marginals_are_numpy_and_consistent():
    m = fullslam.Mapper()
    square_run(m)
    m.solve()
    cov = m.marginal(3)
    assert isinstance(cov, np.ndarray) and cov.shape == (3, 3)
    np.testing.assert_allclose(cov, cov.T, atol=1e-15)
    assert np.all(np.linalg.eigvalsh(cov) > 0)
    np.testing.assert_array_equal(m.marginal(0), np.zeros((3, 3)))  # The gauge.
    several = m.marginals([1, 3])
    np.testing.assert_allclose(several[1], cov, rtol=1e-12)
    joint = m.joint_marginal([1, 3])
    assert joint.shape == (6, 6)
    np.testing.assert_allclose(joint[3:, 3:], cov, rtol=1e-12)
    groups = m.joint_marginals([[1, 2], [3]])
    assert [j.shape for j in groups] == [(6, 6), (3, 3)]


def test_enable_disable_and_outlier_methods():
    m = fullslam.Mapper(outliers="dcs")
    square_run(m, laps=1)
    bad = m.add_loop_closure(1, 3, fullslam.Pose2(5, 5, 1), INFO)
    s = m.solve()
    assert s.outlier_method == "dcs"
    assert {c.factor: c.inlier for c in s.loop_closures}[bad] is False
    m.disable_factor(bad)
    assert m.graph.factor(bad).enabled is False
    assert all(c.factor != bad for c in m.solve().loop_closures)
    m.enable_factor(bad)
    m.remove_factor(bad)
    with pytest.raises(fullslam.InvalidArgumentError):
        m.enable_factor(bad)


def test_options_objects_and_scheduled_solves():
    o = fullslam.MapperOptions(solve_every=2)
    o.solver.max_iterations = 20
    m = fullslam.Mapper(o, keep_problem=False)
    m.add_pose(0, fullslam.Pose2())
    for i in range(1, 4):
        m.add_odometry(i - 1, i, fullslam.Pose2(1, 0, 0), INFO)
    assert m.last_scheduled_solve is not None or len(m.solves) >= 1
    with pytest.raises(TypeError, match="solve_evry"):
        fullslam.Mapper(solve_evry=3)
    with pytest.raises(fullslam.InvalidArgumentError):
        fullslam.Mapper(solve_every=-1)
    merge = fullslam.MergeOptions(enabled=True, gating_radius=1.0)
    assert merge.gating_radius == 1.0 and fullslam.Mapper(merge=merge) is not None


def test_landmarks_and_merging():
    m = fullslam.Mapper()
    m.add_pose(0, fullslam.Pose2())
    m.add_odometry(0, 1, fullslam.Pose2(1, 0, 0), INFO)
    rb = np.diag([100.0, 2500.0])
    # Two landmarks, one object: sighted from different poses at the same place.
    m.add_range_bearing(0, 100, np.hypot(2, 1), np.arctan2(1, 2), rb)
    m.add_range_bearing(1, 101, np.hypot(1, 1), np.arctan2(1, 1), rb)
    m.add_landmark_descriptor(100, 0.3)
    m.add_landmark_descriptor(101, 0.3)
    m.solve()
    np.testing.assert_allclose(m.point2(100), [2, 1], atol=1e-9)
    passed = m.merge_landmarks()
    assert isinstance(passed, fullslam.MergeSummary) and passed.merged == 1
    assert len(m.merges) == 1 and m.merged_into(m.merges[0].removed) == m.merges[0].kept
    m.undo_merge(0)
    assert m.merges[0].undone


def test_from_graph(test_data):
    g = fullslam.read_graph(str(test_data / "loop2d.g2o"))
    m = fullslam.Mapper.from_graph(g, max_iterations=30)
    assert m.solve().final_chi2 < 1e-9
    fresh = fullslam.read_graph_string("EDGE_SE2 0 1 1 0 0 1 0 0 1 0 1\n")
    with pytest.raises(fullslam.Error):
        fullslam.Mapper.from_graph(fresh)


def test_update_solves_a_window_then_in_full_on_a_disagreeing_loop():
    options = fullslam.MapperOptions(incremental=fullslam.IncrementalOptions(window_poses=3))
    assert options.incremental.window_poses == 3
    m = fullslam.Mapper(options)
    m.add_pose(0, fullslam.Pose2())
    first = m.update()
    assert not first.local  # No full solve before it.
    step = fullslam.Pose2(1.0, 0.0, 0.0)
    for i in range(1, 8):
        m.add_odometry(i - 1, i, step, INFO)
        assert m.update().local
    # A loop closure a metre off the chained estimate: the rule solves in full.
    m.add_loop_closure(7, 0, fullslam.Pose2(-6.0, 0.0, 0.0), INFO)
    full = m.update()
    assert not full.local and full.ok
    assert m.solve().ok
    with pytest.raises(fullslam.InvalidArgumentError):
        fullslam.Mapper(incremental=fullslam.IncrementalOptions(window_poses=0))
