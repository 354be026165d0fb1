"""Pose2, Pose3 and the geometry functions: numpy in and out, the library's
conventions (theta wrapped, quaternions [qx, qy, qz, qw]), Jacobians against
central differences, bad input as exceptions."""

import math
import pickle

import numpy as np
import pytest

import fullslam


def numeric_jacobian(f, x, step=1e-6):
    x = np.asarray(x, dtype=float)
    columns = []
    for i in range(x.size):
        d = np.zeros_like(x)
        d[i] = step
        columns.append((f(x + d) - f(x - d)) / (2 * step))
    return np.column_stack(columns)


def test_pose2_values_and_wrapping():
    p = fullslam.Pose2(1.0, 2.0, 3 * math.pi / 2)
    assert p.x == 1.0 and p.y == 2.0
    assert p.theta == pytest.approx(-math.pi / 2)
    assert isinstance(p.translation, np.ndarray)
    np.testing.assert_allclose(p.rotation, [[0, 1], [-1, 0]], atol=1e-15)
    np.testing.assert_allclose(fullslam.Pose2.from_vector([1, 2, 0.5]).to_vector(), [1, 2, 0.5])


def test_pose2_compose_between_inverse():
    a = fullslam.Pose2(1.0, 0.5, 0.3)
    b = fullslam.Pose2(-0.2, 2.0, -1.1)
    np.testing.assert_allclose(a.between(a * b).to_vector(), b.to_vector(), atol=1e-12)
    np.testing.assert_allclose((a * a.inverse()).to_vector(), [0, 0, 0], atol=1e-12)
    np.testing.assert_allclose(a.transform_from(a.transform_to([3.0, 4.0])), [3, 4])
    np.testing.assert_allclose(a.plus(b.minus(a)).to_vector(), b.to_vector(), atol=1e-12)


def test_pose2_jacobians_match_central_differences():
    a = fullslam.Pose2(1.0, 0.5, 0.3)
    b = fullslam.Pose2(-0.2, 2.0, -1.1)
    c, J_a, J_b = a.compose(b, jacobians=True)
    np.testing.assert_allclose(c.to_vector(), (a * b).to_vector())
    np.testing.assert_allclose(
        J_a, numeric_jacobian(
            lambda v: fullslam.Pose2.from_vector(a.to_vector() + v).compose(b).to_vector(),
            np.zeros(3)), atol=1e-7)
    np.testing.assert_allclose(
        J_b, numeric_jacobian(
            lambda v: a.compose(fullslam.Pose2.from_vector(b.to_vector() + v)).to_vector(),
            np.zeros(3)), atol=1e-7)
    q, J_pose, J_p = a.transform_to(np.array([2.0, -1.0]), jacobians=True)
    assert J_pose.shape == (2, 3) and J_p.shape == (2, 2)
    np.testing.assert_allclose(
        J_p, numeric_jacobian(lambda p: a.transform_to(p), [2.0, -1.0]), atol=1e-7)
    inc, J_u = fullslam.unicycle_increment(1.0, 0.2, 0.5, jacobian=True)
    np.testing.assert_allclose(
        J_u, numeric_jacobian(lambda u: fullslam.unicycle_increment(u[0], u[1], 0.5).to_vector(),
                              [1.0, 0.2]), atol=1e-7)


def test_pose3_quaternion_layout_and_operations():
    q = fullslam.quaternion_exp([0.1, -0.2, 0.3])
    assert q.shape == (4,)
    np.testing.assert_allclose(fullslam.quaternion_log(q), [0.1, -0.2, 0.3], atol=1e-12)
    a = fullslam.Pose3([1.0, 2.0, 3.0], q)
    np.testing.assert_allclose(a.translation, [1, 2, 3])
    np.testing.assert_allclose(a.quaternion, q)
    T = a.matrix()
    assert T.shape == (4, 4)
    np.testing.assert_allclose(fullslam.Pose3.from_matrix(T).quaternion, q, atol=1e-12)
    b = fullslam.Pose3.from_roll_pitch_yaw([0.5, 0, 0], 0.1, 0.2, 0.3)
    np.testing.assert_allclose(a.between(a * b).matrix(), b.matrix(), atol=1e-12)
    np.testing.assert_allclose(a.plus(b.minus(a)).matrix(), b.matrix(), atol=1e-12)
    p = np.array([0.3, -0.4, 2.0])
    np.testing.assert_allclose(a.transform_from(a.transform_to(p)), p, atol=1e-12)
    _, J_pose, J_p = a.transform_to(p, jacobians=True)
    assert J_pose.shape == (3, 6)
    np.testing.assert_allclose(J_p, a.rotation_matrix.T, atol=1e-12)
    np.testing.assert_allclose(fullslam.skew([1, 2, 3]) @ [4, 5, 6], np.cross([1, 2, 3], [4, 5, 6]))


def test_poses_pickle_and_repr():
    a = fullslam.Pose2(1.5, -2.0, 0.25)
    assert pickle.loads(pickle.dumps(a)).to_vector().tolist() == a.to_vector().tolist()
    assert repr(a) == "Pose2(x=1.5, y=-2, theta=0.25)"
    b = fullslam.Pose3([1, 2, 3], [0, 0, 0, 1])
    np.testing.assert_array_equal(pickle.loads(pickle.dumps(b)).matrix(), b.matrix())
    assert "quaternion=[0, 0, 0, 1]" in repr(b)


def test_bad_input_raises():
    with pytest.raises(fullslam.InvalidArgumentError, match="quaternion"):
        fullslam.Pose3([0, 0, 0], [0, 0, 0, 0])
    with pytest.raises(ValueError):
        fullslam.Pose3([0, 0, 0], [0, 0, 0, float("nan")])
    with pytest.raises(fullslam.InvalidArgumentError, match="rotation"):
        fullslam.Pose3.from_matrix(np.diag([2.0, 1, 1, 1]))
    with pytest.raises(TypeError):
        fullslam.Pose2.from_vector([1, 2])
