"""The SB3 callbacks of a training run: periodic outcome checks (and ``best.zip``), pre-training
on demonstrations, checkpoints, an early stop, torch threads and a progress bar; and the
actor-saturation report the checks log.
"""
from __future__ import annotations

import json
import math
import sys
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any, cast

from stable_baselines3.common.callbacks import BaseCallback

from vltsafe_bench.files import write_json_atomic
from vltsafe_bench.training.checkpoints import CHECKPOINT_DIR, save_checkpoint, save_model

if TYPE_CHECKING:
    from vltsafe_bench.algos import ReachAvoidDDPG
    from vltsafe_bench.training.config import TrainConfig

__all__ = ["METRIC_NAMES", "RELABELLING_FILE", "CLONING_CHUNK",
           "SATURATED_SHARE", "actor_snapshot", "saturation_report", "saturation_warning", "RunClock",
           "OutcomeEvalCallback", "DemonstrationCallback", "CheckpointCallback", "StopAtCallback", "ThreadsCallback",
           "ProgressBarCallback", "progress_line"]

METRIC_NAMES = {"success": "safe_succ", "stack_fail": "stack_fail", "object_fail": "obj_fail"}
"""TensorBoard names of the paper's metrics (SafeSucc, StackFail, ObjFail); other outcomes keep theirs."""


RELABELLING_FILE = "relabelling.json"
"""The relabelling rounds of a run, one entry per round (``training.dagger.RoundResult`` and the
run's wall time at its end)."""
ROUNDS_DIR = "rounds"
"""Folder of a run (beside ``checkpoint/``) that keeps the model after each relabelling round,
``round-01.zip`` on: what ``dagger_average_rounds`` averages, and what
``scripts/check_scenes.py`` can compare round by round."""


def round_model_path(out_dir: Path, round_number: int) -> Path:
    """Where the model after relabelling round ``round_number`` (from 1) is kept."""
    return out_dir / ROUNDS_DIR / f"round-{round_number:02d}.zip"


CLONING_CHUNK = 2_500
"""Cloning steps between the pre-training's progress lines and checkpoints (20 k steps of the
transformer ``cpu`` presets take about 27 minutes on one core; a chunk about 3)."""

SATURATED_SHARE = 0.9
"""An actor with at least this share of its action entries at ±1 is reported as saturated."""


def actor_snapshot(model):
    """A CPU copy of the model's actor (an SB3 policy with ``predict``), without its optimizer:
    what the periodic checks send to their workers."""
    import copy

    optimizer, model.actor.optimizer = model.actor.optimizer, None
    try:
        actor = copy.deepcopy(model.actor)
    finally:
        model.actor.optimizer = optimizer
    actor.set_training_mode(False)
    return actor.to("cpu")


def saturation_report(model, batch_size: int = 1024) -> dict[str, Any]:
    """The actor's saturation on states from its replay buffer (or its demonstrations before it
    has any): ``share_at_bound``, pre-tanh magnitudes and ``saturated`` (share ≥ SATURATED_SHARE)."""
    buffer = model.replay_buffer if model.replay_buffer.size() > 0 else model.demo_buffer
    if buffer is None or buffer.size() == 0:
        return {}
    stats = model.saturation(buffer.sample(batch_size).observations)
    return {**stats, "saturated": stats["share_at_bound"] >= SATURATED_SHARE}


def saturation_warning(step: int, report: dict[str, Any]) -> str:
    return (f"warning: the actor is saturated at step {step:,}: {100 * report['share_at_bound']:.0f}% of its "
            f"action entries are at ±1 (mean |pre-tanh| {report['preactivation_abs_mean']:.1f}); tanh's gradient "
            f"vanishes there, so the actor has almost stopped learning")


class RunClock:
    """Wall time of a run across sessions: the time recorded at its checkpoint plus this session's."""

    def __init__(self, before: float = 0.0):
        self.before, self.start = float(before), time.perf_counter()

    def seconds(self) -> float:
        return self.before + time.perf_counter() - self.start


