"""The VLTSafe pull-from-stack task as a Gymnasium environment.

(Past 350 lines because of this docstring: the env's reference, which is also the class's `__doc__`.)

## Description

A Franka Panda holds the bottom of two stacked cereal boxes by a suction-like weld at the
box's exposed end. It must pull the bottom box out from under the top box and slide it into
the chosen goal region on the −x side of the table, without disturbing the top box and
while respecting each clutter object's constraint type. This rebuilds the task of "Vision-
Language Guided Safe Dynamic Manipulation via Object-Centric Transformers" (VLTSafe).

## Action space

`Box(-1, 1, (3,), float32)`: a displacement of the end-effector's mocap target by
`0.02 * a` metres per step, clipped to the mocap workspace x ∈ [−0.5, 0.5], y ∈ [0.3, 0.8],
z ∈ [0.06, 0.6]. The target accumulates (it is not re-centred on the measured end-effector).

| index | action                       | unit (after scaling) |
|-------|------------------------------|----------------------|
| 0     | move target along world x    | 0.02 m per step      |
| 1     | move target along world y    | 0.02 m per step      |
| 2     | move target along world z    | 0.02 m per step      |

Out-of-range entries are clipped; NaN or infinite entries raise `ValueError`, and so does an
action that is not three real numbers (shape other than `(3,)`, e.g. `(1, 3)`; strings, complex
numbers, booleans, objects). Lists, tuples and integer or float arrays of three are taken.

## Observation space

`Dict(tokens=Box(float32, (17, 18)), token_mask=Box(float32, (17,)))`: one token per body,
padded to 14 clutter slots so one policy runs on every `n_objects` (layout in
`vltsafe_bench.core.features`). Rows: 0 end-effector, 1 bottom box, 2 top box, 3.. clutter in
the episode's slot order (a fresh random permutation every episode unless `objects` is given).

| features | meaning                                                                   | unit |
|----------|---------------------------------------------------------------------------|------|
| 0–2      | position: end-effector origin; centre of a body's axis-aligned box        | m    |
| 3–5      | linear velocity (end-effector: finite difference over the step)           | m/s  |
| 6–8      | half-extents of the body's current axis-aligned box (0 for end-effector)  | m    |
| 9–15     | one-hot: ee, bottom_box, top_box, no_contact, soft_contact, any_contact, no_over (observed type) | – |
| 16–17    | one-hot target: bottom_goal, top_goal (on every real token)               | –    |

Other observations, chosen by `obs_mode` (as ManiSkill's `obs_mode`), all derived from these
tokens (`vltsafe_bench.core.observations`):

| obs_mode           | space                                                                  |
|--------------------|------------------------------------------------------------------------|
| "tokens" (default) | the Dict above                                                         |
| "state"            | `Box(STATE_LOW, STATE_HIGH, (323,), float32)`: the tokens row by row, each feature clipped into finite bounds (position x ∈ [−1.5, 1.5], y ∈ [−0.8, 2.0], z ∈ [−1.0, 1.5] m; velocity ±5 m/s; half-extents [0, 0.25] m; one-hots [0, 1]), then `token_mask` |
| "rgb"              | `Dict(image=Box(0, 255, (height, width, 3), uint8), one_hots=Box(0, 1, (17, 9), float32), token_mask)`: the `camera_name` picture, and features 9–17 (role / constraint and target one-hots) of every token row, so that a pixel policy is still told the constraints and the goal (rendered every step and at reset: far slower than physics on a CPU) |

## Margins (metres, positive is good; `vltsafe_bench.core.margins`)

Computed on the state of the observation returned:
- `l_x` target margin: minus the L∞ signed distance of the bottom box's centre to the goal box
  (x ∈ [−0.7, −0.3], y split at 0.595, z ∈ [−0.01, 0.13]); `l_x > 0` inside.
- `g_stack`: the top box within ±0.20 m in x and y of its settled position and at most 0.025 m
  above it (it may drop).
- per object, bottom box vs object axis-aligned boxes, 5 mm threshold: `no_contact` 3-D
  clearance − 5 mm; `no_over` footprint clearance − 5 mm; `soft_contact` +inf while apart, else
  1 m/s − relative speed; `any_contact` +inf.
- `g_x = min(g_stack, objects)`; `g_x < 0` is a violation. Reward: `min(l_x, g_x)`.

## Starting state

Bottom box uniform in x ∈ [0.105, 0.395], y ∈ [0.555, 0.645]; top box on it, offset
U(0.03, 0.04) m in +x, dropped from 2 cm; clutter uniform on the table (x ∈ [−0.65, 0.7],
y ∈ [0.3, 0.9], shrunk by each radius) by rejection sampling: no overlap with placed bodies,
and the bottom box starts clear of every constraint. The arm starts at the reference's hand
pose; while the bodies settle (20 steps) the end-effector lines up above the suction point
8 cm along −x from the bottom box's centre, then descends onto it, and the weld switches on at
the first gripper–box contact (about 43 control steps in all). A
start that already violates a constraint is resampled, up to 10 times; if every one fails,
`reset` raises `RuntimeError` (with options that pin an impossible scene, say). Goal: one of the
two regions, uniformly. `seed`: None or an integer ≥ 0 (numpy integers too); anything else
raises `ValueError`.

## Episode end

`terminated` on success (`l_x > 0` and no violation), on violation (`g_x < 0`), when the
end-effector or a box leaves x ∈ (−0.69, 0.69), y ∈ (0.2, 0.99), z ∈ (−0.2, 1.0), or on a
physics instability (non-finite state or a MuJoCo bad-state warning; the last valid
observation and its info's margins are returned, and the reward is their `min(l_x, g_x)`, as on
every step: blowing up the physics pays no better than the state it blew up from). Truncation
at 300 steps comes from gymnasium's `TimeLimit` wrapper; outside it the registered ids add
`TimeoutOutcome` (`vltsafe_bench.envs.time_limit`), so the info of the truncated step says
`outcome == "timeout"` when the episode was still running (an env made by hand, without the
registration, keeps `"running"` there). After a terminated step, `step` raises `RuntimeError`
until `reset`.

With `on_violation="continue"` (for safe-RL methods that learn from a per-step cost) a
violation does not end the episode: it goes on, each violating step with `cost = 1.0`, and
ends on success (`l_x > 0` with no violation on that step; earlier violations do not prevent
it), on leaving the workspace (also on a violating step), on an instability, or at the time
limit. `outcome` then labels the step, not the episode: a violating step reads `stack_fail` or
`object_fail` with `terminated=False`. Benchmark results use the default, `"terminate"`.

With `failure_check="contact"` (the paper's final evaluation, the reference's "real" check;
`vltsafe_bench.core.contacts`) a failure is a physical contact, not a margin violation: the
top box outside its safety box (`g_stack < 0`, as in the benchmark) is `stack_fail`; else,
objects in slot order, a MuJoCo contact between the bottom box and a `no_contact` object, a
contact with a `soft_contact` object that has also turned by more than 15° about world z since
the end of `reset`, or a contact with a `no_over` object or their centres closer than 5 mm in
x-y, is `object_fail`; `any_contact` objects never fail. Success (`l_x > 0` with no such
failure on that step), leaving the workspace and an instability end the episode as usual. A
margin violation alone then never labels or ends a step, whatever `on_violation` says; it still
costs (`cost`, `violation_*` and `violated` keep their margin meaning in both checks).
`on_violation` says what a contact failure does: `"terminate"` ends the episode on it,
`"continue"` only labels the step. Starts are drawn and resampled by the margins in both
checks, so a seed gives the same scene under either.

## Info

`l_x`, `g_x`, `g_stack` (float), `g_objects` (float32 (14,), +inf on padding),
`constraint_types`, `observed_constraint_types`, `object_names` (tuples of str in slot order),
`target`, `cost` (1.0 if `g_x < 0`), `is_success`, `outcome` (running, success, stack_fail,
object_fail, out_of_bounds, sim_unstable, and timeout on a truncated step), `violated`
("stack", an object name or "": what the margins violate), `failure_check` ("margin" or
"contact", the env's argument), `failed` (what the failure check failed on this step, the cause
of a `stack_fail` / `object_fail` outcome: "stack", an object name or ""; under "margin" it
equals `violated`).

Which constraints this step violates, and by how much (the same keys in both `on_violation`
modes; all zero on a step that violates nothing and on a `sim_unstable` step):

| key                 | type                | meaning                                                     |
|---------------------|---------------------|-------------------------------------------------------------|
| `violation_stack`   | float               | `max(0, −g_stack)`, m                                       |
| `violation_objects` | float32 (14,)       | `max(0, −g_objects)` per slot (0 on padding): m for no_contact / no_over, m/s of excess relative speed for soft_contact |
| `violation_steps`   | int                 | steps of this episode so far with `cost = 1.0`, this one included (0 at reset): the episode's summed cost |

`vltsafe_bench.envs.safety.violations(info)` turns them into a dict name → amount ("stack" and
object names).

## Arguments

- `domain`: "AllFragileConst" | "FixedConst" | "RandomConst" (default).
- `n_objects`: 2..14 (default 6). Default objects: a random subset of the six training kinds
  (n ≤ 6); beyond six, further copies of the training kinds (suffix `_1`, `_2`).
- `render_mode`: None | "rgb_array" (the `camera_name` picture, `width` × `height`).
- `obs_mode`: "tokens" (default) | "state" | "rgb" (see Observation space).
- `on_violation`: "terminate" (default, the benchmark protocol: the first violation ends the
  episode) | "continue" (the episode goes on with a cost on every violating step; see Episode
  end).
- `failure_check`: "margin" (default, the benchmark: a margin violation is a failure) |
  "contact" (the paper's evaluation: a physical contact is; see Episode end).
- `width`, `height`: pixels of `render()` and of the "rgb" observation (default 256 × 256).
- `camera_name`: "front" (default) | "side".
- `uncrowded`: also reject starts that crowd the slide path or put clutter in the goal
  (the reference's `reset_uncrowded`; default False as in its released config).
- `physics`: a `SceneOptions` or dict (box masses in kg, box friction; positive finite
  numbers). Anything else raises `ValueError` naming the option.
- Reset options: `constraint_types`, `observed_constraint_types` (dict name→type or list in
  slot order), `target`, `objects` (list of pool names, in slot order). A value of another kind
  (None, a number, a bare string) raises `ValueError` naming the option.

## Memory

Each multiset of object kinds is its own compiled MuJoCo model, about 43 MB whatever
`n_objects` (nearly all of it the arm's meshes). Compiled models are shared by every env of
the process, in `vltsafe_bench.sim.scene.MODEL_CACHE`, which holds at most
`MODEL_CACHE_BYTES` (512 MiB, about 11 models; `MODEL_CACHE.set_budget(n_bytes)` changes it),
least recently used out. An env keeps up to 16 simulators (an `MjData` each, ~1 MB resident)
for models still in that cache; beyond the budget it holds only the model of its current
scene. `env.unwrapped.model` is this env's own copy of its model, made on first access, so
that editing it changes this env only (until a reset draws other kinds).

## Version history

- v0: first release.
- v0 (same dynamics, margins and default results): keyword arguments `obs_mode`, `on_violation`,
  `width`, `height`, `camera_name`, and the info keys `violation_stack`, `violation_objects`,
  `violation_steps`. Their defaults keep the behaviour of the first release: token
  observations, the episode ends on the first violation, a 256 × 256 front-camera render.
- v0 (same dynamics, margins and outcomes; published results replay exactly): a `sim_unstable`
  step's reward is `min(l_x, g_x)` of the margins its info reports (it was 0.0, more than the
  usual negative step: a learner summing rewards was paid for blowing up the physics). This
  moves the return of episodes that end unstable (none among the published ones) and what a
  learner sees on such steps. Also: `outcome == "timeout"` on the truncated step of the
  registered ids; a step after termination, a reset whose 10 starts all fail, numpy integer
  seeds (now accepted), other bad seeds, actions, reset options and physics values now raise
  clear errors instead of passing silently or failing inside gymnasium or numpy.
- v0 (same dynamics, margins and default results): keyword argument `failure_check` ("margin",
  the default, as before; "contact", the paper's contact check) and the info keys
  `failure_check` and `failed`.
"""
from __future__ import annotations

