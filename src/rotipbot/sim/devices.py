"""Simulated devices: the hardware interfaces, implemented on a SimCell.

Every device registers its servo loop as a hook of the cell, so commands take effect
as simulated time passes (``SimClock.sleep``), exactly as real devices act between reads.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import cv2
import mujoco
import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree

from rotipbot.exceptions import InvalidInputError, InvalidPoseError
from rotipbot.geometry import rotation_about, se3
from rotipbot.geometry.checks import finite_array, transform
from rotipbot.hardware.interfaces import (
    Arm,
    ArmState,
    Clock,
    Gripper,
    GripperState,
    ProtectiveStopError,
    RGBDCamera,
    RGBDFrame,
    TactileFrame,
    TactileSensor,
    TipMotor,
    TipMotorState,
    WrenchSensor,
)
from rotipbot.sensor.model import membrane_map
from rotipbot.sim.cell import (
    GRIP_FORCE_RANGE,
    GRIP_OVERDRIVE,
    SimCell,
    _q_of_width,
    _width_of_q,
)
from rotipbot.tactile.optics import load_optics
from rotipbot.tactile.render import BLUR_MIN_RAD, TactileRenderer


class SimClock(Clock):
    """Simulated time: sleeping advances the physics."""

    def __init__(self, cell: SimCell) -> None:
        self.cell = cell

    def now(self) -> float:
        return self.cell.time

    def sleep(self, seconds: float) -> None:
        self.cell.step(max(1, int(round(seconds / self.cell.model.opt.timestep))))


class _SimDevice:
    def __init__(self, cell: SimCell) -> None:
        self.cell = cell
        self._connected = False

    def connect(self) -> None:
        self._connected = True

    def disconnect(self) -> None:
        self._connected = False

    @property
    def is_connected(self) -> bool:
        return self._connected


@dataclass(frozen=True)
class ArmConfig:
    """UR5e-like Cartesian limits. Reach from the base: 0.85 m (UR5e datasheet)."""

    max_speed: float = 0.25  # m/s (UR5e TCP max 1 m/s)
    max_accel: float = 1.2  # m/s^2
    max_angular_speed: float = 1.0  # rad/s
    max_angular_accel: float = 4.0  # rad/s^2
    force_limit: float = 150.0  # N: protective stop (UR5e default)
    force_filter_s: float = 0.01  # s: the stop watches the low-passed TCP force (UR5e: estimated from joint currents), not 1 ms contact impulses
    reach: float = 0.85


class SimArm(_SimDevice, Arm):
    """The end-effector as a kinematic (mocap) body moved within speed/acceleration limits."""

    def __init__(self, cell: SimCell, config: ArmConfig = ArmConfig()) -> None:
        super().__init__(cell)
        self.config = config
        self._target: NDArray[np.float64] | None = None
        self._twist_cmd: NDArray[np.float64] | None = None
        self._vel = np.zeros(6)  # world (v, w)
        self._target_quat = np.zeros(4)
        self._stopped = False
        self._force = 0.0  # low-passed wrist force (N)
        cell.add_hook(self._servo)

    def pose(self) -> NDArray[np.float64]:
        return self.cell.ee_pose()

    @property
    def target(self) -> NDArray[np.float64] | None:
        """The pose the arm is moving to (None under a twist command)."""
        return self._target

    def read(self) -> ArmState:
        self._require_connected()
        return ArmState(pose=self.pose(), twist=self._vel.copy(), protective_stop=self._stopped)

    def _check(self) -> None:
        self._require_connected()
        if self._stopped:
            raise ProtectiveStopError("arm is in protective stop: call reset_protective_stop()")

    def send_pose(self, T_W_E: NDArray[np.float64]) -> None:
        self._check()
        T = transform(T_W_E, "T_W_E")
        if np.linalg.norm(T[:3, 3]) > self.config.reach:
            raise InvalidPoseError(
                f"pose at {np.round(T[:3, 3], 3).tolist()} m is beyond the arm's reach of {self.config.reach} m"
            )
        self._target, self._twist_cmd = T, None
        mujoco.mju_mat2Quat(self._target_quat, T[:3, :3].ravel())

    def send_twist(self, twist: NDArray[np.float64]) -> None:
        self._check()
        self._twist_cmd, self._target = finite_array(twist, "twist", (6,)), None

    def reset_protective_stop(self) -> None:
        self._stopped = False

    def _error(self) -> NDArray[np.float64]:
        """Straight-line translation and world-frame rotation vector from the current pose
        to the target (quaternion algebra: this runs before every physics step)."""
        assert self._target is not None
        d = self.cell.data
        q_inv, dq, rotvec = np.zeros(4), np.zeros(4), np.zeros(3)
        mujoco.mju_negQuat(q_inv, d.mocap_quat[self.cell.mocap])
        mujoco.mju_mulQuat(dq, self._target_quat, q_inv)
        mujoco.mju_quat2Vel(rotvec, dq, 1.0)
        return np.concatenate([self._target[:3, 3] - d.mocap_pos[self.cell.mocap], rotvec])

    def at_target(self, tol: float = 1e-5) -> bool:
        self._check()
        return self._target is None or float(np.linalg.norm(self._error())) < tol

    def _servo(self, cell: SimCell) -> None:
        dt = cell.model.opt.timestep
        self._force += (
            dt
            / (self.config.force_filter_s + dt)
            * (float(np.linalg.norm(cell.data.sensor("ft_force").data)) - self._force)
        )
        if self._force > self.config.force_limit:
            self._stopped = True
        c = self.config
        e = None if self._target is None else self._error()  # once per step: the pose moves only at the end
        if self._stopped:
            desired = np.zeros(6)
        elif e is not None:
            desired = np.zeros(6)
            for sl, vmax, amax in (
                (slice(0, 3), c.max_speed, c.max_accel),
                (slice(3, 6), c.max_angular_speed, c.max_angular_accel),
            ):
                dist = np.linalg.norm(e[sl])
                if dist > 1e-12:
                    speed = min(vmax, math.sqrt(2 * amax * dist), dist / dt)
                    desired[sl] = e[sl] / dist * speed
        elif self._twist_cmd is not None:
            desired = self._twist_cmd.copy()
            for sl, vmax in ((slice(0, 3), c.max_speed), (slice(3, 6), c.max_angular_speed)):
                n = np.linalg.norm(desired[sl])
                if n > vmax:
                    desired[sl] *= vmax / n
        else:
            desired = np.zeros(6)
        for sl, amax in ((slice(0, 3), c.max_accel), (slice(3, 6), c.max_angular_accel)):
            dv = desired[sl] - self._vel[sl]
            n = np.linalg.norm(dv)
            if n > amax * dt:
                dv *= amax * dt / n
            self._vel[sl] += dv
        if e is not None and np.linalg.norm(e) < 1e-9:
            self._vel[:] = 0
        i = cell.mocap
        turn = self._vel[3:] * dt
        angle = float(np.linalg.norm(turn))
        if angle > 0:
            dq, q = np.zeros(4), np.zeros(4)
            mujoco.mju_axisAngle2Quat(dq, turn / angle, angle)
            mujoco.mju_mulQuat(q, dq, cell.data.mocap_quat[i])
            mujoco.mju_normalize4(q)
            cell.data.mocap_quat[i] = q
        cell.data.mocap_pos[i] += self._vel[:3] * dt


class SimGripper(_SimDevice, Gripper):
    """Robotiq 2F-85-like: opening 0-85 mm between the tip surfaces, grip force 20-235 N."""

    _grasping = False

    def read(self) -> GripperState:
        self._require_connected()
        d, m = self.cell.data, self.cell.model
        q = d.qpos[m.jnt_qposadr[m.joint("active_slide").id]]
        width = _width_of_q(q, self.cell.sensor_model.membrane.radius)
        return GripperState(width=float(width), force=float(abs(d.actuator_force[self.cell.grip_actuator])))

    def send(self, width: float, force_limit: float | None = None) -> None:
        self._require_connected()
        if not 0.0 <= width <= 0.085:
            raise InvalidInputError(f"gripper width must be within the 2F-85 stroke 0..0.085 m, got {width}")
        if force_limit is not None:
            lo, hi = GRIP_FORCE_RANGE
            if not lo <= force_limit <= hi:
                raise InvalidInputError(f"grip force limit must be {lo}..{hi} N (2F-85), got {force_limit}")
            self.cell.model.actuator_forcerange[self.cell.grip_actuator] = (-force_limit, force_limit)
        if width < self.read().width - 1e-4 and not self._grasping:
            # closing: from now on both tips touch every sheet between them. The tips sink
            # into sheets they could not reach while feeding, so the strategy opens a little
            # first; switching these contacts on while they overlap would kick the sheets apart.
            self.cell.enable_grasp_contacts()
            self._grasping = True
        self.cell.data.ctrl[self.cell.grip_actuator] = _q_of_width(
            width - GRIP_OVERDRIVE, self.cell.sensor_model.membrane.radius
        )


class SimTipMotor(_SimDevice, TipMotor):
    """Velocity servo on the tip's roll joint (position loop on an integrated target)."""

    WINDUP = 0.3  # rad the target may lead a stalled tip

    def __init__(self, cell: SimCell, finger: str) -> None:
        super().__init__(cell)
        self.finger = finger
        self._jq = cell.model.jnt_qposadr[cell.roll_joint[finger]]
        self._jv = cell.model.jnt_dofadr[cell.roll_joint[finger]]
        self._act = cell.roll_actuator[finger]
        self._velocity = 0.0
        cell.data.ctrl[self._act] = cell.data.qpos[self._jq]
        cell.add_hook(self._servo)

    def read(self) -> TipMotorState:
        self._require_connected()
        d = self.cell.data
        return TipMotorState(
            angle=float(d.qpos[self._jq]),
            velocity=float(d.qvel[self._jv]),
            torque=float(d.actuator_force[self._act]),
        )

    def send_velocity(self, velocity: float) -> None:
        self._require_connected()
        self._velocity = float(finite_array(velocity, "velocity"))

    def hold(self) -> None:
        self._require_connected()
        self._velocity = 0.0
        self.cell.data.ctrl[self._act] = self.cell.data.qpos[self._jq]

    def _servo(self, cell: SimCell) -> None:
        if self._velocity == 0.0:
            return
        d = cell.data
        target = d.ctrl[self._act] + self._velocity * cell.model.opt.timestep
        angle = d.qpos[self._jq]
        target = float(np.clip(target, angle - self.WINDUP, angle + self.WINDUP))
        lim = cell.cfg.tip.roll_limit
        d.ctrl[self._act] = float(np.clip(target, -lim, lim)) if lim else target


