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
actor+critic parameter set while the other network's stale gradients are still present (REFERENCE
§6.3); here each network's own gradient is clipped, which is what the clip is meant to do.
"""
from __future__ import annotations

from typing import Any, ClassVar

import numpy as np
import torch as th
from stable_baselines3 import DDPG
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.utils import polyak_update
from torch.nn import functional as F

from vltsafe_bench.algos.backup import reach_avoid_target
from vltsafe_bench.algos.buffer import ReachAvoidReplayBuffer
from vltsafe_bench.policies import NoMaskPolicy, VLTSafePolicy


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
    """

    # The MLP baseline is passed as the class ``MlpPolicy``: SB3 refuses the string "MlpPolicy"
    # for Dict observations (it means its own flat-observation policy there).
    policy_aliases: ClassVar[dict[str, type[BasePolicy]]] = {
        **DDPG.policy_aliases,
        "VLTSafePolicy": VLTSafePolicy,
        "NoMaskPolicy": NoMaskPolicy,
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
        super().__init__(policy, env, *args, replay_buffer_class=replay_buffer_class, _init_setup_model=False, **kwargs)
        self.margin_scale = float(margin_scale)
        self.q_loss_scale = float(q_loss_scale)
        self.max_grad_norm = max_grad_norm
        self.start_steps = self.learning_starts if start_steps is None else int(start_steps)
        if _init_setup_model:
            self._setup_model()

    def _sample_action(self, learning_starts: int, action_noise=None, n_envs: int = 1):
        return super()._sample_action(self.start_steps, action_noise, n_envs)

    def _clip(self, parameters) -> None:
        if self.max_grad_norm is not None:
            th.nn.utils.clip_grad_norm_(parameters, self.max_grad_norm)

    def train(self, gradient_steps: int, batch_size: int = 100) -> None:
        self.policy.set_training_mode(True)
        self._update_learning_rate([self.actor.optimizer, self.critic.optimizer])

        actor_losses, critic_losses, targets = [], [], []
        for _ in range(gradient_steps):
            self._n_updates += 1
            data = self.replay_buffer.sample(batch_size, env=self._vec_normalize_env)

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
            critic_losses.append(critic_loss.item())
            targets.append(target.mean().item())

            if self._n_updates % self.policy_delay == 0:
                self.critic.requires_grad_(False)  # the actor step needs d/da only
                actor_loss = -self.critic.q1_forward(data.observations, self.actor(data.observations)).mean()
                self.actor.optimizer.zero_grad()
                actor_loss.backward()
                self._clip(self.actor.parameters())
                self.actor.optimizer.step()
                self.critic.requires_grad_(True)
                actor_losses.append(actor_loss.item())

                polyak_average(self.critic.parameters(), self.critic_target.parameters(), self.tau)
                polyak_average(self.actor.parameters(), self.actor_target.parameters(), self.tau)
                polyak_update(self.critic_batch_norm_stats, self.critic_batch_norm_stats_target, 1.0)
                polyak_update(self.actor_batch_norm_stats, self.actor_batch_norm_stats_target, 1.0)

        self.logger.record("train/n_updates", self._n_updates, exclude="tensorboard")
        self.logger.record("train/critic_loss", np.mean(critic_losses))
        self.logger.record("train/target_mean", np.mean(targets))
        if actor_losses:
            self.logger.record("train/actor_loss", np.mean(actor_losses))
