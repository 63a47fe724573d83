"""numpy-only maths of the benchmark: token layout, geometry, margins, outcomes.

Nothing here imports mujoco or torch, so margins can be recomputed offline.
"""
