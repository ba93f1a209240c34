"""Natural-language instructions for the 34 CALVIN tasks.

:data:`TRAIN_ANNOTATIONS` holds several paraphrases per task, used when
labelling training data; :data:`EVAL_ANNOTATIONS` holds one held-out phrase per
task (in the spirit of CALVIN's ``new_playtable_validation.yaml``) that never
occurs among the training phrases, so evaluation tests language generalisation.
"""

from __future__ import annotations

import random

import numpy as np

_COLOURS = ("red", "blue", "pink")


def _block_tasks() -> tuple[dict[str, tuple[str, ...]], dict[str, str]]:
    """Paraphrases of the per-block tasks (rotate, push, lift), generated per colour."""
    train: dict[str, tuple[str, ...]] = {}
    evals: dict[str, str] = {}
    for c in _COLOURS:
        b = f"{c} block"
        train[f"rotate_{c}_block_right"] = (
            f"take the {b} and rotate it to the right",
            f"turn the {b} clockwise",
            f"grasp the {b} and twist it to the right",
            f"rotate the {b} towards the right",
            f"spin the {b} to the right",
        )
        evals[f"rotate_{c}_block_right"] = f"give the {b} a clockwise quarter turn"
        train[f"rotate_{c}_block_left"] = (
            f"take the {b} and rotate it to the left",
            f"turn the {b} counterclockwise",
            f"grasp the {b} and twist it to the left",
            f"rotate the {b} towards the left",
            f"spin the {b} to the left",
        )
        evals[f"rotate_{c}_block_left"] = f"give the {b} an anticlockwise quarter turn"
        train[f"push_{c}_block_right"] = (
            f"push the {b} to the right",
            f"slide the {b} towards the right",
            f"go push the {b} rightwards",
            f"move the {b} to the right by pushing it",
            f"nudge the {b} to the right side",
        )
        evals[f"push_{c}_block_right"] = f"shove the {b} over to the right without lifting it"
        train[f"push_{c}_block_left"] = (
            f"push the {b} to the left",
            f"slide the {b} towards the left",
            f"go push the {b} leftwards",
            f"move the {b} to the left by pushing it",
            f"nudge the {b} to the left side",
        )
        evals[f"push_{c}_block_left"] = f"shove the {b} over to the left without lifting it"
        train[f"lift_{c}_block_table"] = (
            f"lift the {b} from the table",
            f"pick up the {b} lying on the table",
            f"grasp the {b}, then lift it up",
            f"take the {b} off the table",
            f"raise the {b} from the table surface",
        )
        evals[f"lift_{c}_block_table"] = f"hold the {b} that sits on the table up in the air"
        train[f"lift_{c}_block_slider"] = (
            f"lift the {b} from the sliding cabinet",
            f"pick up the {b} in the slider",
            f"grasp the {b} in the cabinet, then lift it up",
            f"take the {b} out of the sliding cabinet",
            f"raise the {b} from the shelf behind the sliding door",
        )
        evals[f"lift_{c}_block_slider"] = f"retrieve the {b} stored under the sliding door"
        train[f"lift_{c}_block_drawer"] = (
            f"lift the {b} from the drawer",
            f"pick up the {b} in the drawer",
            f"grasp the {b} in the drawer, then lift it up",
            f"take the {b} out of the drawer",
            f"raise the {b} from inside the drawer",
        )
        evals[f"lift_{c}_block_drawer"] = f"fetch the {b} lying inside the open drawer"
    return train, evals


_BLOCK_TRAIN, _BLOCK_EVAL = _block_tasks()

