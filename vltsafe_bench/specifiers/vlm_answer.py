"""The VLM's answer: its JSON schema, built per scene, and the validation of what comes back.

The schema is made for the scene's objects, as in the paper (App. 8.3): for every object an
explanation field and a field whose value is an enum over ``CONSTRAINT_TYPES``, plus
``image_description``, ``target_explanation`` and ``target_region`` (an enum over ``TARGETS``).
Explanations come before their choice and the description first, because the model writes the
fields in schema order, so it reasons before it commits. The VLM specifier (``vlm.py``) sends the
schema with ``strict: true``; the answer is validated again here with pydantic, so servers that
ignore the schema (many local OpenAI-compatible ones only approximate it) still cannot pass an
invalid answer on.

Limits: an answer's message has at most ``MAX_ANSWER_CHARS`` characters, its image description
``MAX_DESCRIPTION_CHARS`` and each explanation ``MAX_EXPLANATION_CHARS``; a longer answer is
invalid. (The schema does not state them: OpenAI's strict mode refuses ``maxLength``.) The
scene's own texts are bounded by :class:`~vltsafe_bench.specifiers.scene.SceneDescription`.

pydantic (like openai) comes with the ``vlm`` extra and is imported only when a schema is built
or an answer validated (:func:`import_extra`), so the rest of the package works without it.
"""
from __future__ import annotations

import importlib
import re
from typing import TYPE_CHECKING, Any, Literal, Sequence

from vltsafe_bench.core.features import CONSTRAINT_TYPES, TARGETS

from .result import SpecifierResult

if TYPE_CHECKING:
    from pydantic import BaseModel, ValidationError

__all__ = ["EXTRA", "MAX_ANSWER_CHARS", "MAX_DESCRIPTION_CHARS", "MAX_EXPLANATION_CHARS",
           "answer_model", "import_extra", "object_keys", "response_schema", "validate_answer"]

_EXPLANATION_PREFIX = "explanation_"
MAX_ANSWER_CHARS = 64_000  # a 14-object answer at every field's limit is ~20,000
MAX_DESCRIPTION_CHARS = 2_000
MAX_EXPLANATION_CHARS = 1_000  # each object's, and the goal's

EXTRA = "vlm"
"""The package extra that installs the VLM backend's dependencies (openai, pydantic)."""

ConstraintType = Literal[CONSTRAINT_TYPES]  # type: ignore[valid-type]
Target = Literal[TARGETS]  # type: ignore[valid-type]


def import_extra(module: str):
    """``module`` imported; if it is missing, an ImportError that names the extra to install."""
    try:
        return importlib.import_module(module)
    except ImportError as error:
        raise ImportError(f"the VLM specifier needs the {module!r} package, which is not installed: "
                          f"pip install 'vltsafe-bench[{EXTRA}]'") from error


def object_keys(names: Sequence[str]) -> tuple[str, ...]:
    """Field names for the objects in the answer schema, one per name, unique.

    Names made of letters, digits and ``_`` are kept as they are (``porcelain_mug_1``); others are
    lowercased with every other character run replaced by ``_`` (``"salad bowl"`` ->
    ``salad_bowl``), prefixed ``obj_`` when they would start with a digit, ``_`` or the
    explanation prefix, and numbered when two names collide.
    """
    keys: list[str] = []
    for name in names:
        key = name if re.fullmatch(r"[A-Za-z][A-Za-z0-9_]{0,63}", name) else (
            re.sub(r"[^a-z0-9]+", "_", name.lower()).strip("_")[:60] or "object")
        if not key[0].isalpha() or key.startswith(_EXPLANATION_PREFIX):
            key = "obj_" + key
        base, i = key, 1
        while key in keys:
            key, i = f"{base}_{i}", i + 1
        keys.append(key)
    return tuple(keys)


