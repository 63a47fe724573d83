"""Object-centric transformer for the VLTSafe observation, with an SB3 adapter at the end.
(Over 350 lines on purpose: the model reads top to bottom as one model file, its docstring included.)

One token per body: row EE_ROW is the end-effector, BOTTOM_ROW/TOP_ROW the two boxes, rows from
FIRST_OBJECT_ROW on the clutter objects, padded (``token_mask`` 0.0). The architecture follows the
reference (docs/reference.md §7):

- tokenizers: F -> 64 -> 64 -> 128 with SiLU after every layer, one for the end-effector and one
  shared by the boxes and all clutter objects (so clutter slots are interchangeable); the critic
  has a third, 3 -> 64 -> 64 -> 128, for the action, appended as the last token. With
  ``box_relative`` (not in the reference) each token first gains 6 features, its offset from
  and its gap to the bottom box (:func:`box_relative_features`), so F becomes F + 6;
- 2 pre-LN blocks (4 heads, qkv without bias, feed-forward 256 with exact GELU), final LayerNorm;
- mean pooling over real tokens only (padding never counts; the critic's action token does);
- heads 64-64 with SiLU: tanh actions for the actor; for the critic the pooled vector is
  concatenated with the raw action ("early_late") -> 131 -> 64 -> 64 -> 1. With
  ``actor_modes > 1`` the actor's head gives that many candidate actions and a score each
  (:mod:`vltsafe_bench.policies.modes`), not in the reference.

No positional embedding: permuting clutter slots permutes tokens and nothing else.

Attention masks (computed here from the tokens, so every method sees the same observation):

- ``"full"`` (NoMask): every real token attends to every real token.
- ``"knn"`` (VLTSafe, docs/reference.md §7.3): the end-effector and both boxes attend to each other and to
  the ``k`` clutter objects nearest the end-effector (3-D distance of centres), and those objects
  attend back to them; objects whose *observed* type is ``any_contact`` are cut off from the
  stack/EE in both directions but still take one of the k slots; every token attends to itself;
  there is no object-object attention. The critic's action token attends only to itself and every
  real observation token may attend to it.

In both, padding is never attended; a padding row attends to itself only (so that its softmax is
defined) and its output is discarded. Trailing slots that are padding in the whole batch are
skipped altogether (exact, and it saves the work of the empty slots).
"""
from __future__ import annotations

from dataclasses import dataclass

import torch
import torch.nn as nn

from vltsafe_bench.core.features import (
    BOTTOM_ROW,
    EE_ROW,
    FIRST_OBJECT_ROW,
    HALF_EXTENTS,
    N_FEATURES,
    N_STACK_TOKENS,
    POSITION,
    role_index,
)
from vltsafe_bench.methods import ATTENTION_KINDS, BUILTIN_METHODS, attention_of
from vltsafe_bench.policies.modes import ModeHead


