"""``vltsafe-bench specify``: choose constraint types and a goal for one scene, or score a
specifier on the published scenes.

Examples::

    vltsafe-bench specify --env VLTSafe/FixedConst-N6-v0 --seed 60600000
    vltsafe-bench specify --env VLTSafe/RandomConst-N6-v0 --seed 7 --backend vlm \\
        --save-image scene.png
    vltsafe-bench specify --image scene.png --objects porcelain_mug toy_sheep salad_bowl
    vltsafe-bench specify --evaluate --backend offline --method scripted --out report.json

The VLM backend reads its model, base URL and API key from ``--model`` / ``--base-url`` or from
``VLTSAFE_VLM_MODEL``, ``OPENAI_BASE_URL`` (or ``VLTSAFE_VLM_BASE_URL``) and ``OPENAI_API_KEY``
(or ``VLTSAFE_VLM_API_KEY``); the key is deliberately not a command-line option, so that it does
not end up in shell history or process lists.
"""
from __future__ import annotations

import argparse
import json
import sys
import warnings

import numpy as np

from .factory import BACKENDS, make_specifier
from .result import SpecifierError, SpecifierWarning, printable
from .scene import DEFAULT_TASK, SceneDescription, describe_scene, reset_scene

__all__ = ["main"]


def _parser() -> argparse.ArgumentParser:
    from vltsafe_bench.arguments import Renamed
    from vltsafe_bench.methods import method_names

    p = argparse.ArgumentParser(
        prog="vltsafe-bench specify",
        description="Choose each object's constraint type and the goal region for a scene.")
    where = p.add_argument_group("scene (one of)")
    where.add_argument("--env", "--env-id", dest="env_id", action=Renamed, deprecated=["--env-id"],
                       help="registered env id, e.g. VLTSafe/FixedConst-N6-v0")
    where.add_argument("--seed", type=int,
                       help="reset seed; the scene is the seed's pinned scene (reset_scene), "
                            "the one --evaluate scores")
    where.add_argument("--image", help="a PNG/JPEG picture of a scene (with --objects)")
    where.add_argument("--objects", nargs="+", metavar="NAME", help="object names in the image")
    where.add_argument("--evaluate", action="store_true",
                       help="score the backend on the published scenes (accuracy, confusion)")
    p.add_argument("--backend", choices=BACKENDS, default="offline")
    p.add_argument("--task", default=DEFAULT_TASK, help="task text given to the specifier")
    p.add_argument("--camera-note", default="",
                   help="with --image: how the picture relates to the robot and the goals")
    p.add_argument("--json", action="store_true", help="print the answer as JSON")
    p.add_argument("--save-image", metavar="PATH", help="save the rendered env image (PNG)")
    p.add_argument("--limit", type=int, help="with --evaluate: only the first N scenes")
    p.add_argument("--envs", "--env-ids", dest="env_ids", nargs="+", metavar="ID", action=Renamed,
                   deprecated=["--env-ids"],
                   help="with --evaluate: only the scenes of these env ids")
    p.add_argument("--method", "--policy", dest="policy", metavar="METHOD", action=Renamed, deprecated=["--policy"],
                   help="with --evaluate: also run paired episodes with this policy "
                        f"({', '.join(method_names())}; see vltsafe_bench.methods)")
    p.add_argument("--checkpoint", help="with --method: the learned policy's checkpoint")
    p.add_argument("--out", "--output", dest="output", metavar="PATH", action=Renamed, deprecated=["--output"],
                   help="with --evaluate: write the JSON report here")
    vlm = p.add_argument_group("vlm backend")
    from .vlm import DEFAULT_MODEL  # numpy only; openai and pydantic are imported on first use

    vlm.add_argument("--model", help=f"model name (default: $VLTSAFE_VLM_MODEL, else {DEFAULT_MODEL})")
    vlm.add_argument("--base-url", help="OpenAI-compatible base URL (default: $OPENAI_BASE_URL)")
    vlm.add_argument("--timeout", type=float, default=60.0,
                     help="seconds for the whole VLM call, retries included (a deadline)")
    vlm.add_argument("--retries", type=int, default=2,
                     help="requests after a failed one (network error, HTTP 408/409/429/5xx, "
                          "invalid answer); 0 sends one request")
    vlm.add_argument("--fallback", action="store_true",
                     help="on VLM failure, answer with the offline lexicon and warn")
    vlm.add_argument("--dry-run", action="store_true",
                     help="print the request (prompts and schema, image elided) and exit")
    return p


