"""The training config: :class:`TrainConfig` (the paper's recipe as its defaults), the
demonstration-seeded recipe :data:`DEMO_SEEDED` that the ``cpu`` presets share, and the
learning-rate schedule.

A preset (:mod:`vltsafe_bench.training.presets`) is a :class:`TrainConfig` value that states only
what it changes from these defaults.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

from vltsafe_bench.algos.demo_losses import MODE_CHOICE_WEIGHT, NEAR_CONSTRAINT_MARGIN
from vltsafe_bench.methods import attention_of, builtin_method, method_names
from vltsafe_bench.policies.transformer import TransformerConfig

__all__ = ["METHODS", "POLICIES", "EVAL_SEED_BASE", "TrainConfig", "DEMO_SEEDED", "CPU_SCHEDULE", "SMOKE",
           "CosineSchedule", "policy_of"]



def policy_of(method: str) -> str:
    """The SB3 policy class (a ``vltsafe_bench.policies`` name) of the built-in trainable
    ``method``, as the method table says."""
    policy = builtin_method(method).policy
    if policy is None:
        raise ValueError(f"method {method!r} is not trainable: the method table gives it no policy class")
    return policy


METHODS = method_names(trainable=True, builtin=True)
"""The methods ``vltsafe-bench train`` trains: the built-in trainable ones, whose presets are in
:mod:`vltsafe_bench.training.presets`."""
POLICIES = tuple(policy_of(m) for m in METHODS)
EVAL_SEED_BASE = 900_000
"""Periodic evaluations reset with seeds EVAL_SEED_BASE + i: inside the training seed range
(< 10**6) and far from the run seeds, so the published evaluation bank is never looked at."""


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
    label_options: tuple[tuple[str, Any], ...] | None = None
    """Planner settings of the relabelling expert (the rounds' and the RL phase's labels) when they
    should differ from the demonstrator's, e.g. a demonstrator with smoother actions to clone and a
    labeller that succeeds more often; None: ``demo_options``. No preset uses it yet."""
    opening_states: int = 0
    """Reset states of training-range scenes (seeds ``demonstrations.OPENING_SEED_BASE + i``), each
    with the demonstrator's first action and the step it leads to, collected into
    ``<out>/openings/``; they join the demonstration rows (0: none)."""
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
    dagger_rounds: int = 0
    """Relabelling rounds (DAgger, :mod:`vltsafe_bench.training.dagger`) after the cloning and
    before the critic's pre-training; 0: none."""
    dagger_episodes: int = 200
    """Training-range episodes the actor rolls per relabelling round."""
    dagger_cloning_steps: int = 1_500
    """Cloning steps (at ``pretrain_batch_size``) after each round's rollouts."""
    dagger_demo_share: float = 0.5
    """Fraction of each of those batches drawn from the demonstrations (the rest: the labelled rollouts)."""
    dagger_noise: float = 0.05
    """Std of the Gaussian noise on the actor's actions in the relabelling rollouts."""
    dagger_average_rounds: int = 0
    """The actor that leaves the rounds (for the critic's pre-training, the first check and the RL
    phase) is the parameter-wise mean of the actors after the last this many rounds
    (:func:`~vltsafe_bench.training.dagger.mean_parameters`); 0: the last round's actor."""
    dagger_retry_share: float = 0.0
    """Up to this share of a round's episodes re-roll the scenes that the previous round's fresh
    rollouts failed (each failed scene once; the rest are fresh scenes); 0: every round fresh.
    No preset uses it: measured on VLTSafe, no better than fresh rounds
    (:mod:`vltsafe_bench.training.presets.vltsafe`)."""
    dagger_success_labels: bool = False
    """The states of a relabelling rollout that ends in success are labelled with the actions the
    actor took there (self-imitation, the rounds' noise included) instead of the expert's: where the
    actor succeeds its own way (it solves scenes its demonstrator fails) the labels no longer pull
    it back to the demonstrator's way. Failed rollouts keep the expert's labels. No preset uses it:
    measured on VLTSafe, its actors time out more (:mod:`vltsafe_bench.training.presets.vltsafe`)."""
    pretrain_learning_rate: float | None = None
    """Learning rate of the pre-training steps (None: ``learning_rate``)."""
    pretrain_batch_size: int | None = None
    """Batch size of the pre-training steps (None: ``batch_size``)."""
    preactivation_penalty: float = 0.0
    """Weight of ``mean(u²)`` on the actor's pre-tanh outputs ``u``: keeps it off the tanh plateau."""
    mode_choice_weight: float = MODE_CHOICE_WEIGHT
    """A multi-mode actor's cloning loss: weight of its scores' cross-entropy (which candidate is
    nearest the label) against that candidate's squared error
    (:func:`vltsafe_bench.algos.demo_losses.mode_cloning_loss`). No preset changes it yet."""
    near_constraint_weight: float = 1.0
    """The cloning steps (pre-training and the relabelling rounds, not the RL phase): how much more
    a labelled row counts whose next state lies within ``near_constraint_margin`` of a constraint
    (its safety margin below it), the batch's weights rescaled to a mean of 1
    (:func:`vltsafe_bench.algos.demo_losses.near_constraint_weights`); 1: every row alike. No preset
    uses it: measured on VLTSafe, its actors hit objects less but time out more
    (:mod:`vltsafe_bench.training.presets.vltsafe`)."""
    near_constraint_margin: float = NEAR_CONSTRAINT_MARGIN
    """Safety margin (m) below which a row counts as near a constraint for ``near_constraint_weight``."""
    labels_abstain: bool = False
    """The planner's hold-still fallback where it has no plan (no pull-out frees the box, no path
    leads to the goal) is no demonstration: such states get no label in the relabelling rounds and
    the RL phase, and such openings are left out. Needs ``demo_method="planner"``."""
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
        from vltsafe_bench.cells import N_OBJECTS
        from vltsafe_bench.demonstrations import MAX_OPENINGS, check_demonstrator
        from vltsafe_bench.domains import check_domain

        check_domain(self.domain)
        if isinstance(self.n_objects, bool) or not isinstance(self.n_objects, int) \
                or self.n_objects not in N_OBJECTS:
            raise ValueError(f"n_objects must be an integer in {N_OBJECTS[0]}..{N_OBJECTS[-1]}, got {self.n_objects!r}")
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
        for name in ("demo_share", "dagger_demo_share", "dagger_retry_share"):
            if not 0.0 <= getattr(self, name) <= 1.0:
                raise ValueError(f"{name} must lie in [0, 1], got {getattr(self, name)!r}")
        if not 0 <= self.opening_states <= MAX_OPENINGS:
            raise ValueError(f"opening_states must lie in 0..{MAX_OPENINGS}, got {self.opening_states!r}")
        for name in ("demo_episodes", "bc_pretrain_steps", "critic_pretrain_steps", "bc_weight",
                     "preactivation_penalty", "mode_choice_weight", "dagger_rounds", "dagger_cloning_steps",
                     "dagger_noise"):
            if getattr(self, name) < 0:
                raise ValueError(f"{name} must be >= 0, got {getattr(self, name)!r}")
        if self.uses_demonstrations and self.demonstrations is None and self.demo_episodes == 0:
            raise ValueError("demo_share, bc_weight, dagger_rounds or pre-training steps need demonstrations: set "
                             "demo_episodes > 0 or give a demonstrations folder")
        check_demonstrator(self.demo_method, self.demo_options)
        if self.label_options is not None:
            check_demonstrator(self.demo_method, self.label_options, field="label_options")
        if not self.near_constraint_weight >= 1:
            raise ValueError(f"near_constraint_weight must be >= 1 (1: every row alike), got "
                             f"{self.near_constraint_weight!r}")
        if not self.near_constraint_margin > 0:
            raise ValueError(f"near_constraint_margin must be > 0 (metres), got {self.near_constraint_margin!r}")
        if not 0 <= self.dagger_average_rounds <= self.dagger_rounds:
            raise ValueError(f"dagger_average_rounds must lie in 0..dagger_rounds ({self.dagger_rounds}), "
                             f"got {self.dagger_average_rounds!r}")
        if self.dagger_rounds and self.dagger_episodes < 1:
            raise ValueError(f"dagger_episodes must be >= 1 when dagger_rounds > 0, got {self.dagger_episodes!r}")
        if self.dagger_success_labels and not self.dagger_rounds:
            raise ValueError("dagger_success_labels needs dagger_rounds > 0: it labels the rounds' rollouts")
        if self.dagger_success_labels and self.transformer.actor_horizon > 1:
            raise ValueError(f"dagger_success_labels takes one-step labels only, got transformer.actor_horizon="
                             f"{self.transformer.actor_horizon!r}")
        if self.labels_abstain and self.demo_method != "planner":
            raise ValueError(f"labels_abstain needs the planner as demonstrator (it knows when it has no plan), "
                             f"got demo_method={self.demo_method!r}")
        if self.expert_relabel and not self.bc_weight:
            raise ValueError("expert_relabel needs bc_weight > 0: the labels only enter the cloning term")
        if not self.uses_demonstrations and (self.demonstrations is not None or self.demo_episodes
                                             or self.opening_states):
            raise ValueError("demonstrations are given but this config does not learn from them (demo_share, "
                             "bc_weight, dagger_rounds and the pre-training steps are all 0); pick a preset that "
                             "uses them")

    @property
    def uses_demonstrations(self) -> bool:
        return bool(self.demo_share or self.bc_weight or self.bc_pretrain_steps or self.critic_pretrain_steps
                    or self.dagger_rounds)

    def labeller_options(self) -> tuple[tuple[str, Any], ...]:
        """The planner settings of the expert that labels the learner's states: ``label_options``
        (None: the demonstrator's), and abstaining where it has no plan if ``labels_abstain``."""
        options = tuple(self.demo_options if self.label_options is None else self.label_options)
        return (*options, ("abstain", True)) if self.labels_abstain else options

    def resolved_env_id(self) -> str:
        """The env trained in: ``env_id`` if given, else the registered id of the config's cell."""
        from vltsafe_bench.cells import Cell

        return self.env_id or Cell(self.domain, self.n_objects).env_id


