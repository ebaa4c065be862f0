"""The simulated RoTipBot cell (MuJoCo), built from a config.

Physics choices, all measured (see `rotipbot bench sim-speed`):

* Sheets are **cross-section strips** along the line the fingers work on (the corner
  bisector by default): each sheet is a chain of rigid segments joined by hinges whose
  stiffness is the beam's bending rigidity E h^3/12 times the local width w(x) of the
  sheet (paper Appendix B), so corner, edge and centre differ through w(x). Segments
  collide with their **real thickness** h. Segment masses are scaled up (x1e4) with the
  same fraction of gravity compensated: the weight stays real, the contact solver gets
  well-conditioned bodies, and the quasi-static feeding is unaffected (inertia only
  enters during accelerations of ~0.1 s).
* Only the top sheets are deformable chains (two by default); the rest of the stack is a
  rigid block, fixed to the stand, whose top is the real stack height. The reduction
  assumes the lower stack does not slide: true on a grippy stand (``stand_friction`` >= the
  sheet-sheet friction) or against a stop, not on a slippery one. When the top unfed sheet has been fed past the active tip, the block gives up one
  more sheet as a chain.
* Contacts: a tip touches only what it can physically reach (the passive tip the top
  sheet; the active tip the top unfed sheet and the one just fed), sheets touch their
  neighbours, every sheet touches the block.
* The elastomer's compliance sits in three orthogonal spring joints under each tip
  (``TipSpec.stiffness``, isotropic), not in soft contacts.
* The stand tilts about the bisector, so gravity in the strip plane is g cos(tilt).
"""

from __future__ import annotations

import math
import tempfile
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path

import mujoco
import numpy as np
from numpy.typing import NDArray

from rotipbot.exceptions import InvalidInputError
from rotipbot.geometry import rotation_about, se3
from rotipbot.hardware.interfaces import DeviceFaultError
from rotipbot.materials import Material, get_material
from rotipbot.sensor.calibration import load_calibration

MAX_SHEETS = 15  # what the stand holds
MAX_STAND_TILT_DEG = 75.0
MIN_TIMESTEP, MAX_TIMESTEP = 1e-5, 0.01  # s, the physics step a cell accepts
# At 1 ms a sheet corner buckled up into the tip moves faster than its 35-um capsules can stop
# in one step, passes through the next sheet, and the crossed pair can lock under the tip
DEFAULT_TIMESTEP = 0.0005
TIP_VARIANTS = ("rotip", "rigid", "tacrot")
LOCATIONS = ("corner", "corner_edge", "edge", "centre")
_BLOCK, _PASSIVE, _ACTIVE, _STAND = 1 << 20, 1 << 21, 1 << 22, 1 << 23
BLOCK_BASE = 0.003  # m of block below the bottom sheet: the block never vanishes
STAND_ORIGIN = np.array([0.45, 0.0, 0.0])
CAMERA_OFFSET = np.array([0.0, 0.07, -0.1])  # RGB-D optical centre in E: translation only (paper Sec. III-B)
MARKER_SIZE = 0.030  # m, the printed square with its white margin
MARKER_LENGTH = 0.0225  # m, its black square (what ArUco measures)
MARKER_POS_S = np.array(
    [0.035, 0.0, 0.0]
)  # ArUco centre on the top sheet, corner frame  # corner of the stack in the world (UR5e base at the origin)
GRIPPER_MASS = 0.925  # kg, Robotiq 2F-85
GRIP_FORCE_RANGE = (20.0, 235.0)  # N, Robotiq 2F-85
GRIP_FORCE_DEFAULT = 40.0
GRIP_OVERDRIVE = 0.003  # m the position target lies beyond the commanded width: force builds when blocked
TIP_AXIS_SPACING = 0.045  # m between the tip axes at slide position 0
HALF_SPACING = TIP_AXIS_SPACING / 2
CORNER_EDGE_MARGIN = 0.012  # m from the sheet's edge to the tips in corner case 1 (along the edge)


def check_stand(n_sheets: int, stand_tilt_deg: float) -> None:
    """The stack and stand the cell can hold, checked where a config is made, not at build."""
    if not 1 <= n_sheets <= MAX_SHEETS:
        raise InvalidInputError(f"n_sheets must be 1..{MAX_SHEETS} (what the stand holds), got {n_sheets}")
    if not 0.0 <= stand_tilt_deg <= MAX_STAND_TILT_DEG:  # NaN fails too
        raise InvalidInputError(
            f"stand_tilt_deg must be in [0, {MAX_STAND_TILT_DEG:g}], got {stand_tilt_deg}"
        )