_SCENE_TRAIN: dict[str, tuple[str, ...]] = {
    "move_slider_left": (
        "push the sliding door to the left",
        "move the slider to the left",
        "slide the door of the cabinet to the left",
        "grasp the handle of the sliding door and pull it left",
        "open the sliding door towards the left",
    ),
    "move_slider_right": (
        "push the sliding door to the right",
        "move the slider to the right",
        "slide the door of the cabinet to the right",
        "grasp the handle of the sliding door and pull it right",
        "shift the sliding door towards the right",
    ),
    "open_drawer": (
        "open the drawer",
        "pull the drawer open",
        "grasp the drawer handle and pull it out",
        "slide the drawer out",
        "pull out the drawer",
    ),
    "close_drawer": (
        "close the drawer",
        "push the drawer shut",
        "grasp the drawer handle and push it in",
        "slide the drawer back in",
        "push in the drawer",
    ),
    "place_in_slider": (
        "put the block into the sliding cabinet",
        "place the grasped block in the slider",
        "store the block in the cabinet",
        "set the object down inside the sliding cabinet",
        "drop the block you are holding into the cabinet",
    ),
    "place_in_drawer": (
        "put the block into the drawer",
        "place the grasped block in the drawer",
        "store the block in the drawer",
        "set the object down inside the drawer",
        "drop the block you are holding into the drawer",
    ),
    "stack_block": (
        "stack the blocks",
        "put the block on top of another block",
        "place the grasped block onto the other block",
        "build a tower of two blocks",
        "stack the object on top of another one",
    ),
    "unstack_block": (
        "unstack the blocks",
        "take the top block off the stack",
        "remove the block lying on top of the other one",
        "pick the stacked block off and set it on the table",
        "take down the upper block of the stack",
    ),
    "turn_on_lightbulb": (
        "turn on the light bulb",
        "switch on the yellow lamp",
        "move the switch up to light the bulb",
        "toggle the light switch to turn on the bulb",
        "make the light bulb glow",
    ),
    "turn_off_lightbulb": (
        "turn off the light bulb",
        "switch off the yellow lamp",
        "move the switch down to turn off the bulb",
        "toggle the light switch to turn off the bulb",
        "make the light bulb go dark",
    ),
    "turn_on_led": (
        "turn on the led",
        "switch on the green light",
        "press the button to turn on the led",
        "push the button so the led lights up",
        "make the green lamp shine",
    ),
    "turn_off_led": (
        "turn off the led",
        "switch off the green light",
        "press the button to turn off the led",
        "push the button so the led goes dark",
        "make the green lamp stop shining",
    ),
    "push_into_drawer": (
        "push the block into the drawer",
        "slide the block off the table into the drawer",
        "shove the object into the open drawer",
        "push the block on the table over into the drawer",
        "sweep the block into the drawer",
    ),
}

_SCENE_EVAL: dict[str, str] = {
    "move_slider_left": "shift the cabinet's sliding panel leftwards",
    "move_slider_right": "bring the cabinet's sliding panel over to the right",
    "open_drawer": "make the drawer stick out",
    "close_drawer": "tuck the drawer away",
    "place_in_slider": "leave the object you carry on the shelf of the sliding cabinet",
    "place_in_drawer": "deposit the object you carry inside the drawer",
    "stack_block": "set the held block down so it rests on top of another",
    "unstack_block": "lift the upper block off the pile",
    "turn_on_lightbulb": "flip the switch so the bulb comes on",
    "turn_off_lightbulb": "flip the switch so the bulb goes out",
    "turn_on_led": "hit the button to light the green lamp",
    "turn_off_led": "hit the button to darken the green lamp",
    "push_into_drawer": "sweep the object from the tabletop so it falls into the drawer",
}

TRAIN_ANNOTATIONS: dict[str, tuple[str, ...]] = {**_BLOCK_TRAIN, **_SCENE_TRAIN}
"""Training paraphrases (at least four) for each of the 34 CALVIN tasks."""

EVAL_ANNOTATIONS: dict[str, str] = {**_BLOCK_EVAL, **_SCENE_EVAL}
"""One held-out evaluation phrase per task, absent from :data:`TRAIN_ANNOTATIONS`."""


def train_annotation(task: str, rng: random.Random | np.random.Generator) -> str:
    """Return a training paraphrase of ``task`` drawn with ``rng``.

    Raises:
        KeyError: if ``task`` is not a CALVIN task.
    """
    if task not in TRAIN_ANNOTATIONS:
        raise KeyError(f"no annotations for unknown task {task!r}")
    phrases = TRAIN_ANNOTATIONS[task]
    if isinstance(rng, np.random.Generator):
        return phrases[int(rng.integers(len(phrases)))]
    return phrases[rng.randrange(len(phrases))]


def eval_annotation(task: str) -> str:
    """Return the held-out evaluation phrase of ``task``.

    Raises:
        KeyError: if ``task`` is not a CALVIN task.
    """
    if task not in EVAL_ANNOTATIONS:
        raise KeyError(f"no evaluation annotation for unknown task {task!r}")
    return EVAL_ANNOTATIONS[task]
