"""Where a policy's object failures happen: in the pull-out, on the table, or with the box lifted.

    python scripts/diagnose_failures.py results/checkpoints/<run>/best.zip [--scenes 40]
    python scripts/diagnose_failures.py --method planner --demonstrator --scenes 200 --first 780000

The policy runs whole episodes on training-range scenes (reset seeds ``--first`` onwards, never
the published bank). Each object failure is put in a phase by the state before its last step:
``pull-out`` while the bottom box is still under the top box, else ``lifted`` with the box's
centre above ``LIFTED_Z``, else ``table``. Printed: the outcomes, then per phase the failures
and the objects they hit, then one line per failed episode (seed, outcome, step, box height; for
an object failure also the object and the box's gaps to it, beside and above, in the state before).
A failed episode whose last state leaves the planner no way into the goal region (no grid cell
of its field, within the arm's reach, has a path there: with its margins, the part of the region
that the box can reach is taken by objects it may not touch, or by the fallen top box) is marked
``goal out of reach`` and counted. It is the planner's view: a policy that passes closer than the
planner's margins, or that left the top box elsewhere, may still get in.

``--demonstrator`` (with ``--method planner``) rolls the planner with the settings of the ``cpu``
recipes' demonstrator (``DEMO_SEEDED['demo_options']``): how much its learners can copy.
``--set NAME=VALUE`` (repeatable, with ``--demonstrator``) changes one of those settings or adds
another ``PlannerConfig`` field, to see what a demonstrator variant would solve before a recipe
is trained on it:

    python scripts/diagnose_failures.py --method planner --demonstrator --set hover_height=0.123 \
        --scenes 200 --first 780000
"""
from __future__ import annotations

import argparse
import sys
from collections import Counter

import numpy as np

LIFTED_Z = 0.045
"""Box-centre height (m) above which the box counts as lifted (it rests on the table at 0.03)."""
PHASES = ("pull-out", "table", "lifted")


def phase_of(under_top_box: bool, box_z: float) -> str:
    """The phase of a state: the pull-out while the box is under the top box, then by its height."""
    if under_top_box:
        return "pull-out"
    return "lifted" if box_z > LIFTED_Z else "table"


def gaps_to_object(box, box_half, obj, obj_half) -> tuple[float, float]:
    """How far (m) the box's footprint is from the object's (0 where they overlap), and how high the
    box's lowest point is above the object's top (negative: below it). Boxes are axis-aligned."""
    apart = np.maximum(np.abs(np.asarray(box[:2]) - obj[:2]) - box_half[:2] - obj_half[:2], 0.0)
    return float(np.hypot(*apart)), float((box[2] - box_half[2]) - (obj[2] + obj_half[2]))


def demonstrator_options(base: tuple, assignments: list[str]) -> tuple:
    """``base`` (pairs of ``PlannerConfig`` field and value) with each ``NAME=VALUE`` of
    ``assignments`` put in: replacing the pair of that name, or added after the others. A value
    is a number, or ``true`` / ``false`` for a switch."""
    options = dict(base)
    for assignment in assignments:
        name, _, value = assignment.partition("=")
        switch = {"true": True, "false": False}.get(value.strip().lower())
        try:
            number = float(value) if switch is None else switch
        except ValueError:
            number = None
        if not name.strip() or number is None:
            raise ValueError(f"--set takes NAME=VALUE with a number or true/false, got {assignment!r}")
        options[name.strip()] = number
    return tuple(options.items())