DEMO_SEEDED: dict[str, Any] = dict(
    demo_episodes=1_500,
    demo_method="planner",
    demo_options=(("lag_feedback", 0.5), ("pull_wide_margin", 0.04), ("comfort_margin", 0.03),
                  ("clearance_time", 0.08), ("cruise_margin", 0.03)),
    opening_states=20_000,
    demo_share=0.25,
    bc_weight=1.0,
    q_filter=False,
    expert_relabel=True,
    labels_abstain=True,
    bc_pretrain_steps=20_000,
    dagger_rounds=12,
    dagger_episodes=200,
    dagger_cloning_steps=1_500,
    dagger_demo_share=0.5,
    dagger_noise=0.05,
    critic_pretrain_steps=3_000,
    pretrain_batch_size=256,
    preactivation_penalty=1e-3,
)
"""The demonstration-seeded recipe the ``cpu`` presets share (the ``paper`` presets stay pure).

- 1 500 privileged-planner episodes on training-range seeds (about 10 minutes on two worker
  processes with another run beside it on the same two cores; 83 % successful in
  AllFragileConst-N6, 88 % in RandomConst-N6). More scenes help the cloned actor: on
  held-out planner states of AllFragileConst-N6 its squared action error after 20 k cloning
  steps was 0.14 with 3 000 episodes against 0.15 with 500, and it solved 17 % of 100
  training-range checks against 6-11 %. After the relabelling rounds 3 000 made no better actor
  (``cpu-5903cb``, in the VLTSafe presets' notes).
- The demonstrator is the planner with ``lag_feedback=0.5``: it makes up for half of the
  end-effector's lag instead of all of it. Its actions change half as much from step to step
  (0.06 against 0.12 in x), which the actor can follow: after 2 500 cloning steps the held-out
  error was 0.12 against 0.17 for the default planner. It costs the demonstrator little (on 60
  training-range scenes of N = 6: 88 % against 95 % in AllFragileConst, 97 % against 95 % in
  RandomConst), while no lag feedback at all (``lag_feedback=0``, 77 % in AllFragileConst) lets
  the box run on into objects after the pull-out.
- It also leaves room for a learner's errors: it pulls out with 4 cm of clearance where some
  direction allows that (``pull_wide_margin``, falling back to the usual 4 mm elsewhere), prefers
  3 cm over 1.5 cm around objects on its way (``comfort_margin``), slows down near them
  (``clearance_time`` 0.08 s against 0.05 s) and passes 3 cm over the objects it lifts the
  box over instead of 1.5 cm (``cruise_margin``). A cloned actor's pull-out was 10-15° off the
  planner's; turned by ±12°, the planned pull stayed a safe pull in 78 % of 200 training-range
  AllFragileConst-N6 reset states against 48 % without these margins (RandomConst-N6: 78.5
  against 57 %; ``python scripts/pull_slack.py``). Of the 20 object failures of the
  ``cpu-d64ec7`` AllFragileConst-N6 actor in 40 training-range scenes, 10 came with the box
  lifted (5 on the tall red mug; the box 0.06-0.175 m high), 6 in the pull-out and 4 on
  the table (``python scripts/diagnose_failures.py <its best.zip>``). The demonstrator itself
  lost little: 83 % against 86 % of 100 training-range AllFragileConst-N6 scenes, 87 % against
  87 % in RandomConst-N6.
- 20 000 openings: the planner's first step from as many more training-range reset states
  (about 11 minutes on two workers, with another run beside it on the same two cores), added
  to the demonstration rows. The first steps decide
  which way the box is pulled out from under the top box, and that is where the cloned actors
  failed: of the 130 object failures of the AllFragileConst-N6 policy of ``cpu-3bcde6`` on the
  published seeds, 75 came within 25 steps, 64 of them on the object nearest the end-effector;
  its first action was a safe pull (by the planner's own sweep test) from only 57.5 % of 200
  held-out training-range reset states. An actor cloned on reset states alone reached 64 % with
  1 250 of them (about what 1 500 episodes give) and 76 % with 20 000 (6 000 steps at batch 256).
- A quarter of each batch from them: enough that the critic keeps valuing solved states while
  the run's own data is poor, little enough that three quarters of every batch is on-policy.
- Every state the run visits is labelled with the demonstrator's action (DAgger-style), and the
  actor's loss adds the cloning error on all labelled rows, weighted 1 against a Q term
  normalised to magnitude 1 (TD3+BC). Cloning only the demonstrator's own states compounds
  errors: the cloned actor reached 6-11 % SafeSucc on the training-range checks of N = 6.
- No Q-filter: with it, the critic (which over-values the actor's own actions) kept cloning on
  only 5-12 % of the demonstration rows of a run, so cloning was all but switched off.
- 20 k cloning steps at batch 256: the cloning error still falls at 20 k steps.
- Then 12 relabelling rounds (DAgger, :mod:`vltsafe_bench.training.dagger`): the actor rolls
  200 fresh training-range scenes with noise 0.05, the planner labels every state it visits, and
  1 500 cloning steps follow on batches half from the demonstrations and half from the labelled
  rollouts. The cloned actor's squared error on its own rollouts was 10-20x its error on the
  demonstrations (0.37 against 0.085 in the pull-out, 1.7 after it); the RL phase's labelled
  updates did not close that gap (checks 16 % after cloning and 11-19 % over 75 k env steps).
  Measured from the same cloned VLTSafe actor in AllFragileConst-N6 (one loaded core): 20 % of
  100 training-range checks before, 37 % after the 12 rounds (29 min); the rounds' own rollouts
  went from 13.5 % to 26-31.5 %. More was no better with the VLTSafe ``cpu`` actor of
  ``cpu-763ffd``: with 16 rounds (and a 10 k-step RL phase) the seed-0 actors after
  pre-training solved 151 (AllFragileConst-N6) and 153 (RandomConst-N6) of 200 training-range
  scenes (seeds 780 000 + i), the 12-round ones 152 and 154; the four extra rounds took 21-22
  minutes in those runs (3-3.6 minutes a round in the 12-round runs). Nor did 4 000 more
  cloning steps at a learning rate falling from 1e-4 to 1e-5 on the 12-round actors' own data:
  159 of 200 and 148 after them. Nor did a fresh actor cloned for 20 k steps on all that a
  12-round run gathered (DAgger's own final step; ``scripts/clone_offline.py`` on the
  FixedConst-N6 seed-1 run): 158 of 200 training-range scenes against the run's own 154.
- Then 3 k critic steps under that actor, on batches mixed as in the RL phase: it values the
  actor's own labelled rollouts, failures included, as well as the demonstrations. The first env
  step is taken by an actor that already imitates the planner on its own states.
- Where the planner has no plan it holds still (a safe way to time out), and that is no label
  for a learner (``labels_abstain``): such states of the rounds and the RL phase carry none, and
  openings where no pull-out frees the box are left out. The 4-candidate actor of the
  ``cpu-b83c27`` AllFragileConst-N6 run had learned a candidate that outputs about (0, 0, 0):
  all 4 timeouts of 16 training-range rollouts ended standing still on it, its score the
  highest, in 3 of them where the planner's label was a move. In 20 more rollouts, 892 of 3 782
  states (24 %) had no plan, all labelled "hold still" (3 of their 7 timeouts stood in such
  states from step 17-18 on); of the 20 000 openings of a run, 417 in AllFragileConst-N6 and
  490 in RandomConst-N6 (2.1 and 2.4 %) are the stay-put of a scene where no pull-out frees
  the box.
- A pre-activation penalty of 1e-3 on ``mean(u²)``: negligible for ``|u|`` near 1, but about 1
  at the ``|u| ≈ 30`` of a saturated actor, so it pulls such an actor back where tanh has slope.
"""


