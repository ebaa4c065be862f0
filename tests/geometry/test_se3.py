import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.linalg import expm

from rotipbot.exceptions import InvalidInputError, InvalidPoseError
from rotipbot.geometry import se3

twists = st.lists(st.floats(-3.0, 3.0), min_size=6, max_size=6).map(np.array)
small_rot_twists = st.tuples(
    st.lists(st.floats(-2, 2), min_size=3, max_size=3), st.lists(st.floats(-1.7, 1.7), min_size=3, max_size=3)
).map(lambda vw: np.array(vw[0] + vw[1]))


def hat(xi):
    v, w = xi[:3], xi[3:]
    W = np.array([[0, -w[2], w[1]], [w[2], 0, -w[0]], [-w[1], w[0], 0]])
    M = np.zeros((4, 4))
    M[:3, :3], M[:3, 3] = W, v
    return M


@given(twists)
def test_exp_matches_matrix_exponential(xi):
    np.testing.assert_allclose(se3.exp(xi), expm(hat(xi)), atol=1e-9)


@given(small_rot_twists)
def test_log_inverts_exp(xi):
    # ||w|| < pi keeps the log unique
    np.testing.assert_allclose(se3.log(se3.exp(xi)), xi, atol=1e-8)


@given(twists, twists)
@settings(max_examples=50)
def test_inverse_and_composition(a, b):
    A, B = se3.exp(a), se3.exp(b)
    np.testing.assert_allclose(se3.compose(A, se3.inverse(A)), np.eye(4), atol=1e-9)
    np.testing.assert_allclose(
        se3.inverse(se3.compose(A, B)), se3.compose(se3.inverse(B), se3.inverse(A)), atol=1e-9
    )
    # exp of a scaled twist composes: exp(s xi) exp(t xi) = exp((s + t) xi)
    np.testing.assert_allclose(se3.compose(se3.exp(0.3 * a), se3.exp(0.5 * a)), se3.exp(0.8 * a), atol=1e-8)


def test_log_translation_first():
    T = se3.make(p=[0.1, -0.2, 0.3])
    np.testing.assert_allclose(se3.log(T), [0.1, -0.2, 0.3, 0, 0, 0], atol=1e-12)


@given(small_rot_twists, twists)
@settings(max_examples=50)
def test_pose_error_carries_pose_to_reference(e, x):
    T = se3.exp(x)
    T_ref = T @ se3.exp(e)
    err = se3.pose_error(T, T_ref)
    np.testing.assert_allclose(err, e, atol=1e-8)
    np.testing.assert_allclose(T @ se3.exp(err), T_ref, atol=1e-9)


def test_pose_error_zero_at_reference():
    T = se3.exp([0.1, 0.2, 0.3, 0.4, -0.5, 0.6])
    np.testing.assert_allclose(se3.pose_error(T, T), np.zeros(6), atol=1e-12)


@pytest.mark.parametrize(
    "bad",
    [np.full((4, 4), np.nan), np.eye(3), np.diag([1.0, 1.0, -1.0, 1.0]), np.diag([2.0, 1.0, 1.0, 1.0])],
)
def test_bad_transforms_raise(bad):
    with pytest.raises(InvalidPoseError):
        se3.log(bad)


def test_bad_twist_raises():
    with pytest.raises(InvalidInputError, match="shape 6"):
        se3.exp([1.0, 2.0])
    with pytest.raises(InvalidInputError, match="NaN"):
        se3.exp([np.nan] * 6)
