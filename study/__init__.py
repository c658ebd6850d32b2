"""The LEAPT study harness: tasks, sessions, recordings, statistics and report."""

import os

# MuJoCo picks its GL backend at import time: offscreen EGL unless the user chose otherwise.
os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("PYOPENGL_PLATFORM", os.environ["MUJOCO_GL"])

__version__ = "0.1.0"
