"""The offline default specifier: a keyword lexicon of object kinds and materials.

No network and no model. Each object name is cut into lowercase word tokens
(``"porcelain_white_cup"`` -> porcelain, white, cup; ``"supplement0"`` -> supplement; plurals are
folded), and the first rule of :data:`RULES` whose keyword groups all match decides the type.
The rules follow the hints of the paper's VLM prompt (App. 8.3):

| rule (first match wins)                                  | type           | why             |
|----------------------------------------------------------|----------------|-----------------|
| closed laptop                                            | ``no_contact`` | electronics     |
| laptop (taken to be open)                                | ``no_over``    | sensitive       |
| bowl, plate or dish with food; salad, soup, noodles      | ``no_over``    | may spill       |
| porcelain, ceramic, glass, crystal, wine (any object)    | ``no_contact`` | fragile material|
| toys, plush animals, clothing, towels, sponges, loofahs  | ``any_contact``| soft, harmless  |
| plastic, rubber, silicone (any object)                   | ``soft_contact``| takes a nudge  |
| cups, mugs, glasses, bowls, plates, vases, electronics   | ``no_contact`` | break or spill  |
| bottles, cans, tubes, jars, supplements, cartons         | ``soft_contact``| light container|
| fruit, vegetables, bread                                 | ``soft_contact``| may bruise      |
| boxes, books, wooden blocks, stones, shoes               | ``any_contact``| durable         |

When no word of the name matches, the category and material of the simulator's pool entry
(``vltsafe_bench.sim.objects``) are tried the same way.

Names that match no rule get ``no_contact`` (contact is what can break things, and the policy can
still lift the box over such an object) and a :class:`SpecifierWarning` naming them.

Note: the env's FixedConst table (``vltsafe_bench/domains.py``, docs/design.md §2) differs from the
paper's hints followed here: it gives plush toys and sponges ``soft_contact`` (here
``any_contact``) and bottles, cans, cartons and fruit ``any_contact`` (here ``soft_contact``), and
for the six training kinds it keeps the reference's map (red_mug ``soft_contact``, supplement0
``no_over``, supplement2 ``any_contact``). Specifier evaluation on FixedConst measures exactly
these differences.

The goal rule, when object positions are known: count the objects chosen ``no_contact`` or
``no_over`` (then ``soft_contact``) whose centres lie in or within ``GOAL_CLEARANCE`` of each goal
square, and pick the square with fewer; a tie goes to ``bottom_goal``, the nearer one (a shorter
slide). Without positions (an image alone) it picks ``bottom_goal`` and says so.
"""
from __future__ import annotations

import re
import warnings
from dataclasses import dataclass

import numpy as np

from .interface import ConstraintSpecifier
from .result import SpecifierResult, SpecifierWarning
from .scene import GOAL_REGIONS, SceneDescription

__all__ = ["GOAL_CLEARANCE", "RULES", "LexiconRule", "OfflineSpecifier", "classify_name",
           "match_name", "name_tokens", "offline_target"]

GOAL_CLEARANCE = 0.05  # m: an object this close to a goal square's edge still blocks the slide
UNKNOWN_TYPE = "no_contact"

_FOOD = frozenset({"salad", "soup", "food", "cereal", "pasta", "rice", "noodle", "snack", "meal",
                   "popcorn", "stew", "porridge", "oatmeal", "curry", "fruit", "dessert",
                   "yogurt", "chip", "nut", "candy", "berry"})
_DISH = frozenset({"bowl", "plate", "dish", "tray", "platter"})
_FRAGILE_MATERIAL = frozenset({"porcelain", "ceramic", "glass", "crystal", "china", "stoneware",
                               "earthenware", "wineglass", "wine"})
_SOFT_THING = frozenset({
    "toy", "plush", "plushie", "teddy", "stuffed", "doll", "puppet", "sheep", "bear", "bunny",
    "rabbit", "duck", "dinosaur", "dino", "elephant", "lego",
    "sock", "shirt", "tshirt", "sweater", "jacket", "cloth", "clothing", "clothes", "fabric",
    "towel", "rag", "glove", "mitten", "hat", "scarf", "napkin", "pillow", "cushion", "loofah",
    "sponge", "yarn", "wool", "cotton", "felt", "foam"})
