"""The 3-D sheet: its mesh against exact geometry, its contacts against Coulomb and statics."""

import math

import numpy as np
import pytest

from rotipbot.exceptions import InvalidInputError
from rotipbot.materials import get_material
from rotipbot.sim.cell import HALF_SPACING, LOCATIONS
from rotipbot.sim.sheet3d import (
    SheetSqueeze,
    SheetSqueezeConfig,
    graded_nodes,
    planar_motion,
    sheet_mesh,
    squeeze_line,
)


def test_graded_nodes_span_the_sheet_fine_near_the_tips_and_never_coarser_than_asked():
    xs = graded_nodes(0.3, 0.1, 0.17, fine=0.005, coarse=0.04)
    assert xs[0] == 0.0 and xs[-1] == pytest.approx(0.3)
    steps = np.diff(xs)
    assert np.all(steps > 0)
    inside = (xs[:-1] >= 0.1 - 1e-9) & (xs[1:] <= 0.17 + 1e-9)
    assert inside.sum() >= 14 and np.all(steps[inside] <= 0.005 + 1e-9)
    assert np.all(steps <= 0.04 * 1.3 + 1e-9)  # the last step may absorb a remainder of 0.3 x


@pytest.mark.parametrize("location", LOCATIONS)
def test_the_mesh_tiles_the_square_sheet_and_both_tips_lie_on_it(location):
    cfg = SheetSqueezeConfig(location=location, fine=0.01, coarse=0.05)
    u, pa = squeeze_line(location, cfg.sheet_size, cfg.active_offset)
    pp = pa + u * 2 * HALF_SPACING
    assert np.linalg.norm(u) == pytest.approx(1.0)
    for p in (pa, pp):
        assert np.all((p > 0) & (p < cfg.sheet_size))
    v, t = sheet_mesh(cfg, np.stack([pa, pp]))
    a, b, c = (v[t[:, k], :2] for k in range(3))
    cross = (b - a)[:, 0] * (c - a)[:, 1] - (b - a)[:, 1] * (c - a)[:, 0]
    assert np.all(cross > 0)  # one orientation: the shell's normal is up everywhere
    assert cross.sum() / 2 == pytest.approx(cfg.sheet_size**2)
    assert np.all(v[:, 2] == cfg.contact_radius)


def test_the_corner_squeeze_runs_along_the_bisector_and_case_1_beside_the_edge():
    u, pa = squeeze_line("corner", 0.3, 0.015)
    assert u == pytest.approx([math.sqrt(0.5)] * 2) and np.linalg.norm(pa) == pytest.approx(0.015)
    u, pa = squeeze_line("corner_edge", 0.3, 0.015)
    assert u == pytest.approx([1, 0]) and pa[1] < 0.02


def test_bad_settings_are_named():
    with pytest.raises(InvalidInputError, match="location"):
        SheetSqueezeConfig(location="middle")
    with pytest.raises(InvalidInputError, match="fine"):
        SheetSqueezeConfig(fine=float("nan"))
    with pytest.raises(InvalidInputError, match="coarse"):
        SheetSqueezeConfig(fine=0.02, coarse=0.01)


def test_pressed_tips_carry_their_force_and_the_squeeze_obeys_both_frictions():
    """Statics: the sheet pushes back on the pressed tip with the press force. Coulomb (the
    paper's Appendix C): the spinning tip must drag the sheet under it over the table, so the
    force along the squeeze is at least mu_table N, and it cannot exceed mu_finger N."""
    cfg = SheetSqueezeConfig(location="corner_edge", fine=0.012, coarse=0.06)
    scene = SheetSqueeze(cfg)
    scene.press()
    force, top = scene.tip_contacts()
    assert force[2] == pytest.approx(cfg.normal_force, rel=0.03)
    assert abs(force[:2] @ scene.u) < 0.05
    assert np.abs(scene.vertices()[:, 2] - cfg.contact_radius).max() < 3e-4  # still flat on the table
    samples = []
    scene.squeeze(2.0, 0.4, lambda t, f, z: samples.append((t, f[:2] @ scene.u, f[2])))
    t, along, normal = (np.array(c) for c in zip(*samples, strict=True))
    steady = t > 0.15
    mat = get_material(cfg.material)
    assert np.all(along[steady] < 0)  # the sheet resists being pushed towards the passive tip
    n = normal[steady]
    assert np.all(-along[steady] >= 0.9 * mat.mu_table * n)
    assert np.all(-along[steady] <= 1.02 * mat.mu_finger * n)


def test_planar_motion_recovers_a_known_rotation_and_shift():
    rng = np.random.default_rng(3)
    p = rng.uniform(0, 0.3, (40, 3))
    th = math.radians(-4.0)
    R = np.array([[math.cos(th), -math.sin(th)], [math.sin(th), math.cos(th)]])
    q = p.copy()
    q[:, :2] = p[:, :2] @ R.T + [0.002, 0.005]
    angle, shift = planar_motion(p, q)
    assert angle == pytest.approx(-4.0, abs=1e-9)
    assert shift == pytest.approx(q[:, :2].mean(0) - p[:, :2].mean(0))


def test_a_yaw_error_turns_the_tips_line_about_the_active_tip_and_each_tip_has_its_press():
    cfg = SheetSqueezeConfig(
        location="corner", fine=0.012, coarse=0.06, yaw_error_deg=20.0, passive_force=1.0
    )
    scene = SheetSqueeze(cfg)
    u0, pa = squeeze_line("corner", cfg.sheet_size, cfg.active_offset)
    assert scene.p_active == pytest.approx(pa)
    cross = u0[0] * scene.u[1] - u0[1] * scene.u[0]
    assert math.degrees(math.atan2(cross, u0 @ scene.u)) == pytest.approx(20.0)
    assert np.linalg.norm(scene.p_passive - pa) == pytest.approx(2 * HALF_SPACING)
    scene.press()
    force, _ = scene.tip_contacts()
    assert force[2] == pytest.approx(4.0, rel=0.03)
    with pytest.raises(InvalidInputError, match="passive_force"):
        SheetSqueezeConfig(passive_force=0.0)
