"""The claims report: its statistics, which results it takes, and its verdicts."""
from pathlib import Path

import numpy as np
import pytest

from vltsafe_bench.eval.records import EpisodeRecord
from vltsafe_bench.report.claims import (
    Policy,
    check_claims,
    probability_of_improvement,
    render_claims,
    replicate_statistic,
    retention,
    select_policy,
    verdict,
)
from vltsafe_bench.report.results import Evaluated


def _entry(method, domain, n, successes, episodes=200, train=None, started="2026-12-15T10:00:00",
           train_config=None):
    """An evaluation with ``successes`` of ``episodes`` episodes successful."""
    records = tuple(EpisodeRecord(seed=s, outcome="success" if s < successes else "object_fail", length=10,
                                  violation_step=None, violation_cause="", min_g_x=0.1, final_l_x=0.1,
                                  episode_return=0.0, cost=0.0, target="bottom_goal", constraint_types="",
                                  object_names="", env_id="x", env_version="v0", package_version="0",
                                  mujoco_version="0", torch_version="0", gymnasium_version="0")
                    for s in range(episodes))
    policy = {"method": method}
    if train is not None:
        policy["train"] = train
    if train_config is not None:
        policy["train_config"] = train_config
    run = {"policy": policy, "env": {"id": f"VLTSafe/{domain}-N{n}-v0", "domain": domain, "n_objects": n},
           "started_utc": started}
    return Evaluated(path=Path(f"/r/{method}/{domain}-N{n}/{train}"), run=run, records=records)


def _trained(domain, seed, preset="cpu-aaaaaa"):
    return {"domain": domain, "n_objects": 6, "seed": seed, "preset": preset}


def test_probability_of_improvement_counts_pairs_and_halves_ties():
    assert probability_of_improvement([0.9], [0.1]) == 1.0
    assert probability_of_improvement([0.5], [0.5]) == 0.5
    assert probability_of_improvement([0.2, 0.8], [0.5]) == 0.5
    assert probability_of_improvement([0.2, 0.8], [0.1, 0.9]) == 0.5


def test_the_verdict_follows_the_side_of_zero_the_interval_lies_on():
    assert verdict(0.01, 0.3) == "holds"
    assert verdict(-0.3, -0.01) == "does not hold"
    assert verdict(-0.01, 0.3) == "undecided"


def test_retention_is_the_share_kept_and_zero_without_any_to_keep():
    assert retention(0.8, 0.4) == 0.5
    assert retention(0.0, 0.3) == 0.0


def test_the_bootstrap_covers_seeds_and_episodes():
    rng = np.random.default_rng(0)
    same = Policy("A", "p", ({("D", 6): np.ones(50)},))
    point, reps = replicate_statistic(same, [("D", 6)], lambda r: r, 200, rng)
    assert point == 1.0 and np.all(reps == 1.0)  # all successes: nothing to vary
    half = Policy("B", "p", ({("D", 6): np.r_[np.ones(100), np.zeros(100)]},))
    point, reps = replicate_statistic(half, [("D", 6)], lambda r: r, 2000, rng)
    assert point == 0.5 and 0.03 < reps.std() < 0.045  # binomial sd sqrt(0.25 / 200) = 0.035
    two_seeds = Policy("C", "p", ({("D", 6): np.ones(200)}, {("D", 6): np.zeros(200)}))
    point, reps = replicate_statistic(two_seeds, [("D", 6)], lambda r: r, 2000, rng)
    assert point == 0.5 and set(np.unique(reps)) == {0.0, 0.5, 1.0}  # the seed draw dominates


def test_the_recipe_with_most_seeds_is_taken_then_the_newest_and_shortened_runs_never():
    cell = [("RandomConst", 6)]
    entries = [_entry("vltsafe", "RandomConst", 6, 100, train=_trained("RandomConst", 0, "cpu-old")),
               _entry("vltsafe", "RandomConst", 6, 120, train=_trained("RandomConst", 1, "cpu-old")),
               _entry("vltsafe", "RandomConst", 6, 150, train=_trained("RandomConst", 0, "cpu-new"),
                      started="2026-12-16T00:00:00"),
               _entry("vltsafe", "RandomConst", 6, 190, train=_trained("RandomConst", 0, "cpu@1-of-2"),
                      started="2026-12-17T00:00:00")]
    chosen = select_policy(entries, "vltsafe", "RandomConst", cell)
    assert chosen.preset == "cpu-old" and chosen.seeds == 2
    chosen = select_policy(entries[2:], "vltsafe", "RandomConst", cell)
    assert chosen.preset == "cpu-new"
    chosen = select_policy(entries[:1] + entries[2:3], "vltsafe", "RandomConst", cell)
    assert chosen.preset == "cpu-new"  # one seed each: the newer recipe
    assert select_policy(entries, "vltsafe", "AllFragileConst", cell) is None


