"""The ``evaluate``, ``table``, ``plot``, ``leaderboard``, ``claims`` and ``sweep`` commands.

``main(argv)`` takes the command name first (``["evaluate", "--method", "scripted", ...]``), as
``vltsafe_bench.cli`` passes it. ``evaluate`` takes a registered method (``--method``, see
:mod:`vltsafe_bench.methods`) or brings its own (``--policy module:callable --name LABEL``).
Errors a user can fix (unknown method, missing checkpoint,
unregistered env id or version, invalid sweep file, rejected leaderboard entries) print one
message naming the bad value and the valid choices, and return 2; a sweep with failed runs
returns 1.
"""
from __future__ import annotations

import argparse
import dataclasses
import os
import sys
from pathlib import Path

from vltsafe_bench.cells import ENV_VERSION, N_OBJECTS, Cell, check_n_objects

__all__ = ["main"]

COMMANDS = ("evaluate", "table", "plot", "leaderboard", "claims", "sweep")


def _evaluate_parser() -> argparse.ArgumentParser:
    from vltsafe_bench.eval.protocols import DEFAULT_PROTOCOL, PROTOCOLS
    from vltsafe_bench.eval.seeds import DOMAINS, SEEDS_PER_CELL
    from vltsafe_bench.methods import method_names
    from vltsafe_bench.report.results import USER_RESULTS

    p = argparse.ArgumentParser(prog="vltsafe-bench evaluate",
                                description="Evaluate a policy on the published seeds of one cell.")
    which = p.add_argument_group("policy (a registered method, or your own)")
    which.add_argument("--method", help=f"a registered method: {', '.join(method_names())}")
    which.add_argument("--checkpoint", help="checkpoint of a learned method (SB3 .zip)")
    which.add_argument("--policy", metavar="MODULE:CALLABLE",
                       help="your own method: a callable that returns an object with predict(obs, "
                            "deterministic=True) -> (action, state); modules in the current folder are found")
    which.add_argument("--name", metavar="LABEL", help="with --policy: the label of its rows in tables, figures "
                                                       "and the leaderboard (and, made folder-safe, its name)")
    cell = p.add_argument_group("env (an id, or a domain and a number of objects)")
    cell.add_argument("--env", help="registered env id, e.g. VLTSafe/RandomConst-N6-v0")
    cell.add_argument("--domain", choices=DOMAINS)
    cell.add_argument("--n-objects", type=int, help=f"{N_OBJECTS[0]}..{N_OBJECTS[-1]}")
    p.add_argument("--episodes", type=int, default=None,
                   help=f"first K published seeds of the cell (default all {SEEDS_PER_CELL})")
    p.add_argument("--seeds", help="explicit comma-separated reset seeds (the result is then not leaderboard-eligible)")
    p.add_argument("--protocol", choices=PROTOCOLS, default=DEFAULT_PROTOCOL,
                   help="what fails an episode: benchmark (default; a margin violation) or paper (a physical "
                        "contact, the paper's evaluation; stored in its own <cell>-paper folder)")
    p.add_argument("--workers", type=int, default=2, help="worker processes (default 2)")
    p.add_argument("--results", default=USER_RESULTS,
                   help=f"results root (default {USER_RESULTS}/; name results to add to the committed results)")
    p.add_argument("--run-id", help="folder name under <results>/raw/ (default: from method and checkpoint)")
    p.add_argument("--out", help="write episodes.csv and run.json into this folder instead")
    p.add_argument("--force", action="store_true", help="replace a complete evaluation in the same folder")
    p.add_argument("--record", metavar="PATH", help="also write a rollout video (.gif or .mp4)")
    p.add_argument("--record-seed", type=int, help="seed of the recorded episode (default: the first seed)")
    p.add_argument("--record-steps", type=int, help="cut the recorded episode after this many steps")
    p.add_argument("--record-only", action="store_true", help="only write the video, no evaluation")
    p.add_argument("--record-fps", type=float, default=20.0,
                   help="playback frames per second (default 20; the env runs at 100 steps/s)")
    p.add_argument("--record-camera", default="front", help="camera of the video: front (default) or side")
    p.add_argument("--no-progress", action="store_true")
    return p


