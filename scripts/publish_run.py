"""Publish a finished training run: its small records into results/checkpoints/, then evaluations.

    python scripts/publish_run.py runs/vltsafe-cpu-s0 --method vltsafe --cells RandomConst:6,8,10,12
    python scripts/publish_run.py runs/vltsafe-afc-s0 --method vltsafe --cells AllFragileConst:2,4,6,8,10,12,14 \
        --paper-cells AllFragileConst:6

Copies ``best.zip``, ``train.json``, ``config.json``, ``evaluations.json``, ``relabelling.json``
(if the run had relabelling rounds) and the demonstrations' ``dataset.json`` (never the replay
buffer or the demonstration arrays) into
``<results>/checkpoints/<run_id>/``, with ``run_id = <method>-<domain>-N<n>-s<seed>-<preset>``,
then evaluates that ``best.zip`` on the published seeds of each cell into
``<results>/raw/<run_id>/<cell>/``. Cells already evaluated are skipped, so a rerun resumes; a
checkpoint folder that holds another ``best.zip`` is refused. ``--paper-cells`` are evaluated
once more under the paper's protocol (``<cell>-paper`` folders; Table 1 shows them beside ours).
Publishing removes the run's ``<results>/in-progress/<run_id>/``, if any.

    python scripts/publish_run.py runs/vltsafe-cpu-s1 --method vltsafe --in-progress

records a run that is still training: its ``config.json``, ``evaluations.json`` and
``relabelling.json`` so far and the demonstrations' ``dataset.json`` go to
``<results>/in-progress/<run_id>/`` (no policy, nothing evaluated). Its preset is the one of the
method whose recipe fingerprint matches ``config.json`` (``--preset`` names it where none does).
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import shutil
import sys
from pathlib import Path
from typing import Any

from vltsafe_bench.eval.policies import SHIPPED_MANIFEST, recipe_fingerprint, training_info
from vltsafe_bench.eval.protocols import DEFAULT_PROTOCOL
from vltsafe_bench.eval.records import file_sha256
from vltsafe_bench.files import write_bytes_atomic
from vltsafe_bench.methods import method_names
from vltsafe_bench.report.results import complete_evaluation, evaluation_dir
from vltsafe_bench.runs.commands import main as command
from vltsafe_bench.training.presets import load_presets

SMALL_FILES = ("best.zip", "train.json", "config.json", "evaluations.json")
IN_PROGRESS_FILES = ("config.json", "evaluations.json", "relabelling.json")  # those that exist so far


def parse_cells(text: str) -> list[tuple[str, int]]:
    """``"RandomConst:6,8;FixedConst:6"`` -> ``[("RandomConst", 6), ("RandomConst", 8), ("FixedConst", 6)]``."""
    cells = []
    for part in filter(None, text.split(";")):
        domain, _, counts = part.partition(":")
        if not counts:
            raise ValueError(f"cell group {part!r} is not of the form Domain:n,n,...")
        cells += [(domain, int(n)) for n in counts.split(",")]
    return cells


def evaluation_jobs(cells: list[tuple[str, int]], paper_cells: list[tuple[str, int]]) -> list[tuple[str, int, str]]:
    """``(domain, n, protocol)`` of every evaluation to run: each cell under the benchmark's
    protocol, then each paper cell under the paper's."""
    return [(d, n, DEFAULT_PROTOCOL) for d, n in cells] + [(d, n, "paper") for d, n in paper_cells]


def publish(run_dir: Path, method: str, results: Path) -> tuple[str, Path]:
    train = training_info(run_dir / "best.zip")
    if train is None:
        raise ValueError(f"{run_dir} has no train.json: only a finished run can be published")
    run_id = run_name(method, train)
    target = results / "checkpoints" / run_id
    best = target / "best.zip"
    if best.is_file() and file_sha256(best) != file_sha256(run_dir / "best.zip"):
        raise ValueError(f"{target} already holds another best.zip; remove it first if it is to be replaced")
    for name in SMALL_FILES:
        write_bytes_atomic(target / name, (run_dir / name).read_bytes())
    copy_if_present(run_dir / "relabelling.json", target / "relabelling.json")  # runs with relabelling rounds only
    copy_if_present(run_dir / "demonstrations" / "dataset.json", target / "demonstrations.json")
    update_manifest(target.parent)
    shutil.rmtree(results / "in-progress" / run_id, ignore_errors=True)  # superseded by the published run
    return run_id, best


def run_name(method: str, info: dict) -> str:
    """``<method>-<domain>-N<n>-s<seed>-<preset>``: the run id of published and in-progress records."""
    return f"{method}-{info['domain']}-N{info['n_objects']}-s{info['seed']}-{info['preset']}"


def copy_if_present(source: Path, target: Path) -> None:
    if source.is_file():
        write_bytes_atomic(target, source.read_bytes())


def preset_label(method: str, config: dict, preset: str | None = None) -> str:
    """``<preset>-<fingerprint>`` of a run's ``config.json``, as ``training_info`` labels the
    finished run. The preset is ``preset`` or else the one of ``method`` with that fingerprint."""
    fingerprint = recipe_fingerprint(config)
    if preset is None:
        recipes = {name: recipe_fingerprint(json.loads(json.dumps(dataclasses.asdict(train_config))))
                   for name, train_config in load_presets(method).items()}
        matching = [name for name, recipe in recipes.items() if recipe == fingerprint]
        if not matching:
            known = ", ".join(f"{name}-{recipe}" for name, recipe in recipes.items())
            raise ValueError(f"the run's recipe {fingerprint} is none of the {method} presets ({known}); "
                             "name its preset with --preset")
        preset = matching[0]
    return f"{preset}-{fingerprint}"


