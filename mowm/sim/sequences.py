"""CALVIN's symbolic task-chain model and the sampling of 5-task evaluation chains.

Reproduces the semantics of CALVIN's ``evaluation/sequences.py``:

* a symbolic state is a dict with the keys of :data:`STATE_VALUES`;
* :data:`TASK_CONDITIONS` gives, per task, a tuple of alternative branches
  ``{"condition": ..., "effect": ...}``; a condition value is either a single
  value or a tuple of admissible values;
* a task is *feasible* in a state when exactly one of its branches applies
  (CALVIN's ``check_sequence`` rejects ambiguous tasks, e.g. ``stack_block``
  while two blocks lie on the table);
* a chain is valid when every task is feasible in the running state and no two
  tasks share a CALVIN category (:data:`TASK_CATEGORIES`; rotate and push share
  one);
* the requested number of chains is split evenly over the valid initial states
  (``numpy.array_split`` order), each state's chains are drawn uniformly among
  valid chains of distinct tasks (rejection sampling as CALVIN), and the whole
  list is shuffled. Everything is driven by ``numpy`` Generators seeded from
  ``seed``, never by global random state.

The chains' JSON file is :mod:`mowm.sim.sequence_files`.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from functools import cache
from itertools import product
from typing import Any

import numpy as np

from mowm.sim.task_specs import TASK_NAMES

State = dict[str, Any]
Branch = dict[str, dict[str, Any]]

BLOCK_KEYS: tuple[str, ...] = ("red_block", "blue_block", "pink_block")
BLOCK_PLACES: tuple[str, ...] = (
    ("table", "slider_right", "slider_left", "drawer", "grasped", "stacked_top", "stacked_bottom")
)
STATE_VALUES: dict[str, tuple] = {
    "led": (0, 1),
    "lightbulb": (0, 1),
    "slider": ("right", "left"),
    "drawer": ("closed", "open"),
    "red_block": BLOCK_PLACES,
    "blue_block": BLOCK_PLACES,
    "pink_block": BLOCK_PLACES,
    "grasped": (0, 1),
}
"""Every symbolic attribute and all values it can take during a chain."""

INITIAL_VALUES: dict[str, tuple] = {
    **STATE_VALUES,
    **{b: ("table", "slider_right", "slider_left") for b in BLOCK_KEYS},
    "grasped": (0,),
}
"""Values an attribute may take in an initial state (CALVIN's ``possible_conditions``)."""

TASK_CATEGORIES: dict[str, int] = {
    **{f"rotate_{c}_block_{d}": 1 for c in ("red", "blue", "pink") for d in ("right", "left")},
    **{f"push_{c}_block_{d}": 1 for c in ("red", "blue", "pink") for d in ("right", "left")},
    **dict.fromkeys(("move_slider_left", "move_slider_right"), 2),
    **dict.fromkeys(("open_drawer", "close_drawer"), 3),
    **{f"lift_{c}_block_table": 4 for c in ("red", "blue", "pink")},
    **{f"lift_{c}_block_slider": 5 for c in ("red", "blue", "pink")},
    **{f"lift_{c}_block_drawer": 6 for c in ("red", "blue", "pink")},
    **dict.fromkeys(("place_in_slider", "place_in_drawer"), 7),
    **dict.fromkeys(("turn_on_lightbulb", "turn_off_lightbulb", "turn_on_led", "turn_off_led"), 8),
    "push_into_drawer": 9,
    "stack_block": 10,
    "unstack_block": 11,
}
"""CALVIN's task categories: a chain never contains two tasks of one category."""

_SLIDER_SIDES = (("left", "right"), ("right", "left"))  # (block place, slider state) pairs


def _br(condition: dict[str, Any], effect: dict[str, Any]) -> Branch:
    return {"condition": condition, "effect": effect}


def _build_conditions() -> dict[str, tuple[Branch, ...]]:
    """Assemble the per-task condition/effect table in CALVIN's task order."""
    table: dict[str, tuple[Branch, ...]] = {}
    for kind in ("rotate", "push"):
        for colour in ("red", "blue", "pink"):
            key = f"{colour}_block"
            for side in ("right", "left"):
                table[f"{kind}_{colour}_block_{side}"] = (
                    _br({key: "table", "grasped": 0}, {key: "table"}),
                )
    table["move_slider_left"] = (_br({"slider": "right", "grasped": 0}, {"slider": "left"}),)
    table["move_slider_right"] = (_br({"slider": "left", "grasped": 0}, {"slider": "right"}),)
    table["open_drawer"] = (_br({"drawer": "closed", "grasped": 0}, {"drawer": "open"}),)
    table["close_drawer"] = (_br({"drawer": "open", "grasped": 0}, {"drawer": "closed"}),)
    for colour in ("red", "blue", "pink"):
        key = f"{colour}_block"
        held = {key: "grasped", "grasped": 1}
        table[f"lift_{colour}_block_table"] = (_br({key: "table", "grasped": 0}, held),)
        # a block on one half of the slider is reachable only when the door covers the other half
        table[f"lift_{colour}_block_slider"] = tuple(
            _br({key: f"slider_{place}", "slider": door, "grasped": 0}, held)
            for place, door in _SLIDER_SIDES
        )
        table[f"lift_{colour}_block_drawer"] = (
            _br({key: "drawer", "drawer": "open", "grasped": 0}, held),
        )
    # The block goes into the half the door leaves open, and only if that half is empty.
    # CALVIN's table says `slider_{door}` here, which contradicts its own lift branches (a block
    # in `slider_right` is reachable only with the door `left`): we keep the physical reading.
    not_in = {place: tuple(v for v in BLOCK_PLACES if v != f"slider_{place}")
              for place, _ in _SLIDER_SIDES}
    table["place_in_slider"] = tuple(
        _br({k: "grasped", "slider": door, "grasped": 1,
             **dict.fromkeys([o for o in BLOCK_KEYS if o != k], not_in[place])},
            {k: f"slider_{place}", "grasped": 0})
        for k in BLOCK_KEYS
        for place, door in _SLIDER_SIDES
    )
    table["place_in_drawer"] = tuple(
        _br({k: "grasped", "drawer": "open", "grasped": 1}, {k: "drawer", "grasped": 0})
        for k in BLOCK_KEYS
    )
    pairs = [(top, bottom) for top in BLOCK_KEYS for bottom in BLOCK_KEYS if top != bottom]
    table["stack_block"] = tuple(
        _br(
            {top: "grasped", bottom: "table", "grasped": 1},
            {top: "stacked_top", bottom: "stacked_bottom", "grasped": 0},
        )
        for top, bottom in pairs
    )
    table["unstack_block"] = tuple(
        _br(
            {top: "stacked_top", bottom: "stacked_bottom", "grasped": 0},
            {top: "table", bottom: "table"},
        )
        for top, bottom in pairs
    )
    table["turn_on_lightbulb"] = (_br({"lightbulb": 0, "grasped": 0}, {"lightbulb": 1}),)
    table["turn_off_lightbulb"] = (_br({"lightbulb": 1, "grasped": 0}, {"lightbulb": 0}),)
    table["turn_on_led"] = (_br({"led": 0, "grasped": 0}, {"led": 1}),)
    table["turn_off_led"] = (_br({"led": 1, "grasped": 0}, {"led": 0}),)
    in_slider = ("slider_right", "slider_left")
    # CALVIN only allows pushing a block into the drawer when the other two are stored in the slider
    table["push_into_drawer"] = tuple(
        _br(
            {k: "table", **dict.fromkeys([o for o in BLOCK_KEYS if o != k], in_slider),
             "drawer": "open", "grasped": 0},
            {k: "drawer", "grasped": 0},
        )
        for k in BLOCK_KEYS
    )
    return table


TASK_CONDITIONS: dict[str, tuple[Branch, ...]] = _build_conditions()
"""Per task, the alternative ``{"condition", "effect"}`` branches (CALVIN's ``tasks``)."""


def check_condition(state: Mapping[str, Any], cond: Mapping[str, Any]) -> bool:
    """True if every attribute of ``cond`` matches ``state``.

    A condition value that is a tuple or list means "any of these values".
    """
    for key, want in cond.items():
        have = state[key]
        if isinstance(want, (tuple, list)):
            if have not in want:
                return False
        elif isinstance(want, (str, int)):
            if have != want:
                return False
        else:
            raise TypeError(f"condition value for {key!r} must be str, int or a tuple of them")
    return True


def apply_effect(state: Mapping[str, Any], effect: Mapping[str, Any]) -> State:
    """Return a copy of ``state`` with the attributes of ``effect`` overwritten."""
    return {**state, **effect}


def next_states(state: Mapping[str, Any], task: str) -> list[State]:
    """States reachable by ``task`` from ``state``, one per applicable branch."""
    branches = TASK_CONDITIONS[task]
    return [apply_effect(state, b["effect"]) for b in branches
            if check_condition(state, b["condition"])]


def feasible_tasks(state: Mapping[str, Any]) -> list[str]:
    """Tasks (in :data:`TASK_NAMES` order) with exactly one applicable branch in ``state``."""
    return [t for t in TASK_NAMES if len(next_states(state, t)) == 1]


def is_valid_initial_state(state: Mapping[str, Any]) -> bool:
    """CALVIN's rule: nothing held, one or two blocks on the table, at most one per slider half."""
    if set(state) != set(INITIAL_VALUES):
        return False
    if any(state[k] not in vals for k, vals in INITIAL_VALUES.items()):
        return False
    places = [state[b] for b in BLOCK_KEYS]
    n_table, n_right, n_left = (places.count(p) for p in ("table", "slider_right", "slider_left"))
    return n_table in (1, 2) and n_right < 2 and n_left < 2


def valid_initial_states() -> list[State]:
    """All valid initial symbolic states (192), in CALVIN's enumeration order."""
    keys = list(INITIAL_VALUES)
    states = (dict(zip(keys, vals, strict=False)) for vals in product(*INITIAL_VALUES.values()))
    return [s for s in states if is_valid_initial_state(s)]


def state_after(initial_state: Mapping[str, Any], tasks: Sequence[str]) -> list[State]:
    """The symbolic state after each task of ``tasks``, starting from ``initial_state``.

    Raises:
        ValueError: if a task is unknown or not feasible (zero or several branches apply).
    """
    state: State = dict(initial_state)
    out: list[State] = []
    for i, task in enumerate(tasks):
        if task not in TASK_CONDITIONS:
            raise ValueError(f"unknown task {task!r} at position {i}")
        nxt = next_states(state, task)
        if len(nxt) != 1:
            raise ValueError(f"task {task!r} at position {i} is not feasible in state {state}")
        state = nxt[0]
        out.append(state)
    return out


def check_sequence(initial_state: Mapping[str, Any], tasks: Sequence[str]) -> bool:
    """True if ``tasks`` is a valid chain from ``initial_state`` (feasible, categories unique)."""
    try:
        state_after(initial_state, tasks)
    except ValueError:
        return False
    categories = [TASK_CATEGORIES[t] for t in tasks]
    return len(set(categories)) == len(categories)


# ------------------------------------------------------------------ cached chain model
_KEYS: tuple[str, ...] = tuple(STATE_VALUES)
_CAT_BIT: dict[str, int] = {t: 1 << TASK_CATEGORIES[t] for t in TASK_NAMES}
StateKey = tuple


def _key(state: Mapping[str, Any]) -> StateKey:
    return tuple(state[k] for k in _KEYS)


@cache
def _moves(key: StateKey) -> dict[str, StateKey]:
    """Feasible tasks from a state key, mapped to the successor state key."""
    state = dict(zip(_KEYS, key, strict=False))
    succ = {t: next_states(state, t) for t in TASK_NAMES}
    return {t: _key(n[0]) for t, n in succ.items() if len(n) == 1}


@cache
def _count(key: StateKey, used: int, length: int) -> int:
    """Number of valid chains of ``length`` tasks from ``key`` avoiding the ``used`` categories."""
    if length == 0:
        return 1
    moves = _moves(key).items()
    return sum(_count(k, used | _CAT_BIT[t], length - 1)
               for t, k in moves if not used & _CAT_BIT[t])


def count_chains(initial_state: Mapping[str, Any], chain_length: int = 5) -> int:
    """Number of distinct valid chains of ``chain_length`` tasks from ``initial_state``."""
    return _count(_key(initial_state), 0, chain_length)


def sample_chain(
    initial_state: Mapping[str, Any], rng: np.random.Generator, chain_length: int = 5
) -> tuple[str, ...]:
    """Draw one chain uniformly among the valid chains of ``chain_length`` tasks.

    CALVIN draws ``chain_length`` distinct tasks uniformly and rejects invalid
    draws, i.e. it samples uniformly among valid chains; here the same
    distribution is sampled exactly, one task at a time, with probabilities
    proportional to the number of valid completions (no rejection loop).

    Raises:
        ValueError: if no valid chain of that length exists.
    """
    key, used = _key(initial_state), 0
    if _count(key, used, chain_length) == 0:
        raise ValueError(f"no valid chain of length {chain_length} from {dict(initial_state)}")
    chain: list[str] = []
    for left in range(chain_length, 0, -1):
        options = [(t, k) for t, k in _moves(key).items() if not used & _CAT_BIT[t]]
        weights = np.array([_count(k, used | _CAT_BIT[t], left - 1) for t, k in options],
                           dtype=float)
        task, key = options[int(rng.choice(len(options), p=weights / weights.sum()))]
        used |= _CAT_BIT[task]
        chain.append(task)
    return tuple(chain)


def _sample_chain_calvin(key: StateKey, rs: np.random.RandomState, length: int) -> tuple[str, ...]:
    """CALVIN's own rejection loop: ``choice(tasks, chain_length, replace=False)`` until valid."""
    n = len(TASK_NAMES)
    while True:
        draw = rs.permutation(n)[:length]  # what legacy ``choice(..., replace=False)`` does
        k, used, ok = key, 0, True
        for j in draw:
            task = TASK_NAMES[j]
            nxt = _moves(k).get(task)
            if nxt is None or used & _CAT_BIT[task]:
                ok = False
                break
            k, used = nxt, used | _CAT_BIT[task]
        if ok:
            return tuple(TASK_NAMES[j] for j in draw)


def sample_sequences(
    num_sequences: int, seed: int, chain_length: int = 5, calvin_exact: bool = False
) -> list[tuple[State, tuple[str, ...]]]:
    """Sample ``num_sequences`` (initial state, task chain) pairs, deterministic in ``seed``.

    The count is split over :func:`valid_initial_states` as ``numpy.array_split``
    does (the first states get one more when it does not divide evenly), the
    chains of state ``i`` are drawn with their own random stream and the list
    is shuffled at the end. By default state ``i`` uses
    ``numpy.random.default_rng([seed, i])`` with :func:`sample_chain` and the
    shuffle ``default_rng(seed)``. With ``calvin_exact`` the streams are
    ``RandomState(seed + i)`` running CALVIN's rejection loop and the shuffle
    ``RandomState(seed)``, so ``seed=0`` replays the draws of CALVIN's
    ``get_sequences(num_sequences)`` (slow: about a minute for 1000 chains).
    """
    if num_sequences < 0:
        raise ValueError("num_sequences must be >= 0")
    n_categories = len(set(TASK_CATEGORIES.values()))
    if not 1 <= chain_length <= n_categories:
        raise ValueError(f"chain_length must be in [1, {n_categories}]")
    states = valid_initial_states()
    base, extra = divmod(num_sequences, len(states))
    results: list[tuple[State, tuple[str, ...]]] = []
    for i, state in enumerate(states):
        count = base + (1 if i < extra else 0)
        if count == 0:
            continue
        if count_chains(state, chain_length) == 0:
            raise ValueError(f"no valid chain of length {chain_length} from state {state}")
        if calvin_exact:
            rs = np.random.RandomState(seed + i)
            chains = [_sample_chain_calvin(_key(state), rs, chain_length) for _ in range(count)]
        else:
            rng = np.random.default_rng([seed, i])
            chains = [sample_chain(state, rng, chain_length) for _ in range(count)]
        results.extend((dict(state), chain) for chain in chains)
    if calvin_exact:
        np.random.RandomState(seed).shuffle(results)
        return results
    order = np.random.default_rng(seed).permutation(len(results))
    return [results[j] for j in order]