def _env_choice(args) -> str:
    import gymnasium as gym

    from vltsafe_bench.eval.rollout import env_version

    if args.env and (args.domain or args.n_objects is not None):
        raise ValueError("give either --env or --domain/--n-objects, not both")
    if not args.env:
        if not args.domain or args.n_objects is None:
            raise ValueError("choose the env: --env ID, or --domain D --n-objects N")
        check_n_objects(args.n_objects, "--n-objects")
        return Cell(args.domain, args.n_objects).env_id
    name = args.env.rpartition(":")[2]
    if ":" not in args.env and name not in gym.registry:
        from gymnasium.envs.registration import find_highest_version, get_env_id, parse_env_id

        namespace, base, _ = parse_env_id(name)  # gymnasium's reading of an id, for the hint only
        highest = find_highest_version(namespace, base)
        same = [] if highest is None else [get_env_id(namespace, base, highest)]
        hint = (f"registered version: {', '.join(same)} (env version {ENV_VERSION})" if same
                else f"registered ids look like {Cell('RandomConst', 6).env_id}")
        raise ValueError(f"env id {args.env!r} is not registered; {hint}")
    env_version(args.env)
    return args.env


def _parse_seeds(text: str) -> list[int]:
    """``"1,2,3"`` -> ``[1, 2, 3]``; a seed that is not a non-negative integer is an error naming it."""
    seeds = []
    for part in text.split(","):
        part = part.strip()
        if not part.isdigit():
            raise ValueError(f"--seeds: {part!r} is not a non-negative integer; give comma-separated reset seeds")
        seeds.append(int(part))
    return seeds


def _search_current_folder() -> None:
    """Let ``module:callable`` name a module in the current folder, as ``python -m`` would: a
    console script does not search it. Appended, so it never shadows an installed module."""
    if os.getcwd() not in sys.path:
        sys.path.append(os.getcwd())


def _policy_spec(args):
    """The policy to evaluate: a registered ``--method`` (with its ``--checkpoint``), or
    ``--policy module:callable --name LABEL``; what is wrong fails here, before any episode."""
    from vltsafe_bench.eval.policies import PolicySpec, resolve_callable
    from vltsafe_bench.methods import method_named, outside_method

    if (args.method is None) == (args.policy is None):
        raise ValueError("choose the policy: --method NAME, or --policy module:callable --name LABEL")
    if args.policy is not None:
        if args.name is None:
            raise ValueError("--policy needs --name LABEL, the label its results are listed under")
        if args.checkpoint is not None:
            raise ValueError("--policy takes no --checkpoint: the callable loads whatever it needs")
        _search_current_folder()
        method = outside_method(args.policy, args.name)
        resolve_callable(method.factory)  # an unimportable module fails now, not in a worker
        return PolicySpec(method.name, factory=method.factory, label=method.label)
    if args.name is not None:
        raise ValueError("--name goes with --policy; a registered method is listed under its own label")
    method = method_named(args.method)
    if not method.trainable and args.checkpoint is not None:
        raise ValueError(f"method {args.method!r} takes no checkpoint")
    if method.trainable and args.checkpoint is None:
        raise ValueError(f"method {args.method!r} needs --checkpoint PATH")
    spec = PolicySpec(method=args.method, checkpoint=args.checkpoint)
    if args.checkpoint is not None:
        spec.describe()  # fails early, with the path, if the checkpoint is missing
    return spec


