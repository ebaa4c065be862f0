"""One RoTipBot episode (paper Sec. IV): vision-guided approach, tactile adjustment
(Algorithm 1), feeding with continuous adjustment and tactile counting, grasp, lift.

The strategy talks only to a ``rotipbot.hardware.Rig`` (the devices' interfaces and the
cell's ``RigCalibration``) and to the tactile perception it is given; it sees the tactile
sensors' RGB images, never a simulator's ground truth. Every phase has a time limit and force limits; a failure ends the episode with a reason
(``Abort``) instead of an exception.
"""

from __future__ import annotations

import gc
import math
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation

from rotipbot.control.adjustment import (
    align_reference_to_contact,
    continuous_adjustment,
)
from rotipbot.exceptions import (
    ImplausibleFrameError,
    InvalidInputError,
    MaskError,
    PlaneFitError,
    RotipbotError,
)
from rotipbot.geometry import rotation_about, se3
from rotipbot.hardware.interfaces import DeviceFaultError, ProtectiveStopError, TactileFrame
from rotipbot.hardware.rig import Rig
from rotipbot.hardware.safety import safe_stop
from rotipbot.perception.contact_plane import estimate_contact_plane
from rotipbot.perception.counting import EdgeCounter, along_feed, feed_counter
from rotipbot.perception.pipeline import TactilePerception, perceive_tips
from rotipbot.sensor.calibration import load_calibration
from rotipbot.sensor.model import RoTipModel
from rotipbot.vision.aruco import MarkerNotFoundError, detect_marker
from rotipbot.vision.target import target_pose

CONTACT_AREA_PX = 400  # segmented contact area (full-resolution pixels) that counts as touching
# no contact plane from a segmented mask: too little of it (a tip that does not touch) or no fit
NO_PLANE = (MaskError, PlaneFitError)
GRIP_FORCE = (
    20.0  # N, the 2F-85's least: thin sheets need little, and more presses the stack into its support
)
STALL_WINDOW_S = 1.0  # s over which the active tip must turn at least 20 % of its commanded angle
EPSILON = 0.02  # Algorithm 1: ||e_T[0:3]|| below which PD hands over to feed-forward
FRAME_RATE = 30.0  # Hz of the RoTip cameras
STALE_FRAME_S = 0.5  # s: a newest frame older than this means the camera stream froze
DARK_LEVEL = 16  # grey level: a frame whose brightest pixel is darker has no LED light (camera dark)
PRESS_BACKOFF = 0.004  # m off the surface where the wrist F/T is zeroed before pressing
LOG_FRAMES = 128  # active-tip frames kept for reports (thinned evenly over the feed)


class Abort(RotipbotError):
    def __init__(self, phase: str, reason: str) -> None:
        super().__init__(f"{phase}: {reason}")
        self.phase, self.reason = phase, reason


class OperatorStop(KeyboardInterrupt):
    """Ctrl-C during an episode: the cell was stopped safely; ``result`` is the episode so
    far. Still a KeyboardInterrupt, so a bench of many episodes stops too."""

    def __init__(self, result: dict[str, Any]) -> None:
        super().__init__("operator stop (Ctrl-C)")
        self.result = result