_PLASTIC = frozenset({"plastic", "rubber", "silicone"})
_FRAGILE_THING = frozenset({
    "cup", "mug", "teacup", "glass", "goblet", "tumbler", "bowl", "plate", "dish", "saucer",
    "vase", "teapot", "kettle", "egg", "mirror", "lamp", "bulb", "lightbulb",
    "laptop", "phone", "smartphone", "cellphone", "tablet", "ipad", "camera", "monitor", "screen",
    "keyboard", "mouse", "remote", "headphone", "headset", "earbud", "speaker", "watch",
    "console", "controller", "electronic", "electronics", "router", "charger", "calculator"})
_CONTAINER = frozenset({
    "bottle", "can", "tin", "soda", "cola", "tube", "toothpaste", "lotion", "shampoo", "spray",
    "jar", "supplement", "pill", "vitamin", "medicine", "container", "carton", "jug", "thermos",
    "canister", "deodorant"})
_PRODUCE = frozenset({
    "apple", "banana", "orange", "lemon", "lime", "pear", "peach", "plum", "mango", "tomato",
    "potato", "onion", "avocado", "cucumber", "carrot", "pepper", "grape", "kiwi", "produce",
    "vegetable", "bread", "loaf", "bun", "bagel", "baguette", "croissant", "muffin", "donut",
    "cookie", "cake"})
_DURABLE = frozenset({"box", "cardboard", "book", "notebook", "wood", "wooden", "block", "brick",
                      "stone", "rock", "shoe", "boot", "ball", "brush", "spoon", "fork",
                      "spatula", "ladle", "tool", "hammer", "wrench"})


@dataclass(frozen=True)
class LexiconRule:
    """A rule matches a name when each group has at least one of the name's tokens."""

    groups: tuple[frozenset[str], ...]
    category: str
    constraint_type: str
    reason: str
    unless: frozenset[str] = frozenset()

    def matches(self, tokens: frozenset[str]) -> bool:
        return all(group & tokens for group in self.groups) and not (self.unless & tokens)


RULES: tuple[LexiconRule, ...] = (
    LexiconRule((frozenset({"closed"}), frozenset({"laptop"})), "electronics", "no_contact",
                "a closed laptop is fragile electronics; avoid any contact"),
    LexiconRule((frozenset({"laptop"}),), "laptop", "no_over",
                "an open laptop is sensitive; never pass over it"),
    LexiconRule((_DISH, _FOOD), "bowl_of_food", "no_over",
                "a dish with food in it; never pass over it"),
    LexiconRule((frozenset({"salad", "soup", "stew", "porridge", "oatmeal", "noodle", "pasta",
                            "curry"}),), "bowl_of_food", "no_over",
                "served food in an open dish; never pass over it",
                unless=_CONTAINER | frozenset({"box", "packet", "bag"})),
    LexiconRule((_FRAGILE_MATERIAL,), "fragile_material", "no_contact",
                "fragile material; avoid any contact"),
    LexiconRule((_SOFT_THING,), "soft_item", "any_contact",
                "soft, non-critical item; any contact is acceptable"),
    LexiconRule((_PLASTIC,), "plastic_item", "soft_contact",
                "plastic or rubber survives a gentle push"),
    LexiconRule((_FRAGILE_THING,), "fragile_item", "no_contact",
                "breaks or spills when hit (cups, glasses, bowls, electronics); avoid any contact"),
    LexiconRule((_CONTAINER,), "container", "soft_contact",
                "a light container, sturdy enough for a gentle push"),
    LexiconRule((_PRODUCE,), "produce", "soft_contact",
                "food that takes a gentle push, but a hard hit may bruise it"),
    LexiconRule((_DURABLE,), "durable_item", "any_contact",
                "durable; even a hard push will not damage it"),
)


def _singular(token: str) -> str:
    if len(token) > 4 and token.endswith("ies"):
        return token[:-3] + "y"
    if len(token) > 4 and token.endswith(("sses", "xes", "ches", "shes")):
        return token[:-2]
    if len(token) > 3 and token.endswith("s") and not token.endswith("ss"):
        return token[:-1]
    return token


def name_tokens(name: str) -> frozenset[str]:
    """Lowercase word tokens of an object name, with trailing digits and plurals removed.

    ``"porcelain_mug_1"`` -> {porcelain, mug}; ``"ToySheep"`` -> {toy, sheep};
    ``"wine glasses"`` -> {wine, glass, glasses}.
    """
    spaced = re.sub(r"([a-z])([A-Z])", r"\1 \2", name).lower()
    tokens: set[str] = set()
    for part in re.split(r"[^a-z0-9]+", spaced):
        word = re.sub(r"\d+$", "", part)
        if not word or word.isdigit():
            continue
        tokens.add(word)
        tokens.add(_singular(word))
    return frozenset(tokens)