@dataclass(frozen=True)
class TransformerConfig:
    n_features: int = N_FEATURES
    """Features per observation token."""
    n_embd: int = 128
    """Token embedding width."""
    n_head: int = 4
    """Attention heads per block."""
    n_layer: int = 2
    """Transformer blocks."""
    ff_hidden: int = 256
    """Hidden width of each block's feed-forward layer."""
    tokenizer_hidden: tuple[int, ...] = (64, 64)
    """Hidden widths of the token MLPs (observation and action)."""
    head_hidden: tuple[int, ...] = (64, 64)
    """Hidden widths of the actor and critic heads."""
    attention: str = "knn"
    """``"knn"`` (VLTSafe mask) or ``"full"`` (NoMask)."""
    k_nearest: int = 3
    """Clutter objects nearest the end-effector that the stack attends to (``"knn"`` only)."""
    actor_modes: int = 1
    """Candidate actions of the actor's head (1: the reference's single tanh head; more: a
    :class:`~vltsafe_bench.policies.modes.ModeHead`, for cloning a demonstrator with discrete choices)."""
    actor_horizon: int = 1
    """Steps of each candidate's action chunk (``actor_modes > 1`` only): the candidate's action
    now and at the ``actor_horizon - 1`` steps after it, cloned on the labels of those steps; only
    the first is acted on. 1: one step, as before chunks existed; not in the reference."""
    box_relative: bool = False
    """Append to every token its offset from the bottom box and its per-axis gap to the box
    (:func:`box_relative_features`) before the tokenizers; not in the reference."""
    readout: str = "mean"
    """What the heads read: ``"mean"`` (the reference: the mean of the real tokens' outputs) or
    ``"stack"`` (that mean, then the end-effector's, the bottom box's and the top box's own
    outputs, so the heads need not find the stack in an average over clutter); not in the reference.
    Fresh 4-candidate actors cloned on a ``cpu`` run's data (``scripts/clone_offline.py --set
    readout=stack``) reached a 3.5-9 % lower cloning loss than with ``"mean"`` at equal steps, and
    solved more training-range scenes early (131 against 116 of 200 after 5 k steps, 159 against
    145 at 10 k of 20 k; FixedConst-N6 data) but not at the end (159 against 158 after 20 k;
    RandomConst-N6 data, 5 k steps: 139 against 137), so no preset uses it."""

    @property
    def pooled_width(self) -> int:
        """Width of what the transformer hands to the heads."""
        return self.n_embd * (1 + N_STACK_TOKENS if self.readout == "stack" else 1)

    @property
    def token_width(self) -> int:
        """Features per token as the tokenizers see them."""
        return self.n_features + (N_BOX_RELATIVE if self.box_relative else 0)

    def __post_init__(self):
        if self.attention not in ATTENTION_KINDS:
            raise ValueError(f"attention must be one of {ATTENTION_KINDS}, got {self.attention!r}")
        if self.n_embd % self.n_head:
            raise ValueError(f"n_embd ({self.n_embd}) must be divisible by n_head ({self.n_head})")
        if self.k_nearest < 0:
            raise ValueError(f"k_nearest must be >= 0, got {self.k_nearest}")
        if self.actor_modes < 1:
            raise ValueError(f"actor_modes must be >= 1, got {self.actor_modes}")
        if self.actor_horizon < 1:
            raise ValueError(f"actor_horizon must be >= 1, got {self.actor_horizon}")
        if self.actor_horizon > 1 and self.actor_modes < 2:
            raise ValueError(f"actor_horizon {self.actor_horizon} needs a mode head (actor_modes >= 2), "
                             f"got actor_modes={self.actor_modes}")
        if self.readout not in READOUTS:
            raise ValueError(f"readout must be one of {READOUTS}, got {self.readout!r}")


READOUTS = ("mean", "stack")
N_BOX_RELATIVE = 6
BOX_RELATIVE_SCALE = 10.0
"""The relative features are in decimetres: clearances of a few millimetres then differ by
hundredths, not thousandths, of the inputs' unit."""


def box_relative_features(tokens: torch.Tensor, token_mask: torch.Tensor) -> torch.Tensor:
    """``(B, T, 6)``: each token's centre offset from the bottom box and its gap to the box along
    each axis (``|offset| - own half-extent - box half-extent``; negative where they overlap), in
    decimetres, zero on padding.

    Why: safety here is a matter of millimetre gaps between axis-aligned boxes. From raw positions
    the network has to form these differences itself, across tokens; given them, a token's
    embedding sees its own clearance directly.
    """
    box = tokens[:, BOTTOM_ROW : BOTTOM_ROW + 1]  # (B, 1, F)
    offset = tokens[..., POSITION] - box[..., POSITION]
    gap = offset.abs() - tokens[..., HALF_EXTENTS] - box[..., HALF_EXTENTS]
    return torch.cat([offset, gap], dim=-1) * BOX_RELATIVE_SCALE * token_mask[..., None]


