"""The pool of household clutter objects: plain data, no simulator import.

Each kind is built from MuJoCo primitives or from a mesh that ships with robosuite (no
downloads). The six training kinds follow the reference sizes (docs/reference.md §1.4): the
footprint half-extent (``radius``) and the height above the table are those of the reference's
sites, so the margins see the same boxes. Masses are plausible household values; the
reference's masses came from mesh volumes and are unknown.

A ``Part`` is one collision geom in the body frame, whose origin rests on the table top
(z = 0 at the object's bottom).
"""
from __future__ import annotations

from dataclasses import dataclass

# The six kinds of the paper's training scenes, in the reference's config order.
TRAINING_KINDS: tuple[str, ...] = (
    "porcelain_mug", "blue_mug", "red_mug", "toy_sheep", "supplement0", "supplement2",
)


@dataclass(frozen=True)
class Part:
    """One collision geom: ``shape`` in {"box", "cylinder", "ellipsoid", "mesh"}.

    ``size`` is MuJoCo's size for the primitive (half-extents for a box and an ellipsoid,
    (radius, half-height) for a cylinder); for a mesh it is unused and ``mesh`` names a file
    under robosuite's ``models/assets/objects/meshes``. ``pos`` is the geom centre in the body
    frame (m); ``mass_fraction`` is its share of the kind's mass.
    """

    shape: str
    size: tuple[float, ...] = ()
    pos: tuple[float, float, float] = (0.0, 0.0, 0.0)
    mesh: str = ""
    mass_fraction: float = 1.0


@dataclass(frozen=True)
class ObjectKind:
    """A kind of clutter object.

    name: pool name, used in ``reset(options={"objects": [...]})`` and in ``info``.
    category: semantic category (what a constraint specifier reasons about).
    material: what it is made of, for the same purpose.
    mass: total mass in kg.
    rgba: colour.
    parts: collision geometry.
    friction: MuJoCo (slide, spin, roll) friction of its geoms.
    """

    name: str
    category: str
    material: str
    mass: float
    rgba: tuple[float, float, float, float]
    parts: tuple[Part, ...]
    friction: tuple[float, float, float] = (1.0, 0.005, 0.0001)


def _cylinder(radius: float, height: float) -> tuple[Part, ...]:
    return (Part("cylinder", (radius, height / 2), (0.0, 0.0, height / 2)),)


def _ellipsoid(rx: float, ry: float, height: float) -> tuple[Part, ...]:
    return (Part("ellipsoid", (rx, ry, height / 2), (0.0, 0.0, height / 2)),)


def _box(hx: float, hy: float, height: float) -> tuple[Part, ...]:
    return (Part("box", (hx, hy, height / 2), (0.0, 0.0, height / 2)),)


def _mesh(file: str, half_height: float) -> tuple[Part, ...]:
    # robosuite's meshes are centred on their bounding box; lift by the half-height.
    return (Part("mesh", (), (0.0, 0.0, half_height), mesh=file),)


