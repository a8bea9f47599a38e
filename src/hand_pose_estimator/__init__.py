"""Depth camera driver, synthetic operator/renderer, hand pose estimator network and node."""

import os as _os

# Headless by default: offscreen rendering needs the GL backend chosen before mujoco is imported.
_os.environ.setdefault("MUJOCO_GL", "egl")
