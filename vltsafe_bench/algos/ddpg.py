"""ReachAvoidDDPG: SB3's DDPG with the discounted reach-avoid critic target.

SB3 builds DDPG as TD3 with settings (one critic, no target smoothing, no policy delay). This class
does the same one level down: it keeps DDPG's settings and replaces what the reach-avoid objective
changes, and nothing else:

- ``train()``: the critic target is :func:`~vltsafe_bench.algos.backup.reach_avoid_target` on the
  margins of s' from :class:`~vltsafe_bench.algos.buffer.ReachAvoidReplayBuffer` (the post-decision
  value ``Q(s, a) = V(s')``; see the backup module for why and for episode ends), the critic loss
  is scaled by ``q_loss_scale``, each network's gradient is clipped to ``max_grad_norm``, and the
  critic is frozen during the actor step (as in the reference; it only saves work).
- ``_sample_action()``: uniform random actions for the first ``start_steps`` steps, independently
  of ``learning_starts`` (the reference explores at random for 10 000 steps but starts updating
  after 1 000; SB3 ties both to ``learning_starts``).

The env's reward (``min(l, g)``) is stored but unused. Margins are multiplied by ``margin_scale``
before the backup (the reference works in millimetres: 1000); the env stays in metres.

Deviation from the reference, on purpose: the reference clips each step's gradient over the joint
actor+critic parameter set while the other network's stale gradients are still present
(docs/reference.md §6.3); here each network's own gradient is clipped, which is what the clip is
meant to do.
"""
from __future__ import annotations

from typing import Any, ClassVar

import numpy as np
import torch as th
from stable_baselines3 import DDPG
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.utils import polyak_update
from torch.nn import functional as F

from vltsafe_bench import policies
from vltsafe_bench.algos.backup import reach_avoid_target
from vltsafe_bench.algos.buffer import ReachAvoidReplayBuffer, ReachAvoidReplayBufferSamples
from vltsafe_bench.algos.demo_losses import (
    MODE_CHOICE_WEIGHT,
    NEAR_CONSTRAINT_MARGIN,
    behaviour_cloning_loss,
    mode_cloning_loss,
    near_constraint_weights,
    preactivation_penalty,
    q_filter,
    saturation_stats,
)
from vltsafe_bench.methods import BUILTIN_METHODS
from vltsafe_bench.policies.modes import ModeHead, selected


def polyak_average(params, target_params, tau: float) -> None:
    """target <- (1 - tau) * target + tau * online, in one fused call per network.

    The same update as SB3's ``polyak_update``, which loops over the tensors one at a time; with
    the transformers' ~100 small tensors per network that loop cost several ms per update on CPU.
    """
    with th.no_grad():
        th._foreach_lerp_(list(target_params), list(params), tau)