@dataclass(frozen=True)
class WrenchConfig:
    """UR5e built-in F/T: payload compensation with a mis-estimated tool, plus noise."""

    payload_error: float = 0.08  # relative error of the configured tool mass
    cog_error: tuple[float, float, float] = (0.004, -0.003, 0.005)  # m
    force_noise: float = 0.6  # N (std)
    torque_noise: float = 0.03  # N m (std)


class SimWrenchSensor(_SimDevice, WrenchSensor):
    def __init__(self, cell: SimCell, config: WrenchConfig = WrenchConfig(), seed: int = 0) -> None:
        super().__init__(cell)
        self.config = config
        self.rng = np.random.default_rng(seed)
        m = cell.model
        body = m.body("gripper").id
        self.tool_mass = float(m.body_subtreemass[body])
        self.site = m.site("ft").id

    def _external(self, mass: float, cog_offset: NDArray[np.float64]) -> NDArray[np.float64]:
        d = self.cell.data
        R = d.site_xmat[self.site].reshape(3, 3)
        g_site = R.T @ (self.cell.model.opt.gravity)
        f_parent = d.sensor("ft_force").data.copy()
        t_parent = d.sensor("ft_torque").data.copy()
        cog = self._cog() + cog_offset
        # the parent holds the tool against gravity and the contacts: f_parent + m g + f_ext = 0
        return np.concatenate([-f_parent - mass * g_site, -t_parent - np.cross(cog, mass * g_site)])

    def _cog(self) -> NDArray[np.float64]:
        d, m = self.cell.data, self.cell.model
        body = m.body("gripper").id
        R = d.site_xmat[self.site].reshape(3, 3)
        return R.T @ (d.subtree_com[body] - d.site_xpos[self.site])

    def read(self) -> NDArray[np.float64]:
        self._require_connected()
        c = self.config
        w = self._external(self.tool_mass * (1 + c.payload_error), np.asarray(c.cog_error))
        noise = np.concatenate([self.rng.normal(0, c.force_noise, 3), self.rng.normal(0, c.torque_noise, 3)])
        return w + noise