def check_timestep(timestep: float) -> None:
    """The physics step a cell accepts, checked where a config is made (a cell's, an episode's)."""
    if isinstance(timestep, bool) or not (
        isinstance(timestep, int | float) and MIN_TIMESTEP <= timestep <= MAX_TIMESTEP  # NaN fails too
    ):
        raise InvalidInputError(
            f"timestep must be a number of seconds in [{MIN_TIMESTEP:g}, {MAX_TIMESTEP:g}], got {timestep!r}"
        )


def _q_of_width(width: float, tip_radius: float) -> float:
    """Active slide position for an opening ``width`` between the tip surfaces (2F-85 stroke 0-85 mm)."""
    return (TIP_AXIS_SPACING - (width + 2 * tip_radius)) / 2


def _width_of_q(q: float, tip_radius: float) -> float:
    """Inverse of ``_q_of_width``."""
    return TIP_AXIS_SPACING - 2 * q - 2 * tip_radius


TIP_MASS = 0.06  # kg per RoTip finger body
ROLL_ARMATURE = 1e-4  # kg m^2: motor + gearbox inertia reflected to the tip (a light rotor makes the servo chatter and the tip creep)


@dataclass(frozen=True)
class TipSpec:
    """A fingertip; radius and length come from the sensor calibration."""

    variant: str = "rotip"
    # N/m, isotropic: 4 N indents 2 mm. The paper's skin (``materials.ROTIP_SKIN``) under Hertz
    # indents 2.2 mm at 4 N, between a secant of 1780 and a tangent of 2670 N/m there
    stiffness: float = 2000.0
    damping: float = 30.0
    rim_force_limit: float = 20.3  # N at the rim at 90 deg/s (paper Sec. III-A)
    roll_speed: float = math.radians(90.0)

    def __post_init__(self) -> None:
        if self.variant not in TIP_VARIANTS:
            raise InvalidInputError(
                f"unknown tip variant '{self.variant}' (known: {', '.join(TIP_VARIANTS)})"
            )
        for name in ("stiffness", "damping", "rim_force_limit", "roll_speed"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise InvalidInputError(f"TipSpec.{name} must be a positive number, got {v!r}")

    @property
    def friction(self) -> float | None:
        """Override of the finger-sheet friction: the rigid ablation tip is hard, smooth plastic."""
        return 0.15 if self.variant == "rigid" else None

    @property
    def roll_limit(self) -> float | None:
        return math.radians(720.0) if self.variant == "tacrot" else None


@dataclass(frozen=True)
class CellConfig:
    material: str = "printer"
    n_sheets: int = 10
    stand_tilt_deg: float = 0.0
    tip: TipSpec = field(default_factory=TipSpec)
    location: str = "corner"
    deformable: int | None = 2  # chains at a time; None: every sheet (the reference model)
    strip_length: float = 0.15
    segment: float = 0.006
    bending_halfwidth: float = 0.05  # lateral extent that bends with the strip (m)
    mass_scale: float = 1e4
    placement_noise: float = 0.002  # std of the stack corner position (m)
    timestep: float = DEFAULT_TIMESTEP
    stand_friction: float | None = None  # sheet-on-stand friction; None: the material's mu_table
    seed: int = 0
    sensor: str = "rotip_default"

    def __post_init__(self) -> None:
        get_material(self.material)
        check_stand(self.n_sheets, self.stand_tilt_deg)
        if self.location not in LOCATIONS:
            raise InvalidInputError(f"unknown location '{self.location}' (known: {', '.join(LOCATIONS)})")
        if self.deformable is not None and self.deformable < 1:
            raise InvalidInputError("deformable must be >= 1 or None")
        check_timestep(self.timestep)
        for name, lo, hi in (
            ("segment", 1e-3, 0.05),
            ("strip_length", 0.02, 0.5),
            ("bending_halfwidth", 0.005, 0.3),
            ("mass_scale", 1.0, 1e6),
            ("placement_noise", 0.0, 0.02),
        ):
            v = getattr(self, name)
            if not (np.isfinite(v) and lo <= v <= hi):
                raise InvalidInputError(f"{name} must be in [{lo}, {hi}], got {v}")
        if self.stand_friction is not None and not (
            np.isfinite(self.stand_friction) and 0.0 <= self.stand_friction <= 5.0
        ):
            raise InvalidInputError(f"stand_friction must be in [0, 5] or None, got {self.stand_friction}")


def strip_start(location: str, length: float) -> float:
    """Where the strip begins along its axis: at the sheet's corner/edge, or centred."""
    return -length / 2 if location == "centre" else 0.0


def width_profile(
    location: str, x: NDArray[np.float64] | float, halfwidth: float, seg: float
) -> NDArray[np.float64]:
    """Width w(x) of sheet that bends with the strip (Appendix B, Fig. 19).

    Corner along the bisector: the corner's chord 2x; corner along an edge: one side of the
    strip only; edge and centre: the full bending width.
    """
    x = np.asarray(x, dtype=np.float64)
    full = 2.0 * halfwidth
    if location == "corner":
        return np.clip(2.0 * x, 2.0 * seg, full)
    if location == "corner_edge":
        return np.full_like(x, halfwidth + CORNER_EDGE_MARGIN)
    return np.full_like(x, full)


def _aruco_png(directory: Path) -> Path:
    import cv2

    path = directory / "aruco_4x4_50_id0.png"
    if not path.exists():
        dictionary = cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_4X4_50)
        img = cv2.aruco.generateImageMarker(dictionary, 0, 240)
        img = cv2.copyMakeBorder(img, 40, 40, 40, 40, cv2.BORDER_CONSTANT, value=255)
        cv2.imwrite(str(path), cv2.cvtColor(img, cv2.COLOR_GRAY2RGB))
    return path


