"""Attention masks on hand-made scenes, invariances and sizes of the SB3 policies."""
import numpy as np
import pytest
import torch
from gymnasium import spaces

from vltsafe_bench.core.features import (
    BOTTOM_ROW,
    EE_ROW,
    FIRST_OBJECT_ROW,
    N_FEATURES,
    N_TOKENS,
    POSITION,
    TOP_ROW,
    VELOCITY,
    role_index,
    target_index,
)
from vltsafe_bench.policies import (
    MlpPolicy,
    NoMaskPolicy,
    ObjectTransformer,
    TransformerConfig,
    VLTSafePolicy,
    full_attention_mask,
    knn_attention_mask,
)
from vltsafe_bench.policies.transformer import append_action_token

OBS_SPACE = spaces.Dict({
    "tokens": spaces.Box(-np.inf, np.inf, (N_TOKENS, N_FEATURES), np.float32),
    "token_mask": spaces.Box(0.0, 1.0, (N_TOKENS,), np.float32),
})
ACT_SPACE = spaces.Box(-1.0, 1.0, (3,), np.float32)


def scene(objects: list[tuple[tuple[float, float, float], str]], seed: int = 0):
    """tokens (1, T, F) and token_mask (1, T): EE at the origin, boxes nearby, the given clutter."""
    rng = np.random.default_rng(seed)
    tokens = np.zeros((N_TOKENS, N_FEATURES), np.float32)
    mask = np.zeros(N_TOKENS, np.float32)
    for row, role, pos in ((EE_ROW, "ee", (0, 0, 0)), (BOTTOM_ROW, "bottom_box", (0.05, 0, -0.1)),
                           (TOP_ROW, "top_box", (0.05, 0, -0.04))):
        tokens[row, POSITION] = pos
        tokens[row, role_index(role)] = 1
        mask[row] = 1
    for i, (pos, kind) in enumerate(objects):
        row = FIRST_OBJECT_ROW + i
        tokens[row, POSITION] = pos
        tokens[row, VELOCITY] = rng.normal(size=3) * 0.1
        tokens[row, role_index(kind)] = 1
        mask[row] = 1
    tokens[mask > 0, target_index("top_goal")] = 1
    return torch.as_tensor(tokens[None]), torch.as_tensor(mask[None])


def allowed(mask: torch.Tensor) -> set[tuple[int, int]]:
    return {(int(i), int(j)) for i, j in zip(*torch.nonzero(mask[0], as_tuple=True))}


STACK = (EE_ROW, BOTTOM_ROW, TOP_ROW)


def test_knn_mask_on_a_hand_made_scene():
    # distances from the EE 0.1, 0.2 (durable), 0.3, 0.4, 0.5: k = 3 picks the first three, and
    # the any_contact one is cut off from the stack although it used a slot.
    objects = [((0.3, 0, 0), "no_over"), ((0, 0.2, 0), "any_contact"), ((0.1, 0, 0), "no_contact"),
               ((0, 0, 0.5), "soft_contact"), ((0, -0.4, 0), "no_contact")]
    tokens, token_mask = scene(objects)
    got = allowed(knn_attention_mask(tokens, token_mask, k=3))
    linked = {FIRST_OBJECT_ROW + 0, FIRST_OBJECT_ROW + 2}
    expected = {(i, j) for i in STACK for j in STACK}
    expected |= {(i, o) for i in STACK for o in linked} | {(o, i) for i in STACK for o in linked}
    expected |= {(t, t) for t in range(N_TOKENS)}  # self, padding rows included (never as keys of others)
    assert got == expected


def test_knn_mask_with_fewer_objects_than_k_links_all_real_ones_and_no_padding():
    tokens, token_mask = scene([((0.3, 0, 0), "no_contact"), ((0.6, 0, 0), "soft_contact")])
    got = allowed(knn_attention_mask(tokens, token_mask, k=3))
    objs = {FIRST_OBJECT_ROW, FIRST_OBJECT_ROW + 1}
    expected = {(i, j) for i in STACK for j in STACK}
    expected |= {(i, o) for i in STACK for o in objs} | {(o, i) for i in STACK for o in objs}
    expected |= {(t, t) for t in range(N_TOKENS)}
    assert got == expected


def test_full_mask_attends_all_real_tokens_and_never_padding():
    tokens, token_mask = scene([((0.3, 0, 0), "no_contact"), ((0.6, 0, 0), "any_contact")])
    got = allowed(full_attention_mask(token_mask))
    real = list(range(FIRST_OBJECT_ROW + 2))
    assert got == {(i, j) for i in real for j in real} | {(t, t) for t in range(N_TOKENS)}


