"""``vltsafe-bench train``: train ReachAvoidDDPG with one method's named preset.

The trainable methods are those of :mod:`vltsafe_bench.methods`; their presets live in the
repository's ``baselines/`` folder, one readable file per method (``baselines/vltsafe.py``,
``baselines/nomask.py``, ``baselines/mlp.py``); each file
holds a ``PRESETS`` dict of :class:`TrainConfig` values. :class:`TrainConfig`'s defaults are the
paper's recipe (docs/reference.md §6), so a preset states only what it changes.

A run writes into its output folder:

- ``tb/``: TensorBoard logs (SB3's ``train/``, ``rollout/`` and this module's ``eval/`` keys);
- ``evaluations.json``: every periodic evaluation (SafeSucc / StackFail / ObjFail and the rest,
  from ``info["outcome"]``, on fixed training-range reset seeds, never the published bank);
- ``checkpoint/``: the latest consistent state (model with optimizers, replay buffer, counters),
  written at the start of a rollout so that no collected step or gradient update is lost;
  ``--resume`` continues from it;
- ``config.json``: the resolved config, written when the run starts; ``--resume`` refuses a
  different one;
- ``best.zip`` (highest SafeSucc so far), ``model.zip`` (final) and ``train.json`` (resolved
  config, versions, timings) at the end. Every file is written atomically (temporary file and
  ``os.replace``).

Budgets. The ``paper`` preset (3 M env steps, one update of batch 200 per env step) is meant for
a GPU: on the project's 2-core CPU a transformer update costs 0.2-0.6 s (docs/measured.md), so 3 M
updates would take about a week. The ``cpu`` presets cut the update cost (narrower transformer,
smaller batch) and the update ratio to fit about two hours; both presets run unchanged on a GPU
(``device="auto"``).
"""
from __future__ import annotations

import argparse
import dataclasses
import importlib.util
import json
import math
import os
import pickle
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from vltsafe_bench.demonstrations import check_metadata, read_metadata, success_rate
from vltsafe_bench.eval.periodic import PeriodicChecker
from vltsafe_bench.eval.records import SWAP_SUFFIXES, replace_folder, software_versions, write_atomic, write_json_atomic
from vltsafe_bench.methods import attention_of, builtin_method, method_names
from vltsafe_bench.policies.transformer import TransformerConfig

METHODS = method_names(trainable=True, builtin=True)
"""The methods this module trains: the built-in trainable ones, whose presets are in baselines/."""
POLICIES = tuple(builtin_method(m).policy for m in METHODS)
BASELINES_DIR = Path(__file__).resolve().parents[1] / "baselines"
EVAL_SEED_BASE = 900_000
"""Periodic evaluations reset with seeds EVAL_SEED_BASE + i: inside the training seed range
(< 10**6) and far from the run seeds, so the published evaluation bank is never looked at."""
CHECKPOINT_DIR = "checkpoint"
TRAIN_FILE = "train.json"
CONFIG_FILE = "config.json"