from collections.abc import Mapping

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from vltsafe_bench import domains
from vltsafe_bench.core import features as F
from vltsafe_bench.core.margins import constraint_codes, object_margins, target_margin
from vltsafe_bench.core.observations import N_ONE_HOTS, STATE_HIGH, STATE_LOW, state_vector, token_one_hots
from vltsafe_bench.core.contacts import centre_distance_xy, contact_outcome, yaw_angle, yaw_change
from vltsafe_bench.core.outcomes import FAILURE_CHECKS, ON_VIOLATION, classify, episode_ends, inside_workspace
from vltsafe_bench.core.placement import sample_placement
from vltsafe_bench.core.tokens import build_tokens
from vltsafe_bench.envs.episode import EpisodeDraw, EpisodeState, slot_order
from vltsafe_bench.envs.options import (OBS_MODES, check_choice, checked_action, checked_n_objects,
                                        checked_physics, checked_positive_int, checked_reset_options,
                                        checked_seed, types_from_option)
from vltsafe_bench.sim.grasp import grasp_bottom_box
from vltsafe_bench.sim.objects import TRAINING_KINDS
from vltsafe_bench.sim.scene import CAMERAS, MODEL_CACHE, SceneOptions, build_scene
from vltsafe_bench.sim.simulator import SUBSTEPS, Simulator