@dataclass(frozen=True)
class Strategy:
    """Which parts of RoTipBot run (the paper's ablations switch them off)."""

    tactile_adjustment: bool = True  # Algorithm 1; off: press straight from the vision pose ("S")
    continuous_adjustment: bool = True  # (beta, dx, dz) after each fed sheet
    counting: bool = True  # stop on the tactile count; off: fixed time per sheet (t_feed = l_c / v_feed)
    feed_angle_deg: float = 60.0
    normal_force: float = 4.0  # N per finger: wrist total split by tactile indentation (no TA: halved)
    roll_speed_deg_s: float = 90.0
    pre_contact_offset: float = 0.012  # m back along the approach axis
    feed_forward_speed: float = 0.01  # m/s towards the surface below EPSILON
    kp: float = 2.0
    kd: float = 0.1
    force_limit: float = 25.0  # N per finger (wrist force / 2) before the phase aborts
    vision_noise_deg: float = 0.0  # std of an orientation error added to the vision estimate
    vision_noise_mm: float = 0.0
    max_alignments: int = 6
    compliance_creep: float = 0.0015  # m pressed on after the first touch (about 3 N into the elastomer)
    phase_timeout_s: float = 20.0
    feed_timeout_s: float = 40.0
    l_c: float = 0.015  # m from the active tip to the corner: the fixed-time feed length per sheet

    def __post_init__(self) -> None:
        for name in (
            "normal_force",
            "roll_speed_deg_s",
            "force_limit",
            "phase_timeout_s",
            "feed_timeout_s",
            "l_c",
            "feed_forward_speed",
        ):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise InvalidInputError(f"Strategy.{name} must be a positive number, got {v!r}")
        if not 0.0 < self.feed_angle_deg < 90.0:
            raise InvalidInputError(f"Strategy.feed_angle_deg must be in (0, 90), got {self.feed_angle_deg}")
        if self.max_alignments < 1:
            raise InvalidInputError(f"Strategy.max_alignments must be at least 1, got {self.max_alignments}")


@dataclass(frozen=True)
class FeedFrame:
    """One active-tip frame while feeding: when it was taken, the feed direction in its
    camera frame (what maps its pixels to the feed, ``along_feed``), the edge positions
    along the feed that the counter got (m from the tip's axis) and the count after it."""

    timestamp: float
    feed_dir_C: tuple[float, float, float]
    edges: tuple[float, ...]
    count: int


@dataclass
class EpisodeLog:
    """What happened, phase by phase, for reports, videos and tests."""

    events: list[dict[str, Any]] = field(default_factory=list)
    count_at: list[float] = field(default_factory=list)
    tactile_frames: list[NDArray[np.uint8]] = field(
        default_factory=list
    )  # active tip while feeding, half resolution
    # every feed frame of the active tip: what the counter was given, so that a counter can
    # be replayed offline on the same detections
    feed_frames: list[FeedFrame] = field(default_factory=list)
    _every: int = 1
    _seen: int = 0

    def event(self, t: float, phase: str, what: str, **data: Any) -> None:
        self.events.append({"t": round(t, 4), "phase": phase, "what": what, **data})

    def frame(self, image: NDArray[np.uint8]) -> None:
        """Keep at most LOG_FRAMES frames, evenly spread however long the feed lasts."""
        if self._seen % self._every == 0:
            self.tactile_frames.append(image[::2, ::2].copy())
            if len(self.tactile_frames) >= LOG_FRAMES:
                self.tactile_frames = self.tactile_frames[::2]
                self._every *= 2
        self._seen += 1


