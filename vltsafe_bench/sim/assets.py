"""Where the robot and object model files live: the ones robosuite ships.

Only files are read. robosuite's Python classes are never imported (they pull in heavy
dependencies and break with newer MuJoCo), so ``import vltsafe_bench`` stays fast.
"""
from __future__ import annotations

import functools
import importlib.util
import os


@functools.lru_cache(maxsize=1)
def robosuite_assets_dir() -> str:
    """Absolute path of ``robosuite/models/assets`` without importing robosuite."""
    spec = importlib.util.find_spec("robosuite")
    if spec is None or not spec.submodule_search_locations:
        raise ImportError(
            "vltsafe-bench loads the Panda arm, gripper and object meshes that ship with "
            "robosuite; install it with `pip install 'robosuite>=1.5,<1.6'`"
        )
    root = os.path.join(list(spec.submodule_search_locations)[0], "models", "assets")
    if not os.path.isdir(root):
        raise FileNotFoundError(f"robosuite is installed but has no model assets at {root}")
    return root


def asset_path(*parts: str) -> str:
    """Absolute path of a file under robosuite's assets, checked to exist."""
    path = os.path.join(robosuite_assets_dir(), *parts)
    if not os.path.exists(path):
        raise FileNotFoundError(f"missing robosuite asset {path}")
    return path
