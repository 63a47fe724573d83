"""The command-line vocabulary the sub-commands share (an option type for renamed options).

Kept apart from :mod:`vltsafe_bench.cli`, the top of the package, so that the command modules
(``demo``, ``specify``, ``evaluate``, ...) can use it without importing upwards.
"""
from __future__ import annotations

import argparse
import sys

__all__ = ["Renamed"]


class Renamed(argparse.Action):
    """An option stored like ``store`` whose earlier names still work for one version, each use
    printing a deprecation warning: ``add_argument("--env", "--env-id", action=Renamed,
    deprecated=["--env-id"], dest="env_id")``. The commands share one vocabulary: ``--env`` an env
    id, ``--n-objects`` a count, ``--objects`` names, ``--method`` a registered method (``--policy
    module:callable`` and ``--name LABEL`` an outside one), ``--out`` an output."""

    def __init__(self, option_strings, dest, deprecated=(), **kwargs):
        super().__init__(option_strings, dest, **kwargs)
        self.deprecated = tuple(deprecated)

    def __call__(self, parser, namespace, values, option_string=None):
        if option_string in self.deprecated:
            print(f"warning: {option_string} is deprecated and goes in version 0.2; use {self.option_strings[0]}",
                  file=sys.stderr)
        setattr(namespace, self.dest, values)