def _marker_pieces(cuts: NDArray[np.float64]) -> list[tuple[float, float]]:
    """The printed marker split at the sheet's segment joints (``cuts``: m from the marker's
    left side), one piece per segment, so that the print bends with the sheet."""
    c = sorted({0.0, MARKER_SIZE} | {float(x) for x in cuts if 0.0 < x < MARKER_SIZE})
    return list(zip(c[:-1], c[1:]))


# the plate's 12 triangles over its vertices: bottom 0-3, top 4-7, each (x-, y-), (x-, y+),
# (x+, y-), (x+, y+)
_PLATE_FACES = [
    int(v) for v in "0 1 3 0 3 2 4 6 7 4 7 5 0 2 6 0 6 4 1 5 7 1 7 3 0 4 5 0 5 1 2 3 7 2 7 6".split()
]


def _marker_mesh(spec: mujoco.MjSpec, name: str, a: float, b: float) -> None:
    """A thin plate for the marker's piece from ``a`` to ``b``, centred on its geom, whose
    texture coordinates address that part of the one marker texture (no seams between
    pieces). The texture's u runs along +x, its v along -y."""
    w, half, t = b - a, MARKER_SIZE / 2, 1e-5
    corners = [(x, y) for x in (-w / 2, w / 2) for y in (-half, half)]
    spec.add_mesh(
        name=name,
        uservert=[_r9(v) for z in (-t / 2, t / 2) for x, y in corners for v in (x, y, z)],
        usertexcoord=[
            _r9(v)
            for _z in (0, 1)
            for x, y in corners
            for v in ((a + w / 2 + x) / MARKER_SIZE, (half - y) / MARKER_SIZE)
        ],
        userface=_PLATE_FACES,
    )


@dataclass(frozen=True)
class Layout:
    """Positions the controller needs: where things are in the stand frame S."""

    T_W_S: NDArray[np.float64]
    segment_x0: NDArray[np.float64]  # start of each segment along the strip (S frame, at rest)
    widths: NDArray[np.float64]


def _r6(v: float) -> float:
    """Values enter the model at 6 (``_r6``) or 9 (``_r9``) significant digits: the precision
    every stored episode's model was built with, so that a config still builds that model."""
    return float(f"{float(v):.6g}")


def _r9(v: float) -> float:
    return float(f"{float(v):.9g}")


def _rgba(colour: tuple[float, float, float]) -> list[float]:
    return [*(_r9(c) for c in colour), 1.0]


_ASSETS = Path(__file__).with_name("assets")
_XYAXES = mujoco.mjtOrientation.mjORIENTATION_XYAXES
_G = mujoco.mjtGeom
_J = mujoco.mjtJoint


