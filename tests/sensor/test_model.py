from dataclasses import replace

import numpy as np
import pytest

from rotipbot.exceptions import CalibrationError, InvalidInputError
from rotipbot.sensor import Membrane


def random_pixels(rng, model, n=5000):
    h, w = model.image_shape
    return np.column_stack([rng.uniform(0, w - 1, n), rng.uniform(0, h - 1, n)])


def surface_residual(model, p):
    """Distance of each point from the analytic membrane (Eq. 4), by region."""
    o, r = model.membrane.centre, model.membrane.radius
    sph = np.abs(np.linalg.norm(p - o, axis=1) - r)
    cyl = np.abs(np.hypot(p[:, 0] - o[0], p[:, 1] - o[1]) - r)
    return np.where(p[:, 2] > o[2], sph, cyl)


@pytest.mark.parametrize("which", ["model", "offset_model"])
def test_points_on_membrane_on_ray_and_reproject(which, request, rng):
    model = request.getfixturevalue(which)
    px = random_pixels(rng, model)
    bp = model.backproject(px)
    assert bp.valid.mean() > 0.95
    p = bp.points[bp.valid]
    assert np.max(surface_residual(model, p)) < 1e-12
    # on the ray: the point is a positive multiple of (x_i, y_i, 1)
    xy = np.column_stack(
        [
            (px[bp.valid, 0] - model.intrinsics.cx) / model.intrinsics.fx,
            (px[bp.valid, 1] - model.intrinsics.cy) / model.intrinsics.fy,
        ]
    )
    np.testing.assert_allclose(p[:, :2] / p[:, 2:3], xy, atol=1e-12)
    assert np.all(p[:, 2] > 0)
    np.testing.assert_allclose(model.project(p), px[bp.valid], atol=1e-9)


def test_hemisphere_and_cylinder_regions(offset_model, rng):
    bp = offset_model.backproject(random_pixels(rng, offset_model))
    oz = offset_model.membrane.offset[2]
    z = bp.points[bp.valid, 2]
    hemi = bp.on_hemisphere[bp.valid]
    assert np.all(z[hemi] > oz) and np.all(z[~hemi] <= oz)
    assert hemi.any() and (~hemi).any()


def test_normals_are_unit_outward_and_perpendicular(offset_model, rng):
    bp = offset_model.backproject(random_pixels(rng, offset_model))
    p, n = bp.points[bp.valid], bp.normals[bp.valid]
    np.testing.assert_allclose(np.linalg.norm(n, axis=1), 1.0, atol=1e-12)
    o = offset_model.membrane.centre
    axis_point = np.column_stack([np.full(len(p), o[0]), np.full(len(p), o[1]), np.minimum(p[:, 2], o[2])])
    assert np.all(np.einsum("ij,ij->i", n, p - axis_point) > 0)  # outward
    # perpendicular to the surface: tangents from finite differences along the surface
    eps = 1e-6
    px = offset_model.project(p)
    for d in ([eps * 1e3, 0.0], [0.0, eps * 1e3]):
        q = offset_model.backproject(px + d).points
        t = q - p
        ok = np.isfinite(t).all(axis=1) & (
            bp.on_hemisphere[bp.valid] == offset_model.backproject(px + d).on_hemisphere
        )
        cos = np.abs(np.einsum("ij,ij->i", n[ok], t[ok])) / np.linalg.norm(t[ok], axis=1)
        assert np.max(cos) < 1e-2


def test_membrane_length_bounds_cylinder(model):
    short = replace(model, membrane=replace(model.membrane, cylinder_length=0.005))
    bp_full = model.backproject(model.pixel_grid())
    bp = short.backproject(short.pixel_grid())
    z_min = short.membrane.offset[2] - 0.005
    assert (~bp.valid).any()
    assert np.all(bp_full.points[~bp.valid, 2] < z_min)
    assert np.all(np.isnan(bp.points[~bp.valid]))


def test_axial_ray_hits_apex(offset_model):
    o = offset_model.membrane.centre
    apex = offset_model.membrane.top
    px = offset_model.project(apex[None])
    bp = offset_model.backproject(px)
    np.testing.assert_allclose(bp.normals[0], (bp.points[0] - o) / offset_model.membrane.radius, atol=1e-12)
    # the principal ray (along z) meets the sphere where the analytic solution says
    bp0 = offset_model.backproject([[offset_model.intrinsics.cx, offset_model.intrinsics.cy]])
    r, (ox, oy, oz) = offset_model.membrane.radius, o
    assert bp0.points[0, 2] == pytest.approx(oz + np.sqrt(r * r - ox * ox - oy * oy), abs=1e-12)


def test_distorted_round_trip(model, rng):
    d = replace(model, intrinsics=replace(model.intrinsics, distortion=(-0.05, 0.01, 0.001, -0.0005, 0.0)))
    px = random_pixels(rng, d, 500)
    bp = d.backproject(px)
    np.testing.assert_allclose(d.project(bp.points[bp.valid]), px[bp.valid], atol=1e-3)


def test_bad_inputs(model):
    with pytest.raises(InvalidInputError, match="shape Nx2"):
        model.backproject(np.zeros((4, 3)))
    with pytest.raises(InvalidInputError, match="NaN"):
        model.backproject([[np.nan, 1.0]])
    with pytest.raises(InvalidInputError, match="z > 0"):
        model.project([[0.0, 0.0, -1.0]])


def test_membrane_validation():
    with pytest.raises(CalibrationError, match="inside"):
        Membrane(radius=0.01, cylinder_length=0.02, offset=(0.011, 0.0, 0.02))
    with pytest.raises(CalibrationError, match="positive"):
        Membrane(radius=-0.01, cylinder_length=0.02, offset=(0.0, 0.0, 0.02))


def test_a_point_on_the_cameras_plane_has_no_pixel_and_says_so(model):
    # far off the image but finite: a pinhole projection, however large
    assert np.all(np.isfinite(model.project([[0.01, 0.0, 1e-300]])))
    for p in ([0.01, 0.0, 1e-310], [0.01, 0.0, 0.0], [0.01, 0.0, -0.02]):
        with pytest.raises(InvalidInputError, match="camera"):
            model.project([p])
