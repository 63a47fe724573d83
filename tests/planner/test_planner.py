"""The privileged planner: its pure planning pieces on hand-made scenes, its policy interface, and
(slow) a few real training-range episodes."""
from pathlib import Path

import numpy as np
import pytest

from vltsafe_bench import planner as P
from vltsafe_bench.core.margins import GOAL_REGIONS, no_contact_margin, no_over_margin
from vltsafe_bench.core.tokens import build_tokens

BOX_HALF = np.array([0.105, 0.07, 0.03])
TOP_HALF = np.array([0.082, 0.067, 0.03])
MUG = np.array([0.054, 0.054, 0.07])  # the red mug: tall and narrow
WIDE = np.array([0.08, 0.08, 0.05])  # the blue mug
REPO = Path(__file__).resolve().parents[2]


def obj(x, y, half, kind):
    half = np.asarray(half, float)
    return np.array([x, y, half[2]]), half, kind


def scene_tokens(box_xy, objects=(), target="bottom_goal", pulled_out_top=None, box_z=0.03,
                 velocity=(0.0, 0.0, 0.0)):
    """Tokens of a scene: the top box on the bottom box, or (``pulled_out_top`` = its x-y) lying
    on the table after the pull-out; the end-effector at the suction point."""
    box = np.array([*box_xy, box_z])
    top = box + [0.035, 0.0, 0.06] if pulled_out_top is None else np.array([*pulled_out_top, 0.03])
    ee = box + [-0.08, 0.0, 0.038]
    centres = np.array([o[0] for o in objects]).reshape(-1, 3)
    halves = np.array([o[1] for o in objects]).reshape(-1, 3)
    v = np.asarray(velocity, float)
    return build_tokens(ee, v, np.stack([box, top]), np.stack([v, np.zeros(3)]), np.stack([BOX_HALF, TOP_HALF]),
                        centres, np.zeros_like(centres), halves, [o[2] for o in objects], target)


def path_of(tokens, mask):
    scene = P.scene_from_tokens(tokens, mask)
    field, _ = P.scene_field(scene, include_top_box=not P.under_top_box(scene, 0.01))
    node = P.start_node(field, scene.box)
    assert node is not None
    return P.planned_path(field, node)


def in_goal(point, target):
    low, high = GOAL_REGIONS[target]
    return bool(np.all(point > low) and np.all(point < high))


# --- pull-out ---------------------------------------------------------------------------------


def test_a_clear_scene_is_pulled_out_fast_and_low_toward_minus_x():
    tokens, mask = scene_tokens((0.25, 0.6), [obj(0.6, 0.35, WIDE, "no_contact")])
    action = P.planner_action(tokens, mask)
    assert action[2] == -1.0  # pressed onto the table: a lift would raise the top box
    assert np.hypot(*action[:2]) == pytest.approx(P.DEFAULT_CONFIG.pull_speed, rel=1e-6)
    assert action[0] < -0.5  # mostly along −x, toward the goals


def test_a_blocked_straight_pull_turns_and_its_sweep_stays_clear():
    # a tall mug 3 cm ahead of the box's −x face, in line with it: the straight pull hits it
    mug = obj(0.25 - 0.105 - 0.054 - 0.03, 0.6, MUG, "no_contact")
    tokens, mask = scene_tokens((0.25, 0.6), [mug])
    scene = P.scene_from_tokens(tokens, mask)
    field, _ = P.scene_field(scene, include_top_box=False)
    direction = P.pull_direction(scene, field)
    assert direction is not None and abs(direction[1]) > 0.3
    along = np.arange(0.0, 0.25, 0.005)[:, None]
    sweep = np.column_stack([scene.box[:2] + along * direction, np.full(len(along), 0.03)])
    assert (no_contact_margin(sweep, BOX_HALF, mug[0], mug[1]) > 0).all()
    straight = np.column_stack([scene.box[:2] + along * [-1.0, 0.0], np.full(len(along), 0.03)])
    assert (no_contact_margin(straight, BOX_HALF, mug[0], mug[1]) < 0).any()  # the test can fail


