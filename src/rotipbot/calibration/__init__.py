"""Calibrating a RoTip from data (paper Appendix D): intrinsics from checkerboards, offsets from flat presses."""
