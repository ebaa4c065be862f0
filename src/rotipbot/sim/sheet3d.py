"""One whole sheet as a 3-D shell (MuJoCo flex) under two RoTip tips: the squeeze study in 3-D.

The cell's strips bend in one vertical plane, so where the tips press (centre, edge, corner)
can only enter them through an assumed bending width w(x) (Appendix B). Here the sheet is a
30 x 30 cm triangulated shell with the material's real Young's modulus, Poisson's ratio and
thickness (stretching and bending, ``elastic2d="both"``), on a table with the material's
table friction: which part of the sheet bends, lifts and slides is the physics' answer, not
an input. It is 20-50 times slower than the strip, so it serves the squeeze study and the
fidelity check of the strip's w(x) against it, not the many-episode benches.

The protocol is the strip study's: both tips press with ``normal_force`` on force-controlled
slides, then the active tip spins for ``squeeze_time`` while the passive tip holds. The mesh
is fine (``fine``) around the tips and coarsens away from them; its quads are split along
alternating diagonals, because a shell of triangles folds freely only along its edges and a
single diagonal direction would make folds across it (the corner bisector's) artificially
stiff.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import mujoco
import numpy as np
from numpy.typing import NDArray

from rotipbot.exceptions import InvalidInputError
from rotipbot.hardware.interfaces import DeviceFaultError
from rotipbot.materials import get_material
from rotipbot.sensor.calibration import load_calibration
from rotipbot.sim.cell import (
    CORNER_EDGE_MARGIN,
    HALF_SPACING,
    LOCATIONS,
    ROLL_ARMATURE,
    TIP_MASS,
    TipSpec,
)


@dataclass(frozen=True)
class SheetSqueezeConfig:
    location: str = "corner"
    material: str = "printer"
    sheet_size: float = 0.30  # m, square (Appendix B's 30 x 30 cm shell)
    active_offset: float = 0.015  # m from the corner / edge to the active tip, as the strip study's
    normal_force: float = 4.0  # N per tip
    passive_force: float | None = None  # N, the passive tip's press if not ``normal_force``
    yaw_error_deg: float = 0.0  # the tips' line turned about the active tip off the squeeze line
    tilt_deg: float = 60.0  # the gripper's tilt about the squeeze line (the cell's press pose)
    fine: float = 0.004  # m, mesh spacing within ``refine`` of the tips (6 mm: forces within 5 %)
    coarse: float = 0.04  # m, the largest spacing elsewhere
    refine: float = 0.03
    contact_radius: float = 5e-4  # m: the shell's collision half-thickness (flex contacts need a margin)
    timestep: float = 1e-3
    sensor: str = "rotip_default"
    tip: TipSpec = TipSpec()

    def __post_init__(self) -> None:
        if self.location not in LOCATIONS:
            raise InvalidInputError(f"unknown location '{self.location}' (known: {', '.join(LOCATIONS)})")
        for name, lo, hi in (
            ("sheet_size", 0.1, 1.0),
            ("normal_force", 0.1, 20.0),
            ("yaw_error_deg", -90.0, 90.0),
            ("fine", 1e-3, 0.05),
            ("coarse", 1e-3, 0.2),
            ("refine", 0.0, 0.3),
            ("contact_radius", 1e-5, 2e-3),
            ("timestep", 1e-4, 2e-3),
        ):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and lo <= v <= hi):
                raise InvalidInputError(f"SheetSqueezeConfig.{name} must be in [{lo}, {hi}], got {v!r}")
        if self.passive_force is not None and not (
            isinstance(self.passive_force, (int, float)) and 0.1 <= self.passive_force <= 20.0
        ):
            raise InvalidInputError(
                f"SheetSqueezeConfig.passive_force must be in [0.1, 20], got {self.passive_force!r}"
            )
        if self.coarse < self.fine:
            raise InvalidInputError(f"coarse spacing {self.coarse} is below the fine one {self.fine}")


def squeeze_line(
    location: str, size: float, active_offset: float
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """The direction u in which the active tip pushes the sheet and the active tip's position,
    in the sheet's frame (corner at the origin, sheet on [0, size]^2); the passive tip sits
    2 x HALF_SPACING further along u."""
    if location == "corner":  # case 2: along the corner's bisector
        u = np.array([1.0, 1.0]) / math.sqrt(2.0)
        return u, u * active_offset
    if location == "corner_edge":  # case 1: along the edge, next to it
        return np.array([1.0, 0.0]), np.array([active_offset, CORNER_EDGE_MARGIN])
    if location == "edge":  # into the sheet from the middle of an edge
        return np.array([0.0, 1.0]), np.array([size / 2, active_offset])
    u = np.array([1.0, 0.0])  # centre: the two tips either side of it
    return u, np.full(2, size / 2) - u * HALF_SPACING


def graded_nodes(length: float, lo: float, hi: float, fine: float, coarse: float) -> NDArray[np.float64]:
    """Nodes on [0, length]: spacing ``fine`` on [lo, hi], growing by 1.5x per step to ``coarse``."""
    lo, hi = max(0.0, lo), min(length, hi)
    nodes = list(np.linspace(lo, hi, max(2, int(round((hi - lo) / fine)) + 1)))
    for direction, start, end in ((-1.0, lo, 0.0), (1.0, hi, length)):
        x, h = start, fine
        while abs(end - x) > 1e-9:
            h = min(coarse, 1.5 * h)
            x = x + direction * h
            if (end - x) * direction < 0.3 * h:  # close enough: end on the sheet's edge
                x = end
            nodes.append(x)
    return np.unique(np.round(nodes, 9))


def sheet_mesh(
    cfg: SheetSqueezeConfig, points_of_interest: NDArray[np.float64]
) -> tuple[NDArray[np.float64], NDArray[np.int64]]:
    """Vertices (n x 3, the sheet lying at z = contact_radius) and triangles of the graded mesh."""
    lo = points_of_interest.min(axis=0) - cfg.refine
    hi = points_of_interest.max(axis=0) + cfg.refine
    xs = graded_nodes(cfg.sheet_size, lo[0], hi[0], cfg.fine, cfg.coarse)
    ys = graded_nodes(cfg.sheet_size, lo[1], hi[1], cfg.fine, cfg.coarse)
    gx, gy = np.meshgrid(xs, ys)
    verts = np.column_stack([gx.ravel(), gy.ravel(), np.full(gx.size, cfg.contact_radius)])
    nx = len(xs)
    tris = []
    for j in range(len(ys) - 1):
        for i in range(nx - 1):
            a, b, c, d = j * nx + i, j * nx + i + 1, (j + 1) * nx + i, (j + 1) * nx + i + 1
            tris += [(a, b, d), (a, d, c)] if (i + j) % 2 == 0 else [(a, b, c), (b, d, c)]
    return verts, np.array(tris, dtype=np.int64)


def _tip_xml(
    name: str,
    p: NDArray[np.float64],
    z: float,
    yaw: float,
    tilt: float,
    r: float,
    cyl: float,
    mu: float,
    roll: bool,
) -> str:
    joint = (
        f'<joint name="{name}_roll" type="hinge" axis="0 0 1" damping="0.002" armature="{ROLL_ARMATURE}"/>'
        if roll
        else ""
    )
    return f"""
    <body name="finger_{name}" pos="{p[0]:.6f} {p[1]:.6f} {z:.6f}" euler="0 0 {yaw:.6f}">
      <inertial pos="0 0 0" mass="0.01" diaginertia="1e-6 1e-6 1e-6"/>
      <joint name="{name}_press" type="slide" axis="0 0 1" damping="30"/>
      <body name="roll_{name}" euler="{180.0 + tilt:.6f} 0 0">
        {joint}
        <geom name="tip_{name}" type="capsule" fromto="0 0 {-cyl:.6f} 0 0 0" size="{r:.6f}"
              mass="{TIP_MASS}" friction="{mu} 0.005 0.0001" priority="2"/>
      </body>
    </body>"""


class SheetSqueeze:
    """The scene, stepped by its user: ``press`` then ``squeeze``."""

    def __init__(self, cfg: SheetSqueezeConfig = SheetSqueezeConfig()) -> None:
        self.cfg = cfg
        mat = get_material(cfg.material)
        membrane = load_calibration(cfg.sensor).membrane
        u, self.p_active = squeeze_line(cfg.location, cfg.sheet_size, cfg.active_offset)
        c, s = math.cos(math.radians(cfg.yaw_error_deg)), math.sin(math.radians(cfg.yaw_error_deg))
        self.u = np.array([c * u[0] - s * u[1], s * u[0] + c * u[1]])
        self.p_passive = self.p_active + self.u * 2 * HALF_SPACING
        verts, tris = sheet_mesh(cfg, np.stack([self.p_active, self.p_passive]))
        self.rest = verts  # the flat sheet as meshed
        r, cyl = membrane.radius, membrane.cylinder_length
        mu_f = cfg.tip.friction if cfg.tip.friction is not None else mat.mu_finger
        yaw = math.degrees(math.atan2(self.u[1], self.u[0]))
        z = 2 * cfg.contact_radius + r + 3e-4  # 0.3 mm above the sheet
        S = cfg.sheet_size
        xml = f"""<mujoco model="sheet3d">
  <compiler autolimits="true"/>
  <option timestep="{cfg.timestep}" integrator="discrete" cone="elliptic" impratio="100" solver="Newton"/>
  <default><geom solref="0.002 1" solimp="0.999 0.99999 0.0001"/></default>
  <worldbody>
    <geom name="table" type="box" pos="{S / 2} {S / 2} -0.005" size="{S} {S} 0.005"
          friction="{mat.mu_table} 0.005 0.0001" priority="1"/>
    <flexcomp name="sheet" type="direct" dim="2" radius="{cfg.contact_radius}"
              mass="{mat.grammage * S * S:.9f}"
              point="{" ".join(f"{v:.9f}" for v in verts.ravel())}"
              element="{" ".join(str(i) for i in tris.ravel())}">
      <contact condim="3" friction="{mat.mu_sheet} 0.005 0.0001" selfcollide="none"
               solref="0.002 1" solimp="0.999 0.99999 0.0001"/>
      <elasticity young="{mat.young}" poisson="{mat.poisson}" thickness="{mat.thickness}"
                  elastic2d="both" damping="1e-4"/>
    </flexcomp>
    {_tip_xml("active", self.p_active, z, yaw, cfg.tilt_deg, r, cyl, mu_f, roll=True)}
    {_tip_xml("passive", self.p_passive, z, yaw, cfg.tilt_deg, r, cyl, mu_f, roll=False)}
  </worldbody>
  <actuator>
    <motor name="press_active" joint="active_press"/>
    <motor name="press_passive" joint="passive_press"/>
    <velocity name="spin" joint="active_roll" kv="0.5"
              forcerange="{-cfg.tip.rim_force_limit * r:.6f} {cfg.tip.rim_force_limit * r:.6f}"/>
  </actuator>