class Episode:
    """The strategy on a rig: only the devices' interfaces, the rig's calibration and the
    perception component it is given (the shipped learned models by default)."""

    def __init__(
        self,
        rig: Rig,
        perception: TactilePerception,
        strategy: Strategy = Strategy(),
        target: int = 10,
        on_event: Callable[[dict[str, Any]], None] | None = None,
        seed: int = 0,
        model: RoTipModel | None = None,
    ) -> None:
        if not isinstance(target, int) or target < 1:
            raise InvalidInputError(f"target must be a positive number of sheets, got {target!r}")
        self.rig, self.perception, self.s, self.target = rig, perception, strategy, target
        self.model = model if model is not None else load_calibration(rig.calibration.tactile_sensor)
        self.log = EpisodeLog()
        self.on_event = on_event
        self.rng = np.random.default_rng(seed)
        self.counter: EdgeCounter | None = None
        self.feed_started: float | None = None
        self._masks: list[tuple[TactileFrame, NDArray[np.bool_]]] = []
        self._ends: tuple[TactileFrame | None, NDArray[np.float64]] = (None, np.zeros((0, 2)))
        self.phase = "vision"  # the phase running now: where a stop raised by a device lands

    # ---- helpers -------------------------------------------------------------------------
    @property
    def t(self) -> float:
        return self.rig.clock.now()

    def event(self, phase: str, what: str, **data: Any) -> None:
        self.log.event(self.t, phase, what, **data)
        if self.on_event is not None:
            self.on_event(self.log.events[-1])

    def sleep(self, phase: str, dt: float = 0.01) -> None:
        self.phase = phase
        try:
            self.rig.clock.sleep(dt)
        except ProtectiveStopError as exc:
            raise Abort(phase, f"protective stop: {exc}") from exc
        if self.rig.arm.protective_stopped:
            raise Abort(phase, "protective stop: the wrist force exceeded the arm's limit")

    def move(self, phase: str, T: NDArray[np.float64], timeout: float | None = None) -> None:
        try:
            self.rig.arm.send_pose(T)
        except RotipbotError as exc:
            raise Abort(phase, f"target pose rejected: {exc}") from exc
        t_end = self.t + (timeout or self.s.phase_timeout_s)
        while not self.rig.arm.at_target():
            if self.t > t_end:
                raise Abort(phase, "arm did not reach its target in time")
            self.sleep(phase)

    def contact_mask(self, frame: TactileFrame) -> NDArray[np.bool_]:
        """The perception's contact mask, once per frame (either tip)."""
        for seen, mask in self._masks:
            if seen is frame:
                return mask
        mask = self.perception.contact(frame)
        self._masks = [*self._masks[-3:], (frame, mask)]
        return mask

    def _segmented(self, frame: TactileFrame) -> bool:
        return any(seen is frame for seen, _ in self._masks)

    def read_tactile(self, name: str, phase: str, timeout: float = 1.0) -> TactileFrame:
        """The newest frame of a tip, waiting through dropped ones for up to ``timeout``; a
        stream that stopped, froze or went dark ends the episode with its reason."""
        t_end = self.t + timeout
        while (f := self.rig.tactile[name].read()) is None:
            if self.t > t_end:
                raise Abort(phase, f"tactile stream lost ({name} tip: no frame for {timeout:.0f} s)")
            self.sleep(phase, 1 / FRAME_RATE)
        if self.t - f.timestamp > STALE_FRAME_S:
            raise Abort(
                phase, f"tactile stream frozen ({name} tip: newest frame {self.t - f.timestamp:.1f} s old)"
            )
        if int(f.image[::4, ::4].max()) < DARK_LEVEL:
            raise Abort(phase, f"tactile camera dark ({name} tip: no LED light in the frame)")
        return f

    def readings(self, phase: str = "adjust", ends: bool = False) -> dict[str, TactileFrame]:
        """Both tips' newest frames, each segmented once (later uses are cached); an
        implausible frame ends the episode. ``ends``: also find the sheet ends in a new
        active-tip frame, while the passive tip's is segmented beside it (``perceive_tips``)."""
        frames = {n: self.read_tactile(n, phase) for n in ("active", "passive")}
        new = {n: f for n, f in frames.items() if not self._segmented(f)}
        masks, centres = perceive_tips(self.perception, new, "active" if ends else None)
        for n, mask in masks.items():
            if isinstance(mask, ImplausibleFrameError):
                raise Abort(phase, f"implausible tactile frame ({n} tip): {mask}") from mask
            self._masks = [*self._masks[-3:], (new[n], mask)]
        if centres is not None:
            self._ends = (new["active"], centres)
        return frames

    def touching(self, frames: dict[str, TactileFrame] | None = None) -> list[str]:
        """Tips whose segmented contact area exceeds CONTACT_AREA_PX (Algorithm 1)."""
        frames = self.readings() if frames is None else frames
        return [n for n, f in frames.items() if int(self.contact_mask(f).sum()) >= CONTACT_AREA_PX]

    def wrist_force_W(self, n: int = 3) -> NDArray[np.float64]:
        """The force the tool feels, world frame, averaged over ``n`` readings (one per 2 ms)."""
        fs = []
        for _ in range(n):
            fs.append(np.asarray(self.rig.wrench.read(), np.float64)[:3])
            self.rig.clock.sleep(0.002)
        return np.asarray(self.rig.arm.pose()[:3, :3] @ np.mean(fs, axis=0), np.float64)

    # ---- phase 1: vision (Sec. IV-A) ---------------------------------------------------
    def vision(self, views: Sequence[NDArray[np.float64]]) -> NDArray[np.float64]:
        """Marker pose from the first of ``views`` (end-effector poses) that shows it, chained by Eq. 1."""
        cal = self.rig.calibration
        err: Exception | None = None
        for T_view in views:
            self.move("vision", T_view)
            self.sleep("vision", 0.1)
            frame = self.rig.camera.read()
            try:
                mp = detect_marker(frame.rgb, frame.K, cal.marker_length, depth=frame.depth, rng=self.rng)
                break
            except MarkerNotFoundError as exc:
                err = exc
        else:
            raise Abort("vision", f"{err} from {len(views)} viewpoints")
        T_W_T = target_pose(self.rig.arm.pose(), cal.T_E_camera, mp.T_C_M, cal.T_M_T)
        if self.s.vision_noise_deg or self.s.vision_noise_mm:
            axis = self.rng.normal(size=3)
            axis /= np.linalg.norm(axis)
            dR = Rotation.from_rotvec(
                axis * math.radians(self.rng.normal(0, self.s.vision_noise_deg))
            ).as_matrix()
            T_W_T = se3.make(
                dR @ T_W_T[:3, :3], T_W_T[:3, 3] + self.rng.normal(0, self.s.vision_noise_mm / 1e3, 3)
            )
        self.event("vision", "marker", p_W=np.round(T_W_T[:3, 3], 4).tolist())
        return T_W_T

    # ---- phase 2/3: Algorithm 1 -------------------------------------------------------------
    def servo_to(self, phase: str, T_ref: NDArray[np.float64]) -> list[str]:
        """PD on e_T while ||e_T[0:3]|| > EPSILON, then feed-forward along the approach axis,
        until a tip touches in two successive frames (a single frame's blob can be sensor
        noise); returns the touching tips. The arm stands still while the next frame decides,
        so that confirming a touch does not press further into the stack."""
        t_end = self.t + self.s.phase_timeout_s
        prev = None
        first_seen: dict[str, float] = {}  # tip -> timestamp of the first frame that showed contact
        while True:
            if self.t > t_end:
                raise Abort(
                    phase, "no contact before the phase timeout (surface farther than the vision estimate?)"
                )
            T = self.rig.arm.pose()
            frames = self.readings(phase)
            touching = self.touching(frames)
            first_seen = {n: first_seen.get(n, frames[n].timestamp) for n in touching}
            if first_seen:
                self.rig.arm.send_twist(np.zeros(6))
                if any(frames[n].timestamp > t0 for n, t0 in first_seen.items()):
                    return touching
                self.sleep(phase)
                prev = None  # the derivative restarts from rest
                continue
            R = T[:3, :3]
            e_body = se3.pose_error(
                T, T_ref
            )  # e_T: the twist, in the end-effector frame, that takes T to T_ref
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
            self.sleep(phase)

    def _creep(self, touching: list[str]) -> list[str]:
        """The membrane is soft: after the first touch, press on by up to ``compliance_creep``
        (a few newtons) to see whether the other tip meets the surface too."""
        T = self.rig.arm.pose()
        step = 1e-4
        for i in range(int(self.s.compliance_creep / step)):
            if len(touching) == 2:
                break
            self.rig.arm.send_pose(T @ se3.make(p=[0.0, 0.0, step * (i + 1)]))
            self.sleep("adjust", 0.01)
            touching = self.touching()
        return touching

    def tactile_adjustment(self, T_W_T: NDArray[np.float64]) -> NDArray[np.float64]:
        """Algorithm 1: align the reference to the touched surface until both tips touch."""
        T_ref = T_W_T
        for k in range(self.s.max_alignments):
            T_pre = T_ref @ se3.make(p=[0.0, 0.0, -self.s.pre_contact_offset])
            self.move("approach", T_pre)
            touching = self.servo_to("adjust", T_ref @ se3.make(p=[0.0, 0.0, 0.02]))
            touching = self._creep(touching)
            self.event("adjust", "contact", tips=touching, iteration=k)
            if len(touching) == 2:
                return self.rig.arm.pose()
            if not touching:  # the touch vanished while pressing on: approach the same pose again
                continue
            f = self.readings()[touching[0]]
            try:
                plane = estimate_contact_plane(self.contact_mask(f), self.model, rng=self.rng)
            except NO_PLANE as exc:
                raise Abort("adjust", f"no plane from the {touching[0]} tip: {exc}") from exc
            T_W_C = self.rig.arm.pose() @ f.T_E_C
            n_W = T_W_C[:3, :3] @ plane.normal
            T_ref = align_reference_to_contact(self.rig.arm.pose(), n_W)
            self.event("adjust", "align", normal_W=np.round(n_W, 3).tolist())
        raise Abort(
            "adjust", f"no two-finger contact after {self.s.max_alignments} approaches and alignments"
        )

    def indentation(self, frame: TactileFrame) -> float:
        """How far the touched surface presses into the membrane (m): the hemisphere's
        radius less its centre's distance to the contact plane the segmented mask implies."""
        plane = estimate_contact_plane(self.contact_mask(frame), self.model, rng=self.rng)
        return max(
            0.0,
            self.model.membrane.radius
            - abs(float(plane.normal @ (self.model.membrane.centre - plane.point))),
        )

    def tip_forces(self, wrist_N: float, frames: dict[str, TactileFrame]) -> dict[str, float]:
        """Each tip's share of the press: the wrist measures the sum, the tactile images the
        split (the elastomers are alike, so force goes with indentation)."""
        try:
            d = {n: self.indentation(f) for n, f in frames.items()}
        except NO_PLANE:
            return {n: 0.0 for n in frames}
        total = sum(d.values())
        return {n: wrist_N * v / total if total > 0 else 0.0 for n, v in d.items()}

    def tilt_and_press(self, T_contact: NDArray[np.float64]) -> NDArray[np.float64]:
        """Tilt about the line through the tips' centres to the feeding angle (a sphere turned
        about its centre keeps touching the plane), then press until each tip carries the
        normal force: the wrist F/T gives the total, the tactile images each tip's share.
        The wrist is zeroed just off the surface in the tilted pose, as ``zeroFtSensor`` on
        a UR: what it then reads is the press alone, whatever its payload calibration."""
        self.phase = "adjust"
        down = T_contact[:3, :3][:, 2]
        T_tilt = T_contact @ se3.make(rotation_about("x", math.radians(self.s.feed_angle_deg)))
        T = se3.make(p=-down * PRESS_BACKOFF) @ T_tilt
        self.move("adjust", T)
        self.sleep("adjust", 0.1)
        bias = self.wrist_force_W(20)
        T = se3.make(p=-down * 0.0015) @ T_tilt  # the membrane is still clear of the sheets here
        self.move("adjust", T)
        t_end = self.t + self.s.phase_timeout_s
        while True:
            pressed = float(-(self.wrist_force_W() - bias) @ down)  # the surface pushes the tool back up
            frames = self.readings()
            touching = self.touching(frames)
            if not self.s.tactile_adjustment:  # "S": the wrist's total only, assumed shared equally
                tips = {n: pressed / 2 for n in frames}
            elif len(touching) == 2:
                tips = self.tip_forces(pressed, frames)
            else:
                tips = {n: 0.0 for n in frames}
            if min(tips.values()) >= self.s.normal_force:
                break
            if max(tips.values()) > self.s.force_limit or pressed > 2 * self.s.force_limit:
                raise Abort(
                    "adjust",
                    f"tip force above the limit while pressing ({pressed:.1f} N at the wrist, "
                    f"tips {', '.join(f'{n} {f:.1f} N' for n, f in tips.items())})",
                )
            if self.t > t_end:
                raise Abort(
                    "adjust",
                    f"normal force not reached in time ({pressed:.1f} N at the wrist, tips touching: {touching})",
                )
            T = se3.make(p=down * 2e-4) @ T
            self.move("adjust", T)
            self.sleep("adjust", 0.02)
        self.event(
            "adjust",
            "pressed",
            wrist_force=round(pressed, 2),
            tip_forces=[round(tips[n], 2) for n in ("active", "passive")],
        )
        return self.rig.arm.pose()

    def straight_approach(self, T_W_T: NDArray[np.float64]) -> NDArray[np.float64]:
        """Without Algorithm 1 ("S"): straight to the surface pose vision estimated."""
        self.move("approach", T_W_T)
        return T_W_T

    # ---- phase 4: feeding (Sec. IV-C) ------------------------------------------------------
    def _tip_axis_W(self, f: TactileFrame) -> NDArray[np.float64]:
        T_W_C = self.rig.arm.pose() @ f.T_E_C
        return T_W_C[:3, :3] @ self.model.membrane.centre + T_W_C[:3, 3]

    def _feed_velocity(self, f_active: TactileFrame, feed_dir_W: NDArray[np.float64]) -> float:
        """The spin sense whose contact point moves towards the passive tip (the motor
        turns positively about the tip's axis, the camera's z)."""
        T_W_C = self.rig.arm.pose() @ f_active.T_E_C
        axis = T_W_C[:3, 2]
        contact_W = (
            T_W_C[:3, :3]
            @ estimate_contact_plane(self.contact_mask(f_active), self.model, rng=self.rng).point
            + T_W_C[:3, 3]
        )
        surface_velocity = np.cross(axis, contact_W - self._tip_axis_W(f_active))
        speed = math.radians(self.s.roll_speed_deg_s)
        return speed if surface_velocity @ feed_dir_W > 0 else -speed

    def _count(self, f: TactileFrame, feed_dir_W: NDArray[np.float64]) -> int:
        """Sheet edges in the active tip's frame -> position along the feed from the tip's
        axis (a sheet whose edge has rolled past the axis is held) -> counter."""
        assert self.counter is not None
        seen, centres = self._ends
        if seen is not f:
            centres = self.perception.edges(f, self.contact_mask(f))
        R_W_C = (self.rig.arm.pose() @ f.T_E_C)[:3, :3]
        d = R_W_C.T @ feed_dir_W
        along = along_feed(self.model, centres, d)
        n = self.counter.update(along)
        self.log.feed_frames.append(
            FeedFrame(f.timestamp, (float(d[0]), float(d[1]), float(d[2])), tuple(along[:, 0].tolist()), n)
        )
        return n

    def feed(self, T_press: NDArray[np.float64], thickness: float) -> int:
        self.phase = "feed"
        rig, s = self.rig, self.s
        spacing = rig.calibration.finger_spacing
        rig.motors["passive"].hold()
        r0 = self.readings("feed")
        feed_dir = self._tip_axis_W(r0["passive"]) - self._tip_axis_W(
            r0["active"]
        )  # sheets roll towards the passive tip
        feed_dir /= np.linalg.norm(feed_dir)
        try:
            v = self._feed_velocity(r0["active"], feed_dir)
        except NO_PLANE as exc:
            raise Abort("feed", f"no contact plane under the active tip: {exc}") from exc
        rig.motors["active"].send_velocity(v)
        surface_speed = abs(v) * self.model.membrane.radius
        self.counter = feed_counter(step=surface_speed / FRAME_RATE, refind=self.perception.loses_edges)
        t0, t_end = self.t, self.t + s.feed_timeout_s
        self.feed_started = t0
        t_fixed = self.target * s.l_c / surface_speed
        n_done, last_stamp = 0, -math.inf
        t_stop = math.inf  # once the target is counted: feed on over the counter's stop margin
        spun = [(self.t, rig.motors["active"].read().angle)]  # the motor's angle over the last second
        while True:
            if self.t > t_end:
                raise Abort("feed", f"only {n_done} of {self.target} sheets counted before the feed timeout")
            spun.append((self.t, rig.motors["active"].read().angle))
            while spun[0][0] < self.t - STALL_WINDOW_S:
                spun.pop(0)
            if self.t - t0 > STALL_WINDOW_S and abs(spun[-1][1] - spun[0][1]) < 0.2 * abs(v) * STALL_WINDOW_S:
                raise Abort(
                    "feed",
                    f"stalled tip: the active tip turned {abs(spun[-1][1] - spun[0][1]):.2f} rad in "
                    f"{STALL_WINDOW_S:.0f} s (commanded {abs(v):.2f} rad/s)",
                )
            frames = self.readings("feed", ends=True)
            if frames["active"].timestamp > last_stamp:  # a new frame (30 Hz): perceive and count
                last_stamp = frames["active"].timestamp
                if self.touching(frames) != ["active", "passive"]:
                    raise Abort("feed", "lost contact while feeding")
                self.log.frame(frames["active"].image)
                n = self._count(frames["active"], feed_dir)
                if s.counting and n_done < self.target and n > n_done:
                    self.log.count_at.append(self.t - t0)
                    self.event("feed", "counted", count=n)
                    n_done = n
                    if s.continuous_adjustment:
                        ca = continuous_adjustment(min(n_done, self.target), thickness, spacing)
                        self.move("feed", ca.apply(T_press), timeout=2.0)
                        self.event(
                            "feed",
                            "adjusted",
                            layers=min(n_done, self.target),
                            beta_deg=round(math.degrees(ca.beta), 4),
                            dx_mm=round(float(ca.dx) * 1e3, 4),
                            dz_mm=round(float(ca.dz) * 1e3, 4),
                        )
                if s.counting and n_done >= self.target:
                    t_stop = min(t_stop, self.t + self.counter.stop_margin / surface_speed)
                    if self.t >= t_stop:
                        break
                if not s.counting and self.t - t0 >= t_fixed:
                    break
                if not s.counting and s.continuous_adjustment:
                    est = min(self.target, int((self.t - t0) / (t_fixed / self.target)))
                    if est > n_done:
                        n_done = est
                        self.move(
                            "feed", continuous_adjustment(est, thickness, spacing).apply(T_press), timeout=2.0
                        )
            self.sleep("feed")
        rig.motors["active"].send_velocity(0.0)
        rig.motors["active"].hold()
        self.event("feed", "stopped", counted=self.counter.count, feed_s=round(self.t - t0, 3))
        return self.counter.count

    # ---- phase 5/6: grasp and lift -------------------------------------------------------
    def grasp(self, speed: float = 0.01) -> None:
        """Close slowly until the fingers stop on what lies between them."""
        self.phase = "grasp"
        rig = self.rig
        # open a little first, so that closing starts from a relaxed squeeze
        w = min(0.085, rig.gripper.read().width + 0.004)
        rig.gripper.send(w, force_limit=GRIP_FORCE)
        self.sleep("grasp", 0.3)
        t_end = self.t + self.s.phase_timeout_s
        while w > 0.0 and self.t < t_end:
            w = max(0.0, w - speed * 0.01)
            rig.gripper.send(w, force_limit=GRIP_FORCE)
            self.sleep("grasp")
            if rig.gripper.read().width > w + 0.002:  # blocked: the sheets are pinched
                break
        self.sleep("grasp", 0.2)
        self.event("grasp", "closed", width_mm=round(rig.gripper.read().width * 1e3, 2))

    def lift(self, height: float = 0.03, speed: float = 0.015) -> None:
        """Lift slowly: the sheets' tails still lie on the stack and are dragged along."""
        self.phase = "lift"
        try:
            self.rig.arm.send_twist(np.array([0.0, 0.0, speed, 0.0, 0.0, 0.0]))
            for _ in range(int(round(height / speed / 0.01))):
                self.sleep("lift")
            self.rig.arm.send_twist(np.zeros(6))
        except RotipbotError as exc:
            raise Abort("lift", str(exc)) from exc
        self.sleep("lift", 0.2)
        self.event("lift", "lifted")

    # ---- the whole episode -------------------------------------------------------------------
    def run(self, views: Sequence[NDArray[np.float64]], sheet_thickness: float) -> dict[str, Any]:
        """Vision -> Algorithm 1 (or straight, "S") -> tilt and press -> counted feeding with
        CA -> grasp -> lift. ``views``: end-effector poses from which to look for the marker;
        ``sheet_thickness``: of the handled material (m), for continuous adjustment."""
        return self._run(lambda: self.vision(views), sheet_thickness)

    def run_from_target(self, T_W_T: NDArray[np.float64], sheet_thickness: float) -> dict[str, Any]:
        """The episode after vision, from a known target pose T_W^T (one taught by hand)."""
        T = np.array(T_W_T, np.float64)
        return self._run(lambda: T, sheet_thickness)

    def _run(self, locate: Callable[[], NDArray[np.float64]], sheet_thickness: float) -> dict[str, Any]:
        if not (math.isfinite(sheet_thickness) and 0 < sheet_thickness < 0.005):
            raise InvalidInputError(f"sheet_thickness must be 0-5 mm (metres), got {sheet_thickness}")
        with frozen_heap():
            return self._phases(locate, sheet_thickness)

    def _phases(self, locate: Callable[[], NDArray[np.float64]], sheet_thickness: float) -> dict[str, Any]:
        out: dict[str, Any] = {
            "target": self.target,
            "aborted": None,
            "counted": 0,
            "lifted": False,
            "two_finger_contact": False,
        }
        t0 = self.t
        try:
            T_W_T = locate()
            t_approach = self.t
            T_contact = (
                self.tactile_adjustment(T_W_T) if self.s.tactile_adjustment else self.straight_approach(T_W_T)
            )
            out["two_finger_contact"] = len(self.touching()) == 2
            T_press = self.tilt_and_press(T_contact)
            out["approach_s"] = self.t - t_approach
            out["counted"] = self.feed(T_press, sheet_thickness)
            self.grasp()
            self.lift()
            out["lifted"] = True
        except Abort as exc:
            out["aborted"] = {"phase": exc.phase, "reason": exc.reason}
        except ProtectiveStopError as exc:  # a device or the safety supervisor stopped the cell
            out["aborted"] = {"phase": self.phase, "reason": f"safety stop: {exc}"}
        except DeviceFaultError as exc:
            out["aborted"] = {"phase": self.phase, "reason": f"device fault: {exc}"}
        except KeyboardInterrupt as exc:
            out["aborted"] = {"phase": self.phase, "reason": "operator stop (Ctrl-C)"}
            self._finish(out, t0)
            raise OperatorStop(out) from exc
        return self._finish(out, t0)

    def _finish(self, out: dict[str, Any], t0: float) -> dict[str, Any]:
        if out["aborted"] is not None:
            if self.counter is not None:
                out["counted"] = self.counter.count
            out["aborted"]["unsafe"] = safe_stop(self.rig)  # empty: the cell was left safe
        out.update(robot_time_s=self.t - t0, count_at_s=self.log.count_at, events=self.log.events)
        return out


@contextmanager
def frozen_heap() -> Iterator[None]:
    """Keep what the process allocated before the control loop out of the garbage
    collector while the loop runs (``gc.freeze``): a full collection of a large heap stops
    every thread, the arm's streaming thread too, for as long as it takes (0.7 s over the
    220 000 objects the test suite leaves). Objects made in the loop are still collected."""
    gc.freeze()
    try:
        yield
    finally:
        gc.unfreeze()


def episode_summary(result: dict[str, Any]) -> dict[str, Any]:
    """SR = 1 - |grasped - target| / target (Sec. V-D); pages per minute over the robot time."""
    g, n = result["grasped"], result["target"]
    result["success_rate"] = max(0.0, 1 - abs(g - n) / n)
    result["ppm"] = 60.0 * g / result["robot_time_s"] if result["robot_time_s"] > 0 else 0.0
    return result
