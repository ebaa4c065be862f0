"""One RoTipBot episode (paper Sec. IV): vision-guided approach, tactile adjustment
(Algorithm 1), feeding with continuous adjustment and tactile counting, grasp, lift.

The strategy talks only to the device interfaces of ``rotipbot.hardware`` (arm, gripper,
tip motors, RGB-D camera, tactile sensors) plus the few cell constants a real setup
calibrates (camera mount, finger spacing, marker size and its offset to the corner).
Every phase has a time limit and force limits; a failure ends the episode with a reason
(``Abort``) instead of an exception.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import cv2
import numpy as np
from numpy.typing import NDArray

from rotipbot.control.adjustment import (
    align_reference_to_contact,
    continuous_adjustment,
)
from rotipbot.exceptions import PlaneFitError, RotipbotError
from rotipbot.geometry import rotation_about, se3
from rotipbot.hardware.interfaces import ProtectiveStopError, TactileReading
from rotipbot.perception.contact_plane import estimate_contact_plane
from rotipbot.perception.counting import EdgeCounter, feed_counter
from rotipbot.tactile.render import sheet_boxes
from rotipbot.vision.aruco import MarkerNotFoundError, detect_marker
from rotipbot.vision.target import target_pose

MARKER_LENGTH = 0.0225  # m, black square of the printed marker
CONTACT_AREA_PX = 400  # segmented contact area (full-resolution pixels) that counts as touching
GRIP_FORCE = 20.0  # N, the 2F-85's least: thin sheets need little, and more presses the stack into its support
HELD_PAST_AXIS = 0.0015  # m an edge's box centre must be past the active tip's axis: the box leads the edge itself
STALL_WINDOW_S = 1.0  # s over which the active tip must turn at least 20 % of its commanded angle
EPSILON = 0.02  # Algorithm 1: ||e_T[0:3]|| below which PD hands over to feed-forward


class Abort(RotipbotError):
    def __init__(self, phase: str, reason: str) -> None:
        super().__init__(f"{phase}: {reason}")
        self.phase, self.reason = phase, reason


@dataclass(frozen=True)
class Strategy:
    """Which parts of RoTipBot run (the paper's ablations switch them off)."""

    tactile_adjustment: bool = True  # Algorithm 1; off: press straight from the vision pose ("S")
    continuous_adjustment: bool = True  # (beta, dx, dz) after each fed sheet
    counting: bool = True  # stop on the tactile count; off: fixed time per sheet (t_feed = l_c / v_feed)
    feed_angle_deg: float = 60.0
    normal_force: float = 4.0  # N per finger
    roll_speed_deg_s: float = 90.0
    pre_contact_offset: float = 0.012  # m back along the approach axis
    feed_forward_speed: float = 0.01  # m/s towards the surface below EPSILON
    kp: float = 2.0
    kd: float = 0.1
    force_limit: float = 25.0  # N on a tip before the phase aborts
    vision_noise_deg: float = 0.0  # std of an orientation error added to the vision estimate
    vision_noise_mm: float = 0.0
    max_alignments: int = 6
    compliance_creep: float = 0.0015  # m pressed on after the first touch (about 3 N into the elastomer)
    phase_timeout_s: float = 20.0
    feed_timeout_s: float = 40.0
    l_c: float = 0.015  # m from the active tip to the corner: the fixed-time feed length per sheet
    segmentation: str = "ideal"  # contact masks: "ideal" (indentation > 0) or "learned" (rendered image -> shipped model)
    edge_detection: str = "ideal"  # sheet edges: "ideal" (the sheet ids under the tip) or "learned" (rendered image -> YOLO11)


@dataclass
class EpisodeLog:
    """What happened, phase by phase, for reports, videos and tests."""

    events: list[dict[str, Any]] = field(default_factory=list)
    count_at: list[float] = field(default_factory=list)
    tactile_frames: list[NDArray[np.float32]] = field(default_factory=list)

    def event(self, t: float, phase: str, what: str, **data: Any) -> None:
        self.events.append({"t": round(t, 4), "phase": phase, "what": what, **data})


class Episode:
    """Runs the strategy on a rig (anything with the SimRig's device attributes)."""

    def __init__(self, rig: Any, camera: Any, model: Any, strategy: Strategy = Strategy(), target: int = 10, on_event: Callable[[dict[str, Any]], None] | None = None, seed: int = 0) -> None:
        self.rig, self.camera, self.model, self.s = rig, camera, model, strategy
        self.target = target
        self.log = EpisodeLog()
        self.on_event = on_event
        self.rng = np.random.default_rng(seed)
        self.counter: EdgeCounter | None = None
        self.feed_started: float | None = None
        self._tactile_renderer: Any = None
        self._seg: Any = None
        self._recent_masks: list[tuple[TactileReading, NDArray[np.bool_]]] = []
        self._det: Any = None

    # ---- helpers -------------------------------------------------------------------------
    @property
    def t(self) -> float:
        return self.rig.clock.now()

    def _event(self, phase: str, what: str, **data: Any) -> None:
        self.log.event(self.t, phase, what, **data)
        if self.on_event is not None:
            self.on_event(self.log.events[-1])

    def _sleep(self, phase: str, dt: float = 0.01) -> None:
        try:
            self.rig.clock.sleep(dt)
        except ProtectiveStopError as exc:
            raise Abort(phase, f"protective stop: {exc}") from exc
        if self.rig.arm.read().protective_stop:
            raise Abort(phase, "protective stop: the wrist force exceeded the arm's limit")

    def _move(self, phase: str, T: NDArray[np.float64], timeout: float | None = None) -> None:
        try:
            self.rig.arm.send_pose(T)
        except RotipbotError as exc:
            raise Abort(phase, f"target pose rejected: {exc}") from exc
        t_end = self.t + (timeout or self.s.phase_timeout_s)
        while not self.rig.arm.at_target():
            if self.t > t_end:
                raise Abort(phase, "arm did not reach its target in time")
            self._sleep(phase)

    def _renderer(self) -> Any:
        """The tactile images learned perception sees, rendered from a reading's indentation
        (built on first use: the ideal pipeline never needs it)."""
        if self._tactile_renderer is None:
            from rotipbot.tactile import TactileRenderer, load_optics

            self._tactile_renderer = TactileRenderer(self.model, load_optics(self.model.name))
        return self._tactile_renderer

    def contact_mask(self, r: TactileReading) -> NDArray[np.bool_]:
        """The tip's contact region. ``segmentation="learned"``: the tactile image (rendered
        from the reading's indentation, as the sensor's camera would see it) through the
        shipped DeepLabV3+; ``"ideal"``: wherever the membrane is indented."""
        h, w = self.model.image_shape
        if self.s.segmentation == "learned":
            for seen, mask in self._recent_masks:  # the same frame (either tip): segmented already
                if seen is r:
                    return mask
            if self._seg is None:
                from rotipbot.perception.learned import OnnxSegmenter, shipped_model

                if shipped_model() is None:
                    raise Abort("adjust", "no shipped segmentation model: run `rotipbot train segmentation`")
                self._seg = OnnxSegmenter(shipped_model())
            mask = self._seg(self._renderer().render(r.depth, rng=self.rng).image)
            self._recent_masks = [*self._recent_masks[-3:], (r, mask)]
            return mask
        return cv2.resize((r.depth > 1e-5).astype(np.uint8), (w, h), interpolation=cv2.INTER_NEAREST).astype(bool)

    def _read_tactile(self, name: str, phase: str, timeout: float = 1.0) -> TactileReading:
        """The next frame of a tip, waiting through dropped ones for up to ``timeout``."""
        t_end = self.t + timeout
        while (r := self.rig.tactile[name].read()) is None:
            if self.t > t_end:
                raise Abort(phase, f"tactile stream lost ({name} tip: no frame for {timeout:.0f} s)")
            self._sleep(phase, 1 / 30)
        return r

    def _contacts(self, phase: str = "adjust") -> dict[str, TactileReading]:
        return {n: self._read_tactile(n, phase) for n in ("active", "passive")}

    def _touching(self, readings: dict[str, TactileReading]) -> list[str]:
        """Tips whose segmented contact area exceeds CONTACT_AREA_PX (Algorithm 1)."""
        if self.s.segmentation == "learned":
            return [n for n, r in readings.items() if self.contact_mask(r).sum() >= CONTACT_AREA_PX]
        k = self.model.image_shape[0] // readings["active"].depth.shape[0]
        return [n for n, r in readings.items() if (r.depth > 1e-5).sum() * k * k >= CONTACT_AREA_PX]

    # ---- phase 1: vision (Sec. IV-A) ---------------------------------------------------
    def vision(self, views: list[NDArray[np.float64]], T_E_C: NDArray[np.float64], T_M_T: NDArray[np.float64]) -> NDArray[np.float64]:
        """Marker pose from the first of ``views`` (end-effector poses) that shows it, chained by Eq. 1."""
        for T_view in views:
            self._move("vision", T_view)
            self._sleep("vision", 0.1)
            frame = self.camera.read()
            try:
                mp = detect_marker(frame.rgb, frame.K, MARKER_LENGTH, depth=frame.depth, rng=self.rng)
                break
            except MarkerNotFoundError as exc:
                err = exc
        else:
            raise Abort("vision", f"{err} from {len(views)} viewpoints")
        T_W_T = target_pose(self.rig.arm.pose(), T_E_C, mp.T_C_M, T_M_T)
        if self.s.vision_noise_deg or self.s.vision_noise_mm:
            axis = self.rng.normal(size=3)
            axis /= np.linalg.norm(axis)
            from scipy.spatial.transform import Rotation

            dR = Rotation.from_rotvec(axis * math.radians(self.rng.normal(0, self.s.vision_noise_deg))).as_matrix()
            T_W_T = se3.make(dR @ T_W_T[:3, :3], T_W_T[:3, 3] + self.rng.normal(0, self.s.vision_noise_mm / 1e3, 3))
        self._event("vision", "marker", p_W=np.round(T_W_T[:3, 3], 4).tolist())
        return T_W_T

    # ---- phase 2/3: Algorithm 1 -------------------------------------------------------------
    def _servo_to(self, phase: str, T_ref: NDArray[np.float64]) -> list[str]:
        """PD on e_T while ||e_T[0:3]|| > EPSILON, then feed-forward along the approach axis,
        until a tip touches; returns the touching tips."""
        t_end = self.t + self.s.phase_timeout_s
        prev = None
        while True:
            if self.t > t_end:
                raise Abort(phase, "no contact before the phase timeout (surface farther than the vision estimate?)")
            T = self.rig.arm.pose()
            touching = self._touching(self._contacts())
            if touching:
                self.rig.arm.send_twist(np.zeros(6))
                return touching
            R = T[:3, :3]
            e_body = se3.pose_error(T, T_ref)  # e_T: the twist, in the end-effector frame, that takes T to T_ref
            e = np.concatenate([R @ e_body[:3], R @ e_body[3:]])  # in the world, as the arm takes it
            if np.linalg.norm(e_body[:3]) > EPSILON:
                de = np.zeros(6) if prev is None else (e - prev) / 0.01
                cmd = self.s.kp * e + self.s.kd * de
            else:  # close to the pre-contact pose: creep along the approach axis
                cmd = np.concatenate([R[:, 2] * self.s.feed_forward_speed, self.s.kp * e[3:]])
            prev = e
            try:
                self.rig.arm.send_twist(cmd)
            except RotipbotError as exc:
                raise Abort(phase, str(exc)) from exc
            self._sleep(phase)

    def _creep(self, touching: list[str]) -> list[str]:
        """The membrane is soft: after the first touch, press on by up to ``compliance_creep``
        (a few newtons) to see whether the other tip meets the surface too."""
        T = self.rig.arm.pose()
        step = 1e-4
        for i in range(int(self.s.compliance_creep / step)):
            if len(touching) == 2:
                break
            self.rig.arm.send_pose(T @ se3.make(p=[0.0, 0.0, step * (i + 1)]))
            self._sleep("adjust", 0.01)
            touching = self._touching(self._contacts())
        return touching

    def tactile_adjustment(self, T_W_T: NDArray[np.float64]) -> NDArray[np.float64]:
        """Algorithm 1: align the reference to the touched surface until both tips touch."""
        T_ref = T_W_T
        for k in range(self.s.max_alignments):
            T_pre = T_ref @ se3.make(p=[0.0, 0.0, -self.s.pre_contact_offset])
            self._move("approach", T_pre)
            touching = self._servo_to("adjust", T_ref @ se3.make(p=[0.0, 0.0, 0.02]))
            touching = self._creep(touching)
            self._event("adjust", "contact", tips=touching, iteration=k)
            if len(touching) == 2:
                return self.rig.arm.pose()
            r = self._contacts()[touching[0]]
            try:
                plane = estimate_contact_plane(self.contact_mask(r), self.model, rng=self.rng)
            except PlaneFitError as exc:
                raise Abort("adjust", f"no plane from the {touching[0]} tip: {exc}") from exc
            T_W_C = self.rig.arm.pose() @ r.T_E_C
            n_W = T_W_C[:3, :3] @ plane.normal
            T_ref = align_reference_to_contact(self.rig.arm.pose(), n_W)
            self._event("adjust", "align", normal_W=np.round(n_W, 3).tolist())
        raise Abort("adjust", f"no two-finger contact after {self.s.max_alignments} alignments")

    def tilt_and_press(self, T_contact: NDArray[np.float64]) -> NDArray[np.float64]:
        """Tilt about the line through the tips' centres to the feeding angle (a sphere turned
        about its centre keeps touching the plane), then press to the normal force."""
        down = T_contact[:3, :3][:, 2]
        T = se3.make(p=-down * 0.002) @ T_contact @ se3.make(rotation_about("x", math.radians(self.s.feed_angle_deg)))
        self._move("adjust", T)
        t_end = self.t + self.s.phase_timeout_s
        while True:
            R = self.rig.arm.pose()[:3, :3]
            f = [float(-down @ (R @ r.force)) for r in self._contacts("adjust").values()]  # pushed back against the press
            if min(f) >= self.s.normal_force:
                break
            if max(f) > self.s.force_limit:
                raise Abort("adjust", f"tip force {max(f):.1f} N above the limit while pressing")
            if self.t > t_end:
                raise Abort("adjust", "normal force not reached in time")
            T = se3.make(p=down * 2e-4) @ T
            self._move("adjust", T)
            self._sleep("adjust", 0.02)
        self._event("adjust", "pressed", forces=np.round(f, 2).tolist())
        return self.rig.arm.pose()

    # ---- phase 4: feeding (Sec. IV-C) ------------------------------------------------------
    def _feed_velocity(self, r_active: TactileReading, feed_dir_W: NDArray[np.float64]) -> float:
        """The spin sense whose contact point moves towards the passive tip (the motor
        turns positively about the tip's axis, the camera's z)."""
        T_W_C = self.rig.arm.pose() @ r_active.T_E_C
        axis = T_W_C[:3, 2]
        contact_W = T_W_C[:3, :3] @ estimate_contact_plane(self.contact_mask(r_active), self.model, rng=self.rng).point + T_W_C[:3, 3]
        surface_velocity = np.cross(axis, contact_W - self._tip_axis_W("active", r_active))
        speed = math.radians(self.s.roll_speed_deg_s)
        return speed if surface_velocity @ feed_dir_W > 0 else -speed

    def _tip_axis_W(self, name: str, r: TactileReading) -> NDArray[np.float64]:
        T_W_C = self.rig.arm.pose() @ r.T_E_C
        return T_W_C[:3, :3] @ self.model.membrane.centre + T_W_C[:3, 3]

    def _edge_centres(self, r: TactileReading) -> list[tuple[float, float]]:
        """Centres (pixels) of the sheet edges the active tip sees. ``edge_detection="ideal"``:
        the boxes the renderer labels from the per-pixel sheet ids (a perfect detector);
        ``"learned"``: the shipped YOLO11 detector on the rendered tactile image."""
        if self.s.edge_detection == "learned":
            if self._det is None:
                from rotipbot.perception.edges import load_detector

                self._det = load_detector()
            image = self._renderer().render(r.depth, spin_rate=math.radians(self.s.roll_speed_deg_s), rng=self.rng).image
            return [d.centre for d in self._det(image)]
        h, w = self.model.image_shape
        ids = cv2.resize(r.object_id, (w, h), interpolation=cv2.INTER_NEAREST)
        return [((b.x0 + b.x1) / 2, (b.y0 + b.y1) / 2) for b in sheet_boxes(ids, self.contact_mask(r))]

    def _count(self, r: TactileReading, feed_dir_W: NDArray[np.float64]) -> int:
        """Sheet edges in the active tip's frame -> position along the feed, measured from the
        tip's axis (a sheet whose edge has rolled past the axis is held) -> counter."""
        centres = self._edge_centres(r)
        along = np.zeros((0, 2))
        if len(centres):
            bp = self.model.backproject(np.asarray(centres, np.float64))
            T_W_C = self.rig.arm.pose() @ r.T_E_C
            p_W = bp.points[bp.valid] @ T_W_C[:3, :3].T + T_W_C[:3, 3]
            along = np.column_stack([(p_W - self._tip_axis_W("active", r)) @ feed_dir_W, np.zeros(len(p_W))])
        return self.counter.update(along)

    def feed(self, T_press: NDArray[np.float64], spacing: float, thickness: float) -> int:
        rig, s = self.rig, self.s
        rig.motors["passive"].hold()
        r0 = {n: self._read_tactile(n, "feed") for n in ("active", "passive")}
        feed_dir = self._tip_axis_W("passive", r0["passive"]) - self._tip_axis_W("active", r0["active"])  # sheets roll towards the passive tip
        feed_dir /= np.linalg.norm(feed_dir)
        try:
            v = self._feed_velocity(r0["active"], feed_dir)
        except PlaneFitError as exc:
            raise Abort("feed", f"no contact plane under the active tip: {exc}") from exc
        rig.motors["active"].send_velocity(v)
        surface_speed = abs(v) * self.model.membrane.radius
        self.counter = feed_counter(step=surface_speed / 30, threshold=HELD_PAST_AXIS, refind=s.edge_detection == "learned")
        t0, t_end = self.t, self.t + s.feed_timeout_s
        self.feed_started = t0
        t_fixed = self.target * s.l_c / surface_speed
        n_done, next_frame, dropped = 0, self.t, 0
        spun = [(self.t, rig.motors["active"].read().angle)]  # the motor's angle over the last second
        while True:
            if self.t > t_end:
                raise Abort("feed", f"only {n_done} of {self.target} sheets counted before the feed timeout")
            spun.append((self.t, rig.motors["active"].read().angle))
            while spun[0][0] < self.t - STALL_WINDOW_S:
                spun.pop(0)
            if self.t - t0 > STALL_WINDOW_S and abs(spun[-1][1] - spun[0][1]) < 0.2 * abs(v) * STALL_WINDOW_S:
                raise Abort("feed", f"stalled tip: the active tip turned {abs(spun[-1][1] - spun[0][1]):.2f} rad in {STALL_WINDOW_S:.0f} s (commanded {abs(v):.2f} rad/s)")
            if self.t >= next_frame:  # the tactile stream runs at 30 Hz
                next_frame += 1 / 30
                r, rp = rig.tactile["active"].read(), rig.tactile["passive"].read()
                if r is None or rp is None:  # a dropped frame: the counter waits for the next
                    dropped += 1
                    if dropped > 30:
                        raise Abort("feed", "tactile stream lost (no frame for 1 s while feeding)")
                    self._sleep("feed")
                    continue
                dropped = 0
                if not self._touching({"active": r, "passive": rp}) == ["active", "passive"]:
                    raise Abort("feed", "lost contact while feeding")
                if len(self.log.tactile_frames) < 600:
                    self.log.tactile_frames.append(r.depth.copy())
                n = self._count(r, feed_dir)
                if s.counting and n > n_done:
                    self.log.count_at.append(self.t - t0)
                    self._event("feed", "counted", count=n)
                    n_done = n
                    if s.continuous_adjustment:
                        ca = continuous_adjustment(min(n_done, self.target), thickness, spacing)
                        self._move("feed", ca.apply(T_press), timeout=2.0)
                        self._event("feed", "adjusted", layers=min(n_done, self.target), beta_deg=round(math.degrees(ca.beta), 4), dx_mm=round(float(ca.dx) * 1e3, 4), dz_mm=round(float(ca.dz) * 1e3, 4))
                if s.counting and n_done >= self.target:
                    break
                if not s.counting and self.t - t0 >= t_fixed:
                    break
                if not s.counting and s.continuous_adjustment:
                    est = min(self.target, int((self.t - t0) / (t_fixed / self.target)))
                    if est > n_done:
                        n_done = est
                        self._move("feed", continuous_adjustment(est, thickness, spacing).apply(T_press), timeout=2.0)
            self._sleep("feed")
        rig.motors["active"].send_velocity(0.0)
        rig.motors["active"].hold()
        self._event("feed", "stopped", counted=self.counter.count, feed_s=round(self.t - t0, 3))
        return self.counter.count

    # ---- phase 5/6: grasp and lift -------------------------------------------------------
    def grasp(self, speed: float = 0.01) -> None:
        """Close slowly until the fingers stop on what lies between them."""
        rig = self.rig
        # open a little first, so that closing starts from a relaxed squeeze
        w = min(0.085, rig.gripper.read().width + 0.004)
        rig.gripper.send(w, force_limit=GRIP_FORCE)
        self._sleep("grasp", 0.3)
        t_end = self.t + self.s.phase_timeout_s
        while w > 0.0 and self.t < t_end:
            w = max(0.0, w - speed * 0.01)
            rig.gripper.send(w, force_limit=GRIP_FORCE)
            self._sleep("grasp")
            if rig.gripper.read().width > w + 0.002:  # blocked: the sheets are pinched
                break
        self._sleep("grasp", 0.2)
        self._event("grasp", "closed", width_mm=round(rig.gripper.read().width * 1e3, 2))

    def lift(self, height: float = 0.03, speed: float = 0.015) -> None:
        """Lift slowly: the sheets' tails still lie on the stack and are dragged along."""
        try:
            self.rig.arm.send_twist(np.array([0.0, 0.0, speed, 0.0, 0.0, 0.0]))
            for _ in range(int(round(height / speed / 0.01))):
                self._sleep("lift")
            self.rig.arm.send_twist(np.zeros(6))
        except RotipbotError as exc:
            raise Abort("lift", str(exc)) from exc
        self._sleep("lift", 0.2)
        self._event("lift", "lifted")


def episode_summary(result: dict[str, Any]) -> dict[str, Any]:
    """SR = 1 - |grasped - target| / target (Sec. V-D); pages per minute over the robot time."""
    g, n = result["grasped"], result["target"]
    result["success_rate"] = max(0.0, 1 - abs(g - n) / n)
    result["ppm"] = 60.0 * g / result["robot_time_s"] if result["robot_time_s"] > 0 else 0.0
    return result