def _camera(body: mujoco.MjsBody, name: str, pos: list[float], xyaxes: list[float], fovy: float) -> None:
    cam = body.add_camera(name=name, pos=pos, fovy=fovy)
    cam.alt.type = _XYAXES
    cam.alt.xyaxes = xyaxes


def _finger(
    parent: mujoco.MjsBody,
    tip: TipSpec,
    mu: float,
    r: float,
    cyl: float,
    name: str,
    x: float,
    bit: int,
    affinity: int,
) -> None:
    """A finger on the gripper's slide: the elastomer's compliance as three orthogonal springs
    under the tip, then the motor's unlimited (or TacRot-limited) roll joint."""
    k, b, reach = (2e5, 200.0, 0.0005) if tip.variant == "rigid" else (tip.stiffness, tip.damping, 0.006)
    finger = parent.add_body(name=f"finger_{name}", pos=[_r6(x), 0, 0])
    finger.add_joint(name=f"{name}_slide", type=_J.mjJNT_SLIDE, axis=[1, 0, 0], damping=50)
    finger.add_geom(
        type=_G.mjGEOM_BOX,
        pos=[0, 0, _r6(-cyl - 0.02)],
        size=[0.012, 0.011, 0.02],
        mass=0.05,
        contype=0,
        conaffinity=0,
        rgba=[0.2, 0.2, 0.22, 1],
    )
    body = finger.add_body(
        name=f"tip_{name}", explicitinertial=True, mass=TIP_MASS, inertia=[2e-5, 2e-5, 1e-5]
    )
    for ax, axis in (("x", [1, 0, 0]), ("y", [0, 1, 0]), ("z", [0, 0, 1])):
        body.add_joint(
            name=f"{name}_comp{ax}",
            type=_J.mjJNT_SLIDE,
            axis=axis,
            stiffness=[k, 0, 0],
            damping=b,
            range=[-reach, reach],
        )
    roll = body.add_body(name=f"roll_{name}")
    lim = (
        {"limited": mujoco.mjtLimited.mjLIMITED_TRUE, "range": [-_r6(tip.roll_limit), _r6(tip.roll_limit)]}
        if tip.roll_limit
        else {"limited": mujoco.mjtLimited.mjLIMITED_FALSE}
    )
    roll.add_joint(
        name=f"{name}_roll", type=_J.mjJNT_HINGE, axis=[0, 0, 1], damping=0.002, armature=ROLL_ARMATURE, **lim
    )
    roll.add_geom(
        name=f"tip_{name}",
        type=_G.mjGEOM_CAPSULE,
        fromto=[0, 0, _r6(-cyl), 0, 0, 0],
        size=[_r6(r), 0, 0],
        mass=0.01,
        friction=[mu, 0.005, 0.0001],
        priority=2,
        contype=bit,
        conaffinity=affinity,
        condim=3,
        rgba=[0.95, 0.85, 0.7, 1],
    )
    roll.add_site(name=f"tipsite_{name}", pos=[0, 0, 0])