def mlp(sizes: list[int], activation: type[nn.Module], output_activation: type[nn.Module] | None) -> nn.Sequential:
    layers: list[nn.Module] = []
    for i, (n_in, n_out) in enumerate(zip(sizes[:-1], sizes[1:])):
        layers.append(nn.Linear(n_in, n_out))
        last = i == len(sizes) - 2
        if not last:
            layers.append(activation())
        elif output_activation is not None:
            layers.append(output_activation())
    return nn.Sequential(*layers)


# ------------------------------------------------------------------------------------------------
# attention masks


def knn_attention_mask(tokens: torch.Tensor, token_mask: torch.Tensor, k: int) -> torch.Tensor:
    """VLTSafe mask (see module docstring), bool (B, T, T); ``mask[b, i, j]``: query i sees key j."""
    B, T, _ = tokens.shape
    real = token_mask > 0.5  # (B, T)
    objects = slice(FIRST_OBJECT_ROW, T)
    n_slots = T - FIRST_OBJECT_ROW

    ee = tokens[:, EE_ROW, POSITION]  # (B, 3)
    dist = torch.linalg.vector_norm(tokens[:, objects, POSITION] - ee[:, None, :], dim=-1)  # (B, n_slots)
    dist = dist.masked_fill(~real[:, objects], float("inf"))
    k = min(k, n_slots)
    nearest = torch.zeros(B, n_slots, dtype=torch.bool, device=tokens.device)
    if k > 0:
        idx = dist.topk(k, dim=1, largest=False).indices  # (B, k)
        nearest.scatter_(1, idx, True)
    # fewer than k real objects: topk also picked padding slots; drop them, and any_contact objects
    durable = tokens[:, objects, role_index("any_contact")] > 0.5
    linked = nearest & real[:, objects] & ~durable  # (B, n_slots)

    mask = torch.zeros(B, T, T, dtype=torch.bool, device=tokens.device)
    stack = slice(0, N_STACK_TOKENS)
    stack_real = real[:, stack]  # (B, 3)
    mask[:, stack, stack] = stack_real[:, :, None] & stack_real[:, None, :]
    stack_to_obj = stack_real[:, :, None] & linked[:, None, :]  # (B, 3, n_slots)
    mask[:, stack, objects] = stack_to_obj
    mask[:, objects, stack] = stack_to_obj.transpose(1, 2)
    mask |= torch.eye(T, dtype=torch.bool, device=tokens.device)
    return mask


def full_attention_mask(token_mask: torch.Tensor) -> torch.Tensor:
    """NoMask: real tokens see all real tokens; bool (B, T, T)."""
    real = token_mask > 0.5
    eye = torch.eye(real.shape[1], dtype=torch.bool, device=real.device)
    return (real[:, :, None] & real[:, None, :]) | eye


def append_action_token(mask: torch.Tensor, token_mask: torch.Tensor, attention: str) -> torch.Tensor:
    """Grow a (B, T, T) mask to (B, T+1, T+1) for an action token appended last."""
    B, T, _ = mask.shape
    real = token_mask > 0.5
    out = torch.zeros(B, T + 1, T + 1, dtype=torch.bool, device=mask.device)
    out[:, :T, :T] = mask
    out[:, :T, T] = real  # every real observation token may attend to the action
    out[:, T, T] = True
    if attention == "full":
        out[:, T, :T] = real  # NoMask: the action token sees everything real too
    return out


# ------------------------------------------------------------------------------------------------
# transformer


