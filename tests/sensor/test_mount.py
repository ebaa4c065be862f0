import numpy as np
import pytest

from rotipbot.sensor import FingerMount


def test_spin_is_unlimited_and_periodic(model):
    mount = FingerMount.at([0.02, 0.0, 0.0])
    n = np.array([0.1, 0.2, -0.97])
    a = mount.direction_to_ee(n, 0.3)
    b = mount.direction_to_ee(n, 0.3 + 6 * 2 * np.pi)  # six full turns later
    np.testing.assert_allclose(a, b, atol=1e-12)


def test_camera_pose_puts_hemisphere_centre_on_spin_axis(offset_model):
    mount = FingerMount.at([0.02, 0.0, 0.05])
    for spin in (0.0, 1.0, 17.0):
        T = mount.T_E_C(offset_model, spin)
        centre_E = T[:3, :3] @ offset_model.membrane.centre + T[:3, 3]
        np.testing.assert_allclose(centre_E, [0.02, 0.0, 0.05], atol=1e-12)


def test_quarter_turn_rotates_x_to_y(model):
    mount = FingerMount.at([0.0, 0.0, 0.0])
    np.testing.assert_allclose(mount.direction_to_ee([1.0, 0.0, 0.0], np.pi / 2), [0.0, 1.0, 0.0], atol=1e-12)


def test_bad_mount():
    from rotipbot.exceptions import InvalidPoseError

    with pytest.raises(InvalidPoseError):
        FingerMount.from_matrix(np.full((4, 4), 2.0))
