import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from rotipbot.exceptions import InvalidInputError
from rotipbot.geometry import align, angle_between

vectors = (
    st.lists(st.floats(-1, 1), min_size=3, max_size=3)
    .map(np.array)
    .filter(lambda v: np.linalg.norm(v) > 1e-3)
)


def paper_rodrigues(n1, n2):
    """The paper's formula written out, with the axis normalised."""
    n1, n2 = n1 / np.linalg.norm(n1), n2 / np.linalg.norm(n2)
    a = np.cross(n1, n2)
    a = a / np.linalg.norm(a)
    A = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    t = np.arccos(np.clip(n1 @ n2, -1, 1))
    return np.eye(3) + np.sin(t) * A + (1 - np.cos(t)) * A @ A


@given(vectors, vectors)
def test_align_maps_n1_onto_n2(n1, n2):
    R = align(n1, n2)
    np.testing.assert_allclose(R @ (n1 / np.linalg.norm(n1)), n2 / np.linalg.norm(n2), atol=1e-9)
    np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-12)
    assert np.linalg.det(R) == pytest.approx(1.0)


@given(vectors, vectors)
def test_align_is_the_papers_formula(n1, n2):
    if np.linalg.norm(np.cross(n1 / np.linalg.norm(n1), n2 / np.linalg.norm(n2))) < 1e-4:
        return
    np.testing.assert_allclose(align(n1, n2), paper_rodrigues(n1, n2), atol=1e-8)


def test_parallel_is_identity():
    np.testing.assert_allclose(align([0, 0, 2.0], [0, 0, 1.0]), np.eye(3))


@pytest.mark.parametrize("n", [[0, 0, 1.0], [1.0, 0, 0], [0.3, -0.4, 0.5]])
def test_antiparallel_is_half_turn(n):
    n = np.asarray(n)
    R = align(n, -n)
    np.testing.assert_allclose(R @ n, -n, atol=1e-12)
    assert np.trace(R) == pytest.approx(-1.0)  # rotation by pi


def test_zero_vector_raises():
    with pytest.raises(InvalidInputError, match="non-zero"):
        align([0, 0, 0], [0, 0, 1])


def test_angle_between_small_and_large():
    assert angle_between([1, 0, 0], [1, 1e-9, 0]) == pytest.approx(1e-9, rel=1e-6)
    assert angle_between([1, 0, 0], [-1, 0, 0]) == pytest.approx(np.pi)
