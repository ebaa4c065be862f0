import numpy as np
import pytest

from rotipbot.exceptions import InvalidPoseError
from rotipbot.geometry import rotation_about, se3
from rotipbot.vision import target_pose


def test_chain_maps_points_through_every_frame():
    T_W_E = se3.make(rotation_about("x", np.pi), [0.4, 0.1, 0.5])
    T_E_C = se3.make(p=[0.0, 0.06, 0.02])  # translation-only mount, as in the paper
    T_C_M = se3.make(rotation_about("z", 0.3), [0.01, -0.02, 0.4])
    T_M_T = se3.make(rotation_about("z", np.pi / 4), [0.02, 0.02, 0.0])
    T = target_pose(T_W_E, T_E_C, T_C_M, T_M_T)
    p_T = np.array([0.001, 0.002, 0.003, 1.0])
    step = T_W_E @ (T_E_C @ (T_C_M @ (T_M_T @ p_T)))
    np.testing.assert_allclose(T @ p_T, step, atol=1e-12)


def test_chain_names_the_bad_transform():
    bad = np.eye(4)
    bad[0, 0] = np.nan
    with pytest.raises(InvalidPoseError, match="T_C_M"):
        target_pose(np.eye(4), np.eye(4), bad, np.eye(4))
