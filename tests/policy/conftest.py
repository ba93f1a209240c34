"""Fixtures of the policy tests. The tiny models run on one thread (faster than two for such
sizes, and immune to the OpenMP slowdown when other processes share the cores)."""

from __future__ import annotations

from collections.abc import Iterator

import pytest
import torch

from mowm.config import PolicyConfig
from tests.policy.policy_helpers import tiny_cfg


@pytest.fixture(autouse=True)
def one_thread() -> Iterator[None]:
    n = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(n)


@pytest.fixture
def cfg() -> PolicyConfig:
    return tiny_cfg()
