"""Camera images of an observation, rendered when read.

calvin_env's observation carries ``rgb_obs`` for every step, but a planner that executes an
action chunk reads the image only once per chunk (:mod:`mowm.policy.planner`: every
``policy.execute_steps`` steps), and the TinyRenderer is a large part of a step's cost
(`mowm bench sim`: 398 control steps/s without rendering, 230/s with the 64 px camera).
:class:`LazyImages` is the ``rgb_obs`` mapping: each camera is rendered on first access and
cached. The image shows the simulation as it was when the observation was made, so reading
it after the env has stepped on (or reset) is an error rather than a silently newer frame.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Mapping

import numpy as np


class StaleObservation(RuntimeError):
    """An observation's image was read after the env moved on."""


class LazyImages(Mapping[str, np.ndarray]):
    """``{camera: image}`` rendered on first access; valid while ``clock()`` returns ``tick``."""

    def __init__(self, renderers: Mapping[str, Callable[[], np.ndarray]],
                 clock: Callable[[], int], tick: int) -> None:
        self._renderers = dict(renderers)
        self._clock, self._tick = clock, tick
        self._images: dict[str, np.ndarray] = {}

    def __getitem__(self, key: str) -> np.ndarray:
        if key not in self._images:
            render = self._renderers[key]  # KeyError for a camera the env does not have
            if self._clock() != self._tick:
                raise StaleObservation(f"rgb_obs[{key!r}] read after the env stepped on: read "
                                       "an observation's images before the next step()")
            self._images[key] = render()
        return self._images[key]

    def __iter__(self) -> Iterator[str]:
        return iter(self._renderers)

    def __len__(self) -> int:
        return len(self._renderers)

    @property
    def rendered(self) -> tuple[str, ...]:
        """The cameras rendered so far."""
        return tuple(self._images)


def rendered(obs: Mapping[str, object]) -> dict:
    """``obs`` with its camera images rendered now (a plain dict), for a caller that keeps an
    observation past the env's next step (e.g. the data generator records a frame after it)."""
    return {**obs, "rgb_obs": dict(obs["rgb_obs"])}  # type: ignore[call-overload]


__all__ = ["LazyImages", "StaleObservation", "rendered"]