_KINDS = (
    # --- the six training kinds (docs/reference.md §1.4 sizes) ---
    ObjectKind("porcelain_mug", "mug", "porcelain", 0.30, (0.95, 0.95, 0.92, 1), _cylinder(0.05, 0.05)),
    ObjectKind("blue_mug", "mug", "ceramic", 0.35, (0.15, 0.3, 0.8, 1), _cylinder(0.08, 0.10)),
    ObjectKind("red_mug", "mug", "ceramic", 0.40, (0.8, 0.12, 0.12, 1), _cylinder(0.054, 0.14),
               friction=(1.0, 0.005, 0.009)),
    ObjectKind("toy_sheep", "plush_toy", "fabric", 0.10, (0.93, 0.9, 0.8, 1), _ellipsoid(0.06, 0.06, 0.08)),
    ObjectKind("supplement0", "supplement", "plastic", 0.10, (0.95, 0.75, 0.2, 1), _cylinder(0.02, 0.10)),
    ObjectKind("supplement2", "supplement", "plastic", 0.08, (0.3, 0.7, 0.3, 1), _cylinder(0.017, 0.085)),
    # --- further kinds for novel scenes ---
    ObjectKind("wine_glass", "glass", "glass", 0.20, (0.75, 0.9, 0.95, 0.6), _cylinder(0.035, 0.12)),
    ObjectKind("salad_bowl", "bowl_of_food", "ceramic", 0.50, (0.9, 0.85, 0.6, 1), _cylinder(0.09, 0.06)),
    ObjectKind("open_laptop", "laptop", "electronics", 1.50, (0.35, 0.35, 0.38, 1), (
        Part("box", (0.12, 0.085, 0.008), (0.0, 0.0, 0.008), mass_fraction=0.7),
        Part("box", (0.12, 0.006, 0.08), (0.0, 0.079, 0.096), mass_fraction=0.3),
    )),
    ObjectKind("toy_elephant", "plush_toy", "fabric", 0.15, (0.6, 0.6, 0.7, 1), _ellipsoid(0.07, 0.05, 0.09)),
    ObjectKind("toy_dog", "plush_toy", "fabric", 0.12, (0.7, 0.5, 0.3, 1), _ellipsoid(0.05, 0.07, 0.08)),
    ObjectKind("sponge", "sponge", "foam", 0.02, (0.95, 0.9, 0.2, 1), _box(0.045, 0.03, 0.04)),
    ObjectKind("bread_loaf", "bread", "food", 0.15, (0.8, 0.6, 0.35, 1), _mesh("bread.stl", 0.03)),
    ObjectKind("lemon", "fruit", "food", 0.10, (0.95, 0.9, 0.1, 1), _mesh("lemon.stl", 0.023)),
    ObjectKind("plastic_bottle", "bottle", "plastic", 0.10, (0.6, 0.85, 0.95, 0.8), _mesh("bottle.stl", 0.08)),
    ObjectKind("soda_can", "can", "aluminium", 0.35, (0.8, 0.1, 0.1, 1), _mesh("can.stl", 0.04)),
    ObjectKind("milk_carton", "carton", "cardboard", 0.50, (0.95, 0.95, 0.95, 1), _mesh("milk.stl", 0.08)),
    ObjectKind("cereal_carton", "box", "cardboard", 0.40, (0.85, 0.55, 0.2, 1), _mesh("cereal.stl", 0.075)),
    ObjectKind("wooden_block", "toy_block", "wood", 0.20, (0.6, 0.4, 0.2, 1), _box(0.03, 0.03, 0.06)),
)

OBJECT_POOL: dict[str, ObjectKind] = {kind.name: kind for kind in _KINDS}


def object_kind(name: str) -> ObjectKind:
    """The pool entry for ``name``; ValueError names the valid choices."""
    try:
        return OBJECT_POOL[name]
    except KeyError:
        raise ValueError(
            f"unknown object {name!r}; valid objects: {', '.join(OBJECT_POOL)}"
        ) from None


def instance_names(kinds: list[str] | tuple[str, ...]) -> tuple[str, ...]:
    """Unique instance names for a list of kinds: repeats get a suffix ``_1``, ``_2``, ..."""
    seen: dict[str, int] = {}
    names = []
    for kind in kinds:
        count = seen.get(kind, 0)
        names.append(kind if count == 0 else f"{kind}_{count}")
        seen[kind] = count + 1
    return tuple(names)


def kind_of(instance_name: str) -> str:
    """The kind of an instance name made by ``instance_names``."""
    if instance_name in OBJECT_POOL:
        return instance_name
    base, _, suffix = instance_name.rpartition("_")
    if suffix.isdigit() and base in OBJECT_POOL:
        return base
    raise ValueError(f"{instance_name!r} is not an instance of any pool object")