def _load_image(path: str) -> np.ndarray:
    from PIL import Image

    with Image.open(path) as img:
        return np.asarray(img.convert("RGB"), dtype=np.uint8)


def _env_scene(env_id: str, seed: int, render: bool, task: str,
               save_image: str | None) -> SceneDescription:
    import gymnasium as gym

    env = gym.make(env_id, render_mode="rgb_array" if render else None)
    try:
        obs, info, _ = reset_scene(env, seed)
        scene = describe_scene(env, info, obs, task=task, render=render)
    finally:
        env.close()
    if save_image and scene.image is not None:
        from PIL import Image

        from vltsafe_bench.files import write_file_atomic

        write_file_atomic(save_image, Image.fromarray(scene.image).save)  # the format from the suffix
        print(f"saved the scene image to {save_image}", file=sys.stderr)
    return scene


def _specifier(args):
    if args.backend == "vlm":
        return make_specifier("vlm", model=args.model, base_url=args.base_url,
                              timeout=args.timeout, max_retries=args.retries,
                              fallback=args.fallback)
    return make_specifier(args.backend)


def _print_request(specifier, scene) -> None:
    request = specifier.build_request(scene)
    for message in request["messages"]:
        if isinstance(message["content"], list):
            for part in message["content"]:
                if part["type"] == "image_url":
                    url = part["image_url"]["url"]
                    part["image_url"]["url"] = url[:40] + f"... ({len(url)} characters)"
    print(json.dumps(request, indent=2))


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv and argv[0] == "specify":
        argv = argv[1:]
    parser = _parser()
    args = parser.parse_args(argv)
    modes = [bool(args.env_id or args.seed is not None), bool(args.image or args.objects),
             args.evaluate]
    if sum(modes) != 1:
        parser.error("give either --env and --seed, or --image and --objects, or --evaluate")
    if modes[0] and (args.env_id is None or args.seed is None):
        parser.error("--env and --seed go together")
    if modes[1] and (args.image is None or not args.objects):
        parser.error("--image and --objects go together")
    if modes[1] and args.backend == "oracle":
        parser.error("the oracle needs an env scene (--env/--seed): an image has no truth")
    if not args.evaluate and (args.policy or args.output or args.limit or args.env_ids):
        parser.error("--method, --out, --limit and --envs go with --evaluate")
    if args.dry_run and args.backend != "vlm":
        parser.error("--dry-run shows the VLM request; use it with --backend vlm")

    # Warnings are part of the printed answer here (its "warning:" lines), so do not repeat them.
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", SpecifierWarning)
        return _run(args, modes)


def _run(args, modes) -> int:
    try:
        specifier = _specifier(args)
        if args.evaluate:
            from .evaluation import evaluate_specifier, load_scenes

            scenes = load_scenes(env_ids=args.env_ids)
            scenes = scenes[:args.limit] if args.limit else scenes
            policy = None
            if args.policy:
                from vltsafe_bench.eval.policies import load_policy

                policy = load_policy(args.policy, args.checkpoint)
            report = evaluate_specifier(specifier, policy, scenes=scenes)
            if args.output:
                from vltsafe_bench.files import write_text_atomic

                write_text_atomic(args.output, json.dumps(report.as_dict(), indent=1) + "\n")
            print(json.dumps(report.as_dict(), indent=2) if args.json else report.format_report())
            return 0
        if modes[0]:
            scene = _env_scene(args.env_id, args.seed, specifier.needs_image or
                               bool(args.save_image), args.task, args.save_image)
        else:
            scene = SceneDescription(tuple(args.objects), task=args.task,
                                     image=_load_image(args.image), camera_note=args.camera_note)
        if args.dry_run:
            _print_request(specifier, scene)
            return 0
        result = specifier.specify(scene)
    except SpecifierError as err:
        print(f"vltsafe-bench specify: {printable(str(err))}", file=sys.stderr)
        return 1
    except (ValueError, OSError) as err:
        print(f"vltsafe-bench specify: {printable(str(err))}", file=sys.stderr)
        return 2
    if args.json:
        print(json.dumps(result.as_dict(), indent=2))
    else:
        print(result.format_table())
        if scene.truth is not None and args.backend != "oracle":
            agree = sum(c == t for c, t in zip(result.constraint_types,
                                               scene.truth.constraint_types))
            print(f"truth: {agree}/{len(result.constraint_types)} types agree; true goal "
                  f"{scene.truth.target}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