def masked_attention(q: torch.Tensor, k: torch.Tensor, v: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """Softmax attention with a boolean mask (True: may attend), written out as matrix products.

    Same result as ``F.scaled_dot_product_attention(q, k, v, attn_mask=mask)``, but for these
    17-18-token sequences the explicit form is faster on CPU: the fused kernel cost about 1 ms
    per call at batch 64, a quarter of a cpu-preset update (torch profiler). Every row of the
    masks here attends at least to itself, so no softmax row is all -inf.
    """
    scores = (q @ k.transpose(-2, -1)) * (q.shape[-1] ** -0.5)
    scores = scores.masked_fill(~mask, float("-inf"))
    return scores.softmax(dim=-1) @ v


class SelfAttention(nn.Module):
    def __init__(self, config: TransformerConfig):
        super().__init__()
        self.n_head = config.n_head
        self.c_attn = nn.Linear(config.n_embd, 3 * config.n_embd, bias=False)
        self.c_proj = nn.Linear(config.n_embd, config.n_embd)

    def forward(self, x: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        B, T, C = x.shape
        q, k, v = self.c_attn(x).split(C, dim=2)
        q = q.view(B, T, self.n_head, C // self.n_head).transpose(1, 2)  # (B, nh, T, hs)
        k = k.view(B, T, self.n_head, C // self.n_head).transpose(1, 2)  # (B, nh, T, hs)
        v = v.view(B, T, self.n_head, C // self.n_head).transpose(1, 2)  # (B, nh, T, hs)
        y = masked_attention(q, k, v, mask[:, None])  # (B, nh, T, hs)
        y = y.transpose(1, 2).contiguous().view(B, T, C)  # (B, T, C)
        return self.c_proj(y)


class FeedForward(nn.Module):
    def __init__(self, config: TransformerConfig):
        super().__init__()
        self.c_fc = nn.Linear(config.n_embd, config.ff_hidden)
        self.gelu = nn.GELU()
        self.c_proj = nn.Linear(config.ff_hidden, config.n_embd)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.c_proj(self.gelu(self.c_fc(x)))


class Block(nn.Module):
    def __init__(self, config: TransformerConfig):
        super().__init__()
        self.ln_1 = nn.LayerNorm(config.n_embd)
        self.attn = SelfAttention(config)
        self.ln_2 = nn.LayerNorm(config.n_embd)
        self.mlp = FeedForward(config)

    def forward(self, x: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        x = x + self.attn(self.ln_1(x), mask)
        x = x + self.mlp(self.ln_2(x))
        return x


class ObjectTransformer(nn.Module):
    """Tokens (+ optional action) -> pooled embedding (B, ``config.pooled_width``)."""

    def __init__(self, config: TransformerConfig, action_dim: int = 0):
        super().__init__()
        self.config = config
        sizes = [*config.tokenizer_hidden, config.n_embd]
        self.ee_tokenizer = mlp([config.token_width, *sizes], nn.SiLU, nn.SiLU)
        self.object_tokenizer = mlp([config.token_width, *sizes], nn.SiLU, nn.SiLU)
        self.action_tokenizer = mlp([action_dim, *sizes], nn.SiLU, nn.SiLU) if action_dim else None
        self.blocks = nn.ModuleList([Block(config) for _ in range(config.n_layer)])
        self.ln_f = nn.LayerNorm(config.n_embd)

    def attention_mask(self, tokens: torch.Tensor, token_mask: torch.Tensor) -> torch.Tensor:
        if self.config.attention == "knn":
            mask = knn_attention_mask(tokens, token_mask, self.config.k_nearest)
        else:
            mask = full_attention_mask(token_mask)
        if self.action_tokenizer is not None:
            mask = append_action_token(mask, token_mask, self.config.attention)
        return mask

    def forward(self, tokens: torch.Tensor, token_mask: torch.Tensor,
                action: torch.Tensor | None = None) -> torch.Tensor:
        # Slots that are padding in every row of the batch cannot change any output: drop the
        # trailing ones (N6 scenes use 9 of 17 rows, so this nearly halves the work).
        real_slots = torch.nonzero(token_mask.amax(dim=0) > 0.5)
        used = max(int(real_slots.max()) + 1 if len(real_slots) else 0, N_STACK_TOKENS)
        tokens, token_mask = tokens[:, :used], token_mask[:, :used]  # (B, T, F), (B, T)
        mask = self.attention_mask(tokens, token_mask)  # (B, T', T'), T' = T (+1 with an action)
        if self.config.box_relative:
            tokens = torch.cat([tokens, box_relative_features(tokens, token_mask)], dim=-1)
        x = torch.cat(
            [self.ee_tokenizer(tokens[:, EE_ROW : EE_ROW + 1]), self.object_tokenizer(tokens[:, EE_ROW + 1 :])], dim=1
        )  # (B, T, n_embd)
        weight = token_mask  # (B, T) pooling weights: real tokens only
        if self.action_tokenizer is not None:
            assert action is not None, "the critic's transformer needs the action"
            x = torch.cat([x, self.action_tokenizer(action)[:, None]], dim=1)  # (B, T+1, n_embd)
            weight = torch.cat([weight, torch.ones_like(weight[:, :1])], dim=1)
        for block in self.blocks:
            x = block(x, mask)
        x = self.ln_f(x)
        weight = (weight > 0.5).to(x.dtype)[:, :, None]  # (B, T', 1)
        pooled = (x * weight).sum(dim=1) / weight.sum(dim=1).clamp(min=1.0)  # (B, n_embd)
        if self.config.readout == "stack":  # rows 0..2 are always real: end-effector, both boxes
            return torch.cat([pooled, x[:, :N_STACK_TOKENS].flatten(1)], dim=1)  # (B, 4 n_embd)
        return pooled


class ObjectTransformerQ(nn.Module):
    """Critic network: transformer with an action token, pooled ++ action -> value head."""

    def __init__(self, config: TransformerConfig, action_dim: int):
        super().__init__()
        self.transformer = ObjectTransformer(config, action_dim=action_dim)
        self.head = mlp([config.pooled_width + action_dim, *config.head_hidden, 1], nn.SiLU, None)

    def forward(self, tokens: torch.Tensor, token_mask: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        pooled = self.transformer(tokens, token_mask, action)  # (B, pooled_width)
        return self.head(torch.cat([pooled, action], dim=1))  # (B, 1)


# ------------------------------------------------------------------------------------------------
# SB3 adapter: the actor is SB3's own ``Actor`` on top of a transformer features extractor (its
# ``mu`` head is 128 -> 64 -> 64 -> 3 with tanh when net_arch=[64, 64] and SiLU); the critic
# replaces ``ContinuousCritic`` because the action enters the transformer as a token.

from gymnasium import spaces  # noqa: E402
from stable_baselines3.common.policies import BaseModel  # noqa: E402
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor  # noqa: E402
from stable_baselines3.td3.policies import TD3Policy  # noqa: E402


def _check_observation_space(observation_space: spaces.Space, config: TransformerConfig) -> None:
    if not isinstance(observation_space, spaces.Dict) or {"tokens", "token_mask"} - set(observation_space.spaces):
        raise ValueError("the transformer policies need a Dict observation with 'tokens' and 'token_mask', "
                         f"got {observation_space}")
    shape = observation_space["tokens"].shape
    if len(shape) != 2 or shape[1] != config.n_features or shape[0] <= N_STACK_TOKENS:
        raise ValueError(f"tokens must have shape (>{N_STACK_TOKENS}, {config.n_features}), got {shape}")


class ObjectTransformerExtractor(BaseFeaturesExtractor):
    def __init__(self, observation_space: spaces.Dict, config: TransformerConfig = TransformerConfig()):
        _check_observation_space(observation_space, config)
        super().__init__(observation_space, features_dim=config.pooled_width)
        self.transformer = ObjectTransformer(config)

    def forward(self, observations: dict[str, torch.Tensor]) -> torch.Tensor:
        return self.transformer(observations["tokens"], observations["token_mask"])


class ObjectTransformerCritic(BaseModel):
    """Drop-in for SB3's ``ContinuousCritic``: ``forward`` returns a tuple of (B, 1) values."""

    def __init__(self, observation_space: spaces.Dict, action_space: spaces.Box, config: TransformerConfig,
                 n_critics: int = 1):
        super().__init__(observation_space, action_space, features_extractor=None, normalize_images=False)
        action_dim = int(action_space.shape[0])
        self.n_critics = n_critics
        self.q_networks = nn.ModuleList([ObjectTransformerQ(config, action_dim) for _ in range(n_critics)])

    def forward(self, obs: dict[str, torch.Tensor], actions: torch.Tensor) -> tuple[torch.Tensor, ...]:
        return tuple(q(obs["tokens"].float(), obs["token_mask"].float(), actions) for q in self.q_networks)

    def q1_forward(self, obs: dict[str, torch.Tensor], actions: torch.Tensor) -> torch.Tensor:
        return self.q_networks[0](obs["tokens"].float(), obs["token_mask"].float(), actions)


class ObjectTransformerPolicy(TD3Policy):
    """TD3/DDPG policy with independent transformer actor and critic (``transformer`` configures both)."""

    def __init__(self, observation_space, action_space, lr_schedule,
                 transformer: TransformerConfig = TransformerConfig(), **kwargs):
        if kwargs.pop("share_features_extractor", False):
            raise ValueError("share_features_extractor=True is not supported: actor and critic are independent")
        _check_observation_space(observation_space, transformer)
        self.transformer = transformer
        kwargs.setdefault("net_arch", list(transformer.head_hidden))
        kwargs.setdefault("activation_fn", nn.SiLU)
        super().__init__(
            observation_space, action_space, lr_schedule,
            features_extractor_class=ObjectTransformerExtractor,
            features_extractor_kwargs={"config": transformer},
            normalize_images=False,
            share_features_extractor=False,
            **kwargs,
        )

    def make_actor(self, features_extractor=None):
        actor = super().make_actor(features_extractor)
        if self.transformer.actor_modes > 1:  # replaces SB3's tanh head before the optimiser is built
            actor.mu = ModeHead(actor.features_dim, int(self.action_space.shape[0]), list(actor.net_arch),
                                self.transformer.actor_modes, actor.activation_fn,
                                horizon=self.transformer.actor_horizon).to(self.device)
        return actor

    def make_critic(self, features_extractor=None) -> ObjectTransformerCritic:
        return ObjectTransformerCritic(self.observation_space, self.action_space, self.transformer,
                                       n_critics=self.critic_kwargs["n_critics"]).to(self.device)

    def _get_constructor_parameters(self) -> dict:
        data = super()._get_constructor_parameters()
        for key in ("features_extractor_class", "features_extractor_kwargs", "share_features_extractor",
                    "normalize_images"):
            data.pop(key, None)
        data["transformer"] = self.transformer
        return data


def _checked_config(policy_class: str, transformer: TransformerConfig | None) -> TransformerConfig:
    """``transformer`` (default: the defaults) with the attention kind the method table gives
    ``policy_class`` (:mod:`vltsafe_bench.methods`); another kind is refused, naming the class that has it."""
    attention = attention_of(policy_class)
    if transformer is None:
        return TransformerConfig(attention=attention)
    if transformer.attention != attention:
        other = next((m.policy for m in BUILTIN_METHODS if m.attention == transformer.attention), "another policy")
        raise ValueError(f"{policy_class} needs attention={attention!r}, got {transformer.attention!r}; use {other}")
    return transformer


class VLTSafePolicy(ObjectTransformerPolicy):
    """Object transformer with the k-nearest-neighbour attention mask (the paper's method)."""

    def __init__(self, *args, transformer: TransformerConfig | None = None, **kwargs):
        super().__init__(*args, transformer=_checked_config("VLTSafePolicy", transformer), **kwargs)


class NoMaskPolicy(ObjectTransformerPolicy):
    """Object transformer with full attention over real tokens (VLTSafe-NoMask)."""

    def __init__(self, *args, transformer: TransformerConfig | None = None, **kwargs):
        super().__init__(*args, transformer=_checked_config("NoMaskPolicy", transformer), **kwargs)
