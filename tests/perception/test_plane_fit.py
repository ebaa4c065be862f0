import numpy as np
import pytest

from rotipbot.exceptions import PlaneFitError
from rotipbot.geometry import angle_between
from rotipbot.perception import fit_plane_lstsq, fit_plane_ransac


def plane_with_outliers(rng, n_in, outlier_frac, noise=5e-5):
    normal = rng.normal(size=3)
    normal /= np.linalg.norm(normal)
    u = np.cross(normal, [1.0, 0, 0])
    u /= np.linalg.norm(u)
    v = np.cross(normal, u)
    ab = rng.uniform(-0.01, 0.01, size=(n_in, 2))
    inl = 0.02 * normal + ab[:, :1] * u + ab[:, 1:] * v + rng.normal(0, noise, (n_in, 1)) * normal
    n_out = int(round(n_in * outlier_frac / (1 - outlier_frac)))
    out = rng.uniform(-0.01, 0.01, size=(n_out, 3)) + 0.02 * normal
    return normal, np.vstack([inl, out]), n_in


@pytest.mark.parametrize("outlier_frac", [0.0, 0.3, 0.45])
def test_ransac_recovers_plane_despite_outliers(rng, outlier_frac):
    normal, pts, n_in = plane_with_outliers(rng, 600, outlier_frac)
    plane = fit_plane_ransac(pts, threshold=2e-4, rng=rng)
    assert np.degrees(min(angle_between(plane.normal, normal), angle_between(-plane.normal, normal))) < 0.2
    assert plane.inliers[:n_in].mean() > 0.95
    if outlier_frac:
        assert plane.inliers[n_in:].mean() < 0.1


def test_lstsq_exact_plane():
    pts = np.array([[0, 0, 1.0], [1, 0, 1.0], [0, 1, 1.0], [1, 1, 1.0]])
    n, c = fit_plane_lstsq(pts)
    assert abs(n @ [0, 0, 1]) == pytest.approx(1.0)
    np.testing.assert_allclose(c, [0.5, 0.5, 1.0])


def test_degenerate_inputs_raise(rng):
    with pytest.raises(PlaneFitError, match="collinear"):
        fit_plane_lstsq(np.outer(np.arange(5.0), [1, 2, 3]))
    with pytest.raises(PlaneFitError, match="at least"):
        fit_plane_ransac(np.zeros((2, 3)), 1e-3, rng)