@dataclass(frozen=True)
class TrainConfig:
    """One training run. Defaults are the paper's recipe (docs/reference.md §6; App. Table 2)."""

    policy: str = "VLTSafePolicy"
    """SB3 policy alias of ReachAvoidDDPG: ``VLTSafePolicy``, ``NoMaskPolicy`` or ``MlpPolicy``."""
    domain: str = "RandomConst"
    """Training domain: AllFragileConst, FixedConst or RandomConst."""
    n_objects: int = 6
    """Clutter objects in the training scenes."""
    env_id: str | None = None
    """Overrides ``VLTSafe/<domain>-N<n_objects>-v0`` (e.g. a test env)."""
    total_steps: int = 3_000_000
    """Env steps (paper: 3 M; the reference code configures 4.8 M)."""
    batch_size: int = 200
    """Transitions per gradient step, drawn uniformly with replacement."""
    learning_rate: float = 1e-4
    """AdamW learning rate of the actor and the critic."""
    min_learning_rate: float | None = 1e-5
    """Cosine decay from ``learning_rate`` to this over the run; None keeps it constant. (The
    reference's timm schedule also ramps down from 5e-4 over its first 10 epochs; not copied.)"""
    weight_decay: float = 0.01
    """AdamW weight decay (on every parameter, as in the reference)."""
    adam_eps: float = 1e-8
    """AdamW epsilon."""
    max_grad_norm: float | None = 5.0
    """Gradient-norm clip per network step."""
    polyak: float = 0.995
    """Target-network averaging: target <- polyak * target + (1 - polyak) * online."""
    action_noise: float = 0.1
    """Std of the Gaussian exploration noise added to the actor's action (no decay)."""
    gamma: float = 0.99
    """Discount of the reach-avoid backup."""
    start_steps: int = 10_000
    """Env steps with uniform random actions."""
    update_after: int = 1_000
    """Env steps before the first gradient step."""
    update_every: int = 50
    """Env steps between rounds of gradient steps."""
    updates_per_round: int = 50
    """Gradient steps per round (updates per env step = updates_per_round / update_every)."""
    buffer_size: int = 1_000_000
    """Replay capacity in transitions (the paper says 100 k, the reference code 1 M)."""
    margin_scale: float = 1000.0
    """Margins (metres) are multiplied by this in the backup: the critic works in millimetres."""
    q_loss_scale: float = 1000.0
    """Factor on the critic's squared error (the reference's ``scale_q_loss``)."""
    transformer: TransformerConfig = field(default_factory=TransformerConfig)
    """Transformer sizes and mask (transformer policies only; ``attention`` must match the policy)."""
    mlp_hidden: tuple[int, ...] = (256, 256, 256, 256)
    """Hidden widths of the MLP actor and critic (MlpPolicy only)."""
    eval_every: int = 40_000
    """Env steps between periodic evaluations (0: none)."""
    eval_episodes: int = 80
    """Deterministic episodes per periodic evaluation (the reference tests 80)."""
    eval_workers: int = 2
    """Worker processes that roll the periodic evaluations (each steps a batch of envs)."""
    demo_episodes: int = 0
    """Episodes of ``demo_method`` collected at the start of the run on training-range seeds
    (``demonstrations.DEMO_SEED_BASE + i``) into ``<out>/demonstrations/``; their successful
    episodes seed learning. 0: no demonstrations (the paper's pure recipe)."""
    demo_method: str = "planner"
    """The demonstrator: an evaluable method without a checkpoint (``planner``, ``scripted``)."""
    demo_options: tuple[tuple[str, Any], ...] = ()
    """``(field, value)`` pairs that replace the planner's ``PlannerConfig`` defaults in the
    demonstrator (and the relabelling expert); empty: the ``planner`` method as evaluated."""
    demonstrations: str | None = None
    """A dataset folder to use instead of collecting (``vltsafe-bench train --demonstrations``)."""
    demo_share: float = 0.0
    """Fraction of every batch drawn from the demonstrations."""
    bc_weight: float = 0.0
    """Weight of the Q-filtered behaviour-cloning term in the actor loss (the Q term is then
    normalised by its mean magnitude, as in TD3+BC, so the weight does not depend on units)."""
    q_filter: bool = True
    """Clone a labelled action only where the critic values it above the actor's own; False
    clones every labelled row (TD3+BC). A critic that over-values the actor's own actions
    switches a Q-filter off almost everywhere."""
    bc_pretrain_steps: int = 0
    """Actor steps of pure behaviour cloning on the demonstrations before the first env step."""
    critic_pretrain_steps: int = 0
    """Critic steps of the reach-avoid backup on the demonstrations, after the cloning."""
    pretrain_learning_rate: float | None = None
    """Learning rate of the pre-training steps (None: ``learning_rate``)."""
    pretrain_batch_size: int | None = None
    """Batch size of the pre-training steps (None: ``batch_size``)."""
    preactivation_penalty: float = 0.0
    """Weight of ``mean(u²)`` on the actor's pre-tanh outputs ``u``: keeps it off the tanh plateau."""
    expert_relabel: bool = False
    """Label every state the run visits with ``demo_method``'s action (DAgger-style; the expert
    runs only while collecting, never in the learned policy), so the Q-filtered cloning term
    also covers the learner's own states. Needs ``bc_weight > 0``."""
    checkpoint_every: int = 50_000
    """Env steps between checkpoints for ``--resume`` (0: only at the end)."""
    seed: int = 0
    """Run seed (< 10**6): seeds torch, numpy, the action space and the env's first reset."""
    device: str = "auto"
    """Torch device; "auto" takes a GPU when there is one."""
    n_threads: int | None = None
    """Torch CPU threads for gradient updates (None: torch's default). Acting (batch-1 forward
    passes) always uses one thread on CPU. On a 2-core machine shared with other jobs, two
    threads made ``predict`` 30x slower (5.7 vs 206 ms) and a cpu-preset update 3-10x slower
    (0.2 vs 0.7-2.3 s) than one thread (measured): OpenMP threads wait on each other."""

    def __post_init__(self):
        from vltsafe_bench.core.features import MAX_OBJECTS, MIN_OBJECTS
        from vltsafe_bench.demonstrations import check_demonstrator
        from vltsafe_bench.domains import check_domain

        check_domain(self.domain)
        if isinstance(self.n_objects, bool) or not isinstance(self.n_objects, int) \
                or not MIN_OBJECTS <= self.n_objects <= MAX_OBJECTS:
            raise ValueError(f"n_objects must be an integer in {MIN_OBJECTS}..{MAX_OBJECTS}, got {self.n_objects!r}")
        if self.policy not in POLICIES:
            raise ValueError(f"unknown policy {self.policy!r}; choose one of {list(POLICIES)}")
        expected = attention_of(self.policy)
        if expected and self.transformer.attention != expected:
            raise ValueError(f"policy {self.policy} needs transformer.attention={expected!r}, "
                             f"got {self.transformer.attention!r}")
        if not 0.0 < self.polyak <= 1.0:
            raise ValueError(f"polyak must lie in (0, 1], got {self.polyak}")
        if self.pretrain_batch_size is not None and self.pretrain_batch_size <= 0:
            raise ValueError(f"pretrain_batch_size must be > 0 or None, got {self.pretrain_batch_size}")
        for name in ("total_steps", "batch_size", "update_every", "buffer_size", "eval_workers"):
            if getattr(self, name) <= 0:
                raise ValueError(f"{name} must be > 0, got {getattr(self, name)}")
        if not 0.0 <= self.demo_share <= 1.0:
            raise ValueError(f"demo_share must lie in [0, 1], got {self.demo_share!r}")
        for name in ("demo_episodes", "bc_pretrain_steps", "critic_pretrain_steps", "bc_weight",
                     "preactivation_penalty"):
            if getattr(self, name) < 0:
                raise ValueError(f"{name} must be >= 0, got {getattr(self, name)!r}")
        if self.uses_demonstrations and self.demonstrations is None and self.demo_episodes == 0:
            raise ValueError("demo_share, bc_weight or pre-training steps need demonstrations: set "
                             "demo_episodes > 0 or give a demonstrations folder")
        check_demonstrator(self.demo_method, self.demo_options)
        if self.expert_relabel and not self.bc_weight:
            raise ValueError("expert_relabel needs bc_weight > 0: the labels only enter the cloning term")
        if not self.uses_demonstrations and (self.demonstrations is not None or self.demo_episodes):
            raise ValueError("demonstrations are given but this config does not learn from them (demo_share, "
                             "bc_weight and the pre-training steps are all 0); pick a preset that uses them")

    @property
    def uses_demonstrations(self) -> bool:
        return bool(self.demo_share or self.bc_weight or self.bc_pretrain_steps or self.critic_pretrain_steps)

    def resolved_env_id(self) -> str:
        return self.env_id or f"VLTSafe/{self.domain}-N{self.n_objects}-v0"


