"""Figs. 3 and 4 draw each learned method by one recipe, the one the claims report takes, and
the tables mark it."""
from dataclasses import replace

import pytest

from tests.report.test_claims import _entry, _trained
from vltsafe_bench.report.figures import fig3_series, fig4_series
from vltsafe_bench.report.results import preferred_preset, representative_presets
from vltsafe_bench.report.tables import render_seed_table, render_table1, seed_rows, table1_rows


def _run(entry, seed):
    """``entry`` as the evaluation of training run ``s<seed>`` (figures tell runs apart by run id)."""
    return replace(entry, run={**entry.run, "run_id": f"{entry.method}-{entry.train['preset']}-s{seed}"})


def _history():
    """VLTSafe trained in AllFragileConst-N6 by an old recipe (one seed, evaluated later) and the
    current one (two seeds); a shortened run of a third; NoMask by one recipe; the planner."""
    old = [_entry("vltsafe", "AllFragileConst", n, 50, train=_trained("AllFragileConst", 0, "cpu-old"),
                  started="2026-12-20T00:00:00") for n in (6, 8)]
    current = [_run(_entry("vltsafe", "AllFragileConst", n, 150 - 20 * seed,
                           train=_trained("AllFragileConst", seed, "cpu-new")), seed)
               for seed in (0, 1) for n in (6, 8)]
    shortened = [_entry("vltsafe", "AllFragileConst", 6, 10,
                        train=_trained("AllFragileConst", s, "cpu-x@10-of-20")) for s in (0, 1, 2)]
    nomask = [_entry("nomask", "AllFragileConst", 6, 120, train=_trained("AllFragileConst", 0, "cpu-new"))]
    planner = [_entry("planner", "AllFragileConst", 6, 170)]
    return old + current + shortened + nomask + planner


def test_the_preset_with_most_seeds_wins_then_the_newest_then_the_name():
    assert preferred_preset({"a": 1, "b": 2}, {"a": "2026-12-21", "b": "2026-12-01"}) == "b"
    assert preferred_preset({"a": 1, "b": 1}, {"a": "2026-12-21", "b": "2026-12-01"}) == "a"
    assert preferred_preset({"a": 1, "b": 1}, {}) == "b"
    with pytest.raises(ValueError, match="no presets"):
        preferred_preset({}, {})


def test_each_learned_policy_is_represented_by_one_full_length_recipe():
    chosen = representative_presets(_history())
    assert chosen == {("vltsafe", "AllFragileConst", 6): "cpu-new", ("nomask", "AllFragileConst", 6): "cpu-new"}


def test_fig3_draws_the_representative_recipe_unless_every_recipe_is_asked_for():
    drawn = fig3_series(_history())
    assert sorted(drawn) == [("nomask", "cpu-new"), ("planner", "—"), ("vltsafe", "cpu-new")]
    assert drawn[("vltsafe", "cpu-new")]["SafeSucc"]["percent"] == [70.0, 70.0]  # both seeds pooled
    assert drawn[("vltsafe", "cpu-new")]["SafeSucc"]["runs"] == [[75.0, 65.0], [75.0, 65.0]]
    every = fig3_series(_history(), all_presets=True)
    assert sorted(every) == [("nomask", "cpu-new"), ("planner", "—"), ("vltsafe", "cpu-new"),
                             ("vltsafe", "cpu-old"), ("vltsafe", "cpu-x@10-of-20")]


def test_fig4_takes_one_recipe_per_training_domain():
    entries = [_entry("vltsafe", "RandomConst", 6, 100, train=_trained(domain, 0, preset))
               for domain, preset in (("RandomConst", "cpu-new"), ("FixedConst", "cpu-old"))]
    entries.append(_entry("vltsafe", "RandomConst", 6, 40, train=_trained("RandomConst", 0, "cpu-older"),
                          started="2026-12-01T00:00:00"))
    assert sorted(fig4_series(entries)) == [("FixedConst", "cpu-old"), ("RandomConst", "cpu-new")]
    assert len(fig4_series(entries, all_presets=True)) == 3


def test_the_tables_mark_the_representative_recipe_and_keep_the_others():
    rows = [r for r in table1_rows(_history()) if r["method"] == "vltsafe" and r["source"] == "ours"]
    marked = {(r["preset"], r["domain"]): r["representative"] for r in rows if r["metric"] == "SafeSucc"}
    assert marked[("cpu-new", "AllFragileConst")] and not marked[("cpu-old", "AllFragileConst")]
    assert not marked[("cpu-x@10-of-20", "AllFragileConst")]
    assert not marked[("cpu-new", "RandomConst")]  # no RandomConst-trained run: nothing to represent
    text = render_table1(table1_rows(_history()))
    assert "| VLTsafe | ours (**cpu-new**) |" in text and "| VLTsafe | ours (cpu-old) |" in text
    seeds = seed_rows(_history())
    assert [(r["preset"], r["representative"]) for r in seeds if r["method"] == "vltsafe"] == [
        ("cpu-new", True), ("cpu-old", False), ("cpu-x@10-of-20", False)]
    assert "| VLTsafe | **cpu-new** | AllFragileConst | 2 | 0, 1 |" in render_seed_table(seeds)
