"""Losses and diagnostics of demonstration-seeded DDPG, as pure functions of tensors.

ReachAvoidDDPG learns from demonstrations the way DDPGfD and "Overcoming Exploration in RL
with Demonstrations" (Nair et al., 2018) do, on the reach-avoid critic:

- a fixed share of every batch comes from the demonstrations, so the critic keeps seeing the
  states where the task is solved while its own data is still poor;
- the actor's loss adds a behaviour-cloning term on the demonstration rows, kept only where
  the critic values the demonstrated action above the actor's own (the *Q-filter*): once the
  critic prefers the actor's action, imitation stops pulling it back;
- a small penalty on the actor's pre-tanh outputs keeps it off the tanh plateau, where its
  gradient vanishes and it can no longer learn (the saturated actor outputs ±1 on every step).
- an actor with several candidate actions (``vltsafe_bench.policies.modes``) clones
  winner-take-all: a demonstrated action trains only the candidate nearest to it, and the
  candidates' scores learn which one that was; with action chunks the candidate nearest the
  labels of the next steps as well;
- the cloning steps may weigh the rows near a constraint more than the others (where a
  learner's few millimetres of error decide between success and failure).

Every function here takes plain tensors and returns tensors; :class:`ReachAvoidDDPG` wires them.
"""
from __future__ import annotations

import torch

__all__ = ["q_filter", "behaviour_cloning_loss", "mode_cloning_loss", "chunk_error", "near_constraint_weights",
           "preactivation_penalty", "saturation_stats", "SATURATION_BOUND", "MODE_CHOICE_WEIGHT", "MODE_SPREAD_WEIGHT",
           "MODE_FUTURE_WEIGHT", "NEAR_CONSTRAINT_MARGIN"]

SATURATION_BOUND = 0.99
"""An action entry with ``|a| > SATURATION_BOUND`` counts as at the bound of [-1, 1]."""


def q_filter(q_demo: torch.Tensor, q_policy: torch.Tensor) -> torch.Tensor:
    """1.0 where the critic values the demonstrated action strictly above the actor's, else 0.0.

    :param q_demo: ``Q(s, a_demo)``, shape (B, 1).
    :param q_policy: ``Q(s, mu(s))``, shape (B, 1).
    :return: float mask of shape (B, 1), without gradient.
    """
    return (q_demo > q_policy).to(q_demo.dtype).detach()


def behaviour_cloning_loss(actions: torch.Tensor, demo_actions: torch.Tensor, keep: torch.Tensor) -> torch.Tensor:
    """Mean over the batch of ``keep * ||actions - demo_actions||²`` (0 for an empty batch).

    The mean is over all rows, kept or not, so that the term shrinks as the Q-filter lets go
    instead of staying at full strength on the few rows still kept.

    :param actions: the actor's actions, (B, A).
    :param demo_actions: the demonstrated actions, (B, A).
    :param keep: (B, 1) weights in [0, 1], e.g. from :func:`q_filter`.
    """
    if actions.shape[0] == 0:
        return actions.sum() * 0.0
    squared = ((actions - demo_actions) ** 2).sum(dim=1, keepdim=True)
    return (keep * squared).mean()


MODE_CHOICE_WEIGHT = 0.1
"""Weight of the scores' cross-entropy (which candidate is nearest the demonstrated action)
against the nearest candidate's squared error, in :func:`mode_cloning_loss`."""
MODE_SPREAD_WEIGHT = 0.01
"""Weight of every candidate's squared error: a weak pull that keeps a candidate no demonstrated
action is nearest to from drifting off where no state would ever select it."""


MODE_FUTURE_WEIGHT = 0.5
"""Weight of a candidate's error on the later steps of its chunk (the mean over the labelled ones)
against its first step's, in :func:`mode_cloning_loss`: the first step is the one acted on."""


def chunk_error(chunks: torch.Tensor, labels: torch.Tensor) -> torch.Tensor:
    """``(B, K)``: each candidate's squared error on a row's labelled later steps, averaged over
    those steps (0 for a row with none).

    :param chunks: the candidates' later steps, (B, K, F, A).
    :param labels: the labels of those steps, (B, F, A); NaN where a step has none (after the
        episode's end, or where the labelling expert had no plan).
    """
    labelled = (~torch.isnan(labels).any(dim=2)).to(chunks.dtype)  # (B, F)
    squared = ((chunks - torch.nan_to_num(labels)[:, None]) ** 2).sum(dim=3)  # (B, K, F)
    return (squared * labelled[:, None]).sum(dim=2) / labelled.sum(dim=1, keepdim=True).clamp(min=1.0)