@dataclass(frozen=True)
class DepthNoise:
    """D435-like depth: noise growing with range, dropouts, and a minimum range."""

    sigma_at_1m: float = 0.002
    dropout: float = 0.01
    min_range: float = 0.1
    max_range: float = 3.0


def render_view(renderer: mujoco.Renderer, cell: SimCell, camera: str) -> NDArray[np.uint8]:
    """Render one camera with this renderer's GL context current: another renderer in the
    process (a video recorder) may have made its own current since."""
    ctx = getattr(renderer, "_gl_context", None)
    if ctx is not None:
        ctx.make_current()
    renderer.update_scene(cell.data, camera=camera)
    return renderer.render().copy()


class SimRGBDCamera(_SimDevice, RGBDCamera):
    WIDTH, HEIGHT, FOCAL = 640, 480, 615.0

    def __init__(self, cell: SimCell, noise: DepthNoise = DepthNoise(), seed: int = 0) -> None:
        super().__init__(cell)
        self.noise = noise
        self.rng = np.random.default_rng(seed)
        self._renderer: mujoco.Renderer | None = None

    def connect(self) -> None:
        self._renderer = mujoco.Renderer(self.cell.model, self.HEIGHT, self.WIDTH)
        super().connect()

    def disconnect(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
        super().disconnect()

    @property
    def K(self) -> NDArray[np.float64]:
        return np.array(
            [[self.FOCAL, 0, (self.WIDTH - 1) / 2], [0, self.FOCAL, (self.HEIGHT - 1) / 2], [0, 0, 1.0]]
        )

    def read(self) -> RGBDFrame:
        self._require_connected()
        r = self._renderer
        rgb = render_view(r, self.cell, "wrist_rgbd")
        r.enable_depth_rendering()
        depth = r.render().astype(np.float32)
        r.disable_depth_rendering()
        n = self.noise
        depth = depth + self.rng.normal(0, 1, depth.shape).astype(np.float32) * (n.sigma_at_1m * depth**2)
        holes = (self.rng.random(depth.shape) < n.dropout) | (depth < n.min_range) | (depth > n.max_range)
        depth[holes] = 0.0
        return RGBDFrame(rgb=rgb, depth=depth, K=self.K)


@dataclass(frozen=True)
class TactileTruth:
    """The simulator's ground truth behind one tactile frame (never on a real sensor):
    membrane indentation (m) and which object causes it (-1: none, -2: the stack block,
    else the sheet's index) on a grid of ``stride`` pixels, and the tip's contact force."""

    depth: NDArray[np.float32]
    object_id: NDArray[np.int16]
    stride: int
    force_E: NDArray[np.float64]
    exposure: tuple[NDArray[np.float32], ...] = ()  # the indentation earlier in the frame's exposure


@dataclass(frozen=True)
class TouchScene:
    """What a membrane can touch at one instant (tip pose, the sheets' joints in the stand
    frame, the block's top): an exposure keeps these and renders only the frames that are
    read, so a simulation nobody watches pays nothing for its sensors."""

    T_W_tip: NDArray[np.float64]
    joints: dict[int, NDArray[np.float64]]
    block_top: float


SMOOTHING_PASSES = 3  # corner-cutting passes: 8 points per 6 mm segment


def smooth_polyline(poly: NDArray[np.float64], passes: int = SMOOTHING_PASSES) -> NDArray[np.float64]:
    """A smooth sheet surface from its chain of rigid segments, by Chaikin's corner cutting
    (a quadratic B-spline; the ends stay where they are). Unlike an interpolating spline it
    never overshoots the joints, so sheets lying 0.1 mm apart never cross."""
    p = np.asarray(poly, np.float64)
    for _ in range(passes):
        if len(p) < 3:
            break
        q = 0.75 * p[:-1] + 0.25 * p[1:]
        r = 0.25 * p[:-1] + 0.75 * p[1:]
        p = np.vstack([p[:1], np.column_stack([q, r]).reshape(-1, 3)[1:-1], p[-1:]])
    return p


# m: wider than the smoothed polyline's spacing (0.75 mm), so the cells it passes through touch
GRID_CELL = 0.001
# m: deeper than a membrane yields (about 2 mm at 4 N); points further from a sheet miss it
PENETRATION_REACH = 0.0035


def penetration(
    q_xz: NDArray[np.float64],
    poly_xz: NDArray[np.float64],
    centre_xz: NDArray[np.float64],
    reach: float = PENETRATION_REACH,
) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
    """How far each membrane point lies through a sheet's mid-surface from the side of the
    tip's axis (``centre_xz``), measured along the surface's normal at the nearest point
    (positive: through it), and whether that nearest point lies alongside the sheet rather
    than beyond either end (False, too, for points further than ``reach`` from it). For a
    tip pressed on a flat sheet this is the height difference a height field gives; where a
    fed sheet buckles up beside the tip, the membrane meets its face, not everything below
    its top (a height field made that a mesa many millimetres deep); and a sheet carried
    round over the tip is touched from below. The polyline runs from the sheet's free end
    towards the stack (its upper side: the tangent turned by +90 deg) and must be dense (a
    smoothed one): the nearest point is sought on the two segments beside the nearest joint."""
    below = np.full(len(q_xz), -np.inf)
    alongside = np.zeros(len(q_xz), bool)
    if len(poly_xz) < 2 or not len(q_xz):
        return below, alongside
    # a cheap first cut: only the points in cells of side GRID_CELL within ``reach`` (and a
    # cell) of a cell the sheet passes through can be within ``reach`` of it, ...
    lo = q_xz.min(axis=0) - reach - GRID_CELL
    hi = q_xz.max(axis=0) + reach + GRID_CELL
    kept = np.flatnonzero(((poly_xz >= lo) & (poly_xz <= hi)).all(axis=1))
    local = poly_xz[kept]
    if not len(local):
        return below, alongside
    shape = tuple(((hi - lo) * (1.0 / GRID_CELL)).astype(int) + 1)
    grid = np.zeros(shape, np.uint8)
    cells = ((local - lo) * (1.0 / GRID_CELL)).astype(int)
    grid[cells[:, 0], cells[:, 1]] = 1
    size = 2 * math.ceil(reach / GRID_CELL) + 3
    grid = cv2.dilate(grid, cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (size, size)))
    # ... and none above the sheet's highest point in its column (a point above a sheet
    # that is nearly flat there lies above its upper side)
    top = np.full(shape[0], -np.inf)
    np.maximum.at(top, cells[:, 0], local[:, 1])
    top = cv2.dilate(top[:, None], np.ones((3, 1), np.uint8))[:, 0]
    cq = ((q_xz - lo) * (1.0 / GRID_CELL)).astype(int)  # q >= lo: truncation is the floor
    cand = np.flatnonzero(grid[cq[:, 0], cq[:, 1]].astype(bool) & (q_xz[:, 1] < top[cq[:, 0]] + GRID_CELL))
    dist, nearest = cKDTree(local).query(q_xz[cand], distance_upper_bound=reach)
    found = np.isfinite(dist)
    ok, j = cand[found], kept[nearest[found]]
    q, last = q_xz[ok], len(poly_xz) - 2
    best = np.full(len(ok), np.inf)
    for k in (np.clip(j - 1, 0, last), np.clip(j, 0, last)):
        a, d = poly_xz[k], poly_xz[k + 1] - poly_xz[k]
        length2 = np.maximum(np.einsum("ij,ij->i", d, d), 1e-18)
        t_raw = np.einsum("ij,ij->i", q - a, d) / length2
        r = q - (a + np.clip(t_raw, 0.0, 1.0)[:, None] * d)
        dist2 = np.einsum("ij,ij->i", r, r)
        closer = dist2 < best
        best[closer] = dist2[closer]
        normal = np.column_stack([-d[:, 1], d[:, 0]]) / np.sqrt(length2)[:, None]
        foot = q - r
        side = np.where(np.einsum("ij,ij->i", centre_xz - foot, normal) >= 0.0, 1.0, -1.0)
        below[ok[closer]] = -(side * np.einsum("ij,ij->i", r, normal))[closer]
        beyond = ((k == 0) & (t_raw < 0.0)) | ((k == last) & (t_raw > 1.0))
        alongside[ok[closer]] = ~beyond[closer]
    return below, alongside


