"""The published evaluation seed bank: equal to its rule, disjoint from training seeds."""
import pytest

from vltsafe_bench.eval.seeds import (
    DOMAINS,
    N_OBJECTS,
    SEEDS_PER_CELL,
    TRAINING_SEED_LIMIT,
    assert_not_training_seed,
    cell_name,
    eval_seeds,
    is_published_prefix,
    parse_cell_name,
    published_bank,
    seed_bank,
)


def test_committed_bank_equals_the_rule():
    assert published_bank() == seed_bank()


def test_bank_covers_every_cell_and_is_disjoint_from_training():
    bank = published_bank()["cells"]
    assert set(bank) == {cell_name(d, n) for d in DOMAINS for n in N_OBJECTS}
    every = [s for seeds in bank.values() for s in seeds]
    assert len(every) == len(set(every)) == len(DOMAINS) * len(N_OBJECTS) * SEEDS_PER_CELL
    assert min(every) >= 10**8 > TRAINING_SEED_LIMIT
    assert max(every) < 2**31


def test_rule_example_and_prefixes():
    assert eval_seeds("RandomConst", 6, 3) == [120_600_000, 120_600_001, 120_600_002]
    assert is_published_prefix("RandomConst", 6, [120_600_000, 120_600_001])
    assert not is_published_prefix("RandomConst", 6, [120_600_001])
    assert not is_published_prefix("RandomConst", 6, [])
    assert not is_published_prefix("FixedConst", 6, [120_600_000])


def test_bad_cells_and_training_guard_name_valid_choices():
    with pytest.raises(ValueError, match="valid domains"):
        eval_seeds("Nope", 6)
    with pytest.raises(ValueError, match="2..14"):
        eval_seeds("RandomConst", 15)
    with pytest.raises(ValueError, match="1..200"):
        eval_seeds("RandomConst", 6, 201)
    with pytest.raises(ValueError, match="reserved for evaluation"):
        assert_not_training_seed(eval_seeds("AllFragileConst", 2)[0])
    assert parse_cell_name("AllFragileConst-N12") == ("AllFragileConst", 12)
    with pytest.raises(ValueError, match="form"):
        parse_cell_name("RandomConst6")


def test_bank_domains_match_the_registered_envs():
    envs = pytest.importorskip("vltsafe_bench.envs")
    assert tuple(envs.DOMAINS) == DOMAINS
    for domain in DOMAINS:
        for n in N_OBJECTS:
            assert envs.env_id(domain, n) in envs.BENCHMARK_IDS
