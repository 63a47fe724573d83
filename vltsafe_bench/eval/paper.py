"""The paper's reported numbers (``vltsafe_bench/data/paper_numbers.json``), for comparison only.

They are printed beside our results in Table 1 and drawn beside our curves in Fig. 3 and Fig. 4;
they never enter a metric, a leaderboard or a result file.
"""
from __future__ import annotations

import json
from functools import lru_cache
from importlib import resources

__all__ = ["paper_numbers", "METHOD_LABELS"]

METHOD_LABELS: dict[str, str] = {
    "mlp": "MLP",
    "nomask": "VLTsafe-NoMask",
    "vltsafe": "VLTsafe",
    "scripted": "Scripted controller",
    "planner": "Planner (privileged)",
}
"""Display names, as the paper writes them (the scripted controller and the planner are ours, not
the paper's)."""


@lru_cache(maxsize=1)
def paper_numbers() -> dict:
    text = resources.files("vltsafe_bench").joinpath("data", "paper_numbers.json").read_text(encoding="utf-8")
    return json.loads(text)