class OutcomeEvalCallback(BaseCallback):
    """Every ``every`` env steps (and at the start when ``at_start``): a periodic check of
    ``checker.episodes`` episodes on worker processes. Logs ``eval/safe_succ``,
    ``eval/stack_fail``, ``eval/obj_fail`` (and the other outcomes), the actor's saturation,
    appends to ``evaluations.json`` (rates, Wilson intervals, env step, run wall time) and keeps
    ``best.zip``.

    Rule for ``best.zip``: the check with the highest SafeSucc; a tie keeps the earlier one. All
    checks have the same episodes, so this is also the highest Wilson lower bound. Choosing the
    best of several checks is optimistic by a few points, which is why a policy's score is its
    evaluation on the published seeds, never its best check."""

    def __init__(self, checker, every: int, out_dir: Path, clock: RunClock, at_start: bool = False):
        super().__init__()
        self.checker, self.every, self.out_dir, self.clock, self.at_start = checker, every, out_dir, clock, at_start
        self.path = out_dir / "evaluations.json"
        self.history: list[dict] = []
        self.next_at = every

    def _on_training_start(self) -> None:
        # On resume, keep the evaluations up to the checkpoint; later ones are redone.
        if self.path.is_file():
            self.history = [h for h in json.loads(self.path.read_text()) if h["step"] <= self.num_timesteps]
        self.next_at = (self.history[-1]["step"] if self.history else 0) + self.every
        if self.at_start and not self.history:
            self.run_check()

    def run_check(self) -> dict[str, Any]:
        start = time.perf_counter()
        result = self.checker.check(actor_snapshot(self.model))
        result.update(step=int(self.num_timesteps), seconds=time.perf_counter() - start,
                      wall_seconds=self.clock.seconds(), saturation=saturation_report(self.model))
        for outcome, rate in result["rates"].items():
            self.logger.record(f"eval/{METRIC_NAMES.get(outcome, outcome)}", rate)
        self.logger.record("eval/mean_length", result["mean_length"])
        self.logger.record("eval/actions_at_bound", result["actions_at_bound"])
        if result["saturation"]:
            self.logger.record("eval/actor_saturated", float(result["saturation"]["saturated"]))
            if result["saturation"]["saturated"]:
                print(saturation_warning(self.num_timesteps, result["saturation"]), file=sys.stderr, flush=True)
        best = max((h["rates"].get("success", 0.0) for h in self.history), default=-1.0)
        self.history.append(result)
        write_json_atomic(self.path, self.history)
        if result["rates"].get("success", 0.0) > best:
            save_model(self.model, self.out_dir / "best.zip")
        if self.num_timesteps == 0:  # a check before any env step has no rollout to be logged with
            self.logger.dump(0)
        return result

    def _on_step(self) -> bool:
        if self.every and self.num_timesteps >= self.next_at:
            self.next_at += self.every
            self.run_check()
        return True