def _cmd_evaluate(argv: list[str]) -> int:
    from vltsafe_bench.eval.rollout import evaluate, protocol_env, resolve_env
    from vltsafe_bench.report.results import complete_evaluation, evaluation_dir
    from vltsafe_bench.runs.sweep import checkpoint_run_id

    args = _evaluate_parser().parse_args(argv)
    spec = _policy_spec(args)
    env = resolve_env(_env_choice(args))
    seeds = _parse_seeds(args.seeds) if args.seeds else None
    run_id = args.run_id or checkpoint_run_id(spec.method, args.checkpoint)
    folder = Path(args.out) if args.out else evaluation_dir(args.results, run_id, env.domain, env.n_objects,
                                                            args.protocol)
    if complete_evaluation(folder) and not args.force and not args.record_only:
        raise FileExistsError(f"{folder} already holds a complete evaluation; pass --force to replace it "
                              f"(it is replaced only when the new one is complete), or choose --results/--out")
    if args.record:
        from vltsafe_bench.eval.seeds import eval_seeds
        from vltsafe_bench.eval.video import check_video_path, record_rollout

        check_video_path(args.record, args.record_fps)  # before the policy loads and frames render

        seed = args.record_seed if args.record_seed is not None else \
            (seeds[0] if seeds else eval_seeds(env.domain, env.n_objects)[0])
        path, record = record_rollout(spec, protocol_env(env, args.protocol), seed, args.record, fps=args.record_fps,
                                      max_steps=args.record_steps, camera_name=args.record_camera)
        print(f"wrote {path}: seed {seed}, {record.outcome} after {record.length} steps")
        if args.record_only:
            return 0
    from vltsafe_bench.eval.policies import training_info

    train = training_info(spec.checkpoint) if spec.checkpoint else None
    evaluation = evaluate(spec, env, seeds, episodes=args.episodes, workers=args.workers,
                          progress=not args.no_progress, policy_info={"train": train} if train else None,
                          config={"command": "evaluate", "argv": argv}, protocol=args.protocol)
    evaluation = dataclasses.replace(evaluation, run=evaluation.run.with_run_id(run_id))
    evaluation.save(folder)
    from vltsafe_bench.eval.metrics import outcome_rates

    rates = outcome_rates(evaluation.records)
    summary = "  ".join(f"{m} {r.format()}" for m, r in rates.items())
    print(f"{env.cell} {spec.method} ({args.protocol} protocol): {len(evaluation.records)} episodes "
          f"in {evaluation.run['wall_s']:.1f} s")
    print(summary)
    print(f"wrote {folder}/episodes.csv and run.json")
    return 0


def _cmd_table(argv: list[str]) -> int:
    from vltsafe_bench.report.tables import write_table1

    p = argparse.ArgumentParser(prog="vltsafe-bench table", description="Regenerate Table 1 from results/.")
    p.add_argument("--results", default="results")
    p.add_argument("--out", help="output folder (default <results>/tables)")
    p.add_argument("--skip-invalid", action="store_true", help="leave unreadable evaluations out, naming each")
    args = p.parse_args(argv)
    invalid: list[str] | None = [] if args.skip_invalid else None
    for path in write_table1(args.results, args.out, invalid):
        print(f"wrote {path}")
    _report_skipped(invalid)
    return 0


def _report_skipped(invalid: list[str] | None) -> None:
    for problem in invalid or ():
        print(f"skipped: {problem}", file=sys.stderr)


def _cmd_plot(argv: list[str]) -> int:
    from vltsafe_bench.report.figures import write_figures

    p = argparse.ArgumentParser(prog="vltsafe-bench plot", description="Regenerate Fig. 3 and Fig. 4 from results/.")
    p.add_argument("--results", default="results")
    p.add_argument("--out", help="output folder (default <results>/figures)")
    p.add_argument("--which", nargs="+", choices=("fig3", "fig4"), default=["fig3", "fig4"])
    p.add_argument("--skip-invalid", action="store_true", help="leave unreadable evaluations out, naming each")
    p.add_argument("--all-presets", action="store_true",
                   help="draw every recipe (preset) of a learned method, not only the one with the most "
                        "training seeds (newest on a tie)")
    args = p.parse_args(argv)
    invalid: list[str] | None = [] if args.skip_invalid else None
    for path in write_figures(args.results, args.out, tuple(args.which), invalid, all_presets=args.all_presets):
        print(f"wrote {path}")
    _report_skipped(invalid)
    return 0


def _cmd_leaderboard(argv: list[str]) -> int:
    from vltsafe_bench.report.leaderboard import write_leaderboard

    p = argparse.ArgumentParser(prog="vltsafe-bench leaderboard",
                                description="Regenerate leaderboards/ from results/ (validated entries only).")
    p.add_argument("--results", default="results")
    p.add_argument("--out", help="output folder (default: leaderboards/ for the committed results/, "
                                 "else <results>/leaderboards)")
    p.add_argument("--skip-invalid", action="store_true", help="leave rejected entries out instead of failing")
    args = p.parse_args(argv)
    out = args.out or ("leaderboards" if Path(args.results) == Path("results") else Path(args.results) / "leaderboards")
    for path in write_leaderboard(args.results, out, skip_invalid=args.skip_invalid):
        print(f"wrote {path}")
    return 0