def test_claims_get_verdicts_from_the_numbers_and_undecided_without_results():
    entries = [_entry("vltsafe", "AllFragileConst", 6, 180, train=_trained("AllFragileConst", 0)),
               _entry("nomask", "AllFragileConst", 6, 60, train=_trained("AllFragileConst", 0)),
               _entry("mlp", "AllFragileConst", 6, 120, train=_trained("AllFragileConst", 0)),
               _entry("planner", "AllFragileConst", 6, 170)]
    claims = {c.text: c for c in check_claims(entries)}
    assert claims["AllFragileConst-N6: SafeSucc VLTsafe > VLTsafe-NoMask"].verdict == "holds"
    worse = claims["AllFragileConst-N6: SafeSucc VLTsafe-NoMask > MLP"]
    assert worse.verdict == "does not hold" and worse.p_improvement == "0.00"
    assert worse.difference.startswith("-30.0 pts")
    assert claims["RandomConst-N6: SafeSucc VLTsafe > VLTsafe-NoMask"].verdict == "undecided (no results)"
    close = claims["AllFragileConst-N6: the privileged planner's SafeSucc is above VLTsafe's (the gap to the ceiling)"]
    assert close.verdict == "undecided"  # 85 % vs 90 %: the planner is not significantly above
    text = render_claims(list(claims.values()))
    assert "| AllFragileConst-N6: SafeSucc VLTsafe > VLTsafe-NoMask | 95.5 vs 85.5 | 90.0 (VLTsafe" in text


def test_a_comparison_of_policies_trained_with_different_recipes_says_so():
    from vltsafe_bench.training.config import DEMO_SEEDED

    recipe = {**DEMO_SEEDED, "policy": "VLTSafePolicy"}
    same = {**recipe, "policy": "NoMaskPolicy"}  # another architecture, the same shared recipe
    other = {**same, "dagger_rounds": 0}
    def claims_for(nomask_config):
        entries = [_entry("vltsafe", "AllFragileConst", 6, 180, train=_trained("AllFragileConst", 0),
                          train_config=recipe),
                   _entry("nomask", "AllFragileConst", 6, 60, train=_trained("AllFragileConst", 0, "cpu-bbbbbb"),
                          train_config=nomask_config),
                   _entry("planner", "AllFragileConst", 6, 170)]
        return {c.text: c.verdict for c in check_claims(entries)}

    key = "AllFragileConst-N6: SafeSucc VLTsafe > VLTsafe-NoMask"
    assert claims_for(same)[key] == "holds"
    assert claims_for(other)[key] == "holds (recipes differ)"
    ceiling = "AllFragileConst-N6: the privileged planner's SafeSucc is above VLTsafe-NoMask's (the gap to the ceiling)"
    assert claims_for(other)[ceiling] == "holds"  # the planner has no recipe to differ in


def test_the_report_is_the_same_for_the_same_results():
    entries = [_entry("vltsafe", "RandomConst", 6, 100, train=_trained("RandomConst", 0)),
               _entry("vltsafe", "RandomConst", 6, 90, train=_trained("FixedConst", 0))]
    first, second = render_claims(check_claims(entries)), render_claims(check_claims(entries))
    assert first == second
    claim = next(c for c in check_claims(entries) if c.text.startswith("RandomConst-N6: the RandomConst-trained"))
    assert claim.verdict == "undecided" and claim.p_improvement == "1.00"


@pytest.mark.parametrize("missing", ["/nope"])
def test_a_missing_results_folder_is_an_error(missing, tmp_path):
    from vltsafe_bench.runs.commands import main

    assert main(["claims", "--results", missing]) == 2


def test_a_mean_of_seeds_is_rounded_as_the_tables_round_the_same_value():
    from vltsafe_bench.report.claims import _shown

    mean_of_two_seeds = 100 * (0.25 + 0.285) / 2  # 26.7499... in floating point
    assert f"{mean_of_two_seeds:.1f}" == "26.7"  # what the report showed before
    assert _shown(mean_of_two_seeds, 1) == f"{107 / 400 * 100:.1f}" == "26.8"
    assert _shown(-0.2449, 2) == "-0.24"
