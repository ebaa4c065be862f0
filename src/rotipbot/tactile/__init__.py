"""Tactile images: rendering from membrane indentation, analytic scenes, segmentation."""

from rotipbot.tactile.optics import Optics, load_optics
from rotipbot.tactile.render import Box, TactileFrame, TactileRenderer

__all__ = ["Box", "Optics", "TactileFrame", "TactileRenderer", "load_optics"]
