import numpy as np
import pytest


def test_the_tactile_frame_is_an_image_with_its_truth_behind_it(pressed_rig):
    """A frame holds what a real RoTip gives (the RGB image, time, spin, camera pose); the
    indentation behind it (side channel) peaks where the elastomer yielded ~2 mm under
    ~4.4 N (k = 2000 N/m), under the top sheet alone, and the image changes there."""
    sensor = pressed_rig.tactile["active"]
    frame = sensor.read()
    assert frame.image.shape == (480, 640, 3) and frame.image.dtype == np.uint8
    assert frame.timestamp == pytest.approx(pressed_rig.cell.time, abs=1 / 30)
    assert not hasattr(frame, "depth") and not hasattr(frame, "force")
    truth = sensor.truth(frame)
    assert truth.depth.shape == (240, 320) and truth.stride == 2
    d = truth.depth[truth.depth > 0]
    assert d.size > 80 and 1.0e-3 < d.max() < 3.5e-3
    assert set(np.unique(truth.object_id[truth.depth > 0])) <= {2}  # only the top sheet touches it
    assert truth.force_E[2] < -3.5 or np.linalg.norm(truth.force_E) > 4.0
    free = sensor.renderer.background
    ys, xs = np.nonzero(truth.depth > 5e-4)
    pressed = frame.image[ys * 2, xs * 2].astype(float)
    assert np.abs(pressed - free[ys * 2, xs * 2]).mean() > 10  # the contact shows in the image


def test_frames_come_at_30_hz_of_simulated_time(pressed_rig):
    sensor = pressed_rig.tactile["passive"]
    a = sensor.read()
    assert sensor.read() is a  # the same frame until the camera delivers the next
    pressed_rig.clock.sleep(1 / 30)
    b = sensor.read()
    assert b is not a and b.timestamp - a.timestamp == pytest.approx(1 / 30, abs=2e-3)
    with pytest.raises(KeyError):
        pressed_rig.tactile["active"].truth(b)  # the side channel answers for its own frames only


def test_tactile_empty_in_free_air(make_rig):
    rig = make_rig(n_sheets=1)
    s = rig.tactile["passive"]
    f = s.read()
    t = s.truth(f)
    assert not t.depth.any() and (t.object_id == -1).all()
    assert np.abs(f.image.astype(float) - s.renderer.background).mean() < 4  # the background and noise


def test_the_sheet_surface_is_smooth_and_keeps_the_layers_apart():
    """Corner cutting through a sheet's joints: no overshoot beyond the joints' range, the
    ends stay, and two parallel sheets 0.1 mm apart stay 0.1 mm apart everywhere."""
    from rotipbot.sim.devices import smooth_polyline

    x = np.linspace(0, 0.06, 11)
    z = np.where(x < 0.03, 0.0, (x - 0.03) * 0.5)  # a kink
    poly = np.column_stack([x, np.zeros_like(x), z])
    s = smooth_polyline(poly)
    assert len(s) > 4 * len(poly)
    assert np.allclose(s[0], poly[0]) and np.allclose(s[-1], poly[-1])
    assert s[:, 2].min() >= z.min() - 1e-12 and s[:, 2].max() <= z.max() + 1e-12
    slopes = np.diff(s[:, 2]) / np.diff(s[:, 0])
    assert np.abs(np.diff(slopes)).max() < 0.5 * 0.5  # the kink's slope change is spread over several samples
    upper = smooth_polyline(poly + [0, 0, 1e-4])
    assert np.allclose(upper[:, 2] - s[:, 2], 1e-4)


def test_rgbd_sees_the_aruco_marker(make_rig):
    import cv2

    from rotipbot.sim.cell import MARKER_POS_S
    from rotipbot.sim.devices import SimRGBDCamera
    from rotipbot.sim.scenarios import camera_view_pose, move_to

    rig = make_rig(n_sheets=2)
    cam = SimRGBDCamera(rig.cell)
    cam.connect()
    det = cv2.aruco.ArucoDetector(cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_4X4_50))
    found = 0
    for distance in (0.15, 0.2, 0.25, 0.3):
        move_to(rig, camera_view_pose(rig.cell, MARKER_POS_S, distance))
        frame = cam.read()
        assert frame.rgb.shape == (480, 640, 3) and frame.rgb.dtype == np.uint8
        valid = frame.depth[frame.depth > 0]
        assert valid.size / frame.depth.size > 0.9
        assert np.median(valid) == pytest.approx(
            distance, abs=0.005
        )  # the stack seen square-on at that range
        _, ids, _ = det.detectMarkers(cv2.cvtColor(frame.rgb, cv2.COLOR_RGB2GRAY))
        found += ids is not None and 0 in ids.ravel()
    cam.disconnect()
    assert found >= 3