def answer_model(keys: Sequence[str]) -> type[BaseModel]:
    """The pydantic model of a valid answer for objects with these schema ``keys``.

    Python field names are positional (``type_0``); the JSON names are the keys (aliases), so any
    object name works, including ones that shadow pydantic attributes.
    """
    pydantic = import_extra("pydantic")
    Field, create_model = pydantic.Field, pydantic.create_model
    fields: dict[str, Any] = {}
    for i, key in enumerate(keys):
        fields[f"explanation_{i}"] = (str, Field(alias=f"{_EXPLANATION_PREFIX}{key}"))
        fields[f"type_{i}"] = (ConstraintType, Field(alias=key))
    forbid = pydantic.ConfigDict(extra="forbid")
    objects = create_model("ObjectConstraints", __config__=forbid, **fields)
    return create_model(
        "ConstraintAnswer", __config__=forbid,
        image_description=(str, ...),
        constraint_types=(objects, ...),
        target_explanation=(str, ...),
        target_region=(Target, ...),
    )


def response_schema(keys: Sequence[str]) -> dict[str, Any]:
    """The strict JSON schema (every property required, no extra properties) for ``keys``."""
    return answer_model(keys).model_json_schema(by_alias=True)


def validate_answer(content: str, object_names: tuple[str, ...], keys: tuple[str, ...],
                    source: str) -> SpecifierResult:
    """The answer text ``content`` as a result for ``object_names`` (schema ``keys``), or raise
    ValueError saying what is wrong with it (an invalid answer, worth asking again)."""
    if len(content) > MAX_ANSWER_CHARS:
        raise ValueError(f"the answer is {len(content)} characters, more than the "
                         f"{MAX_ANSWER_CHARS} allowed")
    answer = _parse_json(content, keys)
    _check_text_lengths(answer, keys)
    per_object = answer.constraint_types
    n = len(keys)
    return SpecifierResult(
        object_names=object_names,
        constraint_types=tuple(getattr(per_object, f"type_{i}") for i in range(n)),
        target=answer.target_region,
        explanations=tuple(getattr(per_object, f"explanation_{i}").strip() for i in range(n)),
        target_explanation=answer.target_explanation.strip(),
        scene_summary=answer.image_description.strip(),
        source=source,
    )


def _parse_json(content: str, keys: tuple[str, ...]) -> Any:
    """The answer as an instance of :func:`answer_model`, or ValueError naming the problems."""
    try:
        return answer_model(keys).model_validate_json(content)
    except import_extra("pydantic").ValidationError as err:
        raise ValueError(_describe_validation_error(err, keys)) from None


def _check_text_lengths(answer: Any, keys: tuple[str, ...]) -> None:
    """ValueError if a free text is over its limit (the schema cannot say so, see above)."""
    per_object = answer.constraint_types
    texts = [("image_description", answer.image_description, MAX_DESCRIPTION_CHARS),
             ("target_explanation", answer.target_explanation, MAX_EXPLANATION_CHARS)]
    texts += [(f"{_EXPLANATION_PREFIX}{key}", getattr(per_object, f"explanation_{i}"),
               MAX_EXPLANATION_CHARS) for i, key in enumerate(keys)]
    for label, text, limit in texts:
        if len(text) > limit:
            raise ValueError(f"{label} is {len(text)} characters, more than the {limit} allowed")


def _describe_validation_error(err: ValidationError, keys: Sequence[str]) -> str:
    """One line per problem, with JSON field names and the valid choices."""
    problems = []
    for e in err.errors()[:8]:
        where = ".".join(str(p) for p in e.get("loc", ())) or "answer"
        if e.get("type") == "json_invalid":
            problems.append(f"not valid JSON ({e.get('msg')})")
        elif e.get("type") == "missing":
            problems.append(f"missing field {where!r}")
        elif e.get("type") == "literal_error":
            given = repr(e.get("input"))
            problems.append(f"{where} = {given if len(given) <= 80 else given[:77] + '...'}: {e.get('msg')}")
        else:
            problems.append(f"{where}: {e.get('msg')}")
    return "; ".join(problems) + f" (objects expected: {list(keys)})"