@pytest.mark.parametrize("attention", ["knn", "full"])
def test_action_token_rows_and_columns(attention):
    tokens, token_mask = scene([((0.3, 0, 0), "no_contact"), ((0.6, 0, 0), "any_contact")])
    base = knn_attention_mask(tokens, token_mask, 3) if attention == "knn" else full_attention_mask(token_mask)
    mask = append_action_token(base, token_mask, attention)[0]
    a = N_TOKENS
    real = token_mask[0] > 0.5
    assert torch.equal(mask[:a, a], real)  # every real observation token may attend to the action
    assert mask[a, a]
    if attention == "knn":
        assert not mask[a, :a].any()  # the action token attends only to itself
    else:
        assert torch.equal(mask[a, :a], real)


def _random_scene(seed: int, n_objects: int):
    rng = np.random.default_rng(seed)
    kinds = ["no_contact", "soft_contact", "any_contact", "no_over"]
    objects = [(tuple(rng.uniform(-0.6, 0.6, 3)), kinds[rng.integers(4)]) for _ in range(n_objects)]
    tokens, token_mask = scene(objects, seed)
    tokens[0, :FIRST_OBJECT_ROW, VELOCITY] = torch.as_tensor(rng.normal(size=(3, 3)), dtype=torch.float32)
    return tokens, token_mask


def _policy(cls, seed=0):
    torch.manual_seed(seed)
    return cls(OBS_SPACE, ACT_SPACE, lambda _: 1e-4, n_critics=1)


def _actor_and_q(policy, tokens, token_mask, action):
    obs = {"tokens": tokens, "token_mask": token_mask}
    with torch.no_grad():
        return policy.actor(obs), policy.critic.q1_forward(obs, action)


@pytest.mark.parametrize("cls", [VLTSafePolicy, NoMaskPolicy])
def test_permuting_clutter_slots_changes_nothing(cls):
    policy = _policy(cls)
    n = 8
    tokens, token_mask = _random_scene(1, n)
    perm = torch.as_tensor(np.random.default_rng(2).permutation(N_TOKENS - FIRST_OBJECT_ROW)) + FIRST_OBJECT_ROW
    order = torch.cat([torch.arange(FIRST_OBJECT_ROW), perm])  # padding rows move too
    action = torch.tensor([[0.3, -0.2, 0.9]])
    a1, q1 = _actor_and_q(policy, tokens, token_mask, action)
    a2, q2 = _actor_and_q(policy, tokens[:, order], token_mask[:, order], action)
    torch.testing.assert_close(a1, a2, rtol=0, atol=1e-6)
    torch.testing.assert_close(q1, q2, rtol=0, atol=1e-6)


@pytest.mark.parametrize("cls", [VLTSafePolicy, NoMaskPolicy])
def test_padding_content_never_changes_the_output(cls):
    policy = _policy(cls)
    tokens, token_mask = _random_scene(3, 5)
    garbage = tokens.clone()
    pad = token_mask[0] < 0.5
    garbage[0, pad] = torch.randn(int(pad.sum()), N_FEATURES) * 10  # includes near-EE positions
    action = torch.tensor([[-0.5, 0.1, 0.0]])
    a1, q1 = _actor_and_q(policy, tokens, token_mask, action)
    a2, q2 = _actor_and_q(policy, garbage, token_mask, action)
    torch.testing.assert_close(a1, a2, rtol=0, atol=1e-6)
    torch.testing.assert_close(q1, q2, rtol=0, atol=1e-6)


@pytest.mark.parametrize("attention", ["knn", "full"])
def test_trailing_padding_slots_are_skipped_exactly(attention):
    torch.manual_seed(0)
    model = ObjectTransformer(TransformerConfig(attention=attention), action_dim=3)
    a, b = _random_scene(6, 4), _random_scene(7, 6)
    tokens, token_mask = torch.cat([a[0], b[0]]), torch.cat([a[1], b[1]])
    action = torch.randn(2, 3)
    used = FIRST_OBJECT_ROW + 6
    with torch.no_grad():
        full = model(tokens, token_mask, action)
        cut = model(tokens[:, :used], token_mask[:, :used], action)
        alone = model(tokens[:1], token_mask[:1], action[:1])  # its own batch: 7 rows used
    torch.testing.assert_close(full, cut, rtol=0, atol=1e-6)
    torch.testing.assert_close(full[:1], alone, rtol=0, atol=1e-6)