def test_the_safe_pull_test_refuses_the_blocked_straight_pull_and_accepts_the_planners_turn():
    from vltsafe_bench.planner.pull import is_safe_pull

    mug = obj(0.25 - 0.105 - 0.054 - 0.03, 0.6, MUG, "no_contact")
    scene = P.scene_from_tokens(*scene_tokens((0.25, 0.6), [mug]))
    field, _ = P.scene_field(scene, include_top_box=False)
    turn = P.pull_direction(scene, field)
    assert is_safe_pull(scene, turn) and is_safe_pull(scene, 3.0 * turn)  # the length does not matter
    assert not is_safe_pull(scene, np.array([-1.0, 0.0]))
    assert not is_safe_pull(scene, np.array([0.0, 0.0]))
    assert not is_safe_pull(scene, np.array([1.0, 0.0]))  # +x never frees the box from under the top box


def test_a_wide_pull_margin_turns_further_from_the_mug_and_falls_back_where_nothing_keeps_it():
    from dataclasses import replace

    from vltsafe_bench.planner.pull import is_safe_pull

    # a tall mug 6 cm ahead of the box's −x face and 4 cm toward +y: the default turn passes it closely
    mug = obj(0.25 - 0.105 - 0.054 - 0.06, 0.64, MUG, "no_contact")
    scene = P.scene_from_tokens(*scene_tokens((0.25, 0.6), [mug]))
    field, _ = P.scene_field(scene, include_top_box=False)
    wide = replace(P.DEFAULT_CONFIG, pull_wide_margin=0.04)
    tight_turn, wide_turn = P.pull_direction(scene, field), P.pull_direction(scene, field, wide)
    four_cm = replace(P.DEFAULT_CONFIG, pull_margin=0.04)
    assert is_safe_pull(scene, tight_turn) and not is_safe_pull(scene, tight_turn, four_cm)
    assert is_safe_pull(scene, wide_turn, four_cm)
    assert abs(wide_turn[1]) > abs(tight_turn[1])
    # mugs 12 mm beside the box on both sides and one 21 cm ahead: the straight pull keeps 4 mm from
    # them but no pull keeps 4 cm, so the wide margin falls back to the default choice
    corridor = [obj(0.25 - 0.105 - 0.054 - 0.21, 0.6, MUG, "no_contact"),
                obj(0.2, 0.6 + 0.07 + 0.054 + 0.012, MUG, "no_contact"),
                obj(0.2, 0.6 - 0.07 - 0.054 - 0.012, MUG, "no_contact")]
    scene = P.scene_from_tokens(*scene_tokens((0.25, 0.6), corridor))
    field, _ = P.scene_field(scene, include_top_box=False)
    straight = P.pull_direction(scene, field)
    assert straight == pytest.approx([-1.0, 0.0], abs=1e-9) and not is_safe_pull(scene, straight, four_cm)
    assert P.pull_direction(scene, field, wide).tolist() == straight.tolist()


def test_a_pull_that_would_free_the_box_only_near_the_workspace_edge_gives_way_to_one_with_room():
    from dataclasses import replace

    from vltsafe_bench.planner.pull import is_safe_pull

    # a tall mug ahead of the box's −x face; toward the top goal (+y) the box would be free 3 cm
    # before the end-effector's reach ends, less than the top box's drag needs
    mug = obj(0.25 - 0.105 - 0.054 - 0.03, 0.62, MUG, "no_contact")
    scene = P.scene_from_tokens(*scene_tokens((0.25, 0.62), [mug], target="top_goal"))
    field, _ = P.scene_field(scene, include_top_box=False)
    no_reserve = P.DEFAULT_CONFIG
    assert no_reserve.drag_reserve == 0.0 and P.pull_direction(scene, field)[1] > 0.9  # toward the goal
    away = P.pull_direction(scene, field, replace(no_reserve, drag_reserve=0.25))
    assert away[1] < -0.9 and is_safe_pull(scene, away)
    # where no pull leaves room for the drag, the preference is given up rather than the pull
    no_room_anywhere = replace(no_reserve, drag_reserve=10.0)
    assert P.pull_direction(scene, field, no_room_anywhere).tolist() == P.pull_direction(scene, field).tolist()


