"""A scripted cell for the strategy (no MuJoCo): a flat stack at z = 0, two soft spherical
tips, scripted sheets fed under the active one. The tactile sensors play images whose
contact follows the analytic press of a plane (``plane_press_mask``); a stub perception
reads the contact back from the image and reports the scripted sheet edges, so the
episode's own logic (phases, counting, aborts) is what is tested."""

from __future__ import annotations

import math

import numpy as np

from rotipbot.control.episode import Episode, Strategy
from rotipbot.exceptions import ImplausibleFrameError
from rotipbot.geometry import rotation_about, se3
from rotipbot.hardware.interfaces import (
    Arm,
    ArmState,
    Clock,
    DeviceFaultError,
    Gripper,
    GripperState,
    RGBDCamera,
    TactileFrame,
    TactileSensor,
    TipMotor,
    TipMotorState,
    WrenchSensor,
)
from rotipbot.hardware.rig import Rig, RigCalibration
from rotipbot.perception.pipeline import plausibility
from rotipbot.sensor.synthetic import plane_press_mask

HALF = 0.0225  # m, tip axis to the gripper centre
K_TIP = 2000.0  # N/m, the elastomer
BG, CONTACT = 150, 60  # grey levels of the free membrane and of a contact


class World:
    def __init__(self, model, feed_every: float = 0.8, fault: str | None = None, slope: float = 0.0) -> None:
        self.model, self.t, self.fault = model, 0.0, fault
        self.normal = np.array([-slope, 0.0, 1.0]) / np.hypot(
            slope, 1.0
        )  # the stack's surface through (0.45, 0, 0)
        self.T = se3.make(rotation_about("x", math.pi), [0.45, 0.0, 0.03])  # E's z points down
        self.twist = np.zeros(6)
        self.spin = {"active": 0.0, "passive": 0.0}
        self.omega = {"active": 0.0, "passive": 0.0}
        self.width, self.width_cmd = 0.045, 0.045
        self.feed_every = feed_every
        self.feed_t0: float | None = None

    def step(self, dt: float) -> None:
        if self.fault == "unstable" and self.feed_t0 is not None and self.t > self.feed_t0 + 0.5:
            raise DeviceFaultError(f"simulation unstable at t = {self.t:.3f} s")
        self.t += dt
        v, w = self.twist[:3], self.twist[3:]
        if np.linalg.norm(w) > 0:
            self.T = se3.make(rotation_about("z", 0.0) @ _rotvec(w * dt) @ self.T[:3, :3], self.T[:3, 3])
        self.T[:3, 3] += v * dt
        for n in self.spin:
            self.spin[n] += self.omega[n] * dt
        if self.omega["active"] and self.feed_t0 is None:
            self.feed_t0 = self.t
        self.width = max(0.040, self.width_cmd)  # the fed sheets block the fingers at 40 mm

    def T_E_tip(self, name: str) -> np.ndarray:
        x = -HALF if name == "active" else HALF
        return se3.make(p=[x, 0.0, 0.0]) @ se3.make(rotation_about("z", self.spin[name]))

    def penetration(self, name: str) -> float:
        centre = (self.T @ self.T_E_tip(name))[:3, 3]
        return max(0.0, self.model.membrane.radius - float(self.normal @ (centre - [0.45, 0.0, 0.0])))

    def fed(self) -> list[float]:
        """Where each fed sheet's edge lies along the feed from the active tip's axis (m)."""
        if self.feed_t0 is None:
            return []
        speed = abs(self.omega["active"]) * self.model.membrane.radius
        elapsed = self.t - self.feed_t0
        return [
            speed * (elapsed - k * self.feed_every) - 0.003
            for k in range(int(elapsed // self.feed_every) + 1)
        ]


def _rotvec(v):
    from scipy.spatial.transform import Rotation

    return Rotation.from_rotvec(v).as_matrix()


class FakeClock(Clock):
    def __init__(self, world: World) -> None:
        self.world = world

    def now(self) -> float:
        return self.world.t

    def sleep(self, seconds: float) -> None:
        self.world.step(seconds)


class _Dev:
    def __init__(self, world: World) -> None:
        self.world, self.connected = world, True

    def connect(self) -> None:
        self.connected = True

    def disconnect(self) -> None:
        self.connected = False

    @property
    def is_connected(self) -> bool:
        return self.connected


class FakeArm(_Dev, Arm):
    def read(self) -> ArmState:
        return ArmState(self.world.T.copy(), self.world.twist.copy(), False)

    def send_pose(self, T) -> None:
        self.world.T, self.world.twist = np.array(T, float), np.zeros(6)

    def send_twist(self, twist) -> None:
        self.world.twist = np.asarray(twist, float)

    def at_target(self, tol: float = 1e-5) -> bool:
        return True


class FakeGripper(_Dev, Gripper):
    def read(self) -> GripperState:
        return GripperState(self.world.width, 0.0)

    def send(self, width: float, force_limit: float | None = None) -> None:
        self.world.width_cmd = width


class FakeMotor(_Dev, TipMotor):
    def __init__(self, world: World, name: str) -> None:
        super().__init__(world)
        self.name = name

    def read(self) -> TipMotorState:
        return TipMotorState(self.world.spin[self.name], self.world.omega[self.name], 0.0)

    def send_velocity(self, velocity: float) -> None:
        self.world.omega[self.name] = 0.0 if self.world.fault == "stall" else velocity

    def hold(self) -> None:
        self.world.omega[self.name] = 0.0


class FakeWrench(_Dev, WrenchSensor):
    def read(self):
        f_W = (
            self.world.normal * K_TIP * (self.world.penetration("active") + self.world.penetration("passive"))
        )
        return np.concatenate([self.world.T[:3, :3].T @ f_W + 0.3, np.zeros(3)])  # with an unzeroed bias


class FakeTactile(_Dev, TactileSensor):
    """Plays the analytic press of the stack's plane as images, at 30 Hz."""

    def __init__(self, world: World, name: str) -> None:
        super().__init__(world)
        self.name, self.tick, self.frame = name, -1, None
        self.edges: dict[int, np.ndarray] = {}  # id(frame) -> edge pixels: the stub perception's script

    def read(self) -> TactileFrame | None:
        w, m = self.world, self.world.model
        if w.fault == "drop" and w.feed_t0 is not None:
            return None
        tick = int(w.t * 30 + 1e-9)
        if self.frame is not None and (tick == self.tick or (w.fault == "freeze" and w.feed_t0 is not None)):
            return self.frame
        self.tick = tick
        T_E_C = self.world.T_E_tip(self.name) @ se3.make(p=-m.membrane.centre)
        R_W_C = (w.T @ T_E_C)[:3, :3]
        image = np.full((*m.image_shape, 3), BG, np.uint8)
        d = w.penetration(self.name)
        if d > 0:
            image[plane_press_mask(m, R_W_C.T @ w.normal, d)] = CONTACT
        if w.fault == "dark" and w.feed_t0 is not None:
            image[:] = 0
        if w.fault == "noise" and w.feed_t0 is not None:  # a camera that shows snow
            image = np.random.default_rng(tick).integers(0, 256, image.shape, dtype=np.uint8)
        reference = np.full((*m.image_shape, 3), BG, np.uint8)
        self.frame = TactileFrame(
            image=image, timestamp=w.t, spin=w.spin[self.name], T_E_C=T_E_C, reference=reference
        )
        self.edges[id(self.frame)] = self._edge_pixels(R_W_C) if self.name == "active" else np.zeros((0, 2))
        return self.frame

    def _edge_pixels(self, R_W_C) -> np.ndarray:
        m, w = self.world.model, self.world
        feed_W = np.array([1.0, 0.0, 0.0])  # from the active (x = -HALF) to the passive tip
        down_C = R_W_C.T @ [0.0, 0.0, -1.0]
        contact_C = m.membrane.centre + m.membrane.radius * down_C
        pts = [
            contact_C + s * (R_W_C.T @ feed_W) for s in w.fed() if -0.004 < s < 0.004
        ]  # inside the contact patch
        return m.project(np.array(pts)) if pts else np.zeros((0, 2))


class StubPerception:
    name, loses_edges = "stub", False

    def __init__(self, sensors: dict[str, FakeTactile]) -> None:
        self.sensors = sensors

    def contact(self, frame: TactileFrame) -> np.ndarray:
        mask = frame.image[..., 0] == CONTACT
        why = plausibility(frame.image, frame.reference, mask)  # the check the learned perception makes
        if why is not None:
            raise ImplausibleFrameError(why)
        return mask

    def edges(self, frame: TactileFrame, contact) -> np.ndarray:
        return self.sensors["active"].edges.get(id(frame), np.zeros((0, 2)))


def make_episode(
    model,
    target: int = 3,
    fault: str | None = None,
    strategy: Strategy = Strategy(),
    slope: float = 0.0,
    world: World | None = None,
    arm: Arm | None = None,
):
    """The strategy on the scripted cell; ``world`` and ``arm`` replace the scripted ones
    (e.g. a real arm driver whose controller moves the world)."""
    world = World(model, fault=fault, slope=slope) if world is None else world
    tactile = {n: FakeTactile(world, n) for n in ("active", "passive")}
    cal = RigCalibration(
        T_E_camera=se3.make(p=[0, 0.07, -0.1]),
        finger_spacing=2 * HALF,
        T_E_finger={n: world.T_E_tip(n) for n in ("active", "passive")},
        marker_length=0.0225,
        T_M_T=np.eye(4),
    )
    rig = Rig(
        clock=FakeClock(world),
        arm=FakeArm(world) if arm is None else arm,
        gripper=FakeGripper(world),
        motors={n: FakeMotor(world, n) for n in ("active", "passive")},
        tactile=tactile,
        camera=_NoCamera(world),
        wrench=FakeWrench(world),
        calibration=cal,
    )
    return world, Episode(rig, StubPerception(tactile), strategy, target=target, model=model)


class _NoCamera(_Dev, RGBDCamera):
    def read(self):
        raise AssertionError("these tests start from the vision estimate")


def run_from_vision_estimate(world: World, ep: Episode) -> dict:
    """The phases after vision, as ``Episode.run`` chains them, from a level pose 5 mm above the stack."""
    T_W_T = se3.make(world.T[:3, :3], [0.45, 0.0, ep.model.membrane.radius + 0.002])
    from rotipbot.control.episode import Abort, frozen_heap

    out = {"aborted": None, "counted": 0}
    try:
        with frozen_heap():  # as Episode.run holds it
            T_c = ep.tactile_adjustment(T_W_T)
            T_p = ep.tilt_and_press(T_c)
            out["counted"] = ep.feed(T_p, thickness=1e-4)
            ep.grasp()
    except Abort as exc:
        out["aborted"] = (exc.phase, exc.reason)
    out["phases"] = [e["phase"] + ":" + e["what"] for e in ep.log.events]
    return out
