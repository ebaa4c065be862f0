import numpy as np
import pytest

from rotipbot.exceptions import InvalidInputError
from rotipbot.vision.aruco import MarkerNotFoundError, detect_marker


def test_marker_pose_from_the_simulated_camera_matches_the_stack(make_episode_setup):
    """Recovered marker pose vs the simulator's truth: depth refinement within 2 mm and 2 deg."""
    rig, ep, views = make_episode_setup(n_sheets=10)
    from rotipbot.geometry import se3
    from rotipbot.sim.cell import CAMERA_OFFSET

    ep.move("vision", views[0])
    frame = rig.camera.read()
    mp = detect_marker(frame.rgb, frame.K, 0.0225, depth=frame.depth)
    T_S_M = rig.cell.T_S_W @ rig.arm.pose() @ se3.make(p=CAMERA_OFFSET) @ mp.T_C_M
    truth = rig.cell.to_stand(rig.cell.data.site("marker").xpos[None])[0]
    assert np.linalg.norm(T_S_M[:3, 3] - truth) < 0.002
    assert np.degrees(np.arccos(np.clip(T_S_M[2, 2], -1, 1))) < 2.0  # marker normal = stack normal
    assert np.degrees(np.arccos(np.clip(T_S_M[0, 0], -1, 1))) < 2.0  # printed with its x along the bisector
    with pytest.raises(MarkerNotFoundError):
        detect_marker(np.full_like(frame.rgb, 200), frame.K, 0.0225)


def test_bad_input_is_named():
    with pytest.raises(InvalidInputError, match="rgb"):
        detect_marker(np.zeros((4, 4), np.uint8), np.eye(3), 0.02)
    with pytest.raises(InvalidInputError, match="depth"):
        detect_marker(np.zeros((4, 4, 3), np.uint8), np.eye(3), 0.02, depth=np.zeros((3, 3), np.float32))
    rgb, K = np.zeros((480, 640, 3), np.uint8), np.array([[600.0, 0, 320], [0, 600, 240], [0, 0, 1]])
    with pytest.raises(InvalidInputError, match="not a camera matrix"):
        detect_marker(rgb, np.zeros((3, 3)), 0.02)
    with pytest.raises(InvalidInputError, match="millimetres"):
        detect_marker(rgb, K, 0.02, depth=np.full((480, 640), 500, np.uint16))
    with pytest.raises(InvalidInputError, match="metres in"):
        detect_marker(rgb, K, 0.02, depth=np.full((480, 640), 500.0, np.float32))
    with pytest.raises(InvalidInputError, match="marker_length"):
        detect_marker(rgb, K, -0.02)


def test_the_marker_bends_with_a_limp_sheet_and_stays_readable(make_episode_setup):
    """The print is cut at the sheet's segment joints, one piece per segment, so a limp
    sheet (silk) cannot poke through it: found from every viewpoint, where a rigid print
    on one segment was lost from three of the four (silk, seed 2)."""
    from rotipbot.geometry import se3
    from rotipbot.sim.cell import CAMERA_OFFSET, MARKER_SIZE

    rig, ep, views = make_episode_setup(material="silk", n_sheets=3, target=1, seed=2)
    m = rig.cell.model
    pieces = [m.geom(g) for g in rig.cell.marker_geoms]
    assert len({p.bodyid[0] for p in pieces}) == len(pieces) > 1  # one piece per segment
    # a piece's width is its middle extent (thickness 10 um, height 30 mm; MuJoCo may reorder a mesh's axes)
    extent = [
        np.sort(
            np.ptp(
                m.mesh_vert[
                    m.mesh_vertadr[p.dataid[0]] : m.mesh_vertadr[p.dataid[0]] + m.mesh_vertnum[p.dataid[0]]
                ],
                axis=0,
            )
        )[1]
        for p in pieces
    ]
    assert sum(extent) == pytest.approx(MARKER_SIZE, abs=1e-6)  # float32 vertices
    truth = rig.cell.to_stand(rig.cell.data.site("marker").xpos[None])[0]
    for v in views:
        ep.move("vision", v)
        frame = rig.camera.read()
        mp = detect_marker(frame.rgb, frame.K, 0.0225, depth=frame.depth)
        T_S_M = rig.cell.T_S_W @ rig.arm.pose() @ se3.make(p=CAMERA_OFFSET) @ mp.T_C_M
        assert np.linalg.norm(T_S_M[:3, 3] - truth) < 0.002