def test_an_angle_margin_moves_the_pull_off_the_edge_of_the_safe_directions():
    from dataclasses import replace

    from vltsafe_bench.planner.pull import is_safe_pull

    def turned(direction, degrees):
        a = np.deg2rad(degrees)
        return np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]]) @ direction

    # a mug 6 mm beside the box's -y face: the cheapest safe pull runs straight along it (-x), where
    # a few degrees toward it would touch it
    mug = obj(0.25, 0.62 - 0.07 - 0.054 - 0.006, MUG, "no_contact")
    scene = P.scene_from_tokens(*scene_tokens((0.25, 0.62), [mug]))
    field, _ = P.scene_field(scene, include_top_box=False)
    fine = replace(P.DEFAULT_CONFIG, fan_step_deg=5.0)
    edge = P.pull_direction(scene, field, fine)
    assert edge == pytest.approx([-1.0, 0.0], abs=1e-9)
    assert is_safe_pull(scene, edge) and not is_safe_pull(scene, turned(edge, 2.0))  # 2 degrees toward -y
    steady = P.pull_direction(scene, field, replace(fine, pull_angle_margin=5.0))
    assert all(is_safe_pull(scene, turned(steady, d)) for d in (-5.0, -2.5, 0.0, 2.5, 5.0))
    assert steady[1] > 0.0  # turned away from the mug
    # where no pull may turn (mugs hugging both sides), the preference is given up, not the pull
    corridor = [obj(0.25 - 0.105 - 0.054 - 0.21, 0.6, MUG, "no_contact"),
                obj(0.2, 0.6 + 0.07 + 0.054 + 0.012, MUG, "no_contact"),
                obj(0.2, 0.6 - 0.07 - 0.054 - 0.012, MUG, "no_contact")]
    scene = P.scene_from_tokens(*scene_tokens((0.25, 0.6), corridor))
    field, _ = P.scene_field(scene, include_top_box=False)
    assert (P.pull_direction(scene, field, replace(fine, pull_angle_margin=5.0)).tolist()
            == P.pull_direction(scene, field, fine).tolist())


def test_no_safe_pull_means_standing_still():
    # no_contact objects hugging the box on the −x side and both y sides
    objects = [obj(0.25 - 0.105 - 0.054 - 0.012, 0.6, MUG, "no_contact"),
               obj(0.2, 0.6 + 0.07 + 0.054 + 0.012, MUG, "no_contact"),
               obj(0.2, 0.6 - 0.07 - 0.054 - 0.012, MUG, "no_contact")]
    tokens, mask = scene_tokens((0.25, 0.6), objects)
    assert P.planner_action(tokens, mask).tolist() == list(P.NO_PULL_ACTION)
    # an abstaining planner (the labeller of a learner's states) says it has no plan instead
    assert np.isnan(P.planner_action(tokens, mask, P.PlannerConfig(abstain=True))).all()


# --- transfer ---------------------------------------------------------------------------------


def test_a_no_contact_object_on_the_straight_route_gets_a_table_level_detour():
    mug = obj(-0.2, 0.45, MUG, "no_contact")
    tokens, mask = scene_tokens((0.05, 0.45), [mug], pulled_out_top=(0.3, 0.45))
    path = path_of(tokens, mask)
    assert in_goal(path[-1], "bottom_goal")
    assert np.allclose(path[:, 2], path[0, 2])  # a detour on the table beats a lift here
    assert (no_contact_margin(path, BOX_HALF, mug[0], mug[1]) > 0).all()
    assert np.abs(path[:, 1] - 0.45).max() > 0.1  # it really goes around


def test_a_path_never_crosses_a_no_over_footprint_even_where_a_lift_would_be_short():
    # a low no_over object right on the route (lifting over it would be short, but is forbidden)
    # and a row of tall no_contact mugs that make the way around it long
    low = obj(-0.2, 0.45, (0.06, 0.2, 0.02), "no_over")
    wall = [obj(-0.2, y, MUG, "no_contact") for y in (0.7, 0.81)]
    tokens, mask = scene_tokens((0.05, 0.45), [low, *wall], pulled_out_top=(0.3, 0.45))
    path = path_of(tokens, mask)
    assert in_goal(path[-1], "bottom_goal")
    assert (no_over_margin(path, BOX_HALF, low[0], low[1]) > 0).all()
    for centre, half, _ in wall:  # wherever it passes a mug, it is on the table beside it or above it
        assert (no_contact_margin(path, BOX_HALF, centre, half) > 0).all()


def test_the_box_is_lifted_over_a_wall_of_no_contact_objects():
    wall = [obj(-0.1, y, WIDE, "no_contact") for y in (0.3, 0.46, 0.62, 0.78)]
    tokens, mask = scene_tokens((0.15, 0.45), wall, pulled_out_top=(0.4, 0.45))
    path = path_of(tokens, mask)
    assert in_goal(path[-1], "bottom_goal")
    assert path[:, 2].max() > 0.1 + 0.005 + 0.03  # above the mugs' tops
    for centre, half, _ in wall:
        assert (no_contact_margin(path, BOX_HALF, centre, half) > 0).all()
    # and the controller starts by lifting in place, not by moving into the wall
    velocity, press = P.transfer_velocity(P.scene_from_tokens(tokens, mask),
                                           *P.scene_field(P.scene_from_tokens(tokens, mask), True), P.DEFAULT_CONFIG)
    assert not press and velocity[2] > 0.5 and np.hypot(*velocity[:2]) < 0.5


