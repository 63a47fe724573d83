"""Cells own their name, env id and published seeds; nothing else formats or parses them."""
import gymnasium as gym
import pytest

import vltsafe_bench
from vltsafe_bench.cells import CELLS, ENV_VERSION, N_OBJECTS, Cell, check_n_objects, published_bank
from vltsafe_bench.domains import DOMAINS
from vltsafe_bench.eval.seeds import eval_seeds, seed_bank


def test_a_cell_names_its_env_id_folder_and_seeds():
    cell = Cell("RandomConst", 6)
    assert cell.name == str(cell) == "RandomConst-N6"
    assert cell.env_id == f"VLTSafe/RandomConst-N6-{ENV_VERSION}"
    assert cell.seeds()[:2] == [120_600_000, 120_600_001]
    assert cell.seeds(3) == eval_seeds("RandomConst", 6, 3)


def test_every_cell_is_registered_with_its_own_domain_and_count():
    assert len(CELLS) == len(DOMAINS) * len(N_OBJECTS)
    assert vltsafe_bench.BENCHMARK_IDS == tuple(cell.env_id for cell in CELLS)
    for cell in CELLS:
        assert gym.spec(cell.env_id).kwargs == {"domain": cell.domain, "n_objects": cell.n_objects}
        assert Cell.of_env_id(cell.env_id) == cell
        assert Cell.from_name(cell.name) == cell


def test_the_bank_holds_exactly_the_cells():
    assert list(published_bank()["cells"]) == [cell.name for cell in CELLS]
    assert published_bank()["cells"] == seed_bank()["cells"]


def test_ids_that_are_not_cells_are_not_guessed_at():
    assert Cell.of_env_id("VLTSafe/PullFromStack-v0") is None
    assert Cell.of_env_id("VLTSafe/RandomConst-N6-v9") is None  # another version is another env


@pytest.mark.parametrize("domain, n, match", [
    ("Nope", 6, "unknown domain 'Nope'; valid domains are"),
    ("RandomConst", 15, "n_objects=15 has no cell; valid values are 2..14"),
    ("RandomConst", 1, "valid values are 2..14"),
    ("RandomConst", "6", "n_objects='6'"),
    ("RandomConst", True, "n_objects=True"),
    ("RandomConst", 6.5, "n_objects=6.5"),
])
def test_bad_cells_name_the_value_and_the_choices(domain, n, match):
    with pytest.raises(ValueError, match=match):
        Cell(domain, n)


def test_counts_may_be_any_integral_number():
    import numpy as np

    assert Cell("FixedConst", np.int64(8)).n_objects == 8 and type(Cell("FixedConst", 8.0).n_objects) is int
    assert check_n_objects(14) == 14
    with pytest.raises(ValueError, match="--n-objects=0"):
        check_n_objects(0, "--n-objects")


def test_cells_order_by_domain_then_count():
    assert sorted([Cell("RandomConst", 4), Cell("AllFragileConst", 12), Cell("RandomConst", 2)]) == [
        Cell("AllFragileConst", 12), Cell("RandomConst", 2), Cell("RandomConst", 4)]


@pytest.mark.parametrize("name", ["RandomConst6", "RandomConst-N15", "Other-N6", "RandomConst-N06"])
def test_bad_cell_names_name_the_form(name):
    with pytest.raises(ValueError, match=f"cell name '{name}' is not of the form"):
        Cell.from_name(name)


def test_seed_prefixes_are_checked():
    with pytest.raises(ValueError, match="choose 1..200"):
        Cell("RandomConst", 6).seeds(201)
    with pytest.raises(ValueError, match="episodes=0"):
        Cell("RandomConst", 6).seeds(0)
