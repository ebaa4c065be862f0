"""Named errors, so callers can tell bad input from bad calibration from bad luck."""

from __future__ import annotations


class RotipbotError(Exception):
    """Base class of every error this package raises on purpose."""


class InvalidInputError(RotipbotError, ValueError):
    """An argument has the wrong shape, dtype or contains NaN/inf."""


class InvalidPoseError(InvalidInputError):
    """A transform is not a proper rigid transform (not 4x4, not orthonormal, NaN)."""


class CalibrationError(RotipbotError):
    """A calibration file is missing, malformed or physically impossible."""


class MaskError(InvalidInputError):
    """A contact mask cannot be used: wrong size, empty or too small."""


class PlaneFitError(RotipbotError):
    """Too few consistent 3-D points to determine a contact plane."""


class CalibrationDataError(RotipbotError):
    """Calibration images or masks are unusable (no checkerboard found, too few views)."""


class ImplausibleFrameError(RotipbotError):
    """A tactile frame unlike any frame of a touching or free tip (noise, another sensor's
    reference, a lighting failure): acting on it would be acting on noise."""