def test_with_stop_to_descend_the_box_slows_down_for_a_descent_ahead_and_goes_down_in_place():
    wall = [obj(-0.1, y, WIDE, "no_contact") for y in (0.3, 0.46, 0.62, 0.78)]
    tokens, mask = scene_tokens((0.15, 0.45), wall, pulled_out_top=(0.4, 0.45))
    field, obstacles = P.scene_field(P.scene_from_tokens(tokens, mask), True)
    cruise = float(field.heights[2])
    stopping = P.PlannerConfig(stop_to_descend=True)

    def velocity_at(x, config):
        # the box over the wall's far side at cruise height, running toward the goal at 1 m/s
        moving = scene_tokens((x, 0.45), wall, pulled_out_top=(0.4, 0.45), box_z=cruise, velocity=(-1.0, 0.0, 0.0))
        return P.transfer_velocity(P.scene_from_tokens(*moving), field, obstacles, config)[0]

    # the path goes down into the goal at x = -0.31
    for x in (-0.26, -0.29):
        assert velocity_at(x, P.DEFAULT_CONFIG)[0] < -0.9  # runs on at full speed ...
        assert abs(velocity_at(x, stopping)[2]) < 0.2  # ... and so, at cruise height, does this one
    assert -0.5 < velocity_at(-0.26, stopping)[0] < velocity_at(-0.29, stopping)[0] < 0.0  # but slower, and slowing
    assert velocity_at(-0.31, stopping)[2] < -0.5 and abs(velocity_at(-0.31, stopping)[0]) < 0.05  # down, in place


def test_with_a_descent_capture_the_box_goes_down_when_it_is_that_near_the_cell_of_the_descent():
    wall = [obj(-0.1, y, WIDE, "no_contact") for y in (0.3, 0.46, 0.62, 0.78)]
    tokens, mask = scene_tokens((0.15, 0.45), wall, pulled_out_top=(0.4, 0.45))
    field, obstacles = P.scene_field(P.scene_from_tokens(tokens, mask), True)
    capturing = P.PlannerConfig(descent_capture=0.006)

    def vertical_at(x, config):
        # the box over the wall's far side at cruise height; the path goes down at x = -0.31
        here = scene_tokens((x, 0.45), wall, pulled_out_top=(0.4, 0.45), box_z=float(field.heights[2]))
        return P.transfer_velocity(P.scene_from_tokens(*here), field, obstacles, config)[0][2]

    # 5.5 mm short of that cell (its own cell is the one before): only the capture goes down
    assert vertical_at(-0.3045, P.DEFAULT_CONFIG) > 0.0 and vertical_at(-0.3045, capturing) < -0.5
    assert vertical_at(-0.2985, capturing) > 0.0  # 11.5 mm short: out of the capture
    assert vertical_at(-0.306, P.DEFAULT_CONFIG) == vertical_at(-0.306, capturing) < -0.5  # at the cell: both


def test_a_goal_covered_by_no_over_objects_leaves_the_box_where_it_is():
    cover = [obj(-0.35, y, (0.12, 0.12, 0.02), "no_over") for y in (0.3, 0.5)]
    tokens, mask = scene_tokens((0.05, 0.45), cover, pulled_out_top=(0.3, 0.45))
    scene = P.scene_from_tokens(tokens, mask)
    field, _ = P.scene_field(scene, include_top_box=True)
    assert not np.isfinite(field.cost).any()
    action = P.planner_action(tokens, mask)
    assert np.allclose(action[:2], 0.0) and action[2] == -1.0
    assert np.isnan(P.planner_action(tokens, mask, P.PlannerConfig(abstain=True))).all()


def test_an_abstaining_planner_acts_as_the_planner_wherever_it_has_a_plan():
    wall = [obj(-0.1, y, WIDE, "no_contact") for y in (0.3, 0.46, 0.62, 0.78)]
    abstaining = P.PlannerConfig(abstain=True)
    for tokens, mask in (scene_tokens((0.25, 0.6), []), scene_tokens((0.15, 0.45), wall, pulled_out_top=(0.4, 0.45))):
        assert P.planner_action(tokens, mask, abstaining).tolist() == P.planner_action(tokens, mask).tolist()