def test_a_tip_feels_only_the_sheets_it_can_touch(make_rig):
    """In the reduced stack a fed sheet collides with the active tip only while it is the
    last one fed; older ones can pass through the tip. Those must not indent its membrane
    (they did, and the counter saw their ends cross its line again): while four sheets are
    fed, every frame of the active tip shows only the sheets it can touch. Where one sheet's
    end lies on the next, the membrane steps down by a sheet's thickness (the strips may sink
    into each other in the contact solver; the sensor must not see that)."""
    from rotipbot.sim.scenarios import PressRoll, press, roll

    rig = make_rig(n_sheets=5)
    seen: set[int] = set()
    steps: list[float] = []

    def check(r):
        s = r.tactile["active"]
        f = s.read()
        if (
            f.timestamp < r.cell.time - 1e-9
        ):  # rendered earlier in this 1/30 s: against the sheets touchable then
            return
        truth = s.truth(f)
        ids = set(np.unique(truth.object_id[truth.depth > 0]).tolist()) - {-2}
        assert ids <= set(r.cell.sheets_touching("active")), (r.cell.fed, ids)
        seen.update(ids)
        o, d = truth.object_id, truth.depth
        for oo, dd in ((o, d), (o.T, d.T)):  # along rows, then along columns
            i, j = np.nonzero((oo[:, 1:-2] >= 0) & (oo[:, 2:-1] >= 0) & (oo[:, 1:-2] != oo[:, 2:-1]))
            j = j + 1  # the step lies between pixels j and j + 1; the surface's slope from either side
            slope = 0.5 * ((dd[i, j] - dd[i, j - 1]) + (dd[i, j + 2] - dd[i, j + 1]))
            steps.extend(np.abs(dd[i, j + 1] - dd[i, j] - slope).tolist())

    press(rig, PressRoll())
    roll(rig, PressRoll(roll_time=6.0), on_step=check, until=lambda r: len(r.cell.fed) >= 4)
    assert len(rig.cell.fed) >= 4 and seen >= {1, 2, 3, 4}  # the fed sheets were felt while touchable
    h = rig.cell.material.thickness
    # one sheet's thickness where a sheet ends on another (9 in 10 of the steps; the rest are
    # where a fed sheet's end meets the next on a bend, which its own slope distorts)
    assert len(steps) > 100 and np.percentile(steps, 10) > 0.6 * h


def test_a_spinning_tips_frame_integrates_its_exposure(make_rig):
    """While the active tip rolls at 90 deg/s, each frame carries the indentation at two
    earlier instants of its 1/30 s exposure (the tip turned in between, so they differ
    from the frame's own); a still tip's frame has none, and its image is the still render."""
    from rotipbot.sim.scenarios import PressRoll, press, roll

    rig = make_rig(n_sheets=3, material="printer")
    press(rig, PressRoll())
    sensor = rig.tactile["active"]
    still = sensor.truth(sensor.read())
    assert still.exposure == ()
    frames = []
    roll(rig, PressRoll(roll_time=0.3), on_step=lambda r: frames.append(sensor.read()))
    truth = sensor.truth(frames[-1])
    assert len(truth.exposure) == sensor.EXPOSURE_SAMPLES - 1
    for d in truth.exposure:
        assert d.shape == truth.depth.shape and np.abs(d - truth.depth).max() > 1e-5


def test_an_exposure_instant_is_kept_as_it_was(make_rig):
    """A frame's exposure is rendered when the frame is read, from what the membrane touched
    at each earlier instant: that snapshot must not follow the simulation on (the sheets and
    the tip move while the tip rolls), so it indents exactly as the scene did then."""
    from rotipbot.sim.scenarios import PressRoll, press, roll

    rig = make_rig(n_sheets=3, material="printer")
    press(rig, PressRoll())
    sensor = rig.tactile["active"]
    roll(rig, PressRoll(roll_time=0.1))
    pose = sensor.undeformed_pose()
    scene, (depth, ids) = sensor.scene(pose), sensor.indentation(pose)
    assert (depth > 0).sum() > 80
    roll(rig, PressRoll(roll_time=0.1))
    later, _ = sensor.indentation(sensor.undeformed_pose())
    assert np.abs(later - depth).max() > 1e-5  # the scene moved on
    again, again_ids = sensor.indent(scene)
    np.testing.assert_array_equal(again, depth)
    np.testing.assert_array_equal(again_ids, ids)