def test_mask_changes_the_output_relative_to_full_attention():
    # Same weights, different masks: the masked variant must really be masked.
    torch.manual_seed(0)
    knn = ObjectTransformer(TransformerConfig(attention="knn"))
    full = ObjectTransformer(TransformerConfig(attention="full"))
    full.load_state_dict(knn.state_dict())
    tokens, token_mask = _random_scene(4, 10)
    with torch.no_grad():
        assert not torch.allclose(knn(tokens, token_mask), full(tokens, token_mask), atol=1e-4)


def test_far_object_outside_the_knn_set_is_invisible_to_the_stack():
    """A clutter object outside the k nearest attends only to itself and only itself attends to it,
    so through any number of blocks it never reaches the stack tokens (it still counts in the
    pooled mean). Check it on the per-token outputs."""
    torch.manual_seed(0)
    model = ObjectTransformer(TransformerConfig(attention="knn"))
    objects = [((0.1, 0, 0), "no_contact"), ((0.2, 0, 0), "no_contact"), ((0.3, 0, 0), "no_contact"),
               ((0.9, 0, 0), "no_contact")]
    tokens, token_mask = scene(objects)
    moved = tokens.clone()
    moved[0, FIRST_OBJECT_ROW + 3, VELOCITY] += 5.0  # the far (4th nearest) object changes

    def stack_outputs(t):
        mask = model.attention_mask(t, token_mask)
        x = torch.cat([model.ee_tokenizer(t[:, :1]), model.object_tokenizer(t[:, 1:])], dim=1)
        for block in model.blocks:
            x = block(x, mask)
        return model.ln_f(x)[0, :FIRST_OBJECT_ROW]

    with torch.no_grad():
        torch.testing.assert_close(stack_outputs(tokens), stack_outputs(moved), rtol=0, atol=1e-6)


def _count(module):
    return sum(p.numel() for p in module.parameters())


@pytest.mark.parametrize("cls, expected_total", [(VLTSafePolicy, 621_700), (NoMaskPolicy, 621_700),
                                                 (MlpPolicy, 562_436)])
def test_parameter_counts(cls, expected_total, capsys):
    policy = _policy(cls)
    actor, critic = _count(policy.actor), _count(policy.critic)
    with capsys.disabled():
        print(f"\n{cls.__name__}: actor {actor:,} + critic {critic:,} = {actor + critic:,} parameters")
    assert actor + critic == expected_total
    # the paper: ~620 k for the transformer, 540 k for the MLP (the reference code's MLP: ~434 k)
    assert abs(actor + critic - (620_000 if cls is not MlpPolicy else 540_000)) / 6e5 < 0.05


def test_actor_outputs_are_in_the_action_box_and_independent_of_the_critic():
    policy = _policy(VLTSafePolicy)
    tokens, token_mask = _random_scene(5, 6)
    a, _ = _actor_and_q(policy, tokens * 100, token_mask, torch.zeros(1, 3))
    assert a.shape == (1, 3) and bool((a.abs() <= 1).all())
    actor_params = {id(p) for p in policy.actor.parameters()}
    assert not actor_params & {id(p) for p in policy.critic.parameters()}


def test_bad_configurations_are_rejected():
    with pytest.raises(ValueError, match="attention"):
        TransformerConfig(attention="sparse")
    with pytest.raises(ValueError, match="NoMaskPolicy"):
        VLTSafePolicy(OBS_SPACE, ACT_SPACE, lambda _: 1e-4, transformer=TransformerConfig(attention="full"))
    with pytest.raises(ValueError, match="tokens"):
        VLTSafePolicy(spaces.Dict({"state": spaces.Box(-1, 1, (2,))}), ACT_SPACE, lambda _: 1e-4)
    with pytest.raises(ValueError, match="share_features_extractor"):
        VLTSafePolicy(OBS_SPACE, ACT_SPACE, lambda _: 1e-4, share_features_extractor=True)


def test_masked_attention_equals_torch_sdpa():
    from torch.nn import functional as F

    from vltsafe_bench.policies.transformer import masked_attention

    gen = torch.Generator().manual_seed(0)
    q, k, v = (torch.randn(5, 4, 18, 16, generator=gen) for _ in range(3))
    mask = torch.rand(5, 1, 18, 18, generator=gen) > 0.5
    mask |= torch.eye(18, dtype=torch.bool)  # as in the policies' masks: every token sees itself
    expected = F.scaled_dot_product_attention(q, k, v, attn_mask=mask)
    torch.testing.assert_close(masked_attention(q, k, v, mask), expected, rtol=1e-5, atol=1e-6)