DT = 0.002 * SUBSTEPS  # s per env step
START_RESAMPLES = 10
_INF_PADDING = np.full(F.MAX_OBJECTS, np.inf, dtype=np.float32)
SIMULATOR_CACHE = 16  # simulators kept per env, one per multiset of object kinds (see _simulator)


def _observation_space(obs_mode: str, width: int, height: int) -> spaces.Space:
    mask = spaces.Box(0.0, 1.0, (F.N_TOKENS,), np.float32)
    if obs_mode == "state":
        return spaces.Box(STATE_LOW, STATE_HIGH, dtype=np.float32)
    if obs_mode == "rgb":
        return spaces.Dict({
            "image": spaces.Box(0, 255, (height, width, 3), np.uint8),
            "one_hots": spaces.Box(0.0, 1.0, (F.N_TOKENS, N_ONE_HOTS), np.float32),
            "token_mask": mask,
        })
    return spaces.Dict({
        "tokens": spaces.Box(-np.inf, np.inf, (F.N_TOKENS, F.N_FEATURES), np.float32),
        "token_mask": mask,
    })


def _copy_observation(observation):
    if isinstance(observation, np.ndarray):
        return observation.copy()
    return {key: value.copy() for key, value in observation.items()}


class PullFromStackEnv(gym.Env):
    __doc__ = __doc__
    metadata = {"render_modes": ["rgb_array"], "render_fps": int(round(1 / DT))}

    def __init__(self, domain: str = "RandomConst", n_objects: int = 6, render_mode: str | None = None,
                 uncrowded: bool = False, physics: SceneOptions | Mapping | None = None, *,
                 obs_mode: str = "tokens", on_violation: str = "terminate", failure_check: str = "margin",
                 width: int = 256, height: int = 256, camera_name: str = "front"):
        domains.check_domain(domain)
        n_objects = checked_n_objects(n_objects)
        if render_mode is not None:
            check_choice("render_mode", render_mode, self.metadata["render_modes"])
        check_choice("obs_mode", obs_mode, OBS_MODES)
        check_choice("on_violation", on_violation, ON_VIOLATION)
        check_choice("failure_check", failure_check, FAILURE_CHECKS)
        check_choice("camera_name", camera_name, CAMERAS)
        self.width, self.height = checked_positive_int("width", width), checked_positive_int("height", height)
        self.camera_name = camera_name
        self.obs_mode = obs_mode
        self.on_violation = on_violation
        self.failure_check = failure_check
        self._contact_check = failure_check == "contact"  # the default path reads no contacts
        self._tokens_mode = obs_mode == "tokens"  # one test per step keeps the default path as it was
        self.domain = domain
        self.n_objects = n_objects
        self.render_mode = render_mode
        self.uncrowded = bool(uncrowded)
        self.physics = checked_physics(physics)
        self.action_space = spaces.Box(-1.0, 1.0, (3,), np.float32)
        self.observation_space = _observation_space(obs_mode, self.width, self.height)
        self._simulators: dict[tuple[str, ...], Simulator] = {}
        # A model to show before the first reset: the training kinds, cycled.
        first_kinds = [TRAINING_KINDS[i % len(TRAINING_KINDS)] for i in range(self.n_objects)]
        self.sim = self._simulator(tuple(sorted(first_kinds)))
        self._episode: EpisodeState | None = None  # None until the first reset
        self._violation_steps = 0
        self._refuse_step: str | None = "call reset() before step()"  # why step() is refused, or None

    # --- MuJoCo handles, as Gymnasium's MuJoCo envs expose them (valid until the next reset).
    @property
    def model(self):
        # Compiled scenes are shared by the envs of a process: hand out this env's own copy, so
        # that editing it changes this env only.
        return self.sim.own_model()

    @property
    def data(self):
        return self.sim.data

    def _simulator(self, sorted_kinds: tuple[str, ...]) -> Simulator:
        """The simulator of these kinds, kept while its compiled model is in the process's model
        cache (``MODEL_CACHE``, bounded by bytes): beyond that budget an env holds at most the
        model of the scene it is using, and the MjData of up to SIMULATOR_CACHE simulators."""
        model = build_scene(sorted_kinds, self.physics)  # also marks the model recently used
        sim = self._simulators.get(sorted_kinds)
        if sim is None or sim.compiled is not model:  # new kinds, or evicted and compiled again
            if sim is not None:
                self._simulators.pop(sorted_kinds).close_renderer()
            elif len(self._simulators) >= SIMULATOR_CACHE:
                self._simulators.pop(next(iter(self._simulators))).close_renderer()
            sim = self._simulators[sorted_kinds] = Simulator(sorted_kinds, self.physics)
        for kinds, cached in list(self._simulators.items()):
            # Neither an evicted model nor a private copy (an edited model) outlives its use.
            if cached is not sim and (cached.owns_model or not MODEL_CACHE.holds(cached.compiled)):
                self._simulators.pop(kinds).close_renderer()
        return sim

    # --- episode set-up --------------------------------------------------------------------

    def _default_kinds(self) -> list[str]:
        """n kinds from the training six: a random subset, then further random copies."""
        kinds: list[str] = []
        while len(kinds) < self.n_objects:
            order = self.np_random.permutation(len(TRAINING_KINDS))[: self.n_objects - len(kinds)]
            kinds += [TRAINING_KINDS[i] for i in order]
        return kinds

    def _draw_episode(self, options: dict) -> EpisodeDraw:
        """The episode's objects, slot order, types and target.

        Every random draw is made whether or not an option pins its result, so pinning one
        part of a scene (say the target) leaves the rest of the seeded scene as it was.
        """
        rng = self.np_random
        default_kinds = self._default_kinds()
        permutation = rng.permutation(self.n_objects)
        slot_kinds = list(options["objects"]) if "objects" in options else default_kinds
        sorted_kinds = tuple(sorted(slot_kinds))
        sim = self._simulator(sorted_kinds)
        order = slot_order(sorted_kinds, slot_kinds)
        if "objects" not in options:
            order = order[permutation]
        names = tuple(sim.instances[i] for i in order)
        true_types = domains.sample_constraint_types(self.domain, names, rng)
        if "constraint_types" in options:
            true_types = types_from_option("constraint_types", options["constraint_types"], names)
        observed = (types_from_option("observed_constraint_types", options["observed_constraint_types"], names)
                    if "observed_constraint_types" in options else true_types)
        target = F.TARGETS[int(rng.integers(len(F.TARGETS)))]
        target = options.get("target", target)
        return EpisodeDraw(sim=sim, order=order, names=names, types=true_types,
                           type_codes=constraint_codes(true_types), observed=observed, target=target)

    def _start(self, draw: EpisodeDraw) -> EpisodeState:
        """Place the drawn scene, let it settle and grasp the bottom box: the episode's start."""
        sim = draw.sim
        sim.set_object_order(draw.order)
        halves, lifts = sim.resting_boxes()
        boxes, objects = sample_placement(self.np_random, halves[:2], halves[2:], lifts[2:],
                                          draw.types, draw.target, self.uncrowded)
        sim.reset(boxes, objects)
        settled_top = grasp_bottom_box(sim)
        # Objects turn from where the episode starts; the margin check reads no rotations.
        start_yaw = yaw_angle(sim.object_rotations()) if self._contact_check else None
        return EpisodeState.after_start(draw, settled_top, start_yaw)

    # --- gymnasium API ---------------------------------------------------------------------

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        self._refuse_step = "call reset() before step()"  # until this reset succeeds
        super().reset(seed=checked_seed(seed))
        options = checked_reset_options(options, self.n_objects)
        for _ in range(START_RESAMPLES):
            draw = self._draw_episode(options)
            self.sim = draw.sim
            self._episode = self._start(draw)
            self._prev_ee = self.sim.ee_position
            self._violation_steps = 0
            observation, info, _ = self._observe(np.zeros(3))
            # By the margins under either check (a margin-clear start passes the contact check),
            # so that a seed draws the same scene under both.
            if info["outcome"] == "running" and not info["violated"]:
                break
        else:
            raise RuntimeError(
                f"no valid start for seed {seed} in {START_RESAMPLES} tries: the last one began "
                f"{info['outcome']!r} ({info['violated'] or 'no violation'}); the options may pin an "
                f"impossible scene (too many objects for the table with these constraint types?)")
        self._last = (observation, info)
        self._refuse_step = None
        return observation, info

    def step(self, action):
        if self._refuse_step is not None:
            raise RuntimeError(self._refuse_step)
        if type(action) is np.ndarray and action.shape == (3,) and action.dtype.kind in "fiu":
            action = action.astype(np.float64)  # the usual action: a real (3,) array
        else:
            action = checked_action(action)
        if not np.isfinite(action).all():
            bad = np.flatnonzero(~np.isfinite(action)).tolist()
            raise ValueError(f"action entries {bad} are not finite: {action.tolist()}")
        sim = self.sim
        sim.move_target(np.minimum(np.maximum(action, -1.0), 1.0))  # = np.clip, with less overhead
        previous = self._prev_ee
        sim.step_physics()
        if not sim.stable():
            # The state is garbage: report the last valid observation (a copy: callers keep them).
            observation, info = self._last
            info = dict(info, g_objects=info["g_objects"].copy(), outcome="sim_unstable", violated="", failed="",
                        is_success=False, cost=0.0, violation_stack=0.0,
                        violation_objects=np.zeros(F.MAX_OBJECTS, np.float32))
            self._refuse_step = "the episode ended (outcome 'sim_unstable'); call reset() before step()"
            # The reward of the margins the info reports (those of the last valid state).
            return _copy_observation(observation), min(info["l_x"], info["g_x"]), True, False, info
        ee = sim.ee_position
        observation, info, ended = self._observe((ee - previous) / DT)
        if info["cost"]:
            self._violation_steps += 1
            info["violation_steps"] = self._violation_steps
        self._prev_ee = ee
        self._last = (observation, info)
        if ended:
            self._refuse_step = f"the episode ended (outcome {info['outcome']!r}); call reset() before step()"
        reward = min(info["l_x"], info["g_x"])
        return observation, reward, ended, False, info

    def _observe(self, ee_velocity: np.ndarray):
        episode = self._episode
        state = self.sim.read()
        bottom = state.box_centre[0]
        # = target_margin(bottom, goal) and stack_margin(top, settled), in one call
        l_x, g_stack = target_margin(state.box_centre, *episode.box_regions).tolist()
        g_objects = object_margins(episode.type_codes, bottom, state.box_half[0], state.box_velocity[0],
                                   state.object_centre, state.object_half, state.object_velocity)
        g_x = min(g_stack, float(g_objects.min()))  # = safety_margin(g_stack, g_objects)
        ee = state.ee_position
        in_workspace = inside_workspace(state.stack_points)
        outcome, violated = classify(l_x, g_stack, g_objects, episode.names, in_workspace, True)
        failed = violated
        if self._contact_check:
            outcome, failed = contact_outcome(
                l_x, g_stack, episode.type_codes, self.sim.bottom_box_contacts(),
                yaw_change(yaw_angle(self.sim.object_rotations()), episode.start_yaw),
                centre_distance_xy(bottom, state.object_centre), episode.names, in_workspace)
        tokens, mask = build_tokens(ee, ee_velocity, state.box_centre, state.box_velocity, state.box_half,
                                    state.object_centre, state.object_velocity, state.object_half,
                                    episode.observed, episode.target)
        padded = _INF_PADDING.copy()
        padded[: len(g_objects)] = g_objects
        cost = 1.0 if g_x < 0 else 0.0
        info = {
            "l_x": l_x, "g_x": g_x, "g_stack": g_stack, "g_objects": padded,
            "constraint_types": episode.types, "observed_constraint_types": episode.observed,
            "object_names": episode.names, "target": episode.target,
            "cost": cost, "is_success": outcome == "success",
            "outcome": outcome, "violated": violated,
            "failure_check": self.failure_check, "failed": failed,
            # -(+inf) padding gives 0; the arithmetic is skipped on the (usual) safe step
            "violation_stack": max(-g_stack, 0.0) if cost else 0.0,
            "violation_objects": np.maximum(-padded, 0.0) if cost else np.zeros(F.MAX_OBJECTS, np.float32),
            "violation_steps": self._violation_steps,
        }
        if self._tokens_mode:
            observation = {"tokens": tokens, "token_mask": mask}
        elif self.obs_mode == "state":
            observation = state_vector(tokens, mask)
        else:
            observation = {"image": self.sim.render(self.camera_name, self.width, self.height),
                           "one_hots": token_one_hots(tokens), "token_mask": mask}
        return observation, info, episode_ends(outcome, in_workspace, self.on_violation)

    def render(self):
        if self.render_mode != "rgb_array":
            return None
        return self.sim.render(self.camera_name, self.width, self.height)

    def close(self):
        for sim in (*self._simulators.values(), self.sim):
            sim.close_renderer()