def test_penetration_is_the_depth_beneath_the_sheet_along_its_normal():
    """Against analytic geometry: beneath a flat sheet it is the height difference; beside a
    vertical face (a fed sheet buckled up next to the tip) it is the distance through the
    face, and the points below the face's top on the tip's side are not inside the sheet at
    all (a height field indented them by the face's whole height); beyond the free end and
    further than the reach nothing touches."""
    from rotipbot.sim.devices import PENETRATION_REACH, penetration, smooth_polyline

    # free end at x = 0, flat to x = 20 mm, then straight up to z = 20 mm (tangent turns left)
    flat = np.column_stack([np.linspace(0, 0.02, 9), np.zeros(9), np.zeros(9)])
    up = np.column_stack([np.full(8, 0.02), np.zeros(8), np.linspace(0.0025, 0.02, 8)])
    poly = smooth_polyline(np.vstack([flat, up]), passes=2)[:, [0, 2]]
    q = np.array(
        [
            [0.010, -0.0015],  # 1.5 mm beneath the flat part
            [0.010, 0.0010],  # 1 mm above it
            [0.0195, 0.010],  # 0.5 mm short of the face, on the tip's side (the height field: 10 mm deep)
            [0.0203, 0.010],  # 0.3 mm through the face
            [-0.002, -0.001],  # beyond the free end
            [0.010, -0.5 * PENETRATION_REACH - 0.004],  # beyond the reach
        ]
    )
    tip = np.array([0.010, 0.012])  # the tip's axis above the sheet, beside the face
    below, alongside = penetration(q, poly, tip)
    np.testing.assert_allclose(below[[0, 2, 3]], [0.0015, -0.0005, 0.0003], atol=2e-5)
    assert alongside[[0, 2, 3]].all() and not alongside[4:].any()
    assert not (alongside[1] and below[1] > 0)  # above the sheet: untouched
    # the same sheet carried over a tip beneath it (as the last fed sheet is carried round the
    # rolling tip): touched from below, so a point 1.5 mm beneath it is 1.5 mm short of it
    below, alongside = penetration(q[:2], poly, np.array([0.010, -0.012]))
    assert alongside[0] and below[0] == pytest.approx(-0.0015, abs=2e-5)
    assert below[1] == pytest.approx(0.0010, abs=2e-5) or not alongside[1]


def test_a_sheet_buckled_up_beside_the_tip_touches_only_its_side(pressed_rig):
    """A fed sheet buckled up steeply (80 deg) beside a pressed tip, its face 1 mm into the
    membrane's side (the strips may enter the membrane's volume before the tip's core stops
    them): it indents the membrane by that 1 mm, not by the 1 / cos(80 deg) = 5.8 mm a height
    field gives a steep face, and the press under the tip stays as it was."""
    from rotipbot.sim.devices import TouchScene

    sensor, cell = pressed_rig.tactile["active"], pressed_rig.cell
    pose = sensor.undeformed_pose()  # the membrane as if it had not yielded: its centre at the origin
    scene = sensor.scene(pose)
    flat_depth, _ = sensor.indent(scene)
    c, r = cell.to_stand(pose[None, :3, 3])[0, [0, 2]], cell.sensor_model.membrane.radius
    theta = np.radians(80.0)
    t, n = np.array([np.cos(theta), np.sin(theta)]), np.array([-np.sin(theta), np.cos(theta)])
    top = max(scene.joints)
    s = (np.arange(len(scene.joints[top])) - 2.0) * cell.cfg.segment
    face_xz = c - (r - 1e-3) * n + s[:, None] * t
    face = np.column_stack([face_xz[:, 0], np.full(len(s), scene.joints[top][0, 1]), face_xz[:, 1]])
    depth, ids = sensor.indent(TouchScene(scene.T_W_tip, {**scene.joints, top + 1: face}, scene.block_top))
    on_face = ids == top + 1
    assert on_face.sum() > 20
    h = cell.material.thickness
    assert depth[on_face].max() == pytest.approx(1e-3 + h / 2, abs=1.5e-4)
    pressed = (flat_depth > 2e-4) & ~on_face
    assert pressed.sum() > 80
    np.testing.assert_allclose(depth[pressed], flat_depth[pressed], atol=1e-6)