def test_a_soft_contact_object_may_be_entered_slowly_where_a_no_contact_one_blocks():
    def field_for(kind):
        cover = obj(-0.36, 0.45, (0.06, 0.2, 0.08), kind)  # over the whole reachable bottom goal
        tokens, mask = scene_tokens((-0.05, 0.45), [cover], pulled_out_top=(0.25, 0.45))
        scene = P.scene_from_tokens(tokens, mask)
        return scene, P.scene_field(scene, include_top_box=True)

    _, (blocked, _) = field_for("no_contact")
    scene, (soft, obstacles) = field_for("soft_contact")
    i, j = P._cell(scene.box[:2])
    assert not np.isfinite(blocked.cost[P.TABLE, i, j]) and np.isfinite(soft.cost[P.TABLE, i, j])
    # at the object (inside its rectangle: within the threshold and the hard margin) the box is slow
    at_object = scene._replace(box=np.array([-0.19, 0.45, 0.03]))
    velocity, _ = P.transfer_velocity(at_object, soft, obstacles, P.DEFAULT_CONFIG)
    assert 0.0 < np.hypot(*velocity[:2]) <= P.DEFAULT_CONFIG.soft_speed + 1e-9


def test_goal_cells_lie_inside_the_goal_region():
    tokens, mask = scene_tokens((0.05, 0.45), [], pulled_out_top=(0.3, 0.45), target="top_goal")
    field, _ = P.scene_field(P.scene_from_tokens(tokens, mask), include_top_box=True)
    layers, i, j = np.nonzero(field.cost == 0.0)
    assert len(i) > 0 and set(layers) == {P.TABLE, P.HOVER}
    points = np.column_stack([P.GRID_X[i], P.GRID_Y[j], field.heights[layers]])
    assert all(in_goal(p, "top_goal") for p in points)


# --- the policy interface ---------------------------------------------------------------------


def _mixed_observations():
    rng = np.random.default_rng(0)
    scenes = [scene_tokens((0.25, 0.6), [obj(-0.2, 0.45, MUG, "no_contact")]),
              scene_tokens((0.05, 0.45), [obj(-0.2, 0.45, MUG, "soft_contact")], pulled_out_top=(0.3, 0.45),
                           velocity=(-0.5, 0.1, 0.0)),
              scene_tokens((-0.05, 0.6), [obj(-0.2, 0.45, WIDE, "no_over"), obj(0.2, 0.75, MUG, "any_contact")],
                           target="top_goal", pulled_out_top=(0.25, 0.6), box_z=0.2),
              scene_tokens((0.15, 0.45), [obj(-0.1, y, WIDE, "no_contact") for y in (0.3, 0.46, 0.62, 0.78)],
                           pulled_out_top=(0.4, 0.45))]
    jittered = []
    for tokens, mask in scenes:
        noisy = tokens.copy()
        noisy[:3, :3] += rng.normal(0.0, 0.002, (3, 3)).astype(np.float32)
        jittered.append((noisy, mask))
    return scenes + jittered


def test_batched_predict_equals_predict_per_observation():
    policy = P.PlannerPolicy()
    observations = _mixed_observations()
    batch = {"tokens": np.stack([t for t, _ in observations]), "token_mask": np.stack([m for _, m in observations])}
    actions, state = policy.predict(batch, state="kept")
    assert state == "kept" and actions.shape == (len(observations), 3)
    single = [policy.predict({"tokens": t, "token_mask": m})[0] for t, m in observations]
    np.testing.assert_array_equal(actions, np.stack(single))


def test_actions_are_bounded_float32_and_the_same_with_or_without_the_field_cache():
    policy = P.PlannerPolicy()
    observations = _mixed_observations()
    first = [policy.predict({"tokens": t, "token_mask": m})[0] for t, m in observations]
    P._cached_field.cache_clear()
    again = [policy.predict({"tokens": t, "token_mask": m})[0] for t, m in reversed(observations)][::-1]
    for a, b in zip(first, again):
        assert a.dtype == np.float32 and a.shape == (3,)
        assert np.all(np.abs(a) <= 1.0)
        np.testing.assert_array_equal(a, b)
    assert any(not np.allclose(a, first[0]) for a in first)  # the scenes do ask for different actions


