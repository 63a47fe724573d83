"""vltsafe-bench: safe dynamic manipulation in clutter (the VLTSafe pull-from-stack task).

``import vltsafe_bench`` registers the environments; it imports neither MuJoCo nor torch.
"""
import os as _os

# Headless rendering unless the user chose a GL backend; MuJoCo reads this at import.
if "MUJOCO_GL" not in _os.environ and not _os.environ.get("DISPLAY"):
    _os.environ["MUJOCO_GL"] = "egl"

from vltsafe_bench.envs.registration import BENCHMARK_IDS, ENV_VERSION, env_id, register_envs

__version__ = "0.1.0"
__all__ = ["BENCHMARK_IDS", "ENV_VERSION", "env_id", "__version__"]

register_envs()
