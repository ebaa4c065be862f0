import numpy as np
import pytest


def test_tactile_depth_where_the_tip_presses(pressed_rig):
    reading = pressed_rig.tactile["active"].read()
    assert reading.depth.shape == (120, 160) and reading.stride == 4
    d = reading.depth[reading.depth > 0]
    assert d.size > 20
    # the elastomer yielded ~2 mm under ~4.4 N (k = 2000 N/m): that is the deepest indentation
    assert 1.0e-3 < d.max() < 3.5e-3
    assert set(np.unique(reading.object_id[reading.depth > 0])) <= {2}  # only the top sheet touches it
    assert reading.force[2] < -3.5 or np.linalg.norm(reading.force) > 4.0


def test_tactile_empty_in_free_air(make_rig):
    rig = make_rig(n_sheets=1)
    r = rig.tactile["passive"].read()
    assert not r.depth.any() and (r.object_id == -1).all()


def test_rgbd_sees_the_aruco_marker(make_rig):
    import cv2

    from rotipbot.sim.cell import MARKER_POS_S
    from rotipbot.sim.devices import SimRGBDCamera
    from rotipbot.sim.scenarios import camera_view_pose, move_to

    rig = make_rig(n_sheets=2)
    cam = SimRGBDCamera(rig.cell)
    try:
        cam.connect()
    except Exception as exc:  # pragma: no cover - machines without EGL
        pytest.skip(f"offscreen rendering unavailable: {exc}")
    det = cv2.aruco.ArucoDetector(cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_4X4_50))
    found = 0
    for distance in (0.15, 0.2, 0.25, 0.3):
        move_to(rig, camera_view_pose(rig.cell, MARKER_POS_S, distance))
        frame = cam.read()
        assert frame.rgb.shape == (480, 640, 3) and frame.rgb.dtype == np.uint8
        valid = frame.depth[frame.depth > 0]
        assert valid.size / frame.depth.size > 0.9
        assert np.median(valid) == pytest.approx(distance, abs=0.005)  # the stack seen square-on at that range
        _, ids, _ = det.detectMarkers(cv2.cvtColor(frame.rgb, cv2.COLOR_RGB2GRAY))
        found += ids is not None and 0 in ids.ravel()
    cam.disconnect()
    assert found >= 3


def test_a_tip_feels_only_the_sheets_it_can_touch(make_rig):
    """In the reduced stack a fed sheet collides with the active tip only while it is the
    last one fed; older ones can pass through the tip. Those must not indent its membrane
    (they did, and the counter saw their ends cross its line again): while four sheets are
    fed, every frame of the active tip shows only the sheets it can touch."""
    from rotipbot.sim.scenarios import PressRoll, press, roll

    rig = make_rig(n_sheets=5)
    seen: set[int] = set()

    def check(r):
        reading = r.tactile["active"].read()
        ids = set(np.unique(reading.object_id[reading.depth > 0]).tolist()) - {-2}
        assert ids <= set(r.cell.sheets_touching("active")), (r.cell.fed, ids)
        seen.update(ids)

    press(rig, PressRoll())
    roll(rig, PressRoll(roll_time=6.0), on_step=check, until=lambda r: len(r.cell.fed) >= 4)
    assert len(rig.cell.fed) >= 4 and seen >= {1, 2, 3, 4}  # the fed sheets were felt while touchable