</mujoco>"""
        self.model = mujoco.MjModel.from_xml_string(xml)
        self.data = mujoco.MjData(self.model)
        self._tip = self.model.geom("tip_active").id
        self._finger_weight = (TIP_MASS + 0.01) * float(-self.model.opt.gravity[2])
        self._f6 = np.zeros(6)
        self._forces = np.array(
            [cfg.normal_force, cfg.normal_force if cfg.passive_force is None else cfg.passive_force]
        )
        mujoco.mj_forward(self.model, self.data)

    @property
    def time(self) -> float:
        return float(self.data.time)

    @property
    def n_vertices(self) -> int:
        return int(self.model.nflexvert)

    def vertices(self) -> NDArray[np.float64]:
        return self.data.flexvert_xpos.copy()

    def tip_contacts(self) -> tuple[NDArray[np.float64], float]:
        """Force (world frame, N) the sheet exerts on the active tip, and the height of its
        highest contact with the sheet (m): far above the sheet's thickness, the buckled sheet
        has reached up the tip's side."""
        total, top = np.zeros(3), 0.0
        for i in range(self.data.ncon):
            c = self.data.contact[i]
            if self._tip in (c.geom[0], c.geom[1]):
                mujoco.mj_contactForce(self.model, self.data, i, self._f6)
                f = c.frame.reshape(3, 3).T @ self._f6[:3]  # on geom[0], from geom[1]
                total += -f if c.geom[0] == self._tip else f
                top = max(top, float(c.pos[2]))
        return total, top

    def _step(self, press: float, spin: float) -> None:
        """``press``: the share of each tip's press force applied (ramped from 0 to 1)."""
        self.data.ctrl[:2] = self._finger_weight - press * self._forces
        self.data.ctrl[2] = spin
        mujoco.mj_step(self.model, self.data)
        if self.data.warning[mujoco.mjtWarning.mjWARN_BADQACC].number or not np.all(
            np.isfinite(self.data.qpos)
        ):
            raise DeviceFaultError(f"3-D sheet simulation diverged at t = {self.time:.3f} s")

    def press(self, ramp: float = 0.2, settle: float = 0.2) -> None:
        """Bring both tips down onto the sheet and up to their press forces."""
        n = int(round((ramp + settle) / self.cfg.timestep))
        for k in range(n):
            self._step(min(1.0, (k + 1) * self.cfg.timestep / ramp), 0.0)

    def squeeze(
        self,
        speed: float,
        duration: float,
        on_sample: Callable[[float, NDArray[np.float64], float], None],
        every: float = 0.01,
    ) -> None:
        """Spin the active tip (its lowest point moving along u) at ``speed`` rad/s, ramped over
        0.1 s; ``on_sample(t, *tip_contacts())`` every ``every`` s."""
        t0, dt = self.time, self.cfg.timestep
        stride = max(1, int(round(every / dt)))
        for k in range(int(round(duration / dt))):
            self._step(1.0, -speed * min(1.0, (k + 1) * dt / 0.1))
            if (k + 1) % stride == 0:
                on_sample(self.time - t0, *self.tip_contacts())


def planar_motion(
    before: NDArray[np.float64], after: NDArray[np.float64]
) -> tuple[float, NDArray[np.float64]]:
    """The rigid in-plane motion (rotation in degrees, counter-clockwise; translation of the
    points' centroid, m) that best maps ``before`` onto ``after`` (n x 2 or n x 3; Kabsch)."""
    a, b = before[:, :2] - before[:, :2].mean(0), after[:, :2] - after[:, :2].mean(0)
    h = a.T @ b
    angle = math.atan2(h[0, 1] - h[1, 0], h[0, 0] + h[1, 1])
    return math.degrees(angle), after[:, :2].mean(0) - before[:, :2].mean(0)