def build_spec(cfg: CellConfig, rng: np.random.Generator, asset_dir: Path) -> tuple[mujoco.MjSpec, Layout]:
    """The cell as an MjSpec: ``assets/cell.xml`` (options, lights, the table) plus the stand,
    the stack and the gripper that ``cfg`` sets. ``rng`` places the stack; ``asset_dir`` holds
    the generated marker texture."""
    mat = get_material(cfg.material)
    sensor = load_calibration(cfg.sensor)
    r, cyl = sensor.membrane.radius, sensor.membrane.cylinder_length
    h, seg, N = mat.thickness, cfg.segment, cfg.n_sheets
    nseg = int(round(cfg.strip_length / seg))
    x0 = strip_start(cfg.location, cfg.strip_length)
    xs = x0 + seg * np.arange(nseg)
    widths = width_profile(cfg.location, xs + seg / 2, cfg.bending_halfwidth, seg)
    origin = STAND_ORIGIN + np.array(
        [rng.normal(0, cfg.placement_noise), rng.normal(0, cfg.placement_noise), 0.0]
    )
    R_WS = rotation_about("x", math.radians(cfg.stand_tilt_deg))
    ms = cfg.mass_scale
    gc = 1.0 - 1.0 / ms
    n_chain0 = N if cfg.deformable is None else min(cfg.deformable, N)
    marker_x0 = MARKER_POS_S[0] - MARKER_SIZE / 2
    marker = _marker_pieces(xs - marker_x0) if cfg.location == "corner" else []

    spec = mujoco.MjSpec.from_file(str(_ASSETS / "cell.xml"))
    spec.option.timestep = cfg.timestep
    spec.add_texture(name="aruco", type=mujoco.mjtTexture.mjTEXTURE_2D, file=str(_aruco_png(asset_dir)))
    spec.add_material(name="aruco").textures[mujoco.mjtTextureRole.mjTEXROLE_RGB] = "aruco"
    for k, (a, b) in enumerate(marker):
        _marker_mesh(spec, f"marker{k}", a, b)

    mu_stand = mat.mu_table if cfg.stand_friction is None else cfg.stand_friction
    block_top = (N - n_chain0) * h
    block_len = cfg.strip_length + 0.2
    block_mass = (N - n_chain0) * float(np.sum(mat.grammage * widths * seg * ms))
    stand = spec.worldbody.add_body(
        name="stand", pos=[_r9(v) for v in origin], quat=[_r9(v) for v in _quat(R_WS)]
    )
    _camera(stand, "side", [_r6(x0 + 0.045), 0.16, 0.012], [-1, 0, 0, 0, 0, 1], 25)
    stand.add_geom(
        name="board",
        type=_G.mjGEOM_BOX,
        pos=[_r6(x0 + cfg.strip_length / 2), 0, _r6(-BLOCK_BASE - 0.006)],
        size=[_r6(block_len / 2), 0.16, 0.006],
        rgba=[0.3, 0.3, 0.32, 1],
        friction=[mu_stand, 0.005, 0.0001],
        priority=3,
        contype=_STAND,
        conaffinity=0,
    )
    block = stand.add_body(name="block")
    block.add_geom(
        name="block",
        type=_G.mjGEOM_BOX,
        pos=[_r6(x0 + cfg.strip_length / 2), 0, _r9((block_top - BLOCK_BASE) / 2)],
        size=[_r6(block_len / 2), 0.16, _r9((block_top + BLOCK_BASE) / 2)],
        mass=_r6(max(block_mass, 1e-3)),
        friction=[mat.mu_sheet if N > n_chain0 else mu_stand, 0.005, 0.0001],
        priority=1,
        contype=_BLOCK,
        conaffinity=_PASSIVE | _ACTIVE | _STAND,
        rgba=_rgba(mat.colour),
        group=1,
    )
    for i in range(N):
        active = i >= N - n_chain0
        neighbours = ((1 << (i - 1)) if i > 0 else 0) | ((1 << (i + 1)) if i < N - 1 else 0)
        ct, ca = ((1 << i), neighbours | _BLOCK) if active else (0, 0)
        body = block.add_body(
            name=f"sheet{i}_0", pos=[_r9(xs[0]), 0, _r9((i + 0.5) * h)], gravcomp=gc if active else 1.0
        )
        body.add_joint(name=f"sheet{i}_x", type=_J.mjJNT_SLIDE, axis=[1, 0, 0])
        body.add_joint(name=f"sheet{i}_z", type=_J.mjJNT_SLIDE, axis=[0, 0, 1])
        body.add_joint(name=f"sheet{i}_r0", type=_J.mjJNT_HINGE, axis=[0, 1, 0])
        for j in range(nseg):
            if j > 0:
                k = mat.bending_rigidity * widths[j] / seg  # the beam's E h^3/12 w(x) over one segment
                body = body.add_body(
                    name=f"sheet{i}_{j}", pos=[_r9(seg), 0, 0], gravcomp=gc if active else 1.0
                )
                body.add_joint(
                    name=f"sheet{i}_r{j}",
                    type=_J.mjJNT_HINGE,
                    axis=[0, 1, 0],
                    stiffness=[_r6(k), 0, 0],
                    damping=_r6(k * 0.02),
                )
            body.add_geom(
                name=f"sheet{i}_c{j}",
                type=_G.mjGEOM_CAPSULE,
                fromto=[0, 0, 0, _r9(seg), 0, 0],
                size=[_r9(h / 2), 0, 0],
                mass=_r6(mat.grammage * widths[j] * seg * ms),
                contype=ct,
                conaffinity=ca,
                friction=[mat.mu_sheet, 0.005, 0.0001],
                group=3,
            )
            body.add_geom(
                name=f"sheet{i}_v{j}",
                type=_G.mjGEOM_BOX,
                pos=[_r9(seg / 2), 0, 0],
                size=[_r9(seg / 2), _r9(widths[j] / 2), _r9(h / 2)],
                contype=0,
                conaffinity=0,
                mass=0,
                rgba=_rgba(mat.colour),
                group=1,
            )
            if i < N - 1:
                continue
            for k_, (a, b) in enumerate(marker):
                if xs[j] <= marker_x0 + (a + b) / 2 < xs[j] + seg:
                    body.add_geom(
                        name=f"marker{k_}",
                        type=_G.mjGEOM_MESH,
                        meshname=f"marker{k_}",
                        pos=[_r9(marker_x0 + (a + b) / 2 - xs[j]), 0, _r9(h / 2 + 2e-4)],
                        material="aruco",
                        contype=0,
                        conaffinity=0,
                        mass=0,
                        group=1,
                    )
            if marker and xs[j] <= MARKER_POS_S[0] < xs[j] + seg:
                body.add_site(
                    name="marker",
                    pos=[_r9(MARKER_POS_S[0] - xs[j]), 0, _r9(h / 2 + 2e-4)],
                    group=5,
                    rgba=[0, 0, 0, 0],
                )

    ee = spec.worldbody.add_body(
        name="ee", mocap=True, pos=[_r9(v) for v in origin + [0.045, 0, 0.1]], quat=[0, 1, 0, 0]
    )
    gripper = ee.add_body(
        name="gripper",
        explicitinertial=True,
        ipos=[0, 0, -0.08],
        mass=GRIPPER_MASS,
        inertia=[2e-3, 2e-3, 1e-3],
    )
    gripper.add_site(name="ft", pos=[0, 0, -0.15])
    gripper.add_geom(
        type=_G.mjGEOM_CYLINDER,
        pos=[0, 0, -0.11],
        size=[0.04, 0.04, 0],
        contype=0,
        conaffinity=0,
        mass=0,
        rgba=[0.15, 0.15, 0.17, 1],
    )
    _camera(
        gripper,
        "wrist_rgbd",
        [_r9(v) for v in CAMERA_OFFSET],
        [1, 0, 0, 0, -1, 0],
        _r6(math.degrees(2 * math.atan(240 / 615.0))),
    )
    tip = cfg.tip
    mu_f = tip.friction if tip.friction is not None else mat.mu_finger
    top_bit = 1 << (N - 1)
    _finger(gripper, tip, mu_f, r, cyl, "active", -HALF_SPACING, _ACTIVE, top_bit | _BLOCK | _PASSIVE)
    _finger(gripper, tip, mu_f, r, cyl, "passive", HALF_SPACING, _PASSIVE, top_bit | _BLOCK | _ACTIVE)

    eq = spec.add_equality(type=mujoco.mjtEq.mjEQ_JOINT, name1="passive_slide", name2="active_slide")
    eq.data[:5] = [0, -1, 0, 0, 0]
    tau = tip.rim_force_limit * r
    for name, joint, (kp, kv, damp), force, ctrl in (
        (
            "grip",
            "active_slide",
            (20000, -1, 1),
            GRIP_FORCE_DEFAULT,
            [_r6(_q_of_width(0.085, r)), _r6(_q_of_width(-GRIP_OVERDRIVE, r))],
        ),
        ("roll_active", "active_roll", (2, 0.05, -1), _r6(tau), None),
        ("roll_passive", "passive_roll", (2, 0.05, -1), _r6(tau), None),
    ):
        act = spec.add_actuator(
            name=name, target=joint, trntype=mujoco.mjtTrn.mjTRN_JOINT, forcerange=[-force, force]
        )
        act.set_to_position(kp=kp, kv=kv, dampratio=damp)
        if ctrl is not None:
            act.ctrlrange = ctrl
    for name, kind in (
        ("ft_force", mujoco.mjtSensor.mjSENS_FORCE),
        ("ft_torque", mujoco.mjtSensor.mjSENS_TORQUE),
    ):
        spec.add_sensor(name=name, type=kind, objtype=mujoco.mjtObj.mjOBJ_SITE, objname="ft")
    T_W_S = se3.make(R_WS, origin)
    return spec, Layout(T_W_S=T_W_S, segment_x0=xs, widths=widths)


