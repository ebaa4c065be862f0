import numpy as np
import pytest

from rotipbot.exceptions import InvalidInputError
from rotipbot.materials import get_material


def test_flat_sheet_bending_rigidity_is_the_plate_formula():
    m = get_material("printer")
    assert m.bending_rigidity == pytest.approx(828e6 * 1e-4**3 / 12)


def test_wrinkles_stiffen_bending_by_the_corrugated_section_second_moment():
    """Integrate z^2 over the area of a sine-corrugated section (a band of thickness h about
    z = a sin(2 pi y / lambda)) on a grid: the wrinkled page's D is E times that per unit width."""
    m = get_material("printer-wrinkled")
    h, a, lam = m.thickness, m.wrinkle, 5e-3
    y = np.linspace(0.0, lam, 2001)[:-1]
    z = np.linspace(-a - h, a + h, 4001)
    Y, Z = np.meshgrid(y, z, indexing="ij")
    inside = np.abs(Z - a * np.sin(2 * np.pi * Y / lam)) <= h / 2
    second_moment_per_width = float(np.sum(Z**2 * inside) * (y[1] - y[0]) * (z[1] - z[0]) / lam)
    assert m.bending_rigidity == pytest.approx(m.young * second_moment_per_width, rel=0.01)
    assert m.bending_rigidity > 50 * get_material("printer").bending_rigidity


def test_unknown_material_names_the_known_ones():
    with pytest.raises(InvalidInputError, match="printer-wrinkled"):
        get_material("cardboard")


def test_skin_moduli_satisfy_the_isotropic_identities():
    from rotipbot.materials import ROTIP_SKIN as s

    assert s.young == pytest.approx(2 * s.shear_modulus * (1 + s.poisson))
    assert s.bulk_modulus == pytest.approx(s.young / (3 * (1 - 2 * s.poisson)))
    assert 0.45 < s.poisson < 0.5  # a nearly incompressible silicone


def test_hertz_depth_inverts_the_force_and_scales_as_d_to_the_3_2():
    from rotipbot.materials import ROTIP_SKIN as s

    d = s.hertz_depth(4.0, 0.012)
    assert s.hertz_force(d, 0.012) == pytest.approx(4.0)
    assert s.hertz_force(2 * d, 0.012) == pytest.approx(4.0 * 2**1.5)


def test_simulated_tip_stiffness_sits_within_the_skin_s_hertz_stiffness_at_the_press_force():
    """The spring under each simulated tip against the paper's skin: at the 4 N press, between
    the Hertz secant F/d and tangent 3F/(2d)."""
    from rotipbot.materials import ROTIP_SKIN
    from rotipbot.sensor.calibration import load_calibration
    from rotipbot.sim.cell import TipSpec

    r = load_calibration("rotip_default").membrane.radius
    d = ROTIP_SKIN.hertz_depth(4.0, r)
    assert 4.0 / d < TipSpec().stiffness < 1.5 * 4.0 / d
