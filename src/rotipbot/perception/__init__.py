"""Tactile perception: from contact masks to contact geometry."""

from rotipbot.perception.contact_plane import (
    ContactPlane,
    boundary_pixels,
    check_mask,
    estimate_contact_plane,
)
from rotipbot.perception.plane_fit import Plane, fit_plane_lstsq, fit_plane_ransac

__all__ = [
    "ContactPlane",
    "Plane",
    "boundary_pixels",
    "check_mask",
    "estimate_contact_plane",
    "fit_plane_lstsq",
    "fit_plane_ransac",
]
