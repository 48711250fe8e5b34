"""NED/FRD (MAVLink, PX4) <-> ENU/FLU (ours): stated once in frames, checked both ways."""

import numpy as np
import pinocchio as pin
import pytest

from aerialmanip import frames


def test_world_axes_map_as_named():
    east, north, up = np.eye(3)
    np.testing.assert_allclose(frames.ned_from_enu(north), [1, 0, 0])
    np.testing.assert_allclose(frames.ned_from_enu(east), [0, 1, 0])
    np.testing.assert_allclose(frames.ned_from_enu(up), [0, 0, -1])
    np.testing.assert_allclose(frames.frd_from_flu([0, 1, 0]), [0, -1, 0])  # left -> -right
    np.testing.assert_allclose(frames.frd_from_flu([0, 0, 1]), [0, 0, -1])  # up -> -down


def test_vectors_round_trip_both_ways():
    rng = np.random.default_rng(3)
    for v in rng.normal(size=(20, 3)):
        np.testing.assert_allclose(frames.enu_from_ned(frames.ned_from_enu(v)), v, atol=1e-15)
        np.testing.assert_allclose(frames.ned_from_enu(frames.enu_from_ned(v)), v, atol=1e-15)
        np.testing.assert_allclose(frames.flu_from_frd(frames.frd_from_flu(v)), v, atol=1e-15)


def test_attitude_round_trip_and_is_a_rotation():
    rng = np.random.default_rng(4)
    for _ in range(20):
        R_WB = pin.exp3(rng.normal(size=3))
        R_NED_FRD = frames.R_NED_FRD_from_R_WB(R_WB)
        np.testing.assert_allclose(R_NED_FRD @ R_NED_FRD.T, np.eye(3), atol=1e-12)
        assert np.linalg.det(R_NED_FRD) == pytest.approx(1.0)
        np.testing.assert_allclose(frames.R_WB_from_R_NED_FRD(R_NED_FRD), R_WB, atol=1e-12)
        # A body vector maps to the same physical world vector in either convention.
        f_B = rng.normal(size=3)
        np.testing.assert_allclose(R_NED_FRD @ frames.frd_from_flu(f_B), frames.ned_from_enu(R_WB @ f_B), atol=1e-12)


def test_heading_facing_north_is_zero_in_ned_and_pi_over_2_in_enu():
    assert frames.yaw_ned_from_enu(np.pi / 2) == pytest.approx(0.0)
    assert frames.yaw_ned_from_enu(0.0) == pytest.approx(np.pi / 2)  # east
    for yaw in np.linspace(-3.1, 3.1, 13):
        assert frames.yaw_enu_from_ned(frames.yaw_ned_from_enu(yaw)) == pytest.approx(yaw)
        # the NED heading is the ZYX yaw of R_NED_FRD
        R_NED_FRD = frames.R_NED_FRD_from_R_WB(pin.rpy.rpyToMatrix(0.0, 0.0, yaw))
        assert pin.rpy.matrixToRpy(R_NED_FRD)[2] == pytest.approx(frames.yaw_ned_from_enu(yaw))


def test_body_rates_flip_with_frd():
    # Yawing left (counter-clockwise seen from above) is +z in FLU, -z (negative yaw rate) in FRD.
    np.testing.assert_allclose(frames.frd_from_flu([0.1, 0.2, 0.3]), [0.1, -0.2, -0.3])


def test_the_tilt_cosine_of_a_whole_log_equals_each_rotation_matrix():
    """frames.world_z_of_body_z (the summary's max tilt, vectorised) against R_WB[2, 2] of
    frames.rotation_from_quat_xyzw quaternion by quaternion, unnormalised ones included."""
    from aerialmanip import frames

    quats = np.random.default_rng(3).normal(size=(500, 4)) * np.array([1.0, 1.0, 1.0, 3.0])
    expected = np.array([frames.rotation_from_quat_xyzw(quat)[2, 2] for quat in quats])
    np.testing.assert_allclose(frames.world_z_of_body_z(quats), expected, rtol=0, atol=1e-14)