class SimTactileSensor(_SimDevice, TactileSensor):
    """One RoTip: its camera image, rendered from the sheets' geometry at 30 Hz of simulated
    time. While the tip spins, the exposure integrates the scene at several instants of the
    simulation, so the stack's contact smears round the tip's axis as it sweeps through the
    camera's frame, while a sheet that rolls with the membrane stays sharp.

    The indentation is measured against the *undeformed* membrane (the tip pose with the
    compliance joint's deflection taken out: the tip's rigid capsule barely penetrates), on
    a grid of ``stride`` pixels against a smooth surface through each sheet's joints, and
    the renderer's elastomer smoothing rounds it further. ``truth(frame)`` is the side
    channel to the ground truth behind a frame, for scoring and the labelled oracle.
    """

    RATE = 30.0  # Hz
    KEEP = 4  # frames whose truth stays reachable
    EXPOSURE_SAMPLES = 3  # instants one frame of a spinning tip integrates (the exposure is 1 / RATE)

    def __init__(
        self,
        cell: SimCell,
        finger: str,
        stride: int = 2,
        seed: int = 0,
        smoothing_passes: int = SMOOTHING_PASSES,
    ) -> None:
        super().__init__(cell)
        self.finger = finger
        self.stride, self.smoothing_passes = stride, smoothing_passes
        model = cell.sensor_model
        pts, valid = membrane_map(model)
        self._valid = valid[::stride, ::stride]
        self._tip_frame_pts = pts[::stride, ::stride][self._valid] - model.membrane.centre
        self.renderer = TactileRenderer(model, load_optics(model.name))
        self.rng = np.random.default_rng(seed)
        self.reference = self.renderer.reference(self.rng)
        m = cell.model
        self._finger_body = m.body(f"finger_{finger}").id
        self._roll_q = m.jnt_qposadr[cell.roll_joint[finger]]
        self._roll_v = m.jnt_dofadr[cell.roll_joint[finger]]
        self._tick = -1
        self._slot = -1
        # (time, what the membrane touched) while spinning
        self._exposure: list[tuple[float, TouchScene]] = []
        cell.add_hook(self._expose)
        self._recent: list[tuple[TactileFrame, TactileTruth]] = []
        self.listeners: list[
            Callable[[TactileFrame, TactileTruth], None]
        ] = []  # each new frame with its truth (dataset recording)

    def undeformed_pose(self) -> NDArray[np.float64]:
        """T_W of the tip as if its membrane had not yielded (the compliance taken out)."""
        d = self.cell.data
        T_W_F = se3.make(d.xmat[self._finger_body].reshape(3, 3), d.xpos[self._finger_body])
        return T_W_F @ se3.make(rotation_about("z", float(d.qpos[self._roll_q])))

    def scene(self, T_W_tip: NDArray[np.float64]) -> TouchScene:
        """What the membrane can touch now, with the tip at ``T_W_tip``."""
        cell = self.cell
        return TouchScene(
            T_W_tip.copy(),
            {i: cell.sheet_polyline(i) for i in cell.sheets_touching(self.finger)},
            cell.block_top(),
        )

    def indentation(self, T_W_tip: NDArray[np.float64]) -> tuple[NDArray[np.float32], NDArray[np.int16]]:
        return self.indent(self.scene(T_W_tip))

    def indent(self, scene: TouchScene) -> tuple[NDArray[np.float32], NDArray[np.int16]]:
        """Indentation (m) and what causes it, on the membrane's ``stride`` grid."""
        cell, T_W_tip, joints = self.cell, scene.T_W_tip, scene.joints
        h = cell.material.thickness
        sheets = [(i, smooth_polyline(j, self.smoothing_passes)) for i, j in joints.items()]
        z_max = max([scene.block_top, *(float(poly[:, 2].max()) + h for _, poly in sheets)])
        # only the membrane's lowest part can touch anything: find it from each point's height
        # alone (with a margin far above rounding), then place just those points exactly
        pts, T_S_W = self._tip_frame_pts, cell.T_S_W
        R_z = T_S_W[2, :3] @ T_W_tip[:3, :3]
        low = np.flatnonzero(pts @ R_z + (T_S_W[2, :3] @ T_W_tip[:3, 3] + T_S_W[2, 3]) < z_max + 1e-6)
        p_low = cell.to_stand(pts[low] @ T_W_tip[:3, :3].T + T_W_tip[:3, 3])
        below_top = p_low[:, 2] < z_max
        near, q = low[below_top], p_low[below_top]
        centre = cell.to_stand(T_W_tip[None, :3, 3])[0]  # the membrane's centre, on the tip's axis
        # how deep each point lies beneath the top of what it touches
        deepest = np.full(len(q), -np.inf)
        owner = np.full(len(q), -1, dtype=np.int16)
        lateral = np.abs(q[:, 1])
        on_block = lateral < 0.16
        deepest[on_block] = scene.block_top - q[on_block, 2]
        owner[on_block] = -2
        lay, mid = cell.layout, cell.cfg.segment / 2
        # ... beneath the top of what lies under each point so far, sheets bottom first
        below = deepest.copy()
        for i, poly in sorted(sheets):
            under, inside = penetration(q[:, [0, 2]], poly[:, [0, 2]], centre[[0, 2]])
            # the width travels with the material: a corner's V-shaped edges move with the sheet
            w = np.interp(q[:, 0], joints[i][:-1, 0] + mid, lay.widths)
            inside &= lateral <= w / 2
            # a sheet lies on the ones beneath it (the contact solver lets strips sink into each
            # other by part of a thickness): its end is a step of one thickness onto the next
            z = np.maximum(under + h / 2, below + h)
            below[inside] = z[inside]
            top = inside & (z > deepest)
            deepest[top] = z[top]
            owner[top] = i
        depth = np.zeros(len(pts))
        ids = np.full(len(pts), -1, dtype=np.int16)
        depth[near] = np.clip(deepest, 0.0, None)
        ids[near] = np.where(depth[near] > 0, owner, -1)
        dmap = np.zeros(self._valid.shape, np.float32)
        omap = np.full(self._valid.shape, -1, np.int16)
        dmap[self._valid] = depth
        omap[self._valid] = ids
        return dmap, omap

    def _expose(self, cell: SimCell) -> None:
        """Before each physics step: at EXPOSURE_SAMPLES instants per frame, while the tip
        turns fast enough to blur, what the membrane touches then."""
        slot = math.floor(cell.time * self.RATE * self.EXPOSURE_SAMPLES + 1e-9)
        if slot == self._slot:
            return
        self._slot = slot
        if abs(float(cell.data.qvel[self._roll_v])) / self.RATE < BLUR_MIN_RAD:
            self._exposure.clear()
            return
        self._exposure = [
            *self._exposure[-(self.EXPOSURE_SAMPLES - 1) :],
            (cell.time, self.scene(self.undeformed_pose())),
        ]

    def read(self) -> TactileFrame:
        self._require_connected()
        cell = self.cell
        tick = int(math.floor(cell.time * self.RATE + 1e-9))
        if tick == self._tick:
            return self._recent[-1][0]
        self._tick = tick
        T = self.undeformed_pose()
        depth, ids = self.indentation(T)
        kept = [sc for t, sc in self._exposure if cell.time - 1.0 / self.RATE < t < cell.time]
        earlier = tuple(self.indent(sc)[0] for sc in kept[-(self.EXPOSURE_SAMPLES - 1) :])
        image = self.renderer.render(depth, during=earlier, rng=self.rng).image
        T_E_C = se3.inverse(cell.ee_pose()) @ T @ se3.make(p=-cell.sensor_model.membrane.centre)
        frame = TactileFrame(
            image=image,
            timestamp=cell.time,
            spin=float(cell.data.qpos[self._roll_q]),
            T_E_C=T_E_C,
            reference=self.reference,
        )
        truth = TactileTruth(
            depth, ids, self.stride, cell.ee_pose()[:3, :3].T @ cell.tip_contact_force(self.finger), earlier
        )
        self._recent = [*self._recent[-(self.KEEP - 1) :], (frame, truth)]
        for fn in self.listeners:
            fn(frame, truth)
        return frame

    def truth(self, frame: TactileFrame) -> TactileTruth:
        """Ground truth behind one of this sensor's recent frames (simulation only)."""
        for f, t in self._recent:
            if f is frame:
                return t
        raise KeyError("not one of this sensor's last frames")
