import numpy as np
import pytest

from rotipbot.exceptions import InvalidInputError
from rotipbot.vision.aruco import MarkerNotFoundError, detect_marker


def test_marker_pose_from_the_simulated_camera_matches_the_stack(make_episode_setup):
    """Recovered marker pose vs the simulator's truth: depth refinement within 2 mm and 2 deg."""
    rig, camera, ep, views, _ = make_episode_setup(n_sheets=10)
    from rotipbot.geometry import se3
    from rotipbot.sim.cell import CAMERA_OFFSET

    ep._move("vision", views[0])
    frame = camera.read()
    mp = detect_marker(frame.rgb, frame.K, 0.0225, depth=frame.depth)
    T_S_M = rig.cell.T_S_W @ rig.arm.pose() @ se3.make(p=CAMERA_OFFSET) @ mp.T_C_M
    truth = rig.cell.to_stand(rig.cell.data.geom("marker").xpos[None])[0]
    assert np.linalg.norm(T_S_M[:3, 3] - truth) < 0.002
    assert np.degrees(np.arccos(np.clip(T_S_M[2, 2], -1, 1))) < 2.0  # marker normal = stack normal
    with pytest.raises(MarkerNotFoundError):
        detect_marker(np.full_like(frame.rgb, 200), frame.K, 0.0225)


def test_bad_input_is_named():
    with pytest.raises(InvalidInputError, match="rgb"):
        detect_marker(np.zeros((4, 4), np.uint8), np.eye(3), 0.02)
    with pytest.raises(InvalidInputError, match="depth"):
        detect_marker(np.zeros((4, 4, 3), np.uint8), np.eye(3), 0.02, depth=np.zeros((3, 3), np.float32))