DEMO_SEEDED: dict[str, Any] = dict(
    demo_episodes=1_500,
    demo_method="planner",
    demo_options=(("lag_feedback", 0.5),),
    demo_share=0.25,
    bc_weight=1.0,
    q_filter=False,
    expert_relabel=True,
    bc_pretrain_steps=20_000,
    critic_pretrain_steps=3_000,
    pretrain_batch_size=256,
    preactivation_penalty=1e-3,
)
"""The demonstration-seeded recipe the ``cpu`` presets share (the ``paper`` presets stay pure).

- 1 500 privileged-planner episodes on training-range seeds (about 4 minutes on two worker
  processes; 84 % successful in AllFragileConst-N6). More scenes help the cloned actor: on
  held-out planner states of AllFragileConst-N6 its squared action error after 20 k cloning
  steps was 0.14 with 3 000 episodes against 0.15 with 500, and it solved 17 % of 100
  training-range checks against 6-11 %.
- The demonstrator is the planner with ``lag_feedback=0.5``: it makes up for half of the
  end-effector's lag instead of all of it. Its actions change half as much from step to step
  (0.06 against 0.12 in x), which the actor can follow: after 2 500 cloning steps the held-out
  error was 0.12 against 0.17 for the default planner. It costs the demonstrator little (on 60
  training-range scenes of N = 6: 88 % against 95 % in AllFragileConst, 97 % against 95 % in
  RandomConst), while no lag feedback at all (``lag_feedback=0``, 77 % in AllFragileConst) lets
  the box run on into objects after the pull-out.
- A quarter of each batch from them: enough that the critic keeps valuing solved states while
  the run's own data is poor, little enough that three quarters of every batch is on-policy.
- Every state the run visits is labelled with the demonstrator's action (DAgger-style), and the
  actor's loss adds the cloning error on all labelled rows, weighted 1 against a Q term
  normalised to magnitude 1 (TD3+BC). Cloning only the demonstrator's own states compounds
  errors: the cloned actor reached 6-11 % SafeSucc on the training-range checks of N = 6.
- No Q-filter: with it, the critic (which over-values the actor's own actions) kept cloning on
  only 5-12 % of the demonstration rows of a run, so cloning was all but switched off.
- 20 k cloning steps at batch 256, then 3 k critic steps under the cloned actor: the cloning
  error still falls at 20 k steps, and the first env step is taken by an actor that already
  imitates the planner.
- A pre-activation penalty of 1e-3 on ``mean(u²)``: negligible for ``|u|`` near 1, but about 1
  at the ``|u| ≈ 30`` of a saturated actor, so it pulls such an actor back where tanh has slope.
"""


