"""MuJoCo simulation of the RoTipBot cell; the embedded default behind every command.

Offscreen rendering uses EGL (Mesa llvmpipe on CPU-only machines) unless MUJOCO_GL is set.
"""

import os

os.environ.setdefault("MUJOCO_GL", "egl")
