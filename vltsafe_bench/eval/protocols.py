"""Evaluation protocols: which failure check an evaluation runs the env with.

| protocol                  | env ``failure_check`` | an episode fails on                              |
|---------------------------|-----------------------|--------------------------------------------------|
| ``"benchmark"`` (default) | ``"margin"``          | its first margin violation (5 mm clearance, ...) |
| ``"paper"``               | ``"contact"``         | a physical contact (the paper's final evaluation, REFERENCE.md §5.3) |

Tables, figures and leaderboards report the benchmark's protocol; Table 1 adds paper-protocol
rows beside ours when such results exist. Every run record stores its protocol
(``run["protocol"]``; a record without the key predates the option and is ``"benchmark"``), the
results tree keeps the protocols in separate folders (``results.evaluation_dir``), and nothing
pools or merges evaluations of different protocols (``results.load_evaluations``).
"""
from __future__ import annotations

from collections.abc import Mapping
from typing import Any

__all__ = ["PROTOCOLS", "DEFAULT_PROTOCOL", "FAILURE_CHECK", "check_protocol", "run_protocol"]

PROTOCOLS: tuple[str, ...] = ("benchmark", "paper")
DEFAULT_PROTOCOL = "benchmark"
FAILURE_CHECK: dict[str, str] = {"benchmark": "margin", "paper": "contact"}
"""The env's ``failure_check`` under each protocol (``vltsafe_bench.core.outcomes.FAILURE_CHECKS``)."""


def check_protocol(protocol: Any) -> str:
    """``protocol`` if it is one of :data:`PROTOCOLS`, else a ``ValueError`` naming the choices."""
    if protocol not in PROTOCOLS:
        raise ValueError(f"unknown protocol {protocol!r}; valid choices: {', '.join(PROTOCOLS)}")
    return protocol


def run_protocol(run: Mapping[str, Any]) -> str:
    """The protocol of a run record: its ``"protocol"``, ``"benchmark"`` when the key is missing
    (records written before the option existed); an unknown value is a ``ValueError``."""
    return check_protocol(run.get("protocol", DEFAULT_PROTOCOL))