@dataclass(frozen=True)
class CosineSchedule:
    """SB3 learning-rate schedule: cosine from ``start`` (progress 1) to ``end`` (progress 0)."""

    start: float
    end: float

    def __call__(self, progress_remaining: float) -> float:
        return self.end + 0.5 * (self.start - self.end) * (1.0 + math.cos(math.pi * (1.0 - progress_remaining)))


# --- presets ---------------------------------------------------------------------------------


def load_presets(method: str) -> dict[str, TrainConfig]:
    """The ``PRESETS`` of ``baselines/<method>.py`` (loaded from the repository checkout)."""
    if method not in METHODS:
        raise ValueError(f"unknown method {method!r}; choose one of {list(METHODS)}")
    path = BASELINES_DIR / f"{method}.py"
    if not path.is_file():
        raise FileNotFoundError(f"{path} not found: training presets live in the repository's baselines/ folder")
    spec = importlib.util.spec_from_file_location(f"vltsafe_baselines_{method}", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return dict(module.PRESETS)


def get_preset(method: str, name: str, **overrides: Any) -> TrainConfig:
    """Preset ``name`` of ``method`` with some fields replaced (e.g. ``seed=3``)."""
    presets = load_presets(method)
    if name not in presets:
        raise ValueError(f"unknown preset {name!r} for method {method!r}; choose one of {sorted(presets)}")
    return dataclasses.replace(presets[name], **overrides)


# --- model -----------------------------------------------------------------------------------


def make_env(config: TrainConfig) -> gym.Env:
    import vltsafe_bench  # noqa: F401  (registers the ids)

    return gym.make(config.resolved_env_id())


def make_model(config: TrainConfig, env: gym.Env, tensorboard_log: str | None = None):
    import torch
    from stable_baselines3.common.noise import NormalActionNoise

    from vltsafe_bench.algos import ReachAvoidDDPG

    policy_kwargs: dict[str, Any] = dict(
        optimizer_class=torch.optim.AdamW,
        optimizer_kwargs=dict(eps=config.adam_eps, weight_decay=config.weight_decay, foreach=True),
    )
    if config.policy == "MlpPolicy":
        policy_kwargs["net_arch"] = list(config.mlp_hidden)
    else:
        policy_kwargs["transformer"] = config.transformer
    n_actions = env.action_space.shape[0]
    lr = (config.learning_rate if config.min_learning_rate is None
          else CosineSchedule(config.learning_rate, config.min_learning_rate))
    from vltsafe_bench import policies

    return ReachAvoidDDPG(
        getattr(policies, config.policy), env,
        learning_rate=lr,
        buffer_size=config.buffer_size,
        learning_starts=config.update_after,
        start_steps=config.start_steps,
        batch_size=config.batch_size,
        tau=1.0 - config.polyak,
        gamma=config.gamma,
        train_freq=(config.update_every, "step"),
        gradient_steps=config.updates_per_round,
        action_noise=NormalActionNoise(np.zeros(n_actions), config.action_noise * np.ones(n_actions)),
        margin_scale=config.margin_scale,
        q_loss_scale=config.q_loss_scale,
        demo_share=config.demo_share,
        bc_weight=config.bc_weight,
        use_q_filter=config.q_filter,
        preactivation_penalty=config.preactivation_penalty,
        max_grad_norm=config.max_grad_norm,
        policy_kwargs=policy_kwargs,
        tensorboard_log=tensorboard_log,
        seed=config.seed,
        device=config.device,
    )


# --- atomic files ----------------------------------------------------------------------------


def save_model(model, path: Path) -> None:
    write_atomic(path, lambda f: model.save(f))


# --- callbacks -------------------------------------------------------------------------------

from stable_baselines3.common.callbacks import BaseCallback  # noqa: E402

METRIC_NAMES = {"success": "safe_succ", "stack_fail": "stack_fail", "object_fail": "obj_fail"}
"""TensorBoard names of the paper's metrics (SafeSucc, StackFail, ObjFail); other outcomes keep theirs."""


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
    """Before the first env step of a fresh run: behaviour cloning and critic pre-training on
    the demonstrations (:meth:`ReachAvoidDDPG.pretrain`), then a checkpoint, so that a resume
    never repeats them."""

    def __init__(self, config: "TrainConfig", checkpoint_dir: Path, clock: RunClock):
        super().__init__()
        self.config, self.checkpoint_dir, self.clock = config, checkpoint_dir, clock

    def _on_training_start(self) -> None:
        if self.num_timesteps > 0:
            return
        config, model = self.config, self.model
        rate = config.pretrain_learning_rate or config.learning_rate
        for optimizer in (model.actor.optimizer, model.critic.optimizer):
            for group in optimizer.param_groups:
                group["lr"] = rate  # train() sets the schedule's rate again on its first call
        start = time.perf_counter()
        losses = model.pretrain(config.bc_pretrain_steps, config.critic_pretrain_steps,
                                config.pretrain_batch_size or config.batch_size)
        print(f"pre-trained on the demonstrations: {config.bc_pretrain_steps} cloning and "
              f"{config.critic_pretrain_steps} critic steps in {time.perf_counter() - start:.0f} s "
              f"({', '.join(f'{k} {v:.4g}' for k, v in sorted(losses.items()))})", file=sys.stderr, flush=True)
        save_checkpoint(model, self.checkpoint_dir, self.clock.seconds())

    def _on_step(self) -> bool:
        return True


class CheckpointCallback(BaseCallback):
    """Every ``every`` steps, at the start of a rollout (when the buffer, the counters and the
    optimizers agree: the previous rollout's updates are done), save everything ``--resume``
    needs into ``checkpoint/`` as one unit (:func:`save_checkpoint`)."""

    def __init__(self, out_dir: Path, every: int, clock: "RunClock"):
        super().__init__()
        self.dir, self.every, self.clock = out_dir / CHECKPOINT_DIR, every, clock
        self.last = None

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


def _check_same_config(out: Path, config: TrainConfig) -> None:
    """Record the run's config in ``out/config.json`` on its first start; on a resume, refuse a
    config that differs from the recorded one (a changed preset must not silently alter a run)."""
    wanted = json.loads(json.dumps(dataclasses.asdict(config)))
    path = out / CONFIG_FILE
    if path.is_file():
        recorded = json.loads(path.read_text())
        changed = sorted(k for k in set(recorded) | set(wanted) if recorded.get(k) != wanted.get(k))
        if changed:
            details = "; ".join(f"{k}: run {recorded.get(k)!r}, now {wanted.get(k)!r}" for k in changed)
            raise ValueError(f"{out} was started with another config ({details}); resume it with the "
                             f"same preset and overrides, or choose another --out")
        return
    out.mkdir(parents=True, exist_ok=True)
    write_json_atomic(path, wanted)


def _steps_recorded(out: Path) -> int:
    """Env steps of the run that ``out/train.json`` describes (0 without one)."""
    try:
        return int(json.loads((out / TRAIN_FILE).read_text())["num_timesteps"])
    except (OSError, ValueError, KeyError, TypeError):
        return 0


class ThreadsCallback(BaseCallback):
    """One torch thread while collecting (batch-1 forward passes), ``n_threads`` for updates."""

    def __init__(self, n_threads: int):
        super().__init__()
        self.n_threads = n_threads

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
        self.total, self.bar, self.lines_every = total, None, lines_every
        self._next_line, self._start = 0, (0.0, 0)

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


def save_checkpoint(model, directory: Path, wall_seconds: float = 0.0) -> None:
    """Write everything ``--resume`` needs as one unit (:func:`~vltsafe_bench.eval.records.replace_folder`):
    model, replay buffer and ``state.json`` (last) go into ``<directory>.new``, which then replaces
    ``directory``; the previous checkpoint is kept as ``<directory>.old`` until the new one is in
    place. A kill at any moment leaves a complete checkpoint, which :func:`complete_checkpoint` finds."""
    def fill(path: Path) -> None:
        save_model(model, path / "model.zip")
        write_atomic(path / "replay_buffer.pkl", lambda f: model.save_replay_buffer(f))
        write_json_atomic(path / "state.json", {"num_timesteps": int(model.num_timesteps),
                                                "n_updates": int(model._n_updates),
                                                "buffer_transitions": int(model.replay_buffer.size()),
                                                "wall_seconds": float(wall_seconds)})

    replace_folder(directory, fill)


def complete_checkpoint(directory: Path) -> Path | None:
    """The newest complete checkpoint folder among ``directory`` and its swap siblings."""
    new, old = (directory.with_name(directory.name + suffix) for suffix in SWAP_SUFFIXES)
    for candidate in (directory, new, old):  # new is complete only if the swap was interrupted
        if (candidate / "state.json").is_file():
            return candidate
    return None


def load_checkpoint(directory: Path, env: gym.Env, config: TrainConfig, tensorboard_log: str | None):
    """The model of the newest complete checkpoint (with its replay buffer) and its state, or
    ``(None, {})`` if there is none."""
    from vltsafe_bench.algos import ReachAvoidDDPG

    found = complete_checkpoint(directory)
    if found is None:
        return None, {}
    state = json.loads((found / "state.json").read_text())
    model = ReachAvoidDDPG.load(found / "model.zip", env=env, device=config.device,
                                tensorboard_log=tensorboard_log)
    try:
        model.load_replay_buffer(found / "replay_buffer.pkl")
    except (EOFError, OSError, ValueError, TypeError, AttributeError, ImportError, pickle.UnpicklingError) as error:
        raise RuntimeError(f"the replay buffer of checkpoint {found} cannot be read ({type(error).__name__}: "
                           f"{error}); the checkpoint is damaged: remove {found} to resume from an "
                           f"earlier one, or start the run afresh") from None
    if (model.num_timesteps, model.replay_buffer.size()) != (state["num_timesteps"], state["buffer_transitions"]):
        raise RuntimeError(f"checkpoint in {found} is inconsistent: {state} vs model at "
                           f"{model.num_timesteps} steps with {model.replay_buffer.size()} transitions")
    # a fresh, reproducible stream of randomness for the continuation
    model.set_random_seed(config.seed + model.num_timesteps)
    return model, state


# --- the run ---------------------------------------------------------------------------------


def train(config: TrainConfig, out_dir: str | os.PathLike, resume: bool = False, method: str | None = None,
          preset_name: str | None = None, progress_bar: bool = True, extra_callbacks: list | None = None,
          stop_at: int | None = None) -> Path:
    """Train one run into ``out_dir``; returns the path of the final ``model.zip``.

    With ``resume`` a finished run is returned as is and an unfinished one continues from its
    checkpoint (starting afresh if it has none). Without it, an existing run folder is an error.

    ``stop_at`` ends the run after that many env steps although it was planned for
    ``config.total_steps``: the learning-rate schedule keeps spanning the planned total, and
    ``train.json`` records both numbers, so a shortened run is never mistaken for a full one.
    It can be resumed later (without ``stop_at``) to the planned total.
    """
    import torch
    from stable_baselines3.common.callbacks import CallbackList

    from vltsafe_bench.eval.seeds import assert_not_training_seed

    out = Path(out_dir)
    final = out / "model.zip"
    if stop_at is not None and not 0 < stop_at <= config.total_steps:
        raise ValueError(f"stop_at must lie in 1..total_steps ({config.total_steps}), got {stop_at}")
    goal = config.total_steps if stop_at is None else stop_at
    if resume and final.is_file() and _steps_recorded(out) >= goal:
        return final
    if not resume and complete_checkpoint(out / CHECKPOINT_DIR) is not None:
        raise FileExistsError(f"{out} already holds a run; pass --resume to continue it or choose another --out")
    assert_not_training_seed(config.seed)
    if config.demonstrations is not None:  # checked before anything of the run is written
        check_metadata(read_metadata(config.demonstrations), config.resolved_env_id(), config.demonstrations,
                       config.demo_method, config.demo_options)
    _check_same_config(out, config)
    n_threads = config.n_threads or torch.get_num_threads()

    env = make_env(config)
    tb = str(out / "tb")
    model, state = load_checkpoint(out / CHECKPOINT_DIR, env, config, tb) if resume else (None, {})
    clock = RunClock(state.get("wall_seconds", 0.0))
    resumed_from = None if model is None else int(model.num_timesteps)
    if model is None:
        model = make_model(config, env, tensorboard_log=tb)
        model.set_random_seed(config.seed)
    demo_record = None
    if config.uses_demonstrations:
        demos = run_demonstrations(config, out)
        model.set_demonstrations(demonstration_buffer(demos, env, model.device))
        demo_record = {"path": str(demos_path(config, out)), "episodes": len(demos.lengths),
                       "success_rate": success_rate(demos), "sha256": demos.meta["episodes_sha256"]}
    if config.expert_relabel:
        from vltsafe_bench.demonstrations import make_demonstrator

        model.set_expert(make_demonstrator(config.demo_method, config.demo_options))
    checker = PeriodicChecker(config.resolved_env_id(), config.eval_episodes, EVAL_SEED_BASE, config.eval_workers)
    callbacks = [ThreadsCallback(n_threads) if model.device.type == "cpu" else None,
                 DemonstrationCallback(config, out / CHECKPOINT_DIR, clock) if config.uses_demonstrations else None,
                 CheckpointCallback(out, config.checkpoint_every, clock),
                 OutcomeEvalCallback(checker, config.eval_every, out, clock, at_start=config.uses_demonstrations)
                 if config.eval_every else None]
    if progress_bar:
        callbacks.append(ProgressBarCallback(goal))
    if stop_at is not None:
        callbacks.append(StopAtCallback(stop_at))
    callbacks = [c for c in callbacks if c is not None] + (extra_callbacks or [])
    start, steps_before = time.perf_counter(), int(model.num_timesteps)
    try:
        if model.num_timesteps < goal:
            # learn() always gets the planned total, so that the schedule does not depend on stop_at
            model.learn(total_timesteps=config.total_steps - model.num_timesteps, callback=CallbackList(callbacks),
                        reset_num_timesteps=resumed_from is None, tb_log_name="run")
    finally:
        checker.close()
    seconds = time.perf_counter() - start
    save_checkpoint(model, out / CHECKPOINT_DIR, clock.seconds())
    save_model(model, final)
    record = {
        "method": method, "preset": preset_name, "config": dataclasses.asdict(config),
        "env_id": config.resolved_env_id(), "num_timesteps": int(model.num_timesteps),
        "planned_steps": config.total_steps, "stopped_at": stop_at,
        "final_learning_rate": float(model.lr_schedule(model._current_progress_remaining)),
        "n_updates": int(model._n_updates), "resumed_from": resumed_from, "device": str(model.device),
        "torch_threads": n_threads, "seconds_this_session": seconds, "wall_seconds": clock.seconds(),
        "steps_per_second_this_session": (model.num_timesteps - steps_before) / max(seconds, 1e-9),
        "demonstrations": demo_record,
        "versions": software_versions(), "checkpoint": str(final),
    }
    write_json_atomic(out / TRAIN_FILE, record)
    env.close()
    return final


DEMONSTRATIONS_DIR = "demonstrations"


def demos_path(config: TrainConfig, out: Path) -> Path:
    return Path(config.demonstrations) if config.demonstrations is not None else out / DEMONSTRATIONS_DIR


def run_demonstrations(config: TrainConfig, out: Path):
    """The run's demonstrations: the given dataset, the one collected earlier into the run folder,
    or a new collection of ``config.demo_episodes`` episodes of ``config.demo_method``."""
    from vltsafe_bench.demonstrations import (
        collect_demonstrations,
        load_demonstrations,
        save_demonstrations,
    )

    path = demos_path(config, out)
    if config.demonstrations is None and not (path / "dataset.json").is_file():
        start = time.perf_counter()
        demos = collect_demonstrations(config.resolved_env_id(), config.demo_method, config.demo_episodes,
                                       workers=config.eval_workers, progress=sys.stderr.isatty(),
                                       options=config.demo_options)
        save_demonstrations(demos, path)
        print(f"collected {len(demos.lengths)} {config.demo_method} episodes in {time.perf_counter() - start:.0f} s "
              f"({100 * success_rate(demos):.0f}% successful) into {path}", file=sys.stderr, flush=True)
    return load_demonstrations(path, config.resolved_env_id())


def demonstration_buffer(demos, env: gym.Env, device="cpu"):
    """A replay buffer of the successful demonstration episodes' transitions."""
    from vltsafe_bench.algos.buffer import ReachAvoidReplayBuffer

    rows = demos.transitions(("success",))
    return ReachAvoidReplayBuffer.from_transitions(env.observation_space, env.action_space, device=device, **rows)


def train_run(method: str, domain: str, n_objects: int, seed: int, preset: str, out_dir: str,
              resume: bool = True) -> tuple[str, dict[str, Any]]:
    """Entry for ``vltsafe_bench.eval.sweep``: (checkpoint path, resolved config)."""
    config = get_preset(method, preset, domain=domain, n_objects=n_objects, seed=seed)
    path = train(config, out_dir, resume=resume, method=method, preset_name=preset, progress_bar=False)
    return str(path), {"method": method, "preset": preset, **dataclasses.asdict(config)}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="vltsafe-bench train", description=__doc__.split("\n\n")[0],
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--method", required=True, choices=METHODS, help="which baselines/<method>.py")
    parser.add_argument("--preset", default="cpu", help="a preset of that file (paper, cpu, smoke, ...)")
    parser.add_argument("--out", help="run folder (checkpoints, logs, final model); required unless --list")
    parser.add_argument("--seed", type=int, help="run seed (< 10**6); default: the preset's")
    parser.add_argument("--domain", help="training domain; default: the preset's")
    parser.add_argument("--n-objects", type=int, help="clutter objects; default: the preset's")
    parser.add_argument("--steps", type=int, help="total env steps; default: the preset's")
    parser.add_argument("--device", help="torch device; default: the preset's ('auto')")
    parser.add_argument("--demonstrations", metavar="DIR",
                        help="a demonstration dataset to learn from instead of collecting one (presets "
                             "with demo_episodes > 0 collect their own into <out>/demonstrations)")
    parser.add_argument("--resume", action="store_true", help="continue the run in --out from its checkpoint")
    parser.add_argument("--stop-at", type=int, help="end after this many env steps; the schedule still spans "
                                                     "the planned total, and train.json records both")
    parser.add_argument("--list", action="store_true", help="print the method's presets and exit")
    args = parser.parse_args(argv)
    if not args.list and args.out is None:
        parser.error("the following arguments are required: --out")
    try:
        if args.list:
            for name, config in load_presets(args.method).items():
                print(f"{name}: {config}")
            return 0
        overrides = {k: v for k, v in dict(seed=args.seed, domain=args.domain, n_objects=args.n_objects,
                                           total_steps=args.steps, device=args.device,
                                           demonstrations=args.demonstrations).items() if v is not None}
        config = get_preset(args.method, args.preset, **overrides)
        path = train(config, args.out, resume=args.resume, method=args.method, preset_name=args.preset,
                     stop_at=args.stop_at)
    except (ValueError, FileExistsError, FileNotFoundError, RuntimeError) as error:  # DemonstrationError is a ValueError
        print(f"vltsafe-bench train: {error}", file=sys.stderr)
        return 2
    print(f"saved {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