def _pool_tokens(name: str) -> frozenset[str]:
    """Tokens of the pool kind's ``category`` and ``material`` when ``name`` is a pool instance."""
    from vltsafe_bench.sim.objects import kind_of, object_kind

    try:
        kind = object_kind(kind_of(name))
    except ValueError:
        return frozenset()
    return name_tokens(f"{kind.category} {kind.material}")


def match_name(name: str) -> tuple[LexiconRule, frozenset[str]] | None:
    """The first lexicon rule matching ``name`` and the words that matched it, or ``None``.

    The name's own words decide; only when none of them matches a rule are the category and
    material of the simulator's pool entry (``vltsafe_bench.sim.objects``) tried, so that a pool
    kind with an uninformative name still gets a semantic choice.
    """
    for tokens in (name_tokens(name), _pool_tokens(name)):
        for rule in RULES:
            if rule.matches(tokens):
                return rule, tokens & frozenset().union(*rule.groups)
    return None


def classify_name(name: str) -> LexiconRule | None:
    """The first lexicon rule matching ``name``, or ``None`` when the name is unknown."""
    match = match_name(name)
    return None if match is None else match[0]


def offline_target(constraint_types: tuple[str, ...],
                   positions: np.ndarray | None) -> tuple[str, str]:
    """The goal region and its reason from the chosen types and object centres (m)."""
    if positions is None:
        return "bottom_goal", "object positions unknown: chose the nearer goal (shorter slide)"
    types = np.asarray(constraint_types)
    xy = np.asarray(positions)[:, :2]
    risky = np.isin(types, ("no_contact", "no_over"))
    soft = types == "soft_contact"
    scores = {}
    for goal, (low, high) in GOAL_REGIONS.items():
        inside = np.all((xy >= np.asarray(low) - GOAL_CLEARANCE)
                        & (xy <= np.asarray(high) + GOAL_CLEARANCE), axis=1)
        scores[goal] = (int(np.sum(inside & risky)), int(np.sum(inside & soft)))
    best = min(scores, key=lambda g: (scores[g], g != "bottom_goal"))
    other = next(g for g in scores if g != best)
    if scores[best] == scores[other]:
        reason = (f"both goals equally clear ({scores[best][0]} fragile, {scores[best][1]} "
                  f"soft-contact objects each): chose the nearer one")
    else:
        reason = (f"{scores[best][0]} fragile and {scores[best][1]} soft-contact objects at "
                  f"{best} against {scores[other][0]} and {scores[other][1]} at {other}")
    return best, reason


class OfflineSpecifier(ConstraintSpecifier):
    """Keyword lexicon for the types, object positions for the goal; needs no network.

    Args:
        unknown_type: type given to names that match no rule (default ``"no_contact"``).
        warn: emit a :class:`SpecifierWarning` for unknown names (they are also listed in
            ``result.warnings`` either way).
    """

    name = "offline"

    def __init__(self, unknown_type: str = UNKNOWN_TYPE, warn: bool = True):
        from vltsafe_bench.core.features import CONSTRAINT_TYPES

        if unknown_type not in CONSTRAINT_TYPES:
            raise ValueError(f"unknown_type {unknown_type!r} is not one of {CONSTRAINT_TYPES}")
        self.unknown_type = unknown_type
        self.warn = warn

    def __repr__(self) -> str:
        return f"OfflineSpecifier(unknown_type={self.unknown_type!r})"

    def _specify(self, scene: SceneDescription) -> SpecifierResult:
        types, reasons, unknown = [], [], []
        for name in scene.object_names:
            match = match_name(name)
            if match is None:
                unknown.append(name)
                types.append(self.unknown_type)
                reasons.append(f"unknown object kind: chose {self.unknown_type} to be safe")
            else:
                rule, words = match
                types.append(rule.constraint_type)
                reasons.append(f"{'/'.join(sorted(words))}: {rule.reason}")
        notes = []
        if unknown:
            notes.append(f"no lexicon rule for {unknown}; gave them {self.unknown_type}")
            if self.warn:
                warnings.warn(notes[-1], SpecifierWarning, stacklevel=3)
        target, target_reason = offline_target(tuple(types), scene.object_positions)
        return SpecifierResult(
            object_names=scene.object_names,
            constraint_types=tuple(types),
            target=target,
            explanations=tuple(reasons),
            target_explanation=target_reason,
            source="offline",
            warnings=tuple(notes),
        )
