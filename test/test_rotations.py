"""Quaternion / rotation-matrix helpers against independent facts."""
import math

import numpy as np
import pytest

from flightwind_ros.core import rotations as r


def _rand_q(rng):
    return r.normalize(rng.normal(size=4))


def test_rotate_matches_matrix_and_inverse():
    rng = np.random.default_rng(1)
    for _ in range(50):
        q = _rand_q(rng)
        v = rng.normal(size=3)
        np.testing.assert_allclose(r.rotate(q, v), r.to_matrix(q) @ v, atol=1e-12)
        np.testing.assert_allclose(r.rotate_inverse(q, r.rotate(q, v)), v, atol=1e-12)
        R = r.to_matrix(q)
        np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-12)
        assert np.linalg.det(R) == pytest.approx(1.0, abs=1e-12)


def test_product_composes_rotations():
    rng = np.random.default_rng(2)
    p, q = _rand_q(rng), _rand_q(rng)
    np.testing.assert_allclose(r.to_matrix(r.mul(p, q)), r.to_matrix(p) @ r.to_matrix(q), atol=1e-12)
    np.testing.assert_allclose(r.mul(q, r.conj(q)), r.IDENTITY, atol=1e-12)


def test_matrix_roundtrip_all_branches():
    rng = np.random.default_rng(3)
    cases = [r.from_axis_angle(a, math.pi - 1e-3) for a in np.eye(3)] + [_rand_q(rng) for _ in range(30)]
    for q in cases:
        q2 = r.from_matrix(r.to_matrix(q))
        assert r.angle_between(q, q2) < 1e-12


def test_yaw_90_maps_body_x_to_north():
    q = r.from_euler(0.0, 0.0, math.pi / 2)      # ENU: yaw 90 deg = facing north
    np.testing.assert_allclose(r.rotate(q, [1, 0, 0]), [0, 1, 0], atol=1e-12)
    q = r.from_euler(0.0, math.radians(30), 0.0)  # FLU: positive pitch tips the nose down
    assert r.rotate(q, [1, 0, 0])[2] == pytest.approx(-0.5)


@pytest.mark.parametrize("rpy", [(0.3, -0.4, 2.0), (-1.0, 1.2, -3.0), (0.1, 0.0, 0.0)])
def test_euler_roundtrip(rpy):
    np.testing.assert_allclose(r.to_euler(r.from_euler(*rpy)), rpy, atol=1e-12)


def test_exp_body_is_exact_rotation():
    q = r.exp_body(r.IDENTITY, [0.0, 1.0, 0.0], math.pi)
    assert r.angle_between(q, r.from_axis_angle([0, 1, 0], math.pi)) < 1e-12