def mode_cloning_loss(candidates: torch.Tensor, scores: torch.Tensor, demo_actions: torch.Tensor,
                      keep: torch.Tensor, choice_weight: float = MODE_CHOICE_WEIGHT,
                      spread_weight: float = MODE_SPREAD_WEIGHT, later_steps: torch.Tensor | None = None,
                      later_labels: torch.Tensor | None = None,
                      future_weight: float = MODE_FUTURE_WEIGHT) -> torch.Tensor:
    """Winner-take-all cloning of a multi-mode actor (``vltsafe_bench.policies.modes``).

    Per row: the squared error of the candidate nearest the demonstrated action, plus
    ``choice_weight`` times the cross-entropy of the scores against that candidate, plus
    ``spread_weight`` times the mean squared error of all candidates; weighted by ``keep`` and
    averaged over all rows as in :func:`behaviour_cloning_loss` (0 for an empty batch).

    With action chunks (``later_steps`` and ``later_labels``) a candidate's error is its first
    step's plus ``future_weight`` times :func:`chunk_error` of its later steps: the nearest
    candidate is the one nearest the labelled chunk, so which candidate a state's label picks
    depends on where the demonstrator goes next, not only on its next action.

    :param candidates: candidate actions, (B, K, A).
    :param scores: their scores, (B, K).
    :param demo_actions: the demonstrated actions, (B, A).
    :param keep: (B, 1) weights in [0, 1].
    :param later_steps: the candidates' later steps, (B, K, F, A).
    :param later_labels: the labels of those steps, (B, F, A), NaN where there is none.
    """
    if candidates.shape[0] == 0:
        return candidates.sum() * 0.0
    squared = ((candidates - demo_actions[:, None]) ** 2).sum(dim=2)  # (B, K)
    if later_steps is not None and later_labels is not None and later_labels.shape[1]:
        squared = squared + future_weight * chunk_error(later_steps, later_labels)
    nearest_error, nearest = squared.min(dim=1)
    choice = torch.nn.functional.cross_entropy(scores, nearest, reduction="none")
    per_row = nearest_error + choice_weight * choice + spread_weight * squared.mean(dim=1)
    return (keep[:, 0] * per_row).mean()


NEAR_CONSTRAINT_MARGIN = 0.015
"""Safety margin (m) below which :func:`near_constraint_weights` counts a row as near a
constraint: the box 2 cm from an object it may not touch (the margin subtracts the 5 mm contact
threshold), and clear of the top box's stack margin (2.5 cm while it rests undisturbed)."""


def near_constraint_weights(g_next: torch.Tensor, margin: float, weight: float) -> torch.Tensor:
    """(B, 1) cloning weights: ``weight`` on the rows whose next state's safety margin is below
    ``margin`` (m; the box within that of an object it may not touch, or the top box near its
    limit), 1 on the others, rescaled to a mean of 1 over the batch so that the loss keeps its size
    and only the share of the near rows in it grows. All ones with ``weight == 1``.

    Why: a learner's failures happen in the few states where it passes close to an object (about
    a tenth of the demonstrators' states lie within 15 mm of their nearest constraint); uniform
    cloning spends nine tenths of its effort where an error of a few millimetres costs nothing.

    :param g_next: safety margins of the rows' next states, (B, 1), metres (+inf: unconstrained).
    """
    raw = 1.0 + (weight - 1.0) * (g_next < margin).to(g_next.dtype)
    return raw / raw.mean().clamp(min=1e-12)


def preactivation_penalty(pre_tanh: torch.Tensor) -> torch.Tensor:
    """Mean squared pre-tanh output ``mean(u²)``; zero at the centre of the tanh, large on its plateau."""
    return (pre_tanh ** 2).mean()


def saturation_stats(actions: torch.Tensor, pre_tanh: torch.Tensor) -> dict[str, float]:
    """How close an actor is to saturation on a batch of states.

    :return: ``share_at_bound``: fraction of action entries with ``|a| > SATURATION_BOUND``;
        ``preactivation_abs_mean`` and ``preactivation_abs_max``: of ``|u|``, where a = tanh(u).
    """
    with torch.no_grad():
        magnitude = pre_tanh.abs()
        return {
            "share_at_bound": float((actions.abs() > SATURATION_BOUND).float().mean()),
            "preactivation_abs_mean": float(magnitude.mean()),
            "preactivation_abs_max": float(magnitude.max()),
        }
