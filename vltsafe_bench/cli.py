"""The ``vltsafe-bench`` command.

Each sub-command lives in the module that owns its work and is imported only when it is run,
so that ``vltsafe-bench --help`` stays fast. A sub-command module exposes
``main(argv: list[str] | None) -> int`` and parses its own arguments.
"""
from __future__ import annotations

import importlib
import sys

# name -> (module, one-line help). Kept in one table so ``--help`` lists every command.
COMMANDS: dict[str, tuple[str, str]] = {
    "demo": ("vltsafe_bench.demo", "run the scripted controller on seeded episodes and save a picture"),
    "train": ("vltsafe_bench.training.cli", "train a reach-avoid DDPG policy from a named preset"),
    "evaluate": ("vltsafe_bench.runs.commands", "evaluate a policy on the published seed bank"),
    "table": ("vltsafe_bench.runs.commands", "regenerate Table 1 from results/"),
    "plot": ("vltsafe_bench.runs.commands", "regenerate Fig. 3 and Fig. 4 from results/"),
    "leaderboard": ("vltsafe_bench.runs.commands", "regenerate leaderboards/ from results/"),
    "claims": ("vltsafe_bench.runs.commands", "check the paper's claims on results/ (results/claims.md)"),
    "sweep": ("vltsafe_bench.runs.commands", "expand and run a sweep file"),
    "specify": ("vltsafe_bench.specifiers.commands", "choose constraint types and goal for a scene"),
}


def _usage() -> str:
    width = max(len(name) for name in COMMANDS)
    lines = ["usage: vltsafe-bench COMMAND [options]", "", "commands:"]
    lines += [f"  {name:<{width}}  {text}" for name, (_, text) in COMMANDS.items()]
    lines += ["", "Run 'vltsafe-bench COMMAND --help' for the options of one command."]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or argv[0] in ("-h", "--help"):
        print(_usage())
        return 0
    name, rest = argv[0], argv[1:]
    if name not in COMMANDS:
        print(f"vltsafe-bench: unknown command {name!r}; choose one of {', '.join(COMMANDS)}",
              file=sys.stderr)
        return 2
    module = importlib.import_module(COMMANDS[name][0])
    entry = getattr(module, "main")
    # Modules that serve several commands take the command name first.
    if COMMANDS[name][0].endswith(".commands"):
        return int(entry([name, *rest]) or 0)
    return int(entry(rest) or 0)


if __name__ == "__main__":
    sys.exit(main())