def goal_out_of_reach(scene) -> bool:
    """True where no cell of the planner's field (with its margins, and the top box where it lies)
    has a path to the goal region: for the planner, the part of it that the box can reach is blocked."""
    from vltsafe_bench.planner.field import scene_field

    field, _ = scene_field(scene, include_top_box=True)
    return not bool(np.isfinite(field.cost).any())


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("checkpoint", nargs="?", help="the policy's checkpoint (none for the planner and scripted)")
    parser.add_argument("--method", default="vltsafe")
    parser.add_argument("--env", default="VLTSafe/AllFragileConst-N6-v0")
    parser.add_argument("--scenes", type=int, default=40)
    parser.add_argument("--first", type=int, default=700_000, help="first reset seed (training range)")
    parser.add_argument("--demonstrator", action="store_true",
                        help="with --method planner: the planner with the cpu recipes' demonstrator settings")
    parser.add_argument("--set", action="append", default=[], metavar="NAME=VALUE",
                        help="with --demonstrator: a planner setting in place of the recipes' (repeatable)")
    args = parser.parse_args(argv)
    if args.demonstrator and args.method != "planner":
        parser.error(f"--demonstrator needs --method planner, got --method {args.method}")
    if args.set and not args.demonstrator:
        parser.error(f"--set changes the demonstrator's settings: it needs --demonstrator, got --set {args.set[0]}")

    import gymnasium as gym
    import torch

    from vltsafe_bench.eval.policies import load_policy
    from vltsafe_bench.eval.seeds import assert_not_training_seed
    from vltsafe_bench.planner.config import DEFAULT_CONFIG
    from vltsafe_bench.planner.scene import scene_from_tokens, under_top_box

    assert_not_training_seed(args.first + args.scenes - 1)
    torch.set_num_threads(1)
    if args.demonstrator:
        from vltsafe_bench.demonstrations import make_demonstrator
        from vltsafe_bench.training.config import DEMO_SEEDED

        try:
            options = demonstrator_options(DEMO_SEEDED["demo_options"], args.set)
            policy = make_demonstrator("planner", options)
        except ValueError as error:
            parser.error(str(error))
        if args.set:
            print(f"demonstrator settings: {dict(options)}")
    else:
        policy = load_policy(args.method, args.checkpoint)
    env = gym.make(args.env)
    outcomes: Counter[str] = Counter()
    hits: dict[str, Counter[str]] = {phase: Counter() for phase in PHASES}
    lines, out_of_reach = [], 0
    for seed in range(args.first, args.first + args.scenes):
        obs, _ = env.reset(seed=seed)
        steps = 0
        while True:
            before = obs
            action, _ = policy.predict(obs, deterministic=True)
            obs, _, terminated, truncated, info = env.step(action)
            steps += 1
            if terminated or truncated:
                break
        outcome = str(info["outcome"])
        outcomes[outcome] += 1
        if outcome == "success":
            continue
        scene = scene_from_tokens(before["tokens"], before["token_mask"])
        phase = phase_of(under_top_box(scene, DEFAULT_CONFIG.pull_clearance), float(scene.box[2]))
        if outcome == "object_fail":
            hits[phase][str(info.get("violated", ""))] += 1
        line = f"seed {seed}: {outcome:12s} step {steps:3d}  box at {scene.box[2]:.3f} m  ({phase})"
        names = list(info["object_names"])
        if outcome == "object_fail" and info.get("violated") in names:
            i = names.index(info["violated"])  # the scene's clutter rows are in the names' slot order
            beside, above = gaps_to_object(scene.box, scene.box_half, scene.objects[i], scene.object_half[i])
            line += f"  {info['violated']}: {beside:.3f} m beside, {above:+.3f} m above its top"
        if goal_out_of_reach(scene_from_tokens(obs["tokens"], obs["token_mask"])):
            out_of_reach += 1
            line += "  goal out of reach"
        lines.append(line)
    env.close()
    print(f"{args.env}, {args.scenes} scenes from seed {args.first}: " +
          ", ".join(f"{name} {count}" for name, count in sorted(outcomes.items())))
    for phase in PHASES:
        objects = ", ".join(f"{name} {count}" for name, count in hits[phase].most_common())
        print(f"object failures, {phase}: {sum(hits[phase].values())}" + (f" ({objects})" if objects else ""))
    print(f"failures that end with the goal out of reach: {out_of_reach}")
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main())