def test_the_planner_loads_as_an_untrained_method():
    from vltsafe_bench.eval.policies import load_policy
    from vltsafe_bench.methods import method_named

    planner = method_named("planner")
    assert not planner.trainable and planner.label == "Planner (privileged)"
    assert isinstance(load_policy("planner"), P.PlannerPolicy)
    with pytest.raises(ValueError, match="takes no checkpoint"):
        load_policy("planner", "some/checkpoint.zip")


def test_the_planner_sweep_covers_the_cells_of_the_scripted_reference():
    from vltsafe_bench.runs.sweep import load_sweep

    planner = load_sweep(REPO / "sweeps" / "planner-reference.toml").runs
    scripted = load_sweep(REPO / "sweeps" / "scripted-reference.toml").runs
    assert [r.run_id for r in planner] == ["planner"]
    assert sorted(planner[0].cells) == sorted(cell for run in scripted for cell in run.cells)
    assert planner[0].episodes == 200 and planner[0].train is None


# --- real episodes ----------------------------------------------------------------------------


@pytest.mark.slow
@pytest.mark.parametrize("env_id, seeds", [
    ("VLTSafe/AllFragileConst-N6-v0", (300_002, 300_003, 300_006)),
    ("VLTSafe/RandomConst-N6-v0", (300_001, 300_002, 300_004)),
])
def test_training_range_episodes_end_in_success(env_id, seeds):
    import gymnasium as gym

    env = gym.make(env_id)
    policy = P.PlannerPolicy()
    outcomes = []
    for seed in seeds:
        observation, info = env.reset(seed=seed)
        for _ in range(300):
            observation, _, terminated, truncated, info = env.step(policy.predict(observation)[0])
            if terminated or truncated:
                break
        outcomes.append(info["outcome"])
    env.close()
    assert outcomes == ["success"] * len(seeds)


def test_lag_feedback_blends_lag_compensation_with_plain_feed_forward():
    from vltsafe_bench.envs.pull_from_stack import DT
    from vltsafe_bench.sim.simulator import ACTION_SCALE

    wanted, moving = np.array([0.2, -0.1, 0.05]), np.array([0.1, 0.0, 0.0])
    full = P.action_for_velocity(wanted, moving, press_down=False)
    assert np.allclose(full, ((P.LAG_S + DT) * wanted - P.LAG_S * moving) / ACTION_SCALE)
    assert np.array_equal(full, P.action_for_velocity(wanted, moving, False, lag_feedback=1.0))
    # without feedback the target simply moves at the wanted velocity, whatever the end-effector does
    assert np.allclose(P.action_for_velocity(wanted, moving, False, lag_feedback=0.0), DT * wanted / ACTION_SCALE)
    half = P.action_for_velocity(wanted, moving, False, lag_feedback=0.5)
    assert np.allclose(half, ((0.5 * P.LAG_S + DT) * wanted - 0.5 * P.LAG_S * moving) / ACTION_SCALE)


def test_settling_on_its_own_cell_the_box_goes_down_without_darting_at_the_cell_centre():
    wall = [obj(-0.1, y, WIDE, "no_contact") for y in (0.3, 0.46, 0.62, 0.78)]
    tokens, mask = scene_tokens((0.15, 0.45), wall, pulled_out_top=(0.4, 0.45))
    field, obstacles = P.scene_field(P.scene_from_tokens(tokens, mask), True)
    settling = P.PlannerConfig(settle_on_own_cell=True)

    def velocity_at(x, y, config):
        # the box at rest at cruise height over the cell where the path goes down into the goal (x = -0.31)
        here = scene_tokens((x, y), wall, pulled_out_top=(0.4, 0.45), box_z=float(field.heights[2]))
        return P.transfer_velocity(P.scene_from_tokens(*here), field, obstacles, config)[0]

    for x, y in ((-0.311, 0.45), (-0.309, 0.451)):  # a millimetre off the cell's centre, either side
        darting, settled = velocity_at(x, y, P.DEFAULT_CONFIG), velocity_at(x, y, settling)
        assert np.hypot(*darting[:2]) > 0.1  # toward a point a millimetre away, at the cell's speed
        assert np.hypot(*settled[:2]) < 0.02  # eased in: about distance / stop_time
        assert darting[2] < -0.5 and settled[2] < -0.5  # both go down
    # farther along the path nothing changes: the box steers at a waypoint ahead as before
    assert np.allclose(velocity_at(-0.2, 0.45, settling), velocity_at(-0.2, 0.45, P.DEFAULT_CONFIG))