def record_in_progress(run_dir: Path, method: str, results: Path, preset: str | None = None) -> Path:
    """Copy the small records of a run that is still training into ``<results>/in-progress/<run_id>/``."""
    config_path = run_dir / "config.json"
    if not config_path.is_file():
        raise FileNotFoundError(f"{run_dir} has no config.json: not a training run")
    if (run_dir / "train.json").is_file():
        raise ValueError(f"{run_dir} has finished (it has train.json): publish it instead")
    config = json.loads(config_path.read_text())
    target = results / "in-progress" / run_name(method, {**config, "preset": preset_label(method, config, preset)})
    for name in IN_PROGRESS_FILES:
        copy_if_present(run_dir / name, target / name)
    copy_if_present(run_dir / "demonstrations" / "dataset.json", target / "demonstrations.json")
    return target


def update_manifest(checkpoints: Path) -> Path:
    """Rewrite ``SHA256SUMS`` (sha256sum's format) for every ``*/best.zip`` in ``checkpoints``:
    the list of shipped checkpoints that loading verifies.

    Listing and writing happen under an exclusive lock: two publications side by side would
    otherwise each write the list they saw, and the later one could drop the other's entry."""
    import fcntl

    with open(checkpoints / f".{SHIPPED_MANIFEST}.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)  # released when the file closes
        lines = [f"{file_sha256(path)}  {path.parent.name}/{path.name}"
                 for path in sorted(checkpoints.glob("*/best.zip"))]
        return write_bytes_atomic(checkpoints / SHIPPED_MANIFEST, ("\n".join(lines) + "\n").encode())


def learning_times(history: list[dict], level: float = 0.5) -> dict[str, Any]:
    """Run wall time (s) of the first check reaching SafeSucc ``level`` (None if none did) and of
    the best check (the one ``best.zip`` holds: highest SafeSucc, the earlier on a tie)."""
    reached = [h["wall_seconds"] for h in history if h["rates"].get("success", 0.0) >= level]
    best = max(history, key=lambda h: (h["rates"].get("success", 0.0), -h["step"]))
    return {"time_to_level": reached[0] if reached else None, "time_to_best": best["wall_seconds"],
            "best_safe_succ": best["rates"].get("success", 0.0), "best_step": best["step"]}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("run_dir", type=Path)
    parser.add_argument("--method", required=True, choices=method_names(trainable=True, builtin=True))
    parser.add_argument("--cells", help="e.g. 'RandomConst:6,8,10,12;FixedConst:6' (required unless --in-progress)")
    parser.add_argument("--paper-cells", default="", help="cells to evaluate also under the paper's protocol, "
                        "same form as --cells (e.g. 'AllFragileConst:6')")
    parser.add_argument("--results", type=Path, default=Path("results"))
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--no-progress", action="store_true")
    parser.add_argument("--in-progress", action="store_true",
                        help="record a run that is still training into <results>/in-progress/; evaluate nothing")
    parser.add_argument("--preset", help="with --in-progress: the run's preset, where its recipe matches none")
    args = parser.parse_args(argv)
    if args.in_progress:
        try:
            target = record_in_progress(args.run_dir, args.method, args.results, args.preset)
        except (ValueError, FileNotFoundError) as error:
            print(f"publish_run: {error}", file=sys.stderr)
            return 2
        print(f"recorded {args.run_dir} in {target}")
        return 0
    if not args.cells:
        parser.error("--cells is required to publish a finished run")
    try:
        jobs = evaluation_jobs(parse_cells(args.cells), parse_cells(args.paper_cells))
        run_id, best = publish(args.run_dir, args.method, args.results)
    except (ValueError, FileNotFoundError) as error:
        print(f"publish_run: {error}", file=sys.stderr)
        return 2
    print(f"published {args.run_dir} as {best.parent}")
    times = learning_times(json.loads((best.parent / "evaluations.json").read_text()))
    to_half = "not reached" if times["time_to_level"] is None else f"{times['time_to_level'] / 60:.0f} min"
    print(f"checks: SafeSucc 50 % {to_half}; best {100 * times['best_safe_succ']:.0f} % at step "
          f"{times['best_step']:,}, {times['time_to_best'] / 60:.0f} min of run wall time")
    for domain, n, protocol in jobs:
        if complete_evaluation(evaluation_dir(args.results, run_id, domain, n, protocol)):
            print(f"{run_id} {domain}-N{n} ({protocol} protocol): already evaluated")
            continue
        code = command(["evaluate", "--method", args.method, "--checkpoint", str(best), "--domain", domain,
                        "--n-objects", str(n), "--protocol", protocol, "--results", str(args.results),
                        "--run-id", run_id, "--workers", str(args.workers),
                        *(["--no-progress"] if args.no_progress else [])])
        if code:
            return code
    return 0


if __name__ == "__main__":
    sys.exit(main())
