import os

# Headless rendering: EGL unless the caller chose another backend.
os.environ.setdefault("MUJOCO_GL", "egl")
