"""Sheet materials with documented parameters.

Mechanics enter the strip model through the bending rigidity per unit width
D = E h^3 / 12 and the areal density, the 3-D sheet (`rotipbot.sim.sheet3d`) through E, nu
and h themselves; friction is given per pair of surfaces.
Sources: printer paper from the paper's Appendix C (E = 828 MPa, nu = 0.3, after Lee et
al. 2016) and Appendix B (finger-sheet 0.5, sheet-table 0.1, after Skedung et al. 2011);
paper-on-paper friction ~0.3-0.4 (TAPPI T 549 ranges); coated paper: thinner and denser,
glossy (lower friction), bending rigidity below printer paper as the paper reports it
least elastic; polypropylene pocket sheet: E ~1.5 GPa, density 905 kg/m^3; fabrics:
bending rigidities in the range of Kawabata KES-FB2 measurements (silk ~1e-6, cotton
shirting ~5e-6, felt ~3e-5, denim ~1e-4 N m), expressed as an equivalent E for the
thickness. Fabric friction: silicone elastomer grips textiles hard (static ~0.9-1.2 on
cotton and denim in skin-simulant studies; 1.0 here); fabric on fabric: silk ~0.3,
cotton and denim ~0.5-0.6, felt ~0.7 (yarn-on-yarn / fabric-on-fabric ranges). The
paper's first failure case needs the layers to grip each other harder than the tip grips
the top one (Sec. V-D-3): that is the ``cotton-high-friction`` stack, layer-on-layer 1.2.
The fingertip's skin: Appendix B's Neo-Hookean C10 and D1 (``ROTIP_SKIN``).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

from rotipbot.exceptions import InvalidInputError


@dataclass(frozen=True)
class Material:
    name: str
    thickness: float  # m
    grammage: float  # kg/m^2
    young: float  # Pa (equivalent, for fabrics)
    poisson: float
    mu_finger: float  # silicone tip on the sheet
    mu_sheet: float  # sheet on sheet
    mu_table: float  # sheet on the stand
    texture: str  # for tactile rendering: smooth | woven | knit | felted
    colour: tuple[float, float, float]
    wrinkle: float = 0.0  # m, amplitude of wrinkles running along the feed direction

    @property
    def bending_rigidity(self) -> float:
        """D = E h^3 / 12 (N m): bending moment per unit width per unit curvature.

        Wrinkles of amplitude a running along the strip corrugate its cross-section: the second
        moment per unit width grows from h^3/12 to h^3/12 + h a^2/2 (a sine profile), which is
        why a wrinkled page will not buckle into the gap (paper Sec. V-D-3, Fig. 16).
        """
        return self.young * (self.thickness**3 / 12.0 + self.thickness * self.wrinkle**2 / 2.0)


FABRIC_TIP_FRICTION = 1.0  # silicone tip on a textile


def _fabric(
    name: str, h: float, D: float, gsm: float, mu_ss: float, texture: str, colour: tuple[float, float, float]
) -> Material:
    return Material(
        name, h, gsm / 1000.0, 12.0 * D / h**3, 0.3, FABRIC_TIP_FRICTION, mu_ss, 0.3, texture, colour
    )


_PRINTER = Material("printer", 1.0e-4, 0.080, 828e6, 0.3, 0.5, 0.3, 0.1, "smooth", (0.97, 0.97, 0.95))

MATERIALS: dict[str, Material] = {
    m.name: m
    for m in (
        _PRINTER,
        Material("coated", 7.0e-5, 0.090, 1.2e9, 0.3, 0.4, 0.2, 0.1, "smooth", (0.92, 0.9, 0.85)),
        Material("plastic", 8.0e-5, 0.072, 1.5e9, 0.4, 0.6, 0.3, 0.15, "smooth", (0.85, 0.92, 0.97)),
        _fabric("silk", 1.0e-4, 1.0e-6, 60.0, 0.3, "woven", (0.9, 0.3, 0.3)),
        _fabric("cotton", 3.0e-4, 5.0e-6, 120.0, 0.5, "woven", (0.3, 0.5, 0.9)),
        _fabric("felt", 1.0e-3, 3.0e-5, 250.0, 0.7, "felted", (0.4, 0.7, 0.4)),
        _fabric("denim", 7.0e-4, 1.0e-4, 400.0, 0.6, "woven", (0.2, 0.25, 0.5)),
        # the paper's first failure case (Sec. V-D-3): layers that grip each other harder
        # than the tip grips the top one
        _fabric("cotton-high-friction", 3.0e-4, 5.0e-6, 120.0, 1.2, "woven", (0.3, 0.4, 0.7)),
        # the paper's second failure case: printer paper with 0.3 mm wrinkles along the feed
        # direction, 55x stiffer in bending
        replace(_PRINTER, name="printer-wrinkled", wrinkle=3.0e-4),
    )
}


@dataclass(frozen=True)
class Elastomer:
    """The fingertip's skin as the paper's FEM models it (Appendix B): Neo-Hookean, C10 and D1
    in Abaqus' convention (C10 = mu / 2, D1 = 2 / K), after the in-situ calibration it cites.

    The simulated tip is a linear spring; ``hertz_force`` says what that spring should be: a
    rigid flat (the stack) pressed into an elastic sphere of the tip's radius. A thin skin on a
    hard core is stiffer than this half-space, so the Hertz value is the soft bound."""

    c10: float  # Pa
    d1: float  # 1/Pa

    @property
    def shear_modulus(self) -> float:
        return 2.0 * self.c10

    @property
    def bulk_modulus(self) -> float:
        return 2.0 / self.d1

    @property
    def young(self) -> float:
        mu, k = self.shear_modulus, self.bulk_modulus
        return 9.0 * k * mu / (3.0 * k + mu)

    @property
    def poisson(self) -> float:
        mu, k = self.shear_modulus, self.bulk_modulus
        return (3.0 * k - 2.0 * mu) / (2.0 * (3.0 * k + mu))

    def hertz_force(self, depth: float, radius: float) -> float:
        """F = 4/3 E* sqrt(R) d^1.5, E* = E / (1 - nu^2) (the flat is rigid)."""
        e_star = self.young / (1.0 - self.poisson**2)
        return 4.0 / 3.0 * e_star * radius**0.5 * depth**1.5

    def hertz_depth(self, force: float, radius: float) -> float:
        return (force / self.hertz_force(1.0, radius)) ** (2.0 / 3.0)


ROTIP_SKIN = Elastomer(c10=0.0335e6, d1=1.2297e-6)  # Appendix B: C10 = 0.0335 MPa, D1 = 1.2297 / MPa


def get_material(name: str) -> Material:
    try:
        return MATERIALS[name]
    except KeyError:
        raise InvalidInputError(f"unknown material '{name}' (known: {', '.join(MATERIALS)})") from None