class DemonstrationCallback(BaseCallback):
    """Before the first env step of a fresh run, the pre-training stages: behaviour cloning of the
    demonstrations, the relabelling rounds (:mod:`vltsafe_bench.training.dagger`) and the critic's
    pre-training. A checkpoint follows every chunk of the cloning, every round and the critic,
    and records the stages done in its ``state.json``, so that a resume goes on where they
    stopped and never repeats one. Each round's result is appended to ``<out>/relabelling.json``.

    :param state: the ``state.json`` of the checkpoint the run resumes from (``{}`` for a fresh
        run). A checkpoint without a ``pretraining`` record was written after all pre-training.
    :param expert: the relabelling rounds' demonstrator (``None``: ``config.demo_method`` with
        ``config.demo_options``).
    """

    def __init__(self, config: TrainConfig, checkpoint_dir: Path, clock: RunClock, state: dict | None = None,
                 expert=None):
        super().__init__()
        self.config, self.checkpoint_dir, self.clock, self.expert = config, checkpoint_dir, clock, expert
        state = state or {}
        self.progress: dict[str, Any] = dict(state.get("pretraining", {"done": bool(state)}))

    def _save(self, model) -> None:
        save_checkpoint(model, self.checkpoint_dir, self.clock.seconds(), pretraining=dict(self.progress))

    def _on_training_start(self) -> None:
        if self.num_timesteps > 0 or self.progress.get("done"):
            return
        config, model = self.config, cast("ReachAvoidDDPG", self.model)
        rate = config.pretrain_learning_rate or config.learning_rate
        for optimizer in (model.actor.optimizer, model.critic.optimizer):
            for group in optimizer.param_groups:
                group["lr"] = rate  # train() sets the schedule's rate again on its first call
        batch = config.pretrain_batch_size or config.batch_size
        if not self.progress.get("cloned"):
            self._clone(model, batch)
            self.progress.update(cloned=True, dagger_rounds=0)
            if config.dagger_rounds:
                self._save(model)
        if self.progress.get("dagger_rounds", 0) < config.dagger_rounds:
            self._relabel(model, batch)
        if config.dagger_average_rounds:
            self._average_rounds(model)
        start = time.perf_counter()
        losses = model.pretrain_critic(config.critic_pretrain_steps, batch)
        print(f"pre-trained the critic: {config.critic_pretrain_steps} steps in {time.perf_counter() - start:.0f} s "
              f"({_losses(losses)})", file=sys.stderr, flush=True)
        self.progress["done"] = True
        self._save(model)

    def _clone(self, model, batch_size: int) -> None:
        """The cloning stage in chunks of :data:`CLONING_CHUNK` steps, each reported on stderr and
        followed by a checkpoint (cheap: the replay buffer is still empty), so that an interrupted
        run resumes at its last chunk instead of cloning from the start."""
        total, done = self.config.bc_pretrain_steps, int(self.progress.get("cloning_steps", 0))
        start = time.perf_counter()
        while done < total:
            steps = min(CLONING_CHUNK, total - done)
            losses = model.pretrain_actor(steps, batch_size)
            done += steps
            self.progress["cloning_steps"] = done
            print(f"cloning the demonstrations: {done}/{total} steps, {time.perf_counter() - start:.0f} s "
                  f"({_losses(losses)})", file=sys.stderr, flush=True)
            if done < total:
                self._save(model)

    def _relabel(self, model, batch_size: int) -> None:
        import dataclasses

        import gymnasium as gym
        import numpy as np

        from vltsafe_bench.demonstrations import make_demonstrator
        from vltsafe_bench.training.dagger import ROLLOUT_ENVS, dagger_round, dagger_seeds, round_seeds

        config = self.config
        record_path = self.checkpoint_dir.parent / RELABELLING_FILE
        done = self.progress["dagger_rounds"]
        history = json.loads(record_path.read_text())[:done] if record_path.is_file() else []
        expert = self.expert or make_demonstrator(config.demo_method, config.labeller_options())
        seeds = dagger_seeds(config.seed, config.dagger_rounds, config.dagger_episodes)
        envs = [gym.make(config.resolved_env_id()) for _ in range(min(ROLLOUT_ENVS, config.dagger_episodes))]
        try:
            for index in range(done, config.dagger_rounds):
                start = time.perf_counter()
                retries = list(history[-1].get("failed_fresh", ())) if history else []
                round_seed_list, retried = round_seeds(seeds[index], retries, config.dagger_retry_share)
                result = dagger_round(model, envs, expert, index, round_seed_list, config.dagger_cloning_steps,
                                      batch_size, config.dagger_demo_share, config.dagger_noise,
                                      np.random.default_rng([config.seed, index]), retried,
                                      config.dagger_success_labels)
                print(f"relabelling round {index + 1}/{config.dagger_rounds}: SafeSucc "
                      f"{100 * result.success_rate:.1f}% of {result.episodes} rollouts ({result.retried} retried), "
                      f"{result.states} labelled states, cloning loss {result.cloning_loss:.4g}, "
                      f"{time.perf_counter() - start:.0f} s",
                      file=sys.stderr, flush=True)
                model.logger.record("pretrain/dagger_success", result.success_rate)
                model.logger.record("pretrain/dagger_cloning_loss", result.cloning_loss)
                model.logger.dump(index + 1)
                history.append({**dataclasses.asdict(result), "wall_seconds": self.clock.seconds()})
                write_json_atomic(record_path, history)
                # kept before the checkpoint that counts the round done, so a resume finds it
                (self.checkpoint_dir.parent / ROUNDS_DIR).mkdir(exist_ok=True)
                save_model(model, round_model_path(self.checkpoint_dir.parent, index + 1))
                self.progress["dagger_rounds"] = index + 1
                self._save(model)
        finally:
            for env in envs:
                env.close()

    def _average_rounds(self, model) -> None:
        """Replace the actor (and its target) by the mean of the kept actors of the last
        ``dagger_average_rounds`` rounds. It reads only the rounds' files, so a resume that
        repeats it gets the same actor."""
        from stable_baselines3.common.save_util import load_from_zip_file

        from vltsafe_bench.training.dagger import mean_parameters

        last, count = self.config.dagger_rounds, self.config.dagger_average_rounds
        paths = [round_model_path(self.checkpoint_dir.parent, number) for number in range(last - count + 1, last + 1)]
        missing = [str(path) for path in paths if not path.is_file()]
        if missing:
            raise FileNotFoundError(f"dagger_average_rounds={count} needs the models of rounds {last - count + 1}-"
                                    f"{last}, but {', '.join(missing)} are missing")
        actors = []
        for path in paths:
            _, params, _ = load_from_zip_file(path, device=model.device)
            policy = cast("dict[str, Any]", params["policy"])  # the policy's state dict
            actors.append({key[len("actor."):]: value for key, value in policy.items() if key.startswith("actor.")})
        mean = mean_parameters(actors)
        model.actor.load_state_dict(mean)
        model.actor_target.load_state_dict(mean)
        print(f"the actor leaving the rounds: the mean of rounds {last - count + 1}-{last}", file=sys.stderr,
              flush=True)

    def _on_step(self) -> bool:
        return True


