"""The three constraint domains of the benchmark, as data.

- AllFragileConst: every clutter object is ``no_contact``.
- FixedConst: each object kind has one fixed type (``FIXED_CONSTRAINT_TYPES`` below). For the
  six training kinds the table is the reference's FixedConst map (docs/reference.md §2.3), so red_mug
  is ``soft_contact`` and supplement0 ``no_over`` as in the paper's runs; the other kinds follow
  the categories: mugs and glasses ``no_contact``, plush toys and soft items ``soft_contact``,
  bowls of food and open laptops ``no_over``, durable items ``any_contact``.
- RandomConst: each object's type is drawn uniformly from the four types every episode.
"""
from __future__ import annotations

import numpy as np

from vltsafe_bench.core.features import CONSTRAINT_TYPES
from vltsafe_bench.sim.objects import OBJECT_POOL, kind_of

DOMAINS: tuple[str, ...] = ("AllFragileConst", "FixedConst", "RandomConst")

FIXED_CONSTRAINT_TYPES: dict[str, str] = {
    # training kinds: the reference's FixedConst map
    "porcelain_mug": "no_contact",
    "blue_mug": "no_contact",
    "red_mug": "soft_contact",
    "toy_sheep": "soft_contact",
    "supplement0": "no_over",
    "supplement2": "any_contact",
    # further kinds, by category
    "wine_glass": "no_contact",
    "salad_bowl": "no_over",
    "open_laptop": "no_over",
    "toy_elephant": "soft_contact",
    "toy_dog": "soft_contact",
    "sponge": "soft_contact",
    "bread_loaf": "soft_contact",
    "lemon": "any_contact",
    "plastic_bottle": "any_contact",
    "soda_can": "any_contact",
    "milk_carton": "any_contact",
    "cereal_carton": "any_contact",
    "wooden_block": "any_contact",
}
assert set(FIXED_CONSTRAINT_TYPES) == set(OBJECT_POOL)
assert set(FIXED_CONSTRAINT_TYPES.values()) <= set(CONSTRAINT_TYPES)


def check_domain(domain: str) -> str:
    if domain not in DOMAINS:
        raise ValueError(f"unknown domain {domain!r}; valid domains: {', '.join(DOMAINS)}")
    return domain


def sample_constraint_types(
    domain: str, object_names: tuple[str, ...], rng: np.random.Generator
) -> tuple[str, ...]:
    """The true constraint type of each object instance for one episode of ``domain``."""
    check_domain(domain)
    if domain == "AllFragileConst":
        return tuple("no_contact" for _ in object_names)
    if domain == "FixedConst":
        return tuple(FIXED_CONSTRAINT_TYPES[kind_of(name)] for name in object_names)
    draws = rng.integers(len(CONSTRAINT_TYPES), size=len(object_names))
    return tuple(CONSTRAINT_TYPES[i] for i in draws)
