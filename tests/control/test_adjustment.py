import numpy as np
import pytest

from rotipbot.control import align_reference_to_contact, continuous_adjustment
from rotipbot.exceptions import InvalidInputError
from rotipbot.geometry import angle_between, rotation_about, se3


def test_hand_computed_values():
    # n = 5 sheets of 0.1 mm with tips 40 mm apart: n h / l = 0.0125
    a = continuous_adjustment(5, 1e-4, 0.04)
    beta = np.arcsin(0.0125)
    assert a.beta == pytest.approx(0.012500326, rel=1e-7) == pytest.approx(beta)
    assert a.dx == pytest.approx(-0.02 * (1 - np.cos(beta)))  # = -1.5625e-6 m
    assert a.dx == pytest.approx(-1.5626e-6, rel=1e-3)
    assert a.dz == pytest.approx(-0.02 * 0.0125)  # = -0.25 mm


def test_zero_layers_is_identity():
    a = continuous_adjustment(0, 1e-4, 0.04)
    np.testing.assert_allclose(a.matrix, np.eye(4))


def test_adjustment_keeps_passive_tip_and_lifts_active_by_stack():
    """Geometric meaning: rotating about the passive tip by beta raises the active tip by n h."""
    l, h, n = 0.04, 1e-4, 12  # noqa: E741 - the paper's symbols
    a = continuous_adjustment(n, h, l)
    T0 = se3.make(rotation_about("z", 0.7), [0.3, -0.1, 0.2])  # any world pose of the local frame
    T1 = a.apply(T0)
    # tips at x = -l/2 (passive pivot) and +l/2 (active), in the local frame
    passive_after = (T1 @ [-l / 2, 0, 0, 1])[:3]
    passive_path = (T0 @ [-l / 2, 0, 0, 1])[:3]
    active_before, active_after = (T0 @ [l / 2, 0, 0, 1])[:3], (T1 @ [l / 2, 0, 0, 1])[:3]
    # the adjustment pivots about the point l/2 along x: the active tip moves by (-l(1-cos), -l sin) in total
    local_shift = se3.inverse(T0) @ np.append(active_after, 1.0)
    assert np.hypot(local_shift[0] - l / 2, local_shift[2]) == pytest.approx(
        np.hypot(l * (1 - np.cos(a.beta)), l * np.sin(a.beta)), rel=1e-9
    )
    assert abs(local_shift[2]) == pytest.approx(n * h, rel=1e-9)
    np.testing.assert_allclose(passive_after, passive_path, atol=1e-12)
    assert np.linalg.norm(active_after - active_before) > 0


def test_too_many_layers_raise():
    with pytest.raises(InvalidInputError, match="exceed"):
        continuous_adjustment(500, 1e-4, 0.04)
    with pytest.raises(InvalidInputError, match="non-negative integer"):
        continuous_adjustment(-1, 1e-4, 0.04)
    with pytest.raises(InvalidInputError, match="NaN"):
        continuous_adjustment(1, np.nan, 0.04)


def test_reference_aligned_to_contact_plane():
    T_ref = se3.make(rotation_about("x", np.pi) @ rotation_about("y", 0.2), [0.4, 0.0, 0.1])
    table_normal = rotation_about("x", 0.15) @ np.array([0.0, 0.0, 1.0])  # surface tilted 8.6 deg
    T_new = align_reference_to_contact(T_ref, table_normal)
    # the refined approach axis points into the surface, square-on
    assert np.degrees(angle_between(T_new[:3, 2], -table_normal)) < 1e-9
    np.testing.assert_allclose(T_new[:3, 3], T_ref[:3, 3])  # [R, 0]: rotation only
