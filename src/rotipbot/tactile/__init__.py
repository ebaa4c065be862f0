"""Tactile images: rendering from membrane indentation, analytic scenes, segmentation."""

from rotipbot.tactile.optics import Optics, load_optics
from rotipbot.tactile.render import Box, RenderedFrame, TactileRenderer

__all__ = ["Box", "Optics", "RenderedFrame", "TactileRenderer", "load_optics"]