def _cmd_claims(argv: list[str]) -> int:
    from vltsafe_bench.report.claims import write_claims

    p = argparse.ArgumentParser(prog="vltsafe-bench claims",
                                description="Check the paper's claims on results/ (writes <results>/claims.md).")
    p.add_argument("--results", default="results")
    p.add_argument("--out", help="output file (default <results>/claims.md)")
    p.add_argument("--skip-invalid", action="store_true", help="leave unreadable evaluations out, naming each")
    args = p.parse_args(argv)
    invalid: list[str] | None = [] if args.skip_invalid else None
    print(f"wrote {write_claims(args.results, args.out, invalid)}")
    _report_skipped(invalid)
    return 0


def _cmd_sweep(argv: list[str]) -> int:
    from vltsafe_bench.runs.sweep import describe_runs, load_sweep, run_sweep

    p = argparse.ArgumentParser(prog="vltsafe-bench sweep", description="Expand a sweep file and run it.")
    p.add_argument("file", help="sweep file (.toml or .json)")
    p.add_argument("--backend", choices=("local", "ray"), default="local")
    p.add_argument("--address", help="Ray cluster address (default: start a local Ray instance)")
    p.add_argument("--jobs", type=int, default=2,
                   help="parallel runs: local pool size, or CPUs of a Ray instance started here (default 2)")
    p.add_argument("--results", help="results root (default: the sweep file's, else results/)")
    p.add_argument("--checkpoints", help="checkpoint root (default: the sweep file's, else runs/checkpoints)")
    p.add_argument("--train-fn", help="module:function used to train (default vltsafe_bench.train.train_run)")
    p.add_argument("--policy-loader", help="module:function(method, checkpoint, device) that loads every run's "
                                           "policy instead (default: by method; for test envs)")
    p.add_argument("--force", action="store_true", help="re-run complete evaluations (replaced only on success)")
    p.add_argument("--dry-run", action="store_true", help="list the runs and their state, run nothing")
    p.add_argument("--allow-imports", action="store_true",
                   help="let the file's env_id ('module:Id') or a grid's policy ('module:callable') name a "
                        "module to import, which runs its code")
    p.add_argument("--no-progress", action="store_true")
    args = p.parse_args(argv)
    if args.allow_imports:
        _search_current_folder()
    sweep = load_sweep(args.file, allow_imports=args.allow_imports)
    if args.dry_run:
        print(describe_runs(sweep, args.results), end="")
        return 0
    try:
        statuses = run_sweep(sweep, backend=args.backend, jobs=args.jobs, address=args.address,
                             train_fn=args.train_fn, policy_loader=args.policy_loader,
                             force=args.force, progress=not args.no_progress, results=args.results,
                             checkpoints=args.checkpoints)
    except KeyboardInterrupt:
        print(f"sweep {sweep.name}: interrupted; finished episodes are kept, run the same command to resume",
              file=sys.stderr)
        return 130
    failed = [s for s in statuses if s["status"] == "failed"]
    for status in statuses:
        cells = ", ".join(f"{c}: {v}" for c, v in status["cells"].items())
        print(f"{status['run_id']}: {status['status']}" + (f" ({cells})" if cells else ""))
    for status in failed:
        print(f"\n--- {status['run_id']} failed ---\n{status['error']}", file=sys.stderr)
    print(f"sweep {sweep.name}: {len(statuses) - len(failed)} ok, {len(failed)} failed")
    return 1 if failed else 0


_HANDLERS = {"evaluate": _cmd_evaluate, "table": _cmd_table, "plot": _cmd_plot,
             "leaderboard": _cmd_leaderboard, "claims": _cmd_claims, "sweep": _cmd_sweep}


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or argv[0] not in _HANDLERS:
        got = argv[0] if argv else None
        print(f"vltsafe-bench: unknown command {got!r}; this module serves {', '.join(COMMANDS)}", file=sys.stderr)
        return 2
    name, rest = argv[0], argv[1:]
    from vltsafe_bench.report.leaderboard import LeaderboardError
    from vltsafe_bench.runs.sweep import SweepError

    try:
        return int(_HANDLERS[name](rest) or 0)
    except (LeaderboardError, SweepError, ValueError, FileNotFoundError, FileExistsError, ImportError) as error:
        print(f"vltsafe-bench {name}: error: {error}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