def _losses(losses: dict[str, float]) -> str:
    return ", ".join(f"{k} {v:.4g}" for k, v in sorted(losses.items()))


class CheckpointCallback(BaseCallback):
    """Every ``every`` steps, at the start of a rollout (when the buffer, the counters and the
    optimizers agree: the previous rollout's updates are done), save everything ``--resume``
    needs into ``checkpoint/`` as one unit (:func:`save_checkpoint`)."""

    def __init__(self, out_dir: Path, every: int, clock: RunClock):
        super().__init__()
        self.dir, self.every, self.clock = out_dir / CHECKPOINT_DIR, every, clock
        self.last = 0  # env steps at the last checkpoint (set when training starts)

    def _on_training_start(self) -> None:
        self.last = self.num_timesteps

    def _on_rollout_start(self) -> None:
        if self.every and self.num_timesteps - self.last >= self.every:
            save_checkpoint(self.model, self.dir, self.clock.seconds())
            self.last = self.num_timesteps

    def _on_step(self) -> bool:
        return True


class StopAtCallback(BaseCallback):
    """Ends ``learn()`` once ``stop_at`` env steps are done (see ``train``'s ``stop_at``)."""

    def __init__(self, stop_at: int):
        super().__init__()
        self.stop_at = stop_at

    def _on_step(self) -> bool:
        return self.num_timesteps < self.stop_at


class ThreadsCallback(BaseCallback):
    """One torch thread while collecting (batch-1 forward passes), ``n_threads`` for updates.

    Also ``n_threads`` from the start of training: the demonstration pre-training runs in the
    callbacks' ``on_training_start``, before the first rollout, and with torch's default of one
    thread per core two runs side by side cloned about 3x slower (measured). It must come first in
    the callback list."""

    def __init__(self, n_threads: int):
        super().__init__()
        self.n_threads = n_threads

    def _on_training_start(self) -> None:
        import torch

        torch.set_num_threads(self.n_threads)

    def _on_rollout_start(self) -> None:
        import torch

        torch.set_num_threads(1)

    def _on_rollout_end(self) -> None:
        import torch

        torch.set_num_threads(self.n_threads)

    def _on_step(self) -> bool:
        return True


def progress_line(done: int, total: int, seconds: float, steps_this_process: int) -> str:
    """``"train: 25,000/250,000 steps (10%), 38.2 steps/s, 1h39m left"`` (rate of this process)."""
    rate = steps_this_process / seconds if seconds > 0 else 0.0
    left = f"{_hours_minutes((total - done) / rate)} left" if rate > 0 else "time left unknown"
    return f"train: {done:,}/{total:,} steps ({100 * done / total:.0f}%), {rate:.1f} steps/s, {left}"


def _hours_minutes(seconds: float) -> str:
    minutes = int(round(seconds / 60))
    return f"{minutes // 60}h{minutes % 60:02d}m"


class ProgressBarCallback(BaseCallback):
    """tqdm bar over env steps (SB3's own bar needs ``rich``). Without a terminal (a run in the
    background with its output in a log file) it prints a plain line every ``lines_every`` steps
    instead: steps done, rate since the start of this process, and the time left at that rate."""

    def __init__(self, total: int, lines_every: int = 5_000):
        super().__init__()
        self.total, self.lines_every = total, lines_every
        self.bar: Any = None  # the tqdm bar, made when training starts
        self._next_line: float = 0
        self._start = (0.0, 0)

    def _on_training_start(self) -> None:
        from tqdm import tqdm

        interactive = sys.stderr.isatty()
        self.bar = tqdm(total=self.total, initial=self.num_timesteps, unit="step", dynamic_ncols=True,
                        disable=not interactive)
        self._start = (time.perf_counter(), self.num_timesteps)
        self._next_line = math.inf if interactive else (self.num_timesteps // self.lines_every + 1) * self.lines_every

    def _on_step(self) -> bool:
        self.bar.update(self.num_timesteps - self.bar.n)
        if self.num_timesteps >= self._next_line:
            self._next_line += self.lines_every
            print(progress_line(self.num_timesteps, self.total, time.perf_counter() - self._start[0],
                                self.num_timesteps - self._start[1]), file=sys.stderr, flush=True)
        return True

    def _on_training_end(self) -> None:
        self.bar.close()
