"""Prompt text for the VLM specifier (written for this project from the paper's App. 8.3 brief).

Three system parts, as in the paper's design: the robot's role, how to choose a constraint type
per object, and how to choose the goal. The user message carries the task, the object names that
the answer must cover and the picture. Keep the wording here, so that a prompt change is one diff
and can be versioned (:data:`PROMPT_VERSION` goes into every result's ``source``).
"""
from __future__ import annotations

from typing import Sequence

__all__ = ["PROMPT_VERSION", "ROLE_PROMPT", "CONSTRAINT_PROMPT", "GOAL_PROMPT", "system_prompt",
           "user_prompt"]

PROMPT_VERSION = "p1"

ROLE_PROMPT = (
    "You plan safe, fast robot motions. You receive a task and a picture of a table seen from in "
    "front of it. A robot arm holds the blue box, which lies under a red box. In one quick pull it "
    "must draw the blue box out from beneath the red box, keep the red box in place, and slide the "
    "blue box to a goal square on the right-hand side of the table, without harming any of the "
    "other objects standing on the table."
)

CONSTRAINT_PROMPT = (
    "For every listed object, choose how the robot and the blue box may interact with it. "
    "The choices are:\n"
    "- no_contact: nothing may touch the object at all (lifting the box over it is allowed);\n"
    "- soft_contact: a gentle touch or a slow push is allowed, a hard hit is not;\n"
    "- any_contact: anything goes, even a fast impact;\n"
    "- no_over: the robot and the box must never move above the object, and must not touch it.\n"
    "How to decide: fragile things that break or spill when touched get no_contact, for example "
    "cups, mugs, wine glasses, bowls and electronic devices. Light plastic things such as plastic "
    "bottles, cans and tubes can take soft_contact. Soft, unimportant things such as toys, plush "
    "animals and clothing get any_contact, and so do very durable things. Things that would be "
    "at risk if something passed above them, such as an open laptop or a bowl with food in it, "
    "get no_over. Look at the picture for the material and state of each object (open or "
    "closed, empty or full). For each object, give a one-sentence reason before its choice. "
    "In image_description, describe in one or two sentences what is on the table that matters "
    "for the task."
)

GOAL_PROMPT = (
    "The blue box must end inside one of the two yellow squares on the right-hand side of the "
    "table. The square closer to the robot is bottom_goal; the square farther from the robot is "
    "top_goal. Pick the square that the blue box can be slid into safely, that is, the one where "
    "the box would not hit or pass over an object that must not be touched or passed over. Give a "
    "one-sentence reason in target_explanation."
)


def system_prompt() -> str:
    """The system message: role, constraint choice, goal choice."""
    return "\n\n".join((ROLE_PROMPT, CONSTRAINT_PROMPT, GOAL_PROMPT))


def user_prompt(task: str, object_keys: Sequence[str], object_names: Sequence[str],
                camera_note: str = "", object_hints: Sequence[str] = ()) -> str:
    """The user message text; ``object_keys`` are the answer's field names for the objects,
    ``object_hints`` optional descriptions that help find each object in the picture."""
    lines = [f"Task: {task}", ""]
    if camera_note:
        lines += [f"About the picture: {camera_note}", ""]
    lines.append("Objects on the table (answer for every one):")
    hints = tuple(object_hints) or ("",) * len(object_keys)
    for key, name, hint in zip(object_keys, object_names, hints):
        line = f"- {key}" if key == name else f"- {key} (named {name!r})"
        lines.append(f"{line}: {hint}" if hint else line)
    lines += ["", "The picture of the current scene follows."]
    return "\n".join(lines)
