"""Quaternion helpers: from a rotation matrix and after body rates, against the matrix forms."""

import math

import numpy as np

from racer.geometry import matrix_from_euler, matrix_from_quat, quat_after_body_rates, quat_from_matrix


def test_quat_from_matrix_round_trips_every_branch():
    for roll, pitch, yaw in [(0.1, -0.2, 0.3), (3.0, 0.1, -0.2), (0.2, 3.0, 1.0), (0.1, 0.2, 3.1), (math.pi, 0.0, 0.0)]:
        r = matrix_from_euler(roll, pitch, yaw)
        q = np.array(quat_from_matrix(r))
        assert abs(np.linalg.norm(q) - 1) < 1e-12 and np.allclose(matrix_from_quat(q), r, atol=1e-12)


def test_body_rates_turn_the_attitude_about_the_body_axes():
    q0 = np.array(quat_from_matrix(matrix_from_euler(0.0, 0.0, 0.5)))
    q = q0
    for _ in range(100):
        q = quat_after_body_rates(q, (0.0, 0.0, 1.0), 0.01)  # 1 rad about body z
    assert np.allclose(matrix_from_quat(q), matrix_from_euler(0.0, 0.0, 1.5), atol=1e-9)
    assert np.array_equal(quat_after_body_rates(q0, (0.0, 0.0, 0.0), 0.02), q0)