class ReachAvoidDDPG(DDPG):
    """DDPG with the discounted reach-avoid backup (VLTSafe App. 8.1.3).

    Takes every argument of :class:`stable_baselines3.DDPG`, plus:

    :param margin_scale: factor applied to ``l_x`` and ``g_x`` (metres) before the backup; the
        critic then predicts values in these units (reference: 1000, i.e. millimetres).
    :param q_loss_scale: factor on the critic's mean squared error (reference: 1000).
    :param max_grad_norm: gradient-norm clip of each network's step (reference: 5.0); ``None``
        disables clipping.
    :param start_steps: env steps with uniform random actions; ``None`` means ``learning_starts``
        (SB3's behaviour).
    :param demo_share: fraction of each batch drawn from the demonstrations once
        :meth:`set_demonstrations` gave them (0: none).
    :param bc_weight: weight of the Q-filtered behaviour-cloning term in the actor's loss; when
        it is used, the actor's Q term is divided by its batch mean magnitude (as in TD3+BC).
    :param use_q_filter: clone an expert action only where the critic values it above the actor's
        own (the Q-filter); ``False`` clones every labelled row (as TD3+BC does).
    :param preactivation_penalty: weight of ``mean(u²)`` on the actor's pre-tanh outputs ``u``.
    :param mode_choice_weight: weight of the scores' cross-entropy in a multi-mode actor's
        cloning loss (:func:`~vltsafe_bench.algos.demo_losses.mode_cloning_loss`).
    :param near_constraint_weight: in the cloning steps (pre-training and :meth:`clone_step`, not
        the RL phase), how much more a labelled row counts whose next state's safety margin is
        below ``near_constraint_margin`` (m)
        (:func:`~vltsafe_bench.algos.demo_losses.near_constraint_weights`); 1: every row alike.
    """

    # The transformer methods' policies by name. The MLP baseline is passed as the class
    # ``MlpPolicy``: SB3 refuses the string "MlpPolicy" for Dict observations (it means its own
    # flat-observation policy there).
    policy_aliases: ClassVar[dict[str, type[BasePolicy]]] = {
        **DDPG.policy_aliases,
        **{m.policy: getattr(policies, m.policy) for m in BUILTIN_METHODS if m.trainable and m.attention},
    }
    replay_buffer: ReachAvoidReplayBuffer

    def __init__(
        self,
        policy,
        env,
        *args: Any,
        margin_scale: float = 1000.0,
        q_loss_scale: float = 1000.0,
        max_grad_norm: float | None = 5.0,
        start_steps: int | None = None,
        demo_share: float = 0.0,
        bc_weight: float = 0.0,
        use_q_filter: bool = True,
        preactivation_penalty: float = 0.0,
        mode_choice_weight: float = MODE_CHOICE_WEIGHT,
        near_constraint_weight: float = 1.0,
        near_constraint_margin: float = NEAR_CONSTRAINT_MARGIN,
        replay_buffer_class: type[ReachAvoidReplayBuffer] = ReachAvoidReplayBuffer,
        _init_setup_model: bool = True,
        **kwargs: Any,
    ):
        if not issubclass(replay_buffer_class, ReachAvoidReplayBuffer):
            raise ValueError(
                f"replay_buffer_class must be ReachAvoidReplayBuffer or a subclass, got {replay_buffer_class!r}"
            )
        if not margin_scale > 0:
            raise ValueError(f"margin_scale must be > 0, got {margin_scale!r}")
        if not q_loss_scale > 0:
            raise ValueError(f"q_loss_scale must be > 0, got {q_loss_scale!r}")
        if max_grad_norm is not None and not max_grad_norm > 0:
            raise ValueError(f"max_grad_norm must be > 0 or None, got {max_grad_norm!r}")
        if not 0.0 <= demo_share <= 1.0:
            raise ValueError(f"demo_share must lie in [0, 1], got {demo_share!r}")
        for name, value in (("bc_weight", bc_weight), ("preactivation_penalty", preactivation_penalty),
                            ("mode_choice_weight", mode_choice_weight)):
            if not value >= 0:
                raise ValueError(f"{name} must be >= 0, got {value!r}")
        if not near_constraint_weight >= 1:
            raise ValueError(f"near_constraint_weight must be >= 1 (1: every row alike), "
                             f"got {near_constraint_weight!r}")
        if not near_constraint_margin > 0:
            raise ValueError(f"near_constraint_margin must be > 0 (metres), got {near_constraint_margin!r}")
        # an actor with action chunks needs each transition's later labels: size the buffer for them
        horizon = getattr((kwargs.get("policy_kwargs") or {}).get("transformer"), "actor_horizon", 1)
        kwargs["replay_buffer_kwargs"] = {"label_horizon": horizon, **(kwargs.get("replay_buffer_kwargs") or {})}
        super().__init__(policy, env, *args, replay_buffer_class=replay_buffer_class, _init_setup_model=False, **kwargs)
        self.margin_scale = float(margin_scale)
        self.q_loss_scale = float(q_loss_scale)
        self.max_grad_norm = max_grad_norm
        self.start_steps = self.learning_starts if start_steps is None else int(start_steps)
        self.demo_share = float(demo_share)
        self.bc_weight = float(bc_weight)
        self.use_q_filter = bool(use_q_filter)
        self.preactivation_penalty = float(preactivation_penalty)
        self.mode_choice_weight = float(mode_choice_weight)
        self.near_constraint_weight = float(near_constraint_weight)
        self.near_constraint_margin = float(near_constraint_margin)
        self.demo_buffer: ReachAvoidReplayBuffer | None = None
        self.expert = None
        if _init_setup_model:
            self._setup_model()

    def _sample_action(self, learning_starts: int, action_noise=None, n_envs: int = 1):
        return super()._sample_action(self.start_steps, action_noise, n_envs)

    def _clip(self, parameters) -> None:
        if self.max_grad_norm is not None:
            th.nn.utils.clip_grad_norm_(parameters, self.max_grad_norm)

    # --- demonstrations ------------------------------------------------------------------

    def _excluded_save_params(self) -> list[str]:
        # The demonstrations are data with their own file; a checkpoint must not copy them.
        return [*super()._excluded_save_params(), "demo_buffer", "expert"]

    def set_demonstrations(self, buffer: ReachAvoidReplayBuffer | None) -> None:
        """Use ``buffer`` (transitions of a demonstrator) for the demonstration share of each
        batch, the behaviour-cloning term and :meth:`pretrain`. ``None`` removes them."""
        if buffer is not None and buffer.size() == 0:
            raise ValueError("the demonstration buffer is empty")
        if buffer is not None and buffer.label_horizon != self.replay_buffer.label_horizon:
            raise ValueError(f"the demonstrations carry labels for chunks of {buffer.label_horizon} steps, the "
                             f"replay buffer for {self.replay_buffer.label_horizon}: build both for the actor's "
                             f"horizon ({self._actor_horizon()})")
        self.demo_buffer = buffer

    def set_expert(self, expert) -> None:
        """Label the state of every transition collected from now on with ``expert``'s action
        (anything with SB3's ``predict``; DAgger-style), so that the Q-filtered cloning term also
        covers the states the learner itself visits. ``None`` stops labelling."""
        self.expert = expert

    def _store_transition(self, replay_buffer, buffer_action, new_obs, reward, dones, infos) -> None:
        if self.expert is not None:
            labels, _ = self.expert.predict(self._last_obs, deterministic=True)
            replay_buffer.pending_expert_actions = np.asarray(labels, dtype=np.float32).reshape(len(dones), -1)
        super()._store_transition(replay_buffer, buffer_action, new_obs, reward, dones, infos)

    def _demo_rows(self, batch_size: int, share: float) -> int:
        if self.demo_buffer is None or share == 0.0:
            return 0
        return min(batch_size, int(round(share * batch_size)))

    def _sample(self, batch_size: int, demo_share: float | None = None) -> tuple[ReachAvoidReplayBufferSamples, int]:
        """A batch whose last ``n_demo`` rows come from the demonstrations (``demo_share`` of it;
        ``None``: the model's ``demo_share``, all of it while the replay buffer is empty); returns
        (batch, n_demo)."""
        if demo_share is None:
            demo_share = self.demo_share if self.replay_buffer.size() or self.demo_buffer is None else 1.0
        n_demo = self._demo_rows(batch_size, demo_share)
        if n_demo == 0:
            return self.replay_buffer.sample(batch_size, env=self._vec_normalize_env), 0
        demo = self.demo_buffer.sample(n_demo)
        if n_demo == batch_size:
            return demo, n_demo
        own = self.replay_buffer.sample(batch_size - n_demo, env=self._vec_normalize_env)
        return concatenate_samples(own, demo), n_demo

    def actor_chunks(self, observations) -> tuple[th.Tensor, th.Tensor | None]:
        """Pre-tanh values of the actor's candidate action chunks (B, K, H, A) and their scores
        (B, K), for a batch; a single-head actor has K = H = 1 and no scores (``None``)."""
        actor = self.actor
        features = actor.extract_features(observations, actor.features_extractor)
        if isinstance(actor.mu, ModeHead):
            return actor.mu.chunks(features)
        return actor.mu[:-1](features)[:, None, None], None

    def actor_candidates(self, observations) -> tuple[th.Tensor, th.Tensor | None]:
        """Pre-tanh values of the actor's candidate actions (B, K, A) (each chunk's first step)
        and their scores (B, K), for a batch, as :meth:`actor_chunks`."""
        chunks, scores = self.actor_chunks(observations)
        return chunks[:, :, 0], scores

    def _actor_horizon(self) -> int:
        return self.actor.mu.horizon if isinstance(self.actor.mu, ModeHead) else 1

    def actor_outputs(self, observations) -> tuple[th.Tensor, th.Tensor]:
        """The actor's actions and their pre-tanh values ``u`` (``a = tanh(u)``) for a batch."""
        pre_tanh = self._chosen(*self.actor_candidates(observations))
        return th.tanh(pre_tanh), pre_tanh

    def critic_choice(self, observations) -> th.Tensor:
        """The actor's candidate actions (B, A) that the critic values most (``Q1``), for a batch:
        a test of the critic, which ranks the candidates the actor's scores choose among."""
        with th.no_grad():
            candidates = th.tanh(self.actor_candidates(observations)[0])  # (B, K, A)
            rows, count = candidates.shape[:2]
            repeated = {key: value.repeat_interleave(count, dim=0) for key, value in observations.items()}
            q = self.critic.q1_forward(repeated, candidates.reshape(rows * count, -1)).reshape(rows, count)
            return selected(candidates, q)

    @staticmethod
    def _chosen(candidates: th.Tensor, scores: th.Tensor | None) -> th.Tensor:
        return candidates[:, 0] if scores is None else selected(candidates, scores)

    def saturation(self, observations) -> dict[str, float]:
        """:func:`~vltsafe_bench.algos.demo_losses.saturation_stats` of the actor on a batch."""
        with th.no_grad():
            actions, pre_tanh = self.actor_outputs(observations)
        return saturation_stats(actions, pre_tanh)

    # --- gradient steps --------------------------------------------------------------------

    def _critic_step(self, data: ReachAvoidReplayBufferSamples) -> tuple[float, float]:
        with th.no_grad():
            next_actions = self.actor_target(data.next_observations)
            q_next = th.cat(self.critic_target(data.next_observations, next_actions), dim=1)
            q_next, _ = th.min(q_next, dim=1, keepdim=True)
            target = reach_avoid_target(
                self.margin_scale * data.l_next, self.margin_scale * data.g_next, q_next, data.dones, self.gamma
            )
        current_q = self.critic(data.observations, data.actions)
        critic_loss = self.q_loss_scale * sum(F.mse_loss(q, target) for q in current_q)
        self.critic.optimizer.zero_grad()
        critic_loss.backward()
        self._clip(self.critic.parameters())
        self.critic.optimizer.step()
        return critic_loss.item(), target.mean().item()

    def _actor_step(self, data: ReachAvoidReplayBufferSamples, q_weight: float = 1.0) -> dict[str, float]:
        """One actor step: ``-q_weight·Q(s, mu(s))`` + Q-filtered cloning of the rows that carry an
        expert action (demonstration rows, and own rows labelled by ``expert``) + the pre-activation
        penalty. ``q_weight=0`` is pure behaviour cloning of those rows."""
        self.critic.requires_grad_(False)  # the actor step needs d/da only
        chunks, scores = self.actor_chunks(data.observations)
        candidates = chunks[:, :, 0]
        pre_tanh = self._chosen(candidates, scores)
        actions = th.tanh(pre_tanh)
        loss = self.preactivation_penalty * preactivation_penalty(chunks)
        stats: dict[str, float] = {}
        labelled = ~th.isnan(data.expert_actions).any(dim=1)  # demonstration rows, and expert-labelled own rows
        cloning = bool(labelled.any()) and (self.bc_weight > 0 or not q_weight)
        if q_weight:
            q_policy = self.critic.q1_forward(data.observations, actions)
            q_term = q_policy.mean()
            if cloning:
                # TD3+BC's normalisation: the Q term has magnitude ~1 whatever the critic's units,
                # so bc_weight means the same thing for every margin scale and training stage.
                q_term = q_term / q_policy.abs().mean().detach().clamp(min=1e-6)
            loss = loss - q_weight * q_term
            stats["actor_q"] = q_policy.mean().item()
        if cloning:
            obs = {k: v[labelled] for k, v in data.observations.items()}
            expert = data.expert_actions[labelled]
            if q_weight:
                if self.use_q_filter:
                    with th.no_grad():
                        keep = q_filter(self.critic.q1_forward(obs, expert), q_policy[labelled].detach())
                else:
                    keep = th.ones_like(expert[:, :1])
                weight = self.bc_weight
            else:  # pure cloning: the rows near a constraint may count more
                keep = near_constraint_weights(data.g_next[labelled], self.near_constraint_margin,
                                               self.near_constraint_weight)
                weight = 1.0
            if scores is None:
                bc = behaviour_cloning_loss(actions[labelled], expert, keep)
            else:
                later = data.expert_future[labelled]  # (n, F, A); F = 0 without chunks
                steps = min(later.shape[1], chunks.shape[2] - 1)
                bc = mode_cloning_loss(th.tanh(candidates[labelled]), scores[labelled], expert, keep,
                                       choice_weight=self.mode_choice_weight,
                                       later_steps=th.tanh(chunks[labelled, :, 1 : 1 + steps]),
                                       later_labels=later[:, :steps])
            loss = loss + weight * bc
            stats.update(bc_loss=bc.item(), q_filter_kept=keep.mean().item())
        self.actor.optimizer.zero_grad()
        loss.backward()
        self._clip(self.actor.parameters())
        self.actor.optimizer.step()
        self.critic.requires_grad_(True)
        stats["actor_loss"] = loss.item()
        stats.update(saturation_stats(actions, pre_tanh))
        return stats

    def _update_targets(self, critic: bool = True, actor: bool = True) -> None:
        if critic:
            polyak_average(self.critic.parameters(), self.critic_target.parameters(), self.tau)
            polyak_update(self.critic_batch_norm_stats, self.critic_batch_norm_stats_target, 1.0)
        if actor:
            polyak_average(self.actor.parameters(), self.actor_target.parameters(), self.tau)
            polyak_update(self.actor_batch_norm_stats, self.actor_batch_norm_stats_target, 1.0)

    def train(self, gradient_steps: int, batch_size: int = 100) -> None:
        self.policy.set_training_mode(True)
        self._update_learning_rate([self.actor.optimizer, self.critic.optimizer])

        critic_losses, targets, actor_stats = [], [], []
        for _ in range(gradient_steps):
            self._n_updates += 1
            data, _ = self._sample(batch_size)
            critic_loss, target = self._critic_step(data)
            critic_losses.append(critic_loss)
            targets.append(target)
            if self._n_updates % self.policy_delay == 0:
                actor_stats.append(self._actor_step(data))
                self._update_targets()

        self.logger.record("train/n_updates", self._n_updates, exclude="tensorboard")
        self.logger.record("train/critic_loss", np.mean(critic_losses))
        self.logger.record("train/target_mean", np.mean(targets))
        for key in actor_stats[0] if actor_stats else ():
            reduce = np.max if key == "preactivation_abs_max" else np.mean
            self.logger.record(f"train/{key}", float(reduce([s[key] for s in actor_stats if key in s])))

    def pretrain(self, actor_steps: int, critic_steps: int, batch_size: int) -> dict[str, float]:
        """Pre-train on the demonstrations alone: :meth:`pretrain_actor`, then :meth:`pretrain_critic`."""
        return {**self.pretrain_actor(actor_steps, batch_size), **self.pretrain_critic(critic_steps, batch_size)}

    def pretrain_actor(self, steps: int, batch_size: int) -> dict[str, float]:
        """Behaviour cloning of the demonstrations; the actor's target network then copies it.
        Returns the last step's losses; logs them under ``pretrain/``."""
        if self.demo_buffer is None:
            raise ValueError("pretraining needs demonstrations: call set_demonstrations first")
        self.policy.set_training_mode(True)
        last: dict[str, float] = {}
        for _ in range(steps):
            last.update(self._actor_step(self.demo_buffer.sample(batch_size), q_weight=0.0))
        self.actor_target.load_state_dict(self.actor.state_dict())
        self._log_pretraining(last)
        return last

    def clone_step(self, batch_size: int, demo_share: float) -> float:
        """One cloning step (no Q term) on ``demo_share`` of a batch from the demonstrations and the
        rest from the replay buffer's labelled rows; the actor's target follows. Returns the loss."""
        if self.demo_buffer is None:
            raise ValueError("cloning needs demonstrations: call set_demonstrations first")
        data, _ = self._sample(batch_size, demo_share if self.replay_buffer.size() else 1.0)
        self.policy.set_training_mode(True)
        stats = self._actor_step(data, q_weight=0.0)
        self._update_targets(critic=False)
        return stats.get("bc_loss", float("nan"))  # nan: no row of the batch carried a label

    def pretrain_critic(self, steps: int, batch_size: int) -> dict[str, float]:
        """The critic with the reach-avoid backup under the (cloned) actor: its value of the
        demonstrated behaviour, and of the actor's own once the replay buffer holds transitions
        (batches then mix them as training does, ``demo_share`` from the demonstrations).
        Target networks are synchronised with the online ones before and after.
        Returns the last step's losses; logs them under ``pretrain/``."""
        if self.demo_buffer is None:
            raise ValueError("pretraining needs demonstrations: call set_demonstrations first")
        self.policy.set_training_mode(True)
        self.actor_target.load_state_dict(self.actor.state_dict())
        last: dict[str, float] = {}
        for _ in range(steps):
            last["critic_loss"], last["target_mean"] = self._critic_step(self._sample(batch_size)[0])
            self._update_targets(actor=False)
        self.critic_target.load_state_dict(self.critic.state_dict())
        self._log_pretraining(last)
        return last

    def _log_pretraining(self, values: dict[str, float]) -> None:
        for key, value in values.items():
            self.logger.record(f"pretrain/{key}", value)


def concatenate_samples(first: ReachAvoidReplayBufferSamples,
                        second: ReachAvoidReplayBufferSamples) -> ReachAvoidReplayBufferSamples:
    """Rows of ``first`` then rows of ``second``, field by field (observation dicts key by key)."""
    def join(a, b):
        if isinstance(a, dict):
            return {k: th.cat([a[k], b[k]]) for k in a}
        return th.cat([a, b])

    return ReachAvoidReplayBufferSamples(*(join(a, b) for a, b in zip(first, second)))
