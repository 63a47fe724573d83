"""The paper's reported numbers (``vltsafe_bench/data/paper_numbers.json``), for comparison only.

They are printed beside our results in Table 1 and drawn beside our curves in Fig. 3 and Fig. 4;
they never enter a metric, a leaderboard or a result file.
"""
from __future__ import annotations

import json
from functools import lru_cache
from importlib import resources

__all__ = ["paper_numbers"]

# Display names are the methods' labels (vltsafe_bench.methods), the paper's spelling for its three.


@lru_cache(maxsize=1)
def paper_numbers() -> dict:
    text = resources.files("vltsafe_bench").joinpath("data", "paper_numbers.json").read_text(encoding="utf-8")
    return json.loads(text)
