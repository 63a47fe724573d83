"""A multi-mode actor head: K candidate actions and a score each; the action is the best-scored one.

Why: the demonstrator is a planner, and its action is a discontinuous function of the scene
(pull left or right of a mug, lift over it or go round). A single tanh head fitted by squared
error answers between two such choices, and the average of two safe moves is often the unsafe
one between them. With candidates trained winner-take-all (each demonstrated action pulls only
the candidate nearest to it, and the scores learn which candidate that was), each candidate
settles on one of the demonstrator's modes, and the actor commits to one.

Measured with ``scripts/clone_pullout.py`` (the 20 000 openings of an AllFragileConst-N6 ``cpu``
run, 4 000 cloning steps at batch 256, the same transformer body): on 200 held-out
training-range reset states the actor's pull-out is safe in 96 % of them with 4 candidates, in
87 % with the plain head (the planner: 98.5 %).

Choosing among the candidates by the learned critic (argmax of ``min(Q1, Q2)``) instead of the
scores was worse: the ``cpu-763ffd`` RandomConst-N6 actor solved 111 of 200 training-range
scenes (seeds 780 000 + i) that way, 134 when the critic chose only among candidates scored
within ``log(1/0.3)`` of the best, and 154 by its scores (2026-12-21). Holding on to the
previous step's candidate unless another scores clearly higher did not help either.

The scores are where that actor is weakest (``python scripts/mode_choices.py
results/checkpoints/vltsafe-RandomConst-N6-s0-cpu-763ffd/best.zip --env VLTSafe/RandomConst-N6-v0``,
2026-12-22): on its own rollouts of 40 training-range scenes the chosen candidate was the one
nearest the relabelling expert's label in 39.3 % of 4 887 labelled states (chance: 25 %), and in
8.5 % it was far from the label (squared distance > 0.5) while another candidate was within 0.1.
Its failed episodes had 20.4 such states each, its successes 8.3. In the last steps before two
lifted failures of the ``cpu-500d59`` seed-0 RandomConst-N6 actor (records in
``results/experiments/``) the label climbed, a candidate climbed with it, and the scores (shares
of 0.2-0.45 each) chose one that descended onto the object; with the planner taking over 5 to 40
steps before the failure, both episodes succeeded.

Yet training the choice harder toward that label made worse actors (2026-12-23). Refitting only the
scores (``scripts/refit_choice.py``, the candidates unchanged: the score rows of the head's last
layer fitted to the nearest candidate on two rounds of 200 relabelled training-range rollouts from
seed 790 000, the second by the refitted actor; records in ``results/experiments/``) raised their
agreement with the label on held-out states of those rollouts, weighted by how much the choice
mattered, from 41.5 % to 48.5 % (``cpu-763ffd`` seed-0 AllFragileConst-N6 actor) and from 36.9 % to
49.1 % (RandomConst-N6) in the first round; the second kept the one fit and refitted the other. But
the refitted actors solved 142 and 131 of the 200 training-range scenes from seed 780 000 against
152 and 154 unchanged (``scripts/check_scenes.py``, in the same calls), the RandomConst-N6 one with
36 timeouts against 14; on its own rollouts of the first 40 of them it chose the candidate nearest
the label in 36.2 % of the states (unchanged: 39.3 %) and a far one while another was near in 14.9 %
(8.5 %). A choice fitted on one actor's states does not hold on the states the refitted actor then
reaches, where it wavers between the planner's ways round. A recipe that trains the scores'
cross-entropy at weight 1 instead of 0.1 from the start (``cpu-912033``, in the VLTSafe presets'
notes) rolled out worse from its first relabelling round on.

Action chunks (``TransformerConfig(actor_horizon=H)``): each candidate
also gives its actions for the next ``H - 1`` steps, and the winner-take-all assignment counts
their error against the labels of those steps (the demonstrator's next actions in its episode,
the relabelling expert's labels of the next states of the learner's own rollout;
:func:`vltsafe_bench.algos.demo_losses.mode_cloning_loss`). Why: near an obstacle two of the
planner's ways round often begin with nearly the same action, so the one-step label picks a
candidate all but at random and the scores learn no preference there (on the lifted failures of
the ``cpu-763ffd`` RandomConst-N6 actor the four scores sat at shares of 0.2-0.4 and the chosen
candidate changed from step to step); over a few steps the ways round differ, and the label
picks the candidate of the way the demonstrator goes. Only the first step is acted on, so the
policy stays a function of the observation. Transitions of the RL phase carry no later labels
(their cloning term is the one-step one). No preset uses them: with ``H = 8`` on top of the
VLTSafe ``cpu`` recipe the actors after the relabelling rounds solved fewer training-range scenes
(``cpu-30367f``, in the VLTSafe presets' notes).

The head stays deterministic (DDPG's actor is a function): ``forward`` returns the selected
candidate, so the critic's gradient flows into that candidate only, and the scores learn from the
cloning term alone (:func:`vltsafe_bench.algos.demo_losses.mode_cloning_loss`).
"""
from __future__ import annotations

import torch
import torch.nn as nn

__all__ = ["ModeHead", "selected"]


def selected(values: torch.Tensor, scores: torch.Tensor) -> torch.Tensor:
    """Row ``argmax(scores)`` of each batch entry: ``values`` (B, K, A), ``scores`` (B, K) -> (B, A)."""
    best = scores.argmax(dim=1)  # (B,)
    return values[torch.arange(values.shape[0], device=values.device), best]


class ModeHead(nn.Module):
    """Drop-in for SB3's actor ``mu`` (features -> action in [-1, 1]) with ``modes`` candidates.

    One MLP ``features -> hidden -> modes * (horizon * action_dim + 1)``: per candidate its
    pre-tanh actions for this step and the ``horizon - 1`` steps after it, then its score. Only the
    first step is ever acted on; the later ones are cloned so that a candidate stands for one
    manoeuvre over the next steps, not for one step (see the module's notes on chunks).
    """

    def __init__(self, features_dim: int, action_dim: int, hidden: list[int], modes: int,
                 activation: type[nn.Module], horizon: int = 1):
        super().__init__()
        if modes < 2:
            raise ValueError(f"a mode head needs modes >= 2, got {modes}")
        if horizon < 1:
            raise ValueError(f"a mode head needs horizon >= 1, got {horizon}")
        self.modes, self.action_dim, self.horizon = modes, action_dim, horizon
        sizes = [features_dim, *hidden, modes * (horizon * action_dim + 1)]
        layers: list[nn.Module] = []
        for n_in, n_out in zip(sizes[:-1], sizes[1:]):
            layers += [nn.Linear(n_in, n_out), activation()]
        self.net = nn.Sequential(*layers[:-1])  # no activation after the last layer

    def score_rows(self) -> list[int]:
        """Rows of the last layer's weight that give the candidates' scores."""
        width = self.horizon * self.action_dim + 1
        return [k * width + width - 1 for k in range(self.modes)]

    def chunks(self, features: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Pre-tanh candidate action chunks (B, K, horizon, A) and their scores (B, K)."""
        out = self.net(features).view(-1, self.modes, self.horizon * self.action_dim + 1)  # (B, K, H A + 1)
        return out[..., :-1].view(-1, self.modes, self.horizon, self.action_dim), out[..., -1]

    def candidates(self, features: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Pre-tanh candidate actions (B, K, A) (each chunk's first step) and their scores (B, K)."""
        chunks, scores = self.chunks(features)
        return chunks[:, :, 0], scores

    def forward(self, features: torch.Tensor) -> torch.Tensor:
        pre_tanh, scores = self.candidates(features)
        return torch.tanh(selected(pre_tanh, scores))