CPU_SCHEDULE: dict[str, Any] = dict(
    learning_rate=1e-4,
    min_learning_rate=1e-5,
    pretrain_learning_rate=3e-4,
    start_steps=0,
    update_after=1_000,
    update_every=50,
    updates_per_round=25,
    eval_episodes=100,
    n_threads=1,  # 2 threads on a busy 2-core machine: 3-10x slower updates (measured)
)
"""What the ``cpu`` presets of all methods share besides ``DEMO_SEEDED``: the paper's learning
rate decaying to 1e-5, no random-action phase, one update per 2 env steps, 100-episode checks."""

SMOKE: dict[str, Any] = dict(
    total_steps=300, batch_size=16, start_steps=100, update_after=100, update_every=50, updates_per_round=2,
    buffer_size=1_000, eval_every=300, eval_episodes=1, checkpoint_every=100,
)
"""The ``smoke`` preset of every method: a few hundred steps, for tests and installation checks."""


@dataclass(frozen=True)
class CosineSchedule:
    """SB3 learning-rate schedule: cosine from ``start`` (progress 1) to ``end`` (progress 0)."""

    start: float
    end: float

    def __call__(self, progress_remaining: float) -> float:
        return self.end + 0.5 * (self.start - self.end) * (1.0 + math.cos(math.pi * (1.0 - progress_remaining)))