def test_box_relative_features_give_offsets_and_axis_gaps_to_the_bottom_box_in_decimetres():
    from vltsafe_bench.core.features import HALF_EXTENTS
    from vltsafe_bench.policies.transformer import box_relative_features

    tokens, token_mask = scene([((0.35, 0.0, -0.1), "no_contact")])
    tokens[0, BOTTOM_ROW, HALF_EXTENTS] = torch.tensor([0.1, 0.05, 0.03])
    tokens[0, FIRST_OBJECT_ROW, HALF_EXTENTS] = torch.tensor([0.04, 0.04, 0.05])
    features = box_relative_features(tokens, token_mask)[0]
    # the object sits 0.3 m along +x of the box: 0.3 - 0.04 - 0.1 = 0.16 m of gap in x
    torch.testing.assert_close(features[FIRST_OBJECT_ROW], torch.tensor([3.0, 0.0, 0.0, 1.6, -0.9, -0.8]))
    torch.testing.assert_close(features[BOTTOM_ROW, :3], torch.zeros(3))  # the box against itself
    assert not features[FIRST_OBJECT_ROW + 1 :].any()  # padding stays zero


@pytest.mark.parametrize("cls", [VLTSafePolicy, NoMaskPolicy])
def test_box_relative_inputs_keep_slot_and_padding_invariance(cls):
    torch.manual_seed(0)
    attention = "full" if cls is NoMaskPolicy else "knn"
    config = TransformerConfig(attention=attention, box_relative=True)
    policy = cls(OBS_SPACE, ACT_SPACE, lambda _: 1e-4, n_critics=1, transformer=config)
    tokens, token_mask = _random_scene(4, 6)
    clutter = np.random.default_rng(5).permutation(N_TOKENS - FIRST_OBJECT_ROW) + FIRST_OBJECT_ROW
    order = torch.cat([torch.arange(FIRST_OBJECT_ROW), torch.as_tensor(clutter)])
    garbage = tokens.clone()
    pad = token_mask[0] < 0.5
    garbage[0, pad] = torch.randn(int(pad.sum()), N_FEATURES) * 10
    action = torch.tensor([[0.2, 0.4, -0.3]])
    a1, q1 = _actor_and_q(policy, tokens, token_mask, action)
    for other_tokens, other_mask in ((tokens[:, order], token_mask[:, order]), (garbage, token_mask)):
        a2, q2 = _actor_and_q(policy, other_tokens, other_mask, action)
        torch.testing.assert_close(a1, a2, rtol=0, atol=1e-6)
        torch.testing.assert_close(q1, q2, rtol=0, atol=1e-6)
    plain = TransformerConfig()
    assert policy.actor.features_extractor.transformer.object_tokenizer[0].in_features == plain.n_features + 6


def test_stack_readout_hands_the_heads_the_mean_and_the_three_stack_tokens():
    torch.manual_seed(0)
    config = TransformerConfig(box_relative=True, readout="stack", actor_modes=4)
    policy = VLTSafePolicy(OBS_SPACE, ACT_SPACE, lambda _: 1e-4, n_critics=1, transformer=config)
    assert config.pooled_width == 4 * config.n_embd
    assert policy.actor.features_extractor.features_dim == 4 * config.n_embd
    assert policy.critic.q_networks[0].head[0].in_features == 4 * config.n_embd + ACT_SPACE.shape[0]
    tokens, token_mask = _random_scene(3, 5)  # one scene
    pooled = policy.actor.features_extractor.transformer(tokens, token_mask)
    assert pooled.shape == (1, 4 * config.n_embd)
    action, q = _actor_and_q(policy, tokens, token_mask, torch.zeros(1, 3))
    assert action.shape == (1, 3) and q.shape == (1, 1)
    # the stack rows are read as themselves: moving the top box changes its own slice of the readout
    moved = tokens.clone()
    moved[:, TOP_ROW, 0] += 0.2
    other = policy.actor.features_extractor.transformer(moved, token_mask)
    assert not torch.allclose(pooled[:, 3 * config.n_embd :], other[:, 3 * config.n_embd :])


def test_an_unknown_readout_is_refused_naming_the_choices():
    with pytest.raises(ValueError, match=r"readout must be one of \('mean', 'stack'\), got 'cls'"):
        TransformerConfig(readout="cls")
