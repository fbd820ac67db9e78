"""Tests of imubio.rotations against scipy's Rotation and analytic cases."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from imubio.errors import DegenerateInputError
from imubio.rotations import (
    matrix_from_quat,
    quat_conjugate,
    quat_from_matrix,
    quat_multiply,
    quat_unwrap,
    rotation_angle,
)


def _random_quats(rng, n):
    return Rotation.random(n, random_state=rng).as_quat(scalar_first=True)


def test_quat_from_matrix_matches_scipy():
    rng = np.random.default_rng(1)
    r = Rotation.random(200, random_state=rng)
    q = quat_from_matrix(r.as_matrix())
    # independent reference: scipy's quaternion, sign fixed to w >= 0
    ref = r.as_quat(scalar_first=True)
    ref *= np.where(ref[:, :1] < 0, -1.0, 1.0)
    assert np.allclose(q, ref, atol=1e-12)
    assert (q[:, 0] >= 0).all()


def test_quat_from_matrix_roundtrip_leading_dims():
    rng = np.random.default_rng(2)
    q = _random_quats(rng, 24).reshape(2, 3, 4, 4)
    R = matrix_from_quat(q)
    assert R.shape == (2, 3, 4, 3, 3)
    q2 = quat_from_matrix(R)
    # same rotation: |<q, q2>| = 1
    assert np.allclose(np.abs(np.sum(q * q2, axis=-1)), 1.0, atol=1e-12)


def test_quat_from_matrix_reflection_raises():
    R = np.diag([1.0, 1.0, -1.0])  # det = -1: a mirror, not a rotation
    with pytest.raises(DegenerateInputError, match="reflection"):
        quat_from_matrix(R)


def test_quat_from_matrix_not_orthonormal_raises():
    with pytest.raises(DegenerateInputError, match="not a proper rotation"):
        quat_from_matrix(np.diag([1.0, 1.0, 1.01]))


def test_quat_from_matrix_nan_rows_propagate():
    rng = np.random.default_rng(3)
    R = Rotation.random(5, random_state=rng).as_matrix()
    R[2, 0, 1] = np.nan
    q = quat_from_matrix(R)
    assert np.isnan(q[2]).all()
    assert np.isfinite(q[[0, 1, 3, 4]]).all()


def test_matrix_from_quat_matches_scipy_and_normalises():
    rng = np.random.default_rng(4)
    q = _random_quats(rng, 100)
    scale = rng.uniform(0.5, 2.0, size=(100, 1))
    R = matrix_from_quat(q * scale)
    assert np.allclose(R, Rotation.from_quat(q, scalar_first=True).as_matrix(), atol=1e-12)


def test_matrix_from_quat_zero_norm_raises():
    with pytest.raises(DegenerateInputError, match="zero norm"):
        matrix_from_quat(np.zeros((3, 4)))


def test_matrix_from_quat_bad_shape_raises():
    with pytest.raises(DegenerateInputError, match=r"\(\.\.\., 4\)"):
        matrix_from_quat(np.ones((3, 3)))


def test_quat_multiply_matches_matrix_product():
    rng = np.random.default_rng(5)
    p, q = _random_quats(rng, 50), _random_quats(rng, 50)
    pq = quat_multiply(p, q)
    assert np.allclose(matrix_from_quat(pq), matrix_from_quat(p) @ matrix_from_quat(q), atol=1e-12)


def test_quat_multiply_hamilton_units():
    one, i, j, k = np.eye(4)
    assert np.array_equal(quat_multiply(i, j), k)
    assert np.array_equal(quat_multiply(j, i), -k)
    assert np.array_equal(quat_multiply(i, i), -one)
    assert np.array_equal(quat_multiply(np.stack([i, j]), k), np.stack([-j, i]))  # broadcasting


def test_quat_conjugate_is_inverse():
    rng = np.random.default_rng(6)
    q = _random_quats(rng, 30)
    prod = quat_multiply(q, quat_conjugate(q))
    assert np.allclose(prod, [1.0, 0.0, 0.0, 0.0], atol=1e-12)


def test_quat_unwrap_removes_random_sign_flips():
    rng = np.random.default_rng(7)
    t = np.linspace(0.0, 4.0, 400)
    q = Rotation.from_rotvec(np.stack([np.sin(t), 0.5 * t, np.cos(2 * t)], axis=1)).as_quat(
        scalar_first=True
    )
    q = quat_unwrap(q)  # the smooth reference
    flips = np.where(rng.random(400) < 0.3, -1.0, 1.0)
    flips[0] = 1.0
    out = quat_unwrap(q * flips[:, None])
    assert np.allclose(out, q, atol=1e-15)
    assert (np.sum(out[1:] * out[:-1], axis=1) > 0).all()


def test_quat_unwrap_bridges_nan_gap():
    q = np.array([[1.0, 0, 0, 0], [np.nan] * 4, [np.nan] * 4, [-0.995, -0.0998, 0, 0]])
    out = quat_unwrap(q)
    assert np.isnan(out[1:3]).all()
    assert out[3, 0] > 0


def test_quat_unwrap_short_and_bad_shape():
    assert np.array_equal(quat_unwrap(np.array([[0.0, 1, 0, 0]])), [[0.0, 1, 0, 0]])
    with pytest.raises(DegenerateInputError):
        quat_unwrap(np.ones((2, 3, 4)))


def test_rotation_angle_matches_scipy_magnitude():
    rng = np.random.default_rng(8)
    r = Rotation.random(100, random_state=rng)
    assert np.allclose(rotation_angle(r.as_matrix()), r.magnitude(), atol=1e-12)


def test_rotation_angle_small_angle_accurate():
    # arccos((tr - 1)/2) loses ~1e-8 rad here; the quaternion form must not
    angle = 1e-9
    R = Rotation.from_rotvec([angle, 0.0, 0.0]).as_matrix()
    assert abs(rotation_angle(R) - angle) < 1e-15