def _quat(R: NDArray[np.float64]) -> NDArray[np.float64]:
    q = np.zeros(4)
    mujoco.mju_mat2Quat(q, R.ravel())
    return q


class SimCell:
    """A running cell: MuJoCo model + data + the bookkeeping of the reduced sheet stack."""

    def __init__(self, cfg: CellConfig = CellConfig()) -> None:
        self.cfg = cfg
        self.material: Material = get_material(cfg.material)
        self.stand_friction = self.material.mu_table if cfg.stand_friction is None else cfg.stand_friction
        self.rng = np.random.default_rng(cfg.seed)
        self._assets = tempfile.TemporaryDirectory(prefix="rotipbot-assets-")
        spec, self.layout = build_spec(cfg, self.rng, Path(self._assets.name))
        self.model = spec.compile()
        self.data = mujoco.MjData(self.model)
        self.sensor_model = load_calibration(cfg.sensor)
        m = self.model
        self.n_seg = len(self.layout.segment_x0)
        N = cfg.n_sheets
        self._capsules = np.array(
            [[m.geom(f"sheet{i}_c{j}").id for j in range(self.n_seg)] for i in range(N)]
        )
        self._bodies = np.array([[m.body(f"sheet{i}_{j}").id for j in range(self.n_seg)] for i in range(N)])
        self._block = m.geom("block").id
        self.marker_geoms = [
            g for g in range(m.ngeom) if m.geom(g).name.startswith("marker")
        ]  # the printed marker's pieces
        self.tip_geom = {n: m.geom(f"tip_{n}").id for n in ("active", "passive")}
        self.roll_joint = {n: m.joint(f"{n}_roll").id for n in ("active", "passive")}
        self.roll_actuator = {n: m.actuator(f"roll_{n}").id for n in ("active", "passive")}
        self.grip_actuator = m.actuator("grip").id
        self.mocap = m.body("ee").mocapid[0]
        n_chain0 = N if cfg.deformable is None else min(cfg.deformable, N)
        self.lowest_active = N - n_chain0
        self.top_unfed = N - 1
        self.fed: list[int] = []
        self._hooks: list = []
        self._steps = 0
        self._stack_every = max(1, round(0.01 / cfg.timestep))
        mujoco.mj_forward(m, self.data)

    # ---- time -------------------------------------------------------------------------
    @property
    def time(self) -> float:
        return float(self.data.time)

    def add_hook(self, fn) -> None:
        """``fn(cell)`` runs before every physics step (device servo loops)."""
        self._hooks.append(fn)

    def step(self, n: int = 1) -> None:
        bad = self.data.warning[mujoco.mjtWarning.mjWARN_BADQACC]
        for _ in range(n):
            for fn in self._hooks:
                fn(self)
            mujoco.mj_step(self.model, self.data)
            if bad.number:  # stepping on from a blown-up state can crash the engine itself
                raise DeviceFaultError(
                    f"simulation unstable at t = {self.time:.3f} s (MuJoCo: bad acceleration)"
                )
            self._steps += 1
            if self._steps % self._stack_every == 0:  # every 10 ms
                self._update_stack()
        if not np.all(np.isfinite(self.data.qpos)):
            raise DeviceFaultError(f"simulation diverged at t = {self.time:.3f} s")

    def ee_pose(self) -> NDArray[np.float64]:
        """T_W^E of the (kinematic) end-effector."""
        R = np.zeros(9)
        mujoco.mju_quat2Mat(R, self.data.mocap_quat[self.mocap])
        T = np.eye(
            4
        )  # built directly: a unit quaternion's matrix needs no validation, and this runs every step
        T[:3, :3], T[:3, 3] = R.reshape(3, 3), self.data.mocap_pos[self.mocap]
        return T

    # ---- geometry in the stand frame ---------------------------------------------------
    @cached_property
    def T_S_W(self) -> NDArray[np.float64]:
        return se3.inverse(self.layout.T_W_S)

    def to_stand(self, p_W: NDArray[np.float64]) -> NDArray[np.float64]:
        return p_W @ self.T_S_W[:3, :3].T + self.T_S_W[:3, 3]

    def sheet_polyline(self, i: int) -> NDArray[np.float64]:
        """Segment joints and free end of sheet ``i`` (0 = bottom), (n_seg + 1, 3) in S."""
        starts = self.data.xpos[self._bodies[i]]
        R_last = self.data.xmat[self._bodies[i][-1]].reshape(3, 3)
        end = starts[-1] + R_last[:, 0] * self.cfg.segment
        return self.to_stand(np.vstack([starts, end]))

    def edge_x(self, i: int) -> float:
        """Position of sheet ``i``'s corner edge (the strip's start) along the strip axis."""
        return float(self.to_stand(self.data.xpos[self._bodies[i][0]][None])[0, 0])

    def tip_centre(self, name: str) -> NDArray[np.float64]:
        """Hemisphere centre of a tip in S."""
        return self.to_stand(self.data.site(f"tipsite_{name}").xpos[None])[0]

    # ---- the reduced stack -------------------------------------------------------------
    def _set_contacts(self, i: int, on: bool) -> None:
        N = self.cfg.n_sheets
        ca = ((1 << (i - 1)) if i > 0 else 0) | ((1 << (i + 1)) if i < N - 1 else 0) | _BLOCK
        self.model.geom_contype[self._capsules[i]] = (1 << i) if on else 0
        self.model.geom_conaffinity[self._capsules[i]] = ca if on else 0
        # the broadphase filters body pairs by the OR of their geoms' bits, compiled once
        self.model.body_contype[self._bodies[i]] = (1 << i) if on else 0
        self.model.body_conaffinity[self._bodies[i]] = ca if on else 0

    def _set_block_top(self, top: float) -> None:
        self.model.geom_size[self._block, 2] = (top + BLOCK_BASE) / 2
        self.model.geom_pos[self._block, 2] = (top - BLOCK_BASE) / 2
        if self.lowest_active == 0:  # no sheet left in the block: it is the stand's surface now
            self.model.geom_friction[self._block, 0] = self.stand_friction

    def block_top(self) -> float:
        """Height of the block's top surface in S (the stack below the deformable sheets)."""
        g = self._block
        return float(self.to_stand(self.data.geom_xpos[g][None])[0, 2] + self.model.geom_size[g, 2])

    def _activate(self, i: int) -> None:
        self._set_contacts(i, True)
        self.model.body_gravcomp[self._bodies[i]] = 1.0 - 1.0 / self.cfg.mass_scale
        self.lowest_active = i
        self._set_block_top(i * self.material.thickness)

    def _update_stack(self) -> None:
        u = self.top_unfed
        if u < 0 or self.edge_x(u) <= self.tip_centre("active")[0]:
            return
        self.fed.append(u)
        self.top_unfed = u - 1
        reach = ((1 << (u - 1)) if u > 0 else 0) | (1 << u) | _BLOCK | _PASSIVE
        self._set_tip_reach("active", reach)
        if self.cfg.deformable is not None:
            nxt = u - self.cfg.deformable
            if nxt >= 0 and nxt < self.lowest_active:
                self._activate(nxt)

    def enable_grasp_contacts(self) -> None:
        """Let both tips touch every active sheet: closing pinches the fed sheets."""
        bits = sum(1 << i for i in range(self.lowest_active, self.cfg.n_sheets)) | _BLOCK
        self._set_tip_reach("active", bits | _PASSIVE)
        self._set_tip_reach("passive", bits | _ACTIVE)

    def sheets_touching(self, name: str) -> list[int]:
        """The deformable sheets a tip can touch (its contact bits): the reduced stack lets
        other sheets pass through the tip, and those must not indent its membrane either."""
        bits = int(self.model.geom_conaffinity[self.tip_geom[name]])
        return [i for i in range(self.lowest_active, self.cfg.n_sheets) if bits & (1 << i)]

    def _set_tip_reach(self, name: str, bits: int) -> None:
        g = self.tip_geom[name]
        self.model.geom_conaffinity[g] = bits
        self.model.body_conaffinity[self.model.geom_bodyid[g]] = bits

    def sheets_between_fingers(self) -> int:
        """Ground truth: sheets whose edge has been fed past the active tip."""
        return len(self.fed)

    # ---- forces -------------------------------------------------------------------------
    def tip_contact_force(self, name: str) -> NDArray[np.float64]:
        """Total contact force the environment applies to a tip, world frame."""
        g = self.tip_geom[name]
        total = np.zeros(3)
        f6 = np.zeros(6)
        for k in range(self.data.ncon):
            c = self.data.contact[k]
            if c.geom1 != g and c.geom2 != g:
                continue
            mujoco.mj_contactForce(self.model, self.data, k, f6)
            f = c.frame.reshape(3, 3).T @ f6[:3]  # contact frame -> world; force on geom2 from geom1
            total += f if c.geom2 == g else -f
        return total

    def close(self) -> None:
        self._assets.cleanup()
